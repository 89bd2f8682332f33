"""The analytic backend: the joints integrate the commanded velocities exactly, the tip is the closed-form FK.

No dynamics: an action ``a`` (fractions of the joint speeds) moves joint j by ``a_j · step_size_j`` in one
control period; a joint with stops halts exactly on its limit (the mechanical stop), the continuous q1 is
wrapped into ``[lower, lower + 2π)``. :class:`AnalyticBackend` is the single env's (plain floats: a numpy
call on a 4-vector costs ~1 µs, the whole step ~10), :class:`AnalyticBatch` the vector env's (rows of N
sub-envs); both have the interface of their MuJoCo counterparts in :mod:`sph4_env.backends.mujoco`.
Units: joints [rad, mm, rad, mm], tip mm.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..arm import N_JOINTS, ArmSpec
from ..kinematics import forward_single
from .assignment import checked_assignment

__all__ = ["AnalyticBackend", "AnalyticBatch"]

class AnalyticBackend:
    """One arm, integrated exactly.

    Args:
        arm: The arm.
        step_size: Joint motion of a full action over one control period (4,) [rad, mm, rad, mm].
    """

    name = "analytic"

    def __init__(self, arm: ArmSpec, step_size: Sequence[float]):
        self.arm = arm
        # Per joint (index, step, lower, upper, has stops), plain floats: the step's loop reads one tuple per joint.
        self._joints = [(j, float(v), lo, hi, not c)
                        for j, (v, lo, hi, c) in enumerate(zip(step_size, arm.lower, arm.upper, arm.continuous))]
        self._wrap_joint = arm.wrap_joint  # bound once: the step calls it for q1
        self._q: list[float] = [float(v) for v in np.clip(np.zeros(N_JOINTS), arm.lower, arm.upper)]

    def reset(self, q: Sequence[float]) -> None:
        """Put the arm at ``q`` (4,) [rad, mm, rad, mm] (the caller gives a configuration inside the box)."""
        self._q = [float(v) for v in q]

    def advance(self, action: list[float]) -> tuple[list[float], tuple[float, float, float]]:
        """One control period under ``action``: 4 finite plain floats in [-1, 1] (checked by the caller).

        Returns ``(q, tip)``: the joints after the step [rad, mm, rad, mm] and the tip (mm), new objects.
        """
        new_q = []
        for x, v, (j, step, lo, hi, limited) in zip(self._q, action, self._joints):
            x += v * step
            if limited:  # mechanical stop
                x = lo if x < lo else (hi if x > hi else x)  # noqa: FURB136 - a builtin call costs more
            else:
                x = self._wrap_joint(j, x)
            new_q.append(x)
        self._q = new_q
        return new_q, forward_single(new_q, self.arm)  # a new list every step: the caller may keep it

    def joints(self) -> np.ndarray:
        """Joints (4,) [rad, mm, rad, mm], a new array."""
        return np.array(self._q)

    def targets(self) -> np.ndarray:
        """Where the actions have commanded the joints (4,): the joints themselves (no lag), a new array."""
        return np.array(self._q)

    def settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """Where the joints rest if the commands stop (4,): the joints themselves (no lag, no sag; ``q`` is
        ignored), a new array."""
        return np.array(self._q)

    def plant_settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """:meth:`settled_joints` (the analytic plant is its design)."""
        return np.array(self._q)

    @property
    def encoder_noise(self) -> np.ndarray:
        """The encoders' noise std (4,) [rad, mm, rad, mm]: zeros (exact encoders); a new array."""
        return np.zeros(N_JOINTS)

    @property
    def observation_delay(self) -> int:
        """Env steps by which the encoders lag the joints: 0."""
        return 0

    def make_renderer(self):
        """The analytic backend's renderer (:class:`~sph4_env.render.ArmRenderer`, no GL needed)."""
        from ..render import ArmRenderer  # drawing code only when rendering

        return ArmRenderer(self.arm)

    def draw(self, renderer, line_start, line_end, trace) -> np.ndarray:
        """A frame of the current state with the segment and the tip's trace (mm)."""
        return renderer.draw(np.array(self._q), line_start, line_end, trace)


class AnalyticBatch:
    """N arms integrated exactly, state as rows (joint, N).

    Args:
        arm: The arm.
        step_size: As :class:`AnalyticBackend`.
        num_envs: N.
    """

    name = "analytic"

    def __init__(self, arm: ArmSpec, step_size: Sequence[float], num_envs: int):
        self.arm = arm
        self.num_envs = int(num_envs)
        self._step = [float(v) for v in step_size]
        self._lo, self._hi = list(arm.lower), list(arm.upper)
        self._limited = [not c for c in arm.continuous]
        self._q = np.zeros((N_JOINTS, self.num_envs))

    def reset(self, idx: np.ndarray, q: np.ndarray) -> None:
        """Put arms ``idx`` (k,) at ``q`` (4, k) [rad, mm, rad, mm] (inside the box: the caller's task)."""
        self._q[:, idx] = q

    def step(self, action: np.ndarray, idx: np.ndarray | None = None) -> None:
        """One control period for arms ``idx`` (all if None) under ``action`` (4, N), clipped to [-1, 1]."""
        q = self._q
        mask = None
        if idx is not None:
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[idx] = True
        for j in range(N_JOINTS):
            x = q[j] + action[j] * self._step[j]
            if self._limited[j]:  # mechanical stop
                np.clip(x, self._lo[j], self._hi[j], out=x)
            else:
                x = self.arm.wrap_joint(j, x)
            q[j] = x if mask is None else np.where(mask, x, q[j])

    def joints(self, out: np.ndarray | None = None) -> np.ndarray:
        """Joints (4, N) [rad, mm, rad, mm]: a new array, or written into ``out``."""
        if out is None:
            return self._q.copy()
        out[...] = self._q
        return out

    def targets(self) -> np.ndarray:
        """Where the actions have commanded the joints (4, N): the joints themselves (no lag), a copy."""
        return self._q.copy()

    def settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """Where the joints rest if the commands stop (4, N): the joints themselves (``q`` is ignored), a copy."""
        return self._q.copy()

    def plant_settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """:meth:`settled_joints` (the analytic plant is its design)."""
        return self._q.copy()

    def encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact encoders: noise std (4, N) zeros, delay (N,) zeros."""
        return np.zeros((N_JOINTS, self.num_envs)), np.zeros(self.num_envs, dtype=np.intp)

    def pool_encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """The one plant's exact encoders: noise std (4, 1) zeros, delay (1,) zero."""
        return np.zeros((N_JOINTS, 1)), np.zeros(1, dtype=np.intp)

    @property
    def pool_plants(self) -> list[dict]:
        """One plant, the env's own: ``[{}]``."""
        return [{}]

    @property
    def plant_index(self) -> np.ndarray:
        """Every sub-env on plant 0, (N,) zeros."""
        return np.zeros(self.num_envs, dtype=np.intp)

    @property
    def plants(self) -> list[dict]:
        """N ``{}`` (every sub-env on the one plant)."""
        return [{} for _ in range(self.num_envs)]

    def assign(self, idx: np.ndarray, plants: np.ndarray) -> None:
        """Accept the one plant (0) for sub-envs ``idx`` (k,); ValueError for any other index in ``plants`` (k,)."""
        checked_assignment(idx, plants, 1)  # the one plant, index 0

    def get_state(self) -> dict[str, np.ndarray]:
        """A copy of the state (``{"q": (4, N)}``)."""
        return {"q": self._q.copy()}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`get_state`."""
        self._q[...] = state["q"]
