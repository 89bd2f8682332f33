"""The paper's geometric generator as an expert: joint targets for any state, for imitation (BC, DAgger).

The expert plans once per task (:func:`sph4_env.geometric.plan`) and then answers, for *any* current
joint state — including states the plan itself never visits, as DAgger needs — "which plan point comes
next?": the tip is projected onto the task's original segment, and the target is the joints of the first
plan point beyond that progress. So an expert label always points further along the line, never back.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sph4_env.arm import PAPER_ARM, ArmSpec, short_way
from sph4_env.geometric import Plan, plan
from sph4_env.kinematics import forward

__all__ = ["GeometricExpert", "PlanFollower"]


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


class PlanFollower:
    """Drives an env through the expert's own plan, point after point (open loop in the plan's points).

    Each call returns the normalized joint-velocity action that moves straight (in joint space) towards
    the current plan point at the env's joint-speed limits, scaled down uniformly so no joint exceeds its
    limit; once the joints are at that point it moves on to the next. Because an action that reaches a
    point lands on it exactly, the tip passes through every plan point (to rounding), which is how the
    env's tracking of the paper's plan is checked.

    Args:
        expert_plan: a :class:`~sph4_env.geometric.Plan` (e.g. ``env.unwrapped.task.plan``).
        joint_speeds: (4,) maximum joint speeds of the env (rad/s, mm/s).
        control_period: the env's control period, s.
    """

    def __init__(self, expert_plan: Plan, joint_speeds: Sequence[float], control_period: float):
        self.plan = expert_plan
        self.step_size = np.asarray(joint_speeds, dtype=np.float64) * float(control_period)
        self.index = 1

    def act(self, q: np.ndarray) -> np.ndarray:
        """Action (4,) in [−1, 1] for the current joints ``q`` (4,).

        float64 on purpose: a float32 action would miss the plan point by ~1e-6 of a step.
        """
        q = np.asarray(q, dtype=np.float64)
        n = self.plan.n_div
        while self.index <= n and np.allclose(q, self.plan.q[self.index], rtol=0, atol=1e-12):
            self.index += 1
        if self.index > n:
            return np.zeros(4, dtype=np.float32)
        delta = self.plan.q[self.index] - q
        delta[0] = short_way(delta[0])  # q1 turns the short way
        action = delta / self.step_size
        peak = np.max(np.abs(action))
        if peak > 1.0:
            action /= peak
        return action
