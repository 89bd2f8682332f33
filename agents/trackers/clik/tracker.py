"""``clik``: damped-least-squares CLIK as a :class:`~agents.trackers.Tracker`, with either reference."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sph4_env.tasks import Task

from ..base import Tracker
from .config import ClikConfig
from .law import ClikBatch, ClikController

__all__ = ["ClikTracker"]


class ClikTracker(Tracker):
    """CLIK with the env's control period and joint speeds (so its normalized action is the env's action).

    ``reference="projection"``: one :class:`ClikBatch` for all arms (the law is a function of the joints and the
    segment: what imitation's ``clik`` expert is). ``reference="clock"`` (the default, the evaluation's ``clik``
    baseline): one :class:`ClikController` per arm, each with its own clock since its episode began.

    Args:
        params: The env's :class:`~sph4_env.params.EnvParams`.
        num_envs: N.
        name: The tracker's name in reports.
        **config: Further :class:`ClikConfig` fields (``method`` defaults to ``"dls"``; ``reference``,
            ``cartesian_speed``, ``null_gain``, ...), checked here.
    """

    def __init__(self, params, num_envs: int = 1, *, name: str = "clik", **config):
        self.name, self.num_envs = name, int(num_envs)
        self.config = ClikConfig(dt=params.control_period, max_joint_speed=params.joint_speeds,
                                 **{"method": "dls", **config})
        if self.config.reference == "projection":
            self.law = ClikBatch(self.config, self.num_envs, params.arm)
        else:
            self.controllers = [ClikController(self.config, params.arm) for _ in range(self.num_envs)]

    def reset(self, idx: Sequence[int], tasks: Sequence[Task]) -> None:
        q0 = np.array([t.q_initial for t in tasks]).reshape(-1, 4)
        q1 = np.array([t.q_goal for t in tasks]).reshape(-1, 4)
        if self.config.reference == "projection":
            self.law.reset(idx, q0, q1)
        else:
            for k, a, b in zip(idx, q0, q1):
                self.controllers[int(k)].reset(a, b)

    def act(self, q: np.ndarray) -> np.ndarray:
        if self.config.reference == "projection":
            return self.law.act_normalized(q)
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.num_envs, 4):
            raise ValueError(f"q must have shape ({self.num_envs}, 4), got {q.shape}")
        return np.stack([c.act_normalized(row) for c, row in zip(self.controllers, q)])

    def get_state(self) -> dict:
        if self.config.reference == "projection":
            return super().get_state()
        raise NotImplementedError("a clock-reference CLIK tracker keeps no checkpointable state (use "
                                  "reference='projection', the law imitation checkpoints)")
