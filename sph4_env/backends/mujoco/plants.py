"""Sub-envs of the native vector env over several MuJoCo plants: fixed (:class:`MujocoMixture`, domain
randomisation over ``plant_variants``) or drawn from a pool at every episode start (:class:`MujocoPool`, the env's
``plant_distribution``). Both have :class:`.MujocoBatch`'s interface; units as there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mujoco
import numpy as np

from ...arm import N_JOINTS
from ...plants import PLANT_FIELDS
from ..assignment import checked_assignment
from .backend import MujocoBackend
from .batch import MujocoBatch

__all__ = ["MujocoMixture", "MujocoPool", "plant_fields"]


def plant_fields(backend: MujocoBackend) -> dict:
    """The plant fields (:data:`sph4_env.plants.PLANT_FIELDS`) in which ``backend``'s plant departs from its design."""
    return {f: getattr(backend.params, f) for f, v in PLANT_FIELDS.items() if getattr(backend.params, f) != v}


class MujocoMixture:
    """Sub-envs spread over several plants (domain randomisation): sub-env ``k`` simulates plant ``k mod P``.

    Each plant is a :class:`.MujocoBatch` of its own model (``mujoco.batch.Batch`` steps one model); this class
    routes the batch interface — ``reset``, ``step``, ``joints``, ``settled_joints``, ``encoders``, ``get_state`` /
    ``set_state``, ``data`` — to them by sub-env index, so the vector env above sees one batch. Interleaving
    (rather than blocks) keeps the plants mixed in any prefix of the sub-envs.

    Args:
        backends: One :class:`.MujocoBackend` per plant (same arm, control period and joint speeds).
        num_envs: N ≥ P.
        nthread: As :class:`.MujocoBatch`, for each plant's batch.
    """

    name = "mujoco"

    def __init__(self, backends: Sequence[MujocoBackend], num_envs: int, nthread: int = 0):
        plants = len(backends)
        if plants < 1 or num_envs < plants:
            raise ValueError(f"num_envs = {num_envs} must be >= the number of plants ({plants}) and there must be one")
        self.num_envs = int(num_envs)
        #: Sub-env indices of each plant, (n_p,) each.
        self.members = [np.arange(p, self.num_envs, plants) for p in range(plants)]
        self.parts = [MujocoBatch(b, len(m), nthread=nthread) for b, m in zip(backends, self.members)]
        self._pool = [plant_fields(b) for b in backends]
        self._plant = np.arange(self.num_envs) % plants  # sub-env -> plant
        self._local = np.arange(self.num_envs) // plants  # sub-env -> its row in the plant's batch

    def _split(self, idx: np.ndarray | None):
        """Per plant: (its batch, the plant's members among ``idx``, their local rows); all if ``idx`` is None."""
        if idx is None:
            for part, members in zip(self.parts, self.members):
                yield part, members, None
            return
        idx = np.asarray(idx, dtype=np.int64)
        for p, part in enumerate(self.parts):
            mine = idx[self._plant[idx] == p]
            if len(mine):
                yield part, mine, self._local[mine]

    def reset(self, idx: np.ndarray, q: np.ndarray) -> None:
        """As :meth:`.MujocoBatch.reset`: simulations ``idx`` (k,) at rest at ``q`` (4, k)."""
        idx = np.asarray(idx, dtype=np.int64)
        column = {int(k): j for j, k in enumerate(idx)}
        for part, mine, local in self._split(idx):
            part.reset(local, q[:, [column[int(k)] for k in mine]])

    def step(self, action: np.ndarray, idx: np.ndarray | None = None) -> None:
        """As :meth:`.MujocoBatch.step`: ``action`` (4, N) for all sub-envs, simulations ``idx`` stepped."""
        for part, mine, local in self._split(idx):
            if idx is None:
                part.step(action[:, mine])
            else:
                sub = np.zeros((N_JOINTS, part.num_envs))
                sub[:, local] = action[:, mine]
                part.step(sub, local)

    def joints(self, out: np.ndarray | None = None) -> np.ndarray:
        """Joints (4, N) [rad, mm, rad, mm], as :meth:`.MujocoBatch.joints`."""
        q = np.empty((N_JOINTS, self.num_envs)) if out is None else out
        for part, members in zip(self.parts, self.members):
            q[:, members] = part.joints()
        return q

    def settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """As :meth:`.MujocoBatch.settled_joints`, each plant with its own (design) sag model."""
        q = self.joints() if q is None else q
        out = np.empty((N_JOINTS, self.num_envs))
        for part, members in zip(self.parts, self.members):
            out[:, members] = part.settled_joints(q[:, members])
        return out

    def targets(self) -> np.ndarray:
        """As :meth:`.MujocoBatch.targets`."""
        out = np.empty((N_JOINTS, self.num_envs))
        for part, members in zip(self.parts, self.members):
            out[:, members] = part.targets()
        return out

    def plant_settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """As :meth:`.MujocoBatch.plant_settled_joints`, each plant with its own true sag."""
        q = self.joints() if q is None else q
        out = np.empty((N_JOINTS, self.num_envs))
        for part, members in zip(self.parts, self.members):
            out[:, members] = part.plant_settled_joints(q[:, members])
        return out

    def encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`.MujocoBatch.encoders`."""
        noise, delay = np.zeros((N_JOINTS, self.num_envs)), np.zeros(self.num_envs, dtype=np.intp)
        for part, members in zip(self.parts, self.members):
            noise[:, members], delay[members] = part.encoders()
        return noise, delay

    def pool_encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """Each plant's encoder noise std (4, P) [rad, mm, rad, mm] and observation delay (P,) int."""
        parts = [part.pool_encoders() for part in self.parts]
        return np.concatenate([noise for noise, _ in parts], axis=1), np.concatenate([delay for _, delay in parts])

    @property
    def pool_plants(self) -> list[dict]:
        """The P variants' plant fields (``mujoco_options`` keys off the design, copies; a variant that changes only
        the design, e.g. ``servo_lag``, is ``{}``: the plant of its options)."""
        return [dict(p) for p in self._pool]

    @property
    def plant_index(self) -> np.ndarray:
        """Sub-env ``k``'s plant, ``k mod P``: (N,) int, a new array."""
        return self._plant.copy()

    @property
    def plants(self) -> list[dict]:
        """Each sub-env's variant's plant fields, ``pool_plants[k mod P]`` (N dicts, copies)."""
        return [dict(self._pool[p]) for p in self._plant]

    def assign(self, idx: np.ndarray, plants: np.ndarray) -> None:
        """Keep sub-envs ``idx`` (k,) on their plants: a mixture's sub-env ``k`` always runs plant ``k mod P``.

        Raises:
            ValueError: if ``plants`` (k,) is not :attr:`plant_index` at ``idx``.
        """
        idx, plants = checked_assignment(idx, plants, len(self.parts))
        own = self._plant[idx]
        if not np.array_equal(plants, own):
            raise ValueError(f"a mixture's sub-env k runs plant k mod {len(self.parts)}: sub-envs {idx.tolist()} are "
                             f"on plants {own.tolist()}, not {plants.tolist()}")

    def data(self, k: int) -> mujoco.MjData:
        """Sub-env ``k``'s MjData (a copy)."""
        return self.parts[int(self._plant[k])].data(int(self._local[k]))

    def plant_state(self, k: int) -> tuple[MujocoBackend, mujoco.MjData]:
        """As :meth:`.MujocoBatch.plant_state`."""
        return self.parts[int(self._plant[k])].plant_state(int(self._local[k]))

    def get_state(self) -> dict[str, dict[str, np.ndarray]]:
        """``{"plant<p>": that plant's MujocoBatch.get_state()}``."""
        return {f"plant{p}": part.get_state() for p, part in enumerate(self.parts)}

    def set_state(self, state: dict[str, dict[str, np.ndarray]]) -> None:
        """Restore :meth:`get_state`."""
        for p, part in enumerate(self.parts):
            part.set_state(state[f"plant{p}"])


