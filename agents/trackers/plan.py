"""The paper's plan as a tracker: its points followed in joint space, or targeted by the tip's progress.

**The open-loop plan** (:class:`GeometricExpert`, :class:`PlanFollower`, :class:`GeometricBatch`). The expert
plans once per task (:func:`sph4_env.planner.plan`) and then answers, for *any* current joint state —
including states the plan itself never visits, as DAgger needs — "which plan point comes next?": the tip is
projected onto the task's original segment, and the target is the joints of the first plan point beyond that
progress. So an expert label always points further along the line, never back.

:class:`GeometricExpert`, :class:`PlanFollower` and :func:`expert_action` are the single-arm forms (the
references the batched :class:`GeometricBatch` is tested against, step for step); :class:`GeometricBatch` is
what :class:`agents.trackers.PlanTracker` drives. Units: joints [rad, mm, rad, mm].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sph4_env.arm import PAPER_ARM, ArmSpec, short_way
from sph4_env.kinematics import forward
from sph4_env.planner import Plan, plan, plan_batch
from sph4_env.tasks import Task

from .base import Tracker

__all__ = ["GeometricBatch", "GeometricExpert", "PlanFollower", "PlanTracker", "expert_action"]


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
        expert_plan: a :class:`~sph4_env.planner.Plan` (e.g. ``env.unwrapped.task.plan``).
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


class GeometricBatch:
    """The geometric expert for N arms at once, in either of its two single-arm forms.

    ``follow_plan=True``: :class:`PlanFollower` (the plan of the task, point after point, moving on only when
    the joints stand on a point exactly: the analytic backend's demonstrations). ``follow_plan=False``: the
    labeler of :func:`expert_action` (the next plan point beyond the tip's progress along the
    task's segment, never behind the episode's previous one: DAgger labels, and the expert under dynamics,
    where the joints never stand exactly on a point). Either way the action moves straight in joint space
    towards the target point, q1 the short way round, scaled uniformly into [-1, 1].

    Args:
        num_envs: N.
        n_div: The plans' subintervals (``task_distribution.n_div``).
        step_size: Joint motion of a full action in one control period (4,) [rad, mm, rad, mm].
        follow_plan: Which form (see above).
        spec: The arm.
    """

    def __init__(self, num_envs: int, n_div: int, step_size: Sequence[float], *, follow_plan: bool,
                 spec: ArmSpec = PAPER_ARM):
        self.num_envs, self.n_div, self.follow_plan, self.spec = int(num_envs), int(n_div), bool(follow_plan), spec
        self.step_size = np.asarray(step_size, dtype=np.float64)
        self._plan_q = np.zeros((self.num_envs, self.n_div + 1, 4))
        self._start = np.zeros((self.num_envs, 3))
        self._axis = np.zeros((self.num_envs, 3))
        self._index = np.ones(self.num_envs, dtype=np.intp)

    def reset(self, idx: Sequence[int], q_initial: np.ndarray, q_goal: np.ndarray,
              plan_q: np.ndarray | None = None) -> None:
        """New tasks for arms ``idx`` (k,): configurations (k, 4), and the plans' joints (k, n_div + 1, 4)
        (default: planned here from ``q_initial`` and ``q_goal``, as :class:`GeometricExpert` does)."""
        idx = np.asarray(idx, dtype=np.intp).reshape(-1)
        q_initial = np.asarray(q_initial, dtype=np.float64).reshape(-1, 4)
        q_goal = np.asarray(q_goal, dtype=np.float64).reshape(-1, 4)
        if plan_q is None:
            plan_q = plan_batch(q_initial, q_goal, self.n_div, spec=self.spec).q
        self._plan_q[idx] = plan_q
        start, end = forward(q_initial, spec=self.spec), forward(q_goal, spec=self.spec)
        self._start[idx], self._axis[idx] = start, end - start
        self._index[idx] = 1

    def act(self, q: np.ndarray) -> np.ndarray:
        """Actions (N, 4) in [-1, 1] for the joints ``q`` (N, 4) (advances each arm's plan index)."""
        q = np.asarray(q, dtype=np.float64)
        rows, n = np.arange(self.num_envs), self.n_div
        if self.follow_plan:
            def standing_on_target() -> np.ndarray:
                target = self._plan_q[rows, np.minimum(self._index, n)]
                return (self._index <= n) & np.all(np.abs(q - target) <= 1e-12, axis=1)

            standing = standing_on_target()
            while standing.any():  # the joints stand on the point (to 1e-12): the next one
                self._index += standing
                standing = standing_on_target()
            done = self._index > n
            target = self._plan_q[rows, np.minimum(self._index, n)]
            delta = target - q
            delta[:, 0] = short_way(delta[:, 0])
        else:
            self._index = np.maximum(self._index, self._target_index(q))
            delta = self.spec.joint_difference(self._plan_q[rows, self._index], q)
            standing = (self._index < n) & np.all(np.abs(delta / self.step_size) <= 1e-9, axis=1)
            while standing.any():  # standing on the target: the next one
                self._index += standing
                delta = np.where(standing[:, None], self.spec.joint_difference(self._plan_q[rows, self._index], q),
                                 delta)
                standing = (self._index < n) & np.all(np.abs(delta / self.step_size) <= 1e-9, axis=1)
            done = np.zeros(self.num_envs, dtype=bool)
        action = delta / self.step_size
        peak = np.max(np.abs(action), axis=1, keepdims=True)
        action = np.where(peak > 1.0, action / np.where(peak > 1.0, peak, 1.0), action)
        return np.where(done[:, None], 0.0, action)

    def _target_index(self, q: np.ndarray) -> np.ndarray:
        """:meth:`GeometricExpert.target_index` per arm: the next plan point beyond the tip's progress."""
        tip = forward(q, spec=self.spec)
        length2 = np.einsum("ni,ni->n", self._axis, self._axis)
        progress = np.clip(np.einsum("ni,ni->n", tip - self._start, self._axis) / length2, 0.0, 1.0)
        return np.minimum(np.floor(progress * self.n_div + 1e-9).astype(np.intp) + 1, self.n_div)


def expert_action(expert: GeometricExpert, q: np.ndarray, step_size: np.ndarray, *, floor: int = 1) -> tuple[np.ndarray, int]:
    """Normalized action (4,) towards the expert's next plan point from joints ``q`` (4,), internal units.

    The target is plan point ``max(floor, expert.target_index(q))``, moved on while the arm already stands on
    it; the action is ``(target - q) / step_size`` with q1 wrapped to (-pi, pi], scaled uniformly so the
    largest ``|component|`` is at most 1. ``step_size`` = joint_speeds * control_period (rad, mm).

    Returns ``(action, index)``; pass ``index`` back as ``floor`` on the next step of the same episode
    (as :class:`GeometricBatch` keeps its index): the progress-based index alone can fall back by one where the joint-space
    move towards a point bends the tip back along the line, and then chatters between two points forever.
    """
    q = np.asarray(q, dtype=np.float64)
    plan_q, n = expert.plan.q, expert.plan.n_div
    index = max(int(floor), int(expert.target_index(q)))
    delta = expert.spec.joint_difference(plan_q[index], q)
    while index < n and np.all(np.abs(delta / step_size) <= 1e-9):  # standing on it: the next one
        index += 1
        delta = expert.spec.joint_difference(plan_q[index], q)
    action = delta / step_size
    peak = float(np.max(np.abs(action)))
    return (action / peak if peak > 1.0 else action), index


class PlanTracker(Tracker):
    """``geometric``: the paper's plan of each task as a tracker (:class:`GeometricBatch`).

    Args:
        params: The env's :class:`~sph4_env.params.EnvParams` (arm, step size, the plans' ``n_div``).
        num_envs: N.
        follow_plan: Follow each task's plan point after point (:class:`PlanFollower`: exact on the analytic
            backend, where the joints land on every point), or target the plan point beyond the tip's progress
            (:func:`expert_action`: DAgger's labels, and the expert under dynamics, whose joints never stand
            exactly on a point). Default: follow on the analytic backend, target on others.
    """

    name = "geometric"

    def __init__(self, params, num_envs: int = 1, *, follow_plan: bool | None = None):
        self.num_envs = int(num_envs)
        self.follow_plan = params.backend == "analytic" if follow_plan is None else bool(follow_plan)
        self.law = GeometricBatch(self.num_envs, params.task_distribution.n_div, params.step_size,
                                  follow_plan=self.follow_plan, spec=params.arm)

    def reset(self, idx: Sequence[int], tasks: Sequence[Task]) -> None:
        q0 = np.array([t.q_initial for t in tasks]).reshape(-1, 4)
        q1 = np.array([t.q_goal for t in tasks]).reshape(-1, 4)
        # Followed: the task's own plan (re-planned where it was); targeted: planned here from the task's start.
        self.law.reset(idx, q0, q1, np.array([t.plan.q for t in tasks]) if self.follow_plan else None)

    def act(self, q: np.ndarray) -> np.ndarray:
        return self.law.act(q)
