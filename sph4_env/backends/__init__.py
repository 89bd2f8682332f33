"""Simulation backends of the env, behind one interface each for the single and the vector env.

* :mod:`sph4_env.backends.analytic`: joint velocities integrated exactly, no dynamics.
* :mod:`sph4_env.backends.mujoco`: the arm as a MuJoCo model built with ``mujoco.MjSpec`` from the
  :class:`~sph4_env.arm.ArmSpec`, driven by integrated-velocity servos (masses, gravity, servo lag).

A single-env backend (:func:`make_backend`) has ``reset(q)``, ``advance(action) -> (q, tip)`` (the step),
``joints()``, ``targets()`` (where the actions have commanded the joints), ``settled_joints()`` (where the
joints come to rest if the commands stop), ``make_renderer()`` and ``draw(renderer, line_start, line_end,
trace)``. A batch backend (:func:`make_batch`) steps N of them as rows: ``reset(idx, q)``, ``step(action, idx)``,
``joints(out=None)``, ``settled_joints(q=None)``, ``get_state()`` and ``set_state(state)``; with
``plant_variants`` (MuJoCo) the rows run on several models (:class:`~.mujoco.MujocoMixture`).

MuJoCo is imported only when a MuJoCo backend is made: ``import sph4_env`` must not pay for (or require) it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from .analytic import AnalyticBackend, AnalyticBatch

if TYPE_CHECKING:
    from ..params import EnvParams
    from .mujoco import MujocoBackend, MujocoBatch, MujocoMixture

__all__ = ["AnalyticBackend", "AnalyticBatch", "make_backend", "make_batch"]


def make_backend(params: EnvParams) -> AnalyticBackend | MujocoBackend:
    """The single-env backend of ``params.backend``."""
    if params.backend == "analytic":
        return AnalyticBackend(params.arm, params.step_size)
    from .mujoco import MujocoBackend

    return MujocoBackend.from_options(params.arm, params.control_period, params.joint_speeds,
                                      params.mujoco_options)


def make_batch(params: EnvParams, num_envs: int, plant_variants: Sequence[Mapping] | None = None
               ) -> AnalyticBatch | MujocoBatch | MujocoMixture:
    """The batch backend of ``params.backend`` for ``num_envs`` sub-envs (MuJoCo: one ``mujoco.batch.Batch``).

    ``plant_variants`` (MuJoCo only): a list of ``mujoco_options`` dicts, each merged over ``params.mujoco_options``;
    sub-env ``k`` simulates variant ``k mod len(plant_variants)`` (:class:`~.mujoco.MujocoMixture`).
    """
    if params.backend == "analytic":
        if plant_variants:
            raise ValueError("plant_variants need backend='mujoco'")
        return AnalyticBatch(params.arm, params.step_size, num_envs)
    from .mujoco import MujocoBackend, MujocoBatch, MujocoMixture

    if not plant_variants:
        return MujocoBatch(make_backend(params), num_envs)
    base = dict(params.mujoco_options or {})
    backends = [MujocoBackend.from_options(params.arm, params.control_period, params.joint_speeds,
                                           {**base, **dict(variant)}) for variant in plant_variants]
    return MujocoMixture(backends, num_envs)