class MujocoPool(MujocoBatch):
    """N simulations over a pool of plants, each sub-env on the plant it drew at its episode's start.

    The plants' models come from one spec with other parameters (:func:`.build_spec`; with a payload in the pool,
    every model has the payload geom), so ``mujoco.batch`` runs them side by side (``Batch.set_models``);
    :meth:`assign` moves sub-envs to other plants (the vector env draws them from its RNG at every episode
    start). The design's sag model is shared: the pool's plants differ only in their plant fields.

    Args:
        backends: One :class:`.MujocoBackend` per plant (same arm, control period, joint speeds and design).
        num_envs: N.
        nthread: As :class:`.MujocoBatch`.
        plants: The plant fields each backend was built with (``mujoco_options`` keys), one dict per backend, for
            :attr:`.MujocoBatch.pool_plants`; default: each backend's plant fields off the design.
    """

    def __init__(self, backends: Sequence[MujocoBackend], num_envs: int, nthread: int = 0, *,
                 plants: Sequence[Mapping] | None = None):
        if not backends:
            raise ValueError("a plant pool needs at least one plant")
        super().__init__(backends[0], num_envs, nthread)
        self.backends = list(backends)
        if plants is None:
            plants = [plant_fields(b) for b in self.backends]
        if len(plants) != len(self.backends):
            raise ValueError(f"{len(plants)} plant dicts for {len(self.backends)} plants")
        self._pool = [dict(p) for p in plants]
        self._models = [b.model for b in self.backends]
        self._batch.set_models([self._models[0]] * self.num_envs)

    def assign(self, idx: np.ndarray, plants: np.ndarray) -> None:
        """Sub-envs ``idx`` (k,) run on pool plants ``plants`` (k,) from now on (before their reset).

        Raises:
            ValueError: for a plant index outside ``[0, P)``.
        """
        super().assign(idx, plants)
        self._batch.set_models([self._models[p] for p in self._plant_of])

    def get_state(self) -> dict:
        """:meth:`.MujocoBatch.get_state` and each sub-env's plant (``"plant_of"``, (N,) int)."""
        return {**super().get_state(), "plant_of": self._plant_of.copy()}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`: the plants first, then the simulations."""
        self.assign(np.arange(self.num_envs), state["plant_of"])
        super().set_state({k: v for k, v in state.items() if k != "plant_of"})
