"""The exact symbolic analysis behind the package's data: none of it runs in the env.

* :mod:`~sph4_env.analysis.rank_deficiency` — the generic engine: every singular set of a position map Φ(q)
  with joint limits, by Jacobian rank deficiency (Abdel-Malek's method, the reach-envelope paper).
* :mod:`~sph4_env.analysis.catalogue` — the engine applied to the spherical arm (what
  :func:`sph4_env.singular.derive_catalogue` builds the env's catalogue from).
* :mod:`~sph4_env.analysis.reference_models` — position maps with known singular sets (a planar two-link arm,
  an anthropomorphic arm, the reach-envelope paper's 7-DOF fingertip model), the engine's test cases.
* :mod:`~sph4_env.analysis.envelope` — the reach-envelope paper's 7-DOF envelope and its 9-DOF sweep.
* :mod:`~sph4_env.analysis.robotics_toolbox` — the arm in the Robotics Toolbox for Python, an independent
  model for cross-checks and benchmarks.

Everything here needs sympy (or the Robotics Toolbox); the env imports none of it. The paper's arm ships its
catalogue and the 7-DOF envelope's sets as data (``sph4_env/data``), so only ``--derive``, another
:class:`~sph4_env.arm.ArmSpec` and the envelope's own derivation run the engine.
"""
