"""The native vector env's MuJoCo backend (:class:`MujocoBatch`): N copies of one model in a ``mujoco.batch.Batch``.

State goes in and out as (joint, N) rows in internal units [rad, mm, rad, mm]; the physics is bit-identical to N
:class:`.MujocoBackend` driven alike. Several plants side by side: :mod:`~sph4_env.backends.mujoco.plants`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..assignment import checked_assignment
from .backend import MujocoBackend
from .params import FROM_SI, TO_SI

#: The first MuJoCo with ``mujoco.batch`` (the native vector env's MuJoCo backend needs it; the single env and
#: ``SyncVectorEnv`` need only the package's floor, ``mujoco>=3.10``: 3.4-3.9 have another ``mj_fullM``).
BATCH_MUJOCO = "4.0"

__all__ = ["BATCH_MUJOCO", "MujocoBatch"]


class MujocoBatch:
    """N copies of a :class:`.MujocoBackend`'s model stepped together by ``mujoco.batch.Batch`` (MuJoCo 4).

    The native vector env's MuJoCo path: one call steps every simulation (on ``nthread`` threads), and
    state goes in and out as (joint, N) arrays. Same model, same servo semantics and bit-identical physics
    as N single backends driven alike (tested).

    Args:
        backend: A :class:`.MujocoBackend` whose model, frame skip and joint speeds are used (its own
            MjData is not touched).
        num_envs: N.
        nthread: Threads of the batch (0: all CPUs). About 2x faster physics on 2 cores than one thread
            (``scripts/bench.py --only mujoco``, ``mujoco_batch_speedup``).

    Raises:
        ImportError: if this MuJoCo has no ``mujoco.batch`` (before MuJoCo 4).
    """

    name = "mujoco"

    def __init__(self, backend: MujocoBackend, num_envs: int, nthread: int = 0):
        try:
            if int(mujoco.__version__.split(".")[0]) < int(BATCH_MUJOCO.split(".")[0]):
                # an older MuJoCo can still find a newer one's mujoco/batch.py (MuJoCo 4's mujoco-core distribution
                # stays when pip installs 3.x over it): refuse by the version, not by what imports
                raise ImportError(mujoco.__version__)
            import mujoco.batch as mjbatch  # MuJoCo >= 4
        except ImportError:
            raise ImportError(f"the native vector env's MuJoCo backend steps its simulations with mujoco.batch, which "
                              f"needs MuJoCo >= {BATCH_MUJOCO} (this is MuJoCo {mujoco.__version__}): pip install "
                              f"'mujoco>={BATCH_MUJOCO}', or make the vector env with vectorization_mode='sync' "
                              "(the single env needs MuJoCo >= 3.10)", name="mujoco.batch") from None

        self.model = backend.model
        self.num_envs = int(num_envs)
        self.frame_skip = backend.frame_skip
        self._batch = mjbatch.Batch(self.model, self.num_envs, nthread=nthread, persistent=True)
        self._qpos = self._batch.bind("qpos")  # (N, 4) live views of the simulations' rows
        self._act = self._batch.bind("act")
        self._ctrl = self._batch.bind("ctrl")
        self.arm = backend.arm
        self._ctrl_scale = backend.ctrl_scale[:, None]  # (4, 1): action fraction -> ctrl (rad/s, m/s)
        self._lo = np.asarray(backend.arm.lower)[:, None]
        self._hi = np.asarray(backend.arm.upper)[:, None]
        self._limited = np.asarray(backend.arm.limited_mask)
        self.gravity_sag = backend.gravity_sag
        #: The plants' backends (P,): sub-env ``k`` runs ``backends[plant_index[k]]`` (one here, a pool's several).
        self.backends = [backend]
        self._pool: list[dict] = [{}]  # the plants' fields, as pool_plants gives them
        self._plant_of = np.zeros(self.num_envs, dtype=np.intp)  # sub-env -> plant

    def reset(self, idx: np.ndarray, q: np.ndarray) -> None:
        """Put simulations ``idx`` (k,) at rest at ``q`` (4, k) [rad, mm, rad, mm], servo targets at ``q``.

        As :meth:`.MujocoBackend.reset` (time, warm starts and activations cleared) but not re-validated: the
        caller gives configurations inside the limits (round-off is clipped).
        """
        idx = np.asarray(idx, dtype=np.int64)
        q = np.where(self._limited[:, None], np.clip(q, self._lo, self._hi), q)
        self._batch.reset(ids=idx, stage=mujoco.mjtStage.mjSTAGE_NONE)
        si = (q * TO_SI[:, None]).T
        self._qpos[idx] = si
        self._act[idx] = si
        self._batch.forward(ids=idx)

    def step(self, action: np.ndarray, idx: np.ndarray | None = None) -> None:
        """One control period for simulations ``idx`` (all if None) under ``action`` (4, N) fractions of the speeds.

        Raises:
            RuntimeError: if a simulation diverged (MuJoCo's message for the first one).
        """
        self._ctrl[:] = (action * self._ctrl_scale).T
        self._batch.step(ids=idx, nstep=self.frame_skip, stage=mujoco.mjtStage.mjSTAGE_POS)
        status = self._batch.status
        if status.any():
            k = int(np.flatnonzero(status)[0])
            raise RuntimeError(f"MuJoCo simulation {k} failed: {self._batch.error(k) or 'status ' + str(status[k])}")

    def joints(self, out: np.ndarray | None = None) -> np.ndarray:
        """Joints (4, N) [rad, mm, rad, mm], q1 wrapped as :meth:`.MujocoBackend.joints`: a new array, or
        written into ``out``."""
        q = self.arm.wrap_rows(self._qpos.T * FROM_SI[:, None])
        if out is None:
            return q
        out[...] = q
        return out

    def settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """Where the joints come to rest if the commands stop now (4, N): the servo targets less the gravity sag
        at the joints ``q`` (4, N; default: read now), as :meth:`.MujocoBackend.settled_joints`. A new array."""
        if q is None:
            q = self.joints()
        target = self.arm.wrap_rows(self._act.T * FROM_SI[:, None])
        return target - self.gravity_sag(q)

    def targets(self) -> np.ndarray:
        """The servo targets (4, N) [rad, mm, rad, mm], q1 wrapped; a new array."""
        return self.arm.wrap_rows(self._act.T * FROM_SI[:, None])

    def plant_settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """:meth:`settled_joints` with each sub-env's plant's own sag (an oracle's knowledge), (4, N)."""
        if q is None:
            q = self.joints()
        out = self.arm.wrap_rows(self._act.T * FROM_SI[:, None])
        for p, backend in enumerate(self.backends):
            mine = self._plant_of == p
            if mine.any():
                out[:, mine] -= backend.plant_sag(q[:, mine])
        return out

    def encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """Each sub-env's encoder noise std (4, N) [rad, mm, rad, mm] and observation delay (N,) int, env steps."""
        noise, delay = self.pool_encoders()
        return noise[:, self._plant_of], delay[self._plant_of]

    def pool_encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """Each plant's encoder noise std (4, P) [rad, mm, rad, mm] and observation delay (P,) int, env steps."""
        noise = np.stack([b.encoder_noise for b in self.backends], axis=1)
        return noise, np.array([b.observation_delay for b in self.backends], dtype=np.intp)

    @property
    def pool_plants(self) -> list[dict]:
        """The plants' fields (P dicts of ``mujoco_options`` keys, copies): ``[{}]``, the one plant of the env's
        ``mujoco_options``; a :class:`.MujocoPool`'s pool."""
        return [dict(p) for p in self._pool]

    @property
    def plant_index(self) -> np.ndarray:
        """Sub-env ``k`` runs ``pool_plants[plant_index[k]]``: (N,) int, a new array (zeros: one plant)."""
        return self._plant_of.copy()

    @property
    def plants(self) -> list[dict]:
        """Each sub-env's plant now (N dicts of plant fields; copies)."""
        return [dict(self._pool[p]) for p in self._plant_of]

    def assign(self, idx: np.ndarray, plants: np.ndarray) -> None:
        """Sub-envs ``idx`` (k,) run on plants ``plants`` (k,) of :attr:`pool_plants` from now on (before their
        reset); one model has one plant (0).

        Raises:
            ValueError: for a plant index outside ``[0, P)``.
        """
        idx, plants = checked_assignment(idx, plants, len(self.backends))
        self._plant_of[idx] = plants

    def data(self, k: int) -> mujoco.MjData:
        """Simulation ``k``'s whole MjData (a copy: for rendering or inspection)."""
        return self._batch.get_data(k)

    def plant_state(self, k: int) -> tuple[MujocoBackend, mujoco.MjData]:
        """Sub-env ``k``'s plant (its :class:`.MujocoBackend`: model, frame skip, control scale) and a copy of its
        MjData, as :meth:`.MujocoBackend.plant_state`."""
        return self.backends[int(self._plant_of[k])], self.data(k)

    #: The MjData state fields a step depends on (the rest is derived from them).
    STATE_FIELDS = ("time", "qpos", "qvel", "act", "qacc_warmstart", "ctrl")

    def get_state(self) -> dict[str, np.ndarray]:
        """Copies of every simulation's state, ``{field: (N, ...)}`` (:attr:`STATE_FIELDS`)."""
        return {name: np.array(self._batch.bind(name)) for name in self.STATE_FIELDS}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`get_state`; the derived quantities are recomputed (``mj_forward``)."""
        for name in self.STATE_FIELDS:
            self._batch.bind(name)[:] = state[name]
        self._batch.forward()
