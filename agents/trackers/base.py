"""The one interface every tracker implements: :class:`Tracker`, N arms, each on its own task, acting on joints.

A tracker is a batched policy on joint states: :meth:`Tracker.reset` hands some of its arms their tasks (the
env's :class:`~sph4_env.tasks.Task` objects), :meth:`Tracker.act` maps the joints of all N arms to the env's
actions. :attr:`Tracker.steers_by` names the joint reading it expects, an attribute both envs have:
``"joints"`` (measured), ``"settled_joints"`` (where the joints come to rest if the commands stop: MuJoCo's
servo targets less the design's gravity sag), ``"plant_settled_joints"`` (the same with the plant's own sag: an
oracle's) or ``"servo_readings"`` (the commanded joints and the joints read, (8,) per arm: an adaptive tracker's) or
``"simulation"`` (the true plant's simulator state itself, per arm: ``paper_ik_mpc``, a reference that knows
everything; such a tracker reads the env through :meth:`Tracker.act_on` / :meth:`Tracker.act_on_env`). The same object serves a native vector env (:meth:`Tracker.reset_from`,
:meth:`Tracker.act_on`: imitation's experts, a residual policy's expert) and, through :class:`EnvTracker`, a
single env (the evaluation's baselines, :class:`agents.trackers.adapter.EnvTracker`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from sph4_env.tasks import Task

__all__ = ["STEERS_BY", "Tracker"]

#: The joint readings a tracker can steer by (attributes of both envs; (4,) on the single env, (N, 4) on the
#: vector env).
STEERS_BY = ("joints", "settled_joints", "plant_settled_joints", "servo_readings", "simulation")


class Tracker(ABC):
    """N arms tracking their own straight segments: a batched policy on joints.

    Attributes:
        name: The tracker's name (its name in :data:`agents.trackers.TRACKERS` and in reports).
        num_envs: N.
        steers_by: The joint reading :meth:`act` expects (one of :data:`STEERS_BY`).
        handing: (N,) bool: the arms it has handed over to a fallback this episode (a tracker with a validity
            check, ``paper_ik_learned``), or None for a tracker that has no fallback.
    """

    name: str
    num_envs: int
    steers_by: str = "joints"
    handing: np.ndarray | None = None

    @abstractmethod
    def reset(self, idx: Sequence[int], tasks: Sequence[Task]) -> None:
        """Arms ``idx`` (k,) take up ``tasks`` (k of them: q_initial, q_goal, the plan)."""

    @abstractmethod
    def act(self, q: np.ndarray) -> np.ndarray:
        """Actions (N, 4) in [-1, 1] (fractions of the joint speeds, float64) for the joints ``q`` (N, 4)
        [rad, mm, rad, mm] of all arms, read as :attr:`steers_by` says."""

    def reference(self, state: np.ndarray) -> np.ndarray:
        """The joints (N, 4) the tracker's law steered by for the reading ``state`` of its last :meth:`act`: the
        reading itself, unless the tracker derives them (an adaptive tracker's estimated settled joints)."""
        return np.asarray(state, dtype=np.float64)

    # ------------------------------------------------------------------ the envs' side
    def reset_from(self, venv, idx: Sequence[int]) -> None:
        """Take up the current tasks of sub-envs ``idx`` of a native vector env."""
        self.reset(idx, [venv.task(int(k)) for k in idx])

    def act_on(self, venv) -> np.ndarray:
        """:meth:`act` on a native vector env's joints, read as :attr:`steers_by` says: (N, 4)."""
        return self.act(getattr(venv, self.steers_by))

    def act_on_env(self, env) -> np.ndarray:
        """The action (4,) of a one-arm tracker on a single env, its joints read as :attr:`steers_by` says."""
        return self.act(np.asarray(getattr(env.unwrapped, self.steers_by))[None, :])[0]

    # ------------------------------------------------------------------ checkpoints
    def get_state(self) -> dict:
        """The per-arm state (copies), for a checkpoint: every numpy array of the tracker and of the ``agents``
        objects it holds (its laws), which is all that :meth:`reset` and :meth:`act` change. Not a deepcopy or a
        pickle: the laws hold the singular catalogue's generated functions, which neither copies."""
        return _array_state(self)

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state` (the tracker must be of the same kind and size)."""
        _set_array_state(self, state)


def _array_state(obj: Any) -> dict:
    out: dict[str, Any] = {}
    for name, value in vars(obj).items():
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
        elif type(value).__module__.startswith("agents.") and hasattr(value, "__dict__"):
            out[name] = _array_state(value)
    return out


def _set_array_state(obj: Any, state: dict) -> None:
    for name, value in state.items():
        if isinstance(value, dict):
            _set_array_state(getattr(obj, name), value)
        else:
            setattr(obj, name, value.copy())
