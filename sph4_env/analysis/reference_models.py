"""Position maps from the source papers, as inputs for :func:`sph4_env.analysis.catalogue.find_singular_sets`.

Each function returns ``(phi, joints, limits)``: sympy expressions, joint symbols and the limit mapping
the generic analysis takes. They exist to test that the analysis is generic (nothing in it knows these
models) and to let anyone rerun the published examples.

* :func:`planar_two_link` — the lecture's two-link planar arm; det J = a1 a2 s2 (singular at
  ϑ2 = 0 and ϑ2 = π).
* :func:`anthropomorphic_arm` — the lecture's anthropomorphic arm (wrist-point position); det J_P =
  −a2 a3 s3 (a2 c2 + a3 c23): the elbow singularity s3 = 0 and the shoulder singularity
  a2 c2 + a3 c23 = 0 (wrist on the base axis).
* :func:`fingertip_7dof` — the reach-envelope paper's 7-DOF all-revolute upper-extremity model, eq. 26, with its
  ranges of motion (section 4). The OCR'd copy prints the ``s8`` term of the first row as
  ``(−c3c4c6 − (c3c5s4 + s3s5)s6)s8``; it must be the q6-derivative of the bracket before it,
  ``c6(−c3c5s4 + s3s5) − c3c4s6``, i.e. ``(−c3c4c6 − (−c3c5s4 + s3s5)s6)s8`` — which is how rows two and
  three are printed. q9 (the last wrist rotation) does not move the fingertip and is left out of Φ by
  the analysis, as the paper notes.
"""

from __future__ import annotations

from ._sympy import sympy as sp

__all__ = ["anthropomorphic_arm", "fingertip_7dof", "planar_two_link"]


def planar_two_link():
    """Two-link planar arm: Φ = [a1 c1 + a2 c12, a1 s1 + a2 s12], joints unlimited, a1, a2 symbolic."""
    q1, q2 = sp.symbols("theta1 theta2", real=True)
    a1, a2 = sp.symbols("a1 a2", positive=True)
    phi = [a1 * sp.cos(q1) + a2 * sp.cos(q1 + q2), a1 * sp.sin(q1) + a2 * sp.sin(q1 + q2)]
    return phi, [q1, q2], {q1: None, q2: None}


def anthropomorphic_arm():
    """Anthropomorphic arm, wrist point: Φ = [c1(a2c2 + a3c23), s1(a2c2 + a3c23), a2s2 + a3s23]."""
    q1, q2, q3 = sp.symbols("theta1 theta2 theta3", real=True)
    a2, a3 = sp.symbols("a2 a3", positive=True)
    reach = a2 * sp.cos(q2) + a3 * sp.cos(q2 + q3)
    phi = [sp.cos(q1) * reach, sp.sin(q1) * reach, a2 * sp.sin(q2) + a3 * sp.sin(q2 + q3)]
    return phi, [q1, q2, q3], {q1: None, q2: None, q3: None}


def fingertip_7dof():
    """The reach-envelope paper's eq. 26 (fingertip of the 7-DOF arm) with its ranges of motion, radians."""
    q3, q4, q5, q6, q7, q8, q9 = joints = sp.symbols("q3:10", real=True)
    c3, c4, c5, c6, c7, c8 = (sp.cos(q) for q in joints[:6])
    s3, s4, s5, s6, s7, s8 = (sp.sin(q) for q in joints[:6])
    x = (-20 * c3 * c5 * s4 + 20 * s3 * s5 + 15 * c6 * (-c3 * c5 * s4 + s3 * s5) - 15 * c3 * c4 * s6
         + 10 * (c8 * (c7 * (c6 * (-c3 * c5 * s4 + s3 * s5) - c3 * c4 * s6) + (c5 * s3 + c3 * s4 * s5) * s7)
                 + (-c3 * c4 * c6 - (-c3 * c5 * s4 + s3 * s5) * s6) * s8))  # sign restored, see docstring
    y = (-20 * c5 * s3 * s4 - 20 * c3 * s5 + 15 * c6 * (-c5 * s3 * s4 - c3 * s5) - 15 * c4 * s3 * s6
         + 10 * (c8 * (c7 * (c6 * (-c5 * s3 * s4 - c3 * s5) - c4 * s3 * s6) + (-c3 * c5 + s3 * s4 * s5) * s7)
                 + (-c4 * c6 * s3 - (-c5 * s3 * s4 - c3 * s5) * s6) * s8))
    z = (20 * c4 * c5 + 15 * c4 * c5 * c6 - 15 * s4 * s6
         + 10 * (c8 * (c7 * (c4 * c5 * c6 - s4 * s6) - c4 * s5 * s7) + (-c6 * s4 - c4 * c5 * s6) * s8))
    deg = sp.pi / 180
    ranges_deg = {q3: (-90, 90), q4: (-110, 120), q5: (-90, 90), q6: (-150, 0), q7: (-60, 60), q8: (-20, 20),
                  q9: (-90, 90)}
    limits = {q: (lo * deg, hi * deg) for q, (lo, hi) in ranges_deg.items()}
    return [x, y, z], list(joints), limits
