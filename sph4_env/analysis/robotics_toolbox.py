"""The arm as a Robotics Toolbox for Python model (``roboticstoolbox.DHRobot``), the benchmarks' reference.

``scripts/bench.py --only generator`` times the paper's generator against RTB's Levenberg–Marquardt IK on
this model; ``tests/test_robotics_toolbox.py`` checks that it is the package's arm (fkine equals
:func:`~sph4_env.kinematics.forward`, limits from the spec, position-only IK lands on the point).
roboticstoolbox-python is the optional ``bench`` extra: importing this module does not import it.
Units: the package's [rad, mm, rad, mm] outside, SI (rad, m) inside the RTB model.
"""

from __future__ import annotations

import math

import numpy as np

from .. import kinematics
from ..arm import PAPER_ARM, REVOLUTE, ArmSpec

__all__ = ["M_PER_MM", "RTB_POSITION_MASK", "RTB_TIP_TOL_MM", "rtb_fkine_mm", "rtb_joint_scale", "rtb_model"]

#: Tip tolerance asked of RTB's LM solvers, mm. Their ``tol`` bounds the residual ``E = ½ eᵀ W e`` with ``e``
#: in metres, so ``tol = ½ (RTB_TIP_TOL_MM · 1e-3)²`` (RTB's default 1e-6 would accept 1.4 mm).
RTB_TIP_TOL_MM = 1e-6
#: Position-only IK: RTB's Cartesian weights (x, y, z, rx, ry, rz); the 4-DOF arm cannot hold an orientation.
RTB_POSITION_MASK = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
#: Metres per millimetre. The RTB model is built in SI units: its LM solvers are tuned for them (in mm
#: the same warm-started solves took some 70x more iterations, with random restarts, and some failed).
M_PER_MM = 1e-3


def rtb_joint_scale() -> np.ndarray:
    """Factors (4,) taking the package's joint vectors [rad, mm, rad, mm] to RTB's [rad, m, rad, m]."""
    return np.where(REVOLUTE, 1.0, M_PER_MM)


def rtb_model(spec: ArmSpec = PAPER_ARM):
    """The arm as a ``roboticstoolbox.DHRobot`` (metres and radians), built from ``spec``.

    Every constant comes from :func:`~sph4_env.kinematics.dh_parameters` evaluated at ``q = 0``, so the model
    is the package's standard-DH table (module docstring of :mod:`sph4_env.kinematics`) by construction:
    at ``q = 0`` the joint's own parameter is its offset. RTB's conventions: a ``RevoluteDH`` has θ as its
    variable, ``θ = q + offset`` (link 3: offset +90°); a ``PrismaticDH`` has d as its variable with θ fixed,
    ``d = q + offset`` (link 4: offset d4). RTB joint vectors are ``q * rtb_joint_scale()``.

    Joint limits are the spec's, except that a continuous joint (q1) gets its range widened by 2π on either
    side: RTB knows no continuous joint, and its solvers reject a solution outside ``qlim`` and restart
    from a random configuration, which a base angle stepping across 0° would trigger. Wrap the result
    with :meth:`ArmSpec.wrap`.

    Raises:
        ImportError: if roboticstoolbox-python is not installed (the ``bench`` extra).
    """
    import roboticstoolbox as rtb

    scale = rtb_joint_scale()
    widen = np.where(spec.continuous, 2 * math.pi, 0.0)
    lower, upper = (spec.lower_array - widen) * scale, (spec.upper_array + widen) * scale
    theta, d, a, alpha = (np.asarray(v, dtype=np.float64) for v in kinematics.dh_parameters(np.zeros(4), spec=spec))
    links = []
    for i, revolute in enumerate(REVOLUTE):
        qlim = [float(lower[i]), float(upper[i])]
        if revolute:
            links.append(rtb.RevoluteDH(d=d[i] * M_PER_MM, a=a[i] * M_PER_MM, alpha=alpha[i], offset=theta[i],
                                        qlim=qlim))
        else:
            links.append(rtb.PrismaticDH(theta=theta[i], a=a[i] * M_PER_MM, alpha=alpha[i],
                                         offset=d[i] * M_PER_MM, qlim=qlim))
    return rtb.DHRobot(links, name="sph4 (from ArmSpec)")


def rtb_fkine_mm(robot, q: np.ndarray) -> np.ndarray:
    """Tip positions (n, 3) in mm from RTB's ``fkine`` on package joint vectors ``q`` (n, 4)."""
    poses = robot.fkine(np.asarray(q, dtype=np.float64).reshape(-1, 4) * rtb_joint_scale())
    return np.asarray(poses.A).reshape(-1, 4, 4)[:, :3, 3] / M_PER_MM
