"""The paper's geometric generator as an expert: joint targets for any state, for imitation (BC, DAgger).

The expert plans once per task (:func:`sph4_env.geometric.plan`) and then answers, for *any* current
joint state — including states the plan itself never visits, as DAgger needs — "which plan point comes
next?": the tip is projected onto the task's original segment, and the target is the joints of the first
plan point beyond that progress. So an expert label always points further along the line, never back.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sph4_env.arm import PAPER_ARM, ArmSpec
from sph4_env.geometric import Plan, plan
from sph4_env.kinematics import forward

__all__ = ["GeometricExpert"]


class GeometricExpert:
    """Joint targets from the paper's plan of one task.

    Args:
        q_initial: (4,) initial configuration, internal units [rad, mm, rad, mm].
        q_goal: (4,) goal configuration.
        n_div: subintervals of the plan (its n_div + 1 points are the targets).
        spec: the arm.

    The segment followed is the *original* one, FK(q_initial) → FK(q_goal), also when the plan was
    re-planned (its start then lies elsewhere): progress is measured along the task's line.
    """

    def __init__(self, q_initial: Sequence[float], q_goal: Sequence[float], n_div: int, *, spec: ArmSpec = PAPER_ARM):
        self.spec = spec
        self.plan: Plan = plan(q_initial, q_goal, n_div, spec=spec)
        self.start = forward(np.asarray(q_initial, dtype=np.float64), spec=spec)
        self.end = forward(np.asarray(q_goal, dtype=np.float64), spec=spec)
        self._axis = self.end - self.start
        self._length2 = float(self._axis @ self._axis)

    def progress(self, q: np.ndarray) -> np.ndarray:
        """Progress t ∈ [0, 1] of the tip's projection onto the segment, shape (...) for q (..., 4)."""
        tip = forward(self.spec.validate_joints(q, check_limits=False), spec=self.spec)
        return np.clip(((tip - self.start) @ self._axis) / self._length2, 0.0, 1.0)

    def target_index(self, q: np.ndarray) -> np.ndarray:
        """Index of the next plan point beyond the current progress, (...) ints in [1, n_div]."""
        n = self.plan.n_div
        return np.minimum(np.floor(self.progress(q) * n + 1e-9).astype(np.intp) + 1, n)

    def target(self, q: np.ndarray) -> np.ndarray:
        """Joint target (..., 4) for joint states (..., 4): the next plan point's joints."""
        return self.plan.q[self.target_index(q)]
