"""Simulation backends of the env.

* ``analytic`` (in :mod:`sph4_env.env`): joint velocities integrated exactly, no dynamics.
* :mod:`sph4_env.backends.mujoco`: the arm as a MuJoCo model built with ``mujoco.MjSpec`` from the
  :class:`~sph4_env.arm.ArmSpec`, driven by integrated-velocity servos (masses, gravity, servo lag).

Nothing is imported here: ``import sph4_env`` must not pay for (or require) MuJoCo.
"""
