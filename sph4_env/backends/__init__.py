"""Simulation backends of the env, behind one interface each for the single and the vector env.

* :mod:`sph4_env.backends.analytic`: joint velocities integrated exactly, no dynamics.
* :mod:`sph4_env.backends.mujoco`: the arm as a MuJoCo model built with ``mujoco.MjSpec`` from the
  :class:`~sph4_env.arm.ArmSpec`, driven by integrated-velocity servos (masses, gravity, servo lag).

:class:`Backend` is the single env's interface (:func:`make_backend`), :class:`BatchBackend` the vector env's
(:func:`make_batch`: N arms as rows; with ``plant_variants`` on MuJoCo the rows run on several models,
:class:`~.mujoco.plants.MujocoMixture`). Both backends implement both with the same signatures
(``tests/test_backends.py`` checks it), encoders and plants included (exact and one plant on the analytic
backend), so the envs need not probe a backend for a member; a backend may add its own methods (MuJoCo's
``raw_joints``, ``tip``).

MuJoCo is imported only when a MuJoCo backend is made: ``import sph4_env`` must not pay for (or require) it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from ..arm import ArmSpec
from .analytic import AnalyticBackend, AnalyticBatch

if TYPE_CHECKING:
    from ..params import EnvParams

__all__ = ["AnalyticBackend", "AnalyticBatch", "Backend", "BatchBackend", "make_backend", "make_batch"]


@runtime_checkable
class Backend(Protocol):
    """One simulated arm, stepped by the single env. Units: joints [rad, mm, rad, mm], Cartesian mm."""

    #: ``"analytic"`` or ``"mujoco"``.
    name: str
    arm: ArmSpec

    def reset(self, q: Sequence[float]) -> None:
        """Put the arm at rest at ``q`` (4,), inside the joint box."""

    def advance(self, action: list[float]) -> tuple[list[float], tuple[float, float, float]]:
        """One control period under ``action``: 4 finite plain floats in [-1, 1], fractions of the joint speeds
        (checked by the caller). Returns ``(q, tip)`` after the step as plain floats, q1 wrapped; new objects."""

    def joints(self) -> np.ndarray:
        """The joints (4,), q1 wrapped into its range; a new array."""

    def targets(self) -> np.ndarray:
        """Where the actions so far have commanded the joints (4,) (MuJoCo's servo targets); a new array."""

    def settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """Where the joints come to rest if the commands stop now (4,), the design's model evaluated at the joints
        ``q`` (default: the simulated ones); a new array."""

    def plant_settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """:meth:`settled_joints` with the plant's own model (an oracle's knowledge); a new array."""

    @property
    def encoder_noise(self) -> np.ndarray:
        """The encoders' Gaussian noise std per joint (4,) [rad, mm, rad, mm], which the env adds to the joints it
        shows (not to what moves); zeros: exact encoders (always on the analytic backend). A new array."""

    @property
    def observation_delay(self) -> int:
        """Env steps by which the encoders' reading lags the joints: 0 or 1 (0 on the analytic backend)."""

    def make_renderer(self) -> Any:
        """A renderer for :meth:`draw` (the backend's own kind)."""

    def draw(self, renderer: Any, line_start: Sequence[float], line_end: Sequence[float],
             trace: np.ndarray) -> np.ndarray:
        """An RGB frame (H, W, 3) uint8 of the current state with the segment and the tip's trace (K, 3), mm."""


@runtime_checkable
class BatchBackend(Protocol):
    """N simulated arms stepped together by the vector env, state as rows (joint, N)."""

    name: str
    num_envs: int

    def reset(self, idx: np.ndarray, q: np.ndarray) -> None:
        """Put arms ``idx`` (k,) at rest at ``q`` (4, k), inside the joint box."""

    def step(self, action: np.ndarray, idx: np.ndarray | None = None) -> None:
        """One control period for arms ``idx`` (all if None) under ``action`` (4, N) in [-1, 1]."""

    def joints(self, out: np.ndarray | None = None) -> np.ndarray:
        """The joints (4, N), q1 wrapped: a new array, or written into ``out``."""

    def targets(self) -> np.ndarray:
        """Where the actions so far have commanded the joints (4, N), q1 wrapped (MuJoCo's servo targets); a new
        array."""

    def settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """Where the joints come to rest if the commands stop now (4, N), given the joints ``q`` (4, N; default:
        read now); a new array."""

    def plant_settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """:meth:`settled_joints` with each sub-env's plant's own model (an oracle's knowledge), (4, N)."""

    def encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """Each sub-env's encoders on its plant now: the noise std (4, N) [rad, mm, rad, mm] and the observation
        delay (N,) int, env steps; zeros: exact (always on the analytic backend). New arrays."""

    def pool_encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`encoders` of each plant of :attr:`pool_plants`: noise std (4, P) [rad, mm, rad, mm], delay (P,)
        int. Whether any is inexact tells whether the sub-envs may ever need encoders. New arrays."""

    @property
    def pool_plants(self) -> list[dict]:
        """The P plants the sub-envs run on: dicts of plant fields (``mujoco_options`` keys, copies). ``{}`` is the
        plant of the env's ``mujoco_options``: the analytic backend and a MuJoCo batch of one model have that one
        plant, a :class:`~.mujoco.plants.MujocoMixture` one ``{}`` per variant, a :class:`~.mujoco.plants.MujocoPool`
        the pool drawn from ``plant_distribution``."""

    @property
    def plant_index(self) -> np.ndarray:
        """The plant of each sub-env: sub-env ``k`` runs ``pool_plants[plant_index[k]]``, (N,) int; a new array."""

    @property
    def plants(self) -> list[dict]:
        """Each sub-env's plant now, ``pool_plants[plant_index[k]]`` for the N sub-envs (copies)."""

    def assign(self, idx: np.ndarray, plants: np.ndarray) -> None:
        """Sub-envs ``idx`` (k,) run on the plants ``plants`` (k,) of :attr:`pool_plants` from now on (call it before
        their :meth:`reset`). Only a :class:`~.mujoco.plants.MujocoPool` moves sub-envs between plants; the other
        batches keep each sub-env on its own and raise ValueError for any other plant."""

    def get_state(self) -> dict:
        """Copies of everything the next steps depend on (picklable)."""

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state` of a batch built alike."""


def make_backend(params: EnvParams, plant: Mapping | None = None) -> Backend:
    """The single-env backend of ``params.backend`` (MuJoCo: ``plant``'s fields over ``params.mujoco_options``)."""
    if params.backend == "analytic":
        return AnalyticBackend(params.arm, params.step_size)
    from .mujoco import MujocoBackend

    return MujocoBackend.from_options(params.arm, params.control_period, params.joint_speeds,
                                      {**(params.mujoco_options or {}), **dict(plant or {})})


def make_batch(params: EnvParams, num_envs: int, plant_variants: Sequence[Mapping] | None = None) -> BatchBackend:
    """The batch backend of ``params.backend`` for ``num_envs`` sub-envs (MuJoCo: one ``mujoco.batch.Batch``).

    ``plant_variants`` (MuJoCo only): a list of ``mujoco_options`` dicts, each merged over ``params.mujoco_options``;
    sub-env ``k`` simulates variant ``k mod len(plant_variants)`` (:class:`~.mujoco.plants.MujocoMixture`). With
    ``params.plant_distribution`` the sub-envs run on its pool of plants (:class:`~.mujoco.plants.MujocoPool`; the
    vector env assigns them at every episode start).
    """
    if params.backend == "analytic":
        if plant_variants:
            raise ValueError("plant_variants need backend='mujoco'")
        return AnalyticBatch(params.arm, params.step_size, num_envs)
    from .mujoco import MujocoBackend, MujocoBatch, MujocoMixture, MujocoPool

    base = dict(params.mujoco_options or {})
    dist = params.plant_distribution
    if dist is not None:
        if plant_variants:
            raise ValueError("give plant_variants or plant_distribution, not both")
        plants = dist.pool_plants()
        backends = [MujocoBackend.from_options(params.arm, params.control_period, params.joint_speeds,
                                               {**base, **plant}, payload_geom=dist.has_payload) for plant in plants]
        return MujocoPool(backends, num_envs, plants=plants)
    if not plant_variants:
        return MujocoBatch(make_backend(params), num_envs)
    backends = [MujocoBackend.from_options(params.arm, params.control_period, params.joint_speeds,
                                           {**base, **dict(variant)}) for variant in plant_variants]
    return MujocoMixture(backends, num_envs)
