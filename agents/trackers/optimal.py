"""``paper_ik_optimal``: the exact motion with the best env return within ``paper_ik_safe``'s step budget, played back.

**The objective is the env's return, step by step.** On the analytic backend a joint action ``a`` moves the joints
by exactly ``a · step`` (:class:`sph4_env.backends.analytic.AnalyticBackend`), and the env scores the joints and the
tip *after* each step (:func:`sph4_env.reward.reward_terms_single`):

    r = − w_dev · deviation − w_sing · max(0, 1 − d / singular_margin)² − w_lim · Σ_j max(0, 1 − m_j / limit_margin)²
        − w_act · mean(a²) + w_prog · Δprogress + w_succ · [in the success ball]

and ends the episode on arrival in the ball. So a motion is a sequence of joint states, one per control step, and
its return is a sum over the steps of a function of two consecutive states. The plan is that sequence.

**The grid** (:meth:`OptimalProfilePlanner.grid`). The segment is cut into ``points`` equal intervals, and where the
line passes near the z-axis (q1 turns fast) also at the points that cut its azimuth into pieces of
``step_1 / azimuth_split``; at each point a grid of ``q2_grid`` slide positions over q2's range, on both branches,
gives a node: its joints in closed form
(eq. 23–26, :meth:`~agents.trackers.safe.SafeProfilePlanner._solve`), kept where q2–q4 are inside their ranges. Its
tip is on the line (deviation 0 to round-off). A point inside the success ball is terminal (the episode ends there);
points within ``1e-7`` mm of the ball's surface are not used, so that round-off cannot change an arrival.

**A step** (:meth:`OptimalProfilePlanner.edges`) goes from a node at point i to a node at point j ≥ i (j = i: the
slide moves, the tip stays; steps back along the line are not considered), on either branch, where every joint moves
at most its step (q1 the short way: off the z-axis that rules out changing branch, across the axis it allows it);
q2 moves at most ``floor(step_2 / Δq2)`` grid positions, and pairs of points that no step can join are skipped by
necessary conditions on the points alone (the tip's travel, its height and its distance from the z-axis in one step,
:meth:`OptimalProfilePlanner._pairs`). Its reward is the env's for that step: the action ``a = Δq / step`` (exactly
the joint motion), the penalties of the node it ends on, the progress ``s_j − s_i`` (fractions of the segment);
arriving at a terminal node adds ``w_succ``. The first step leaves the task's own start
``q_initial`` (not a grid node) for any node one step away.

**The programme** (:meth:`OptimalProfilePlanner.plan`) is a dynamic programme whose layers are control steps:
the value of a node at step k is the best return of k steps from the start ending there (a max-plus product of the
step's edges per layer; ``γ^(k−1)`` on the k-th step's reward with ``gamma``). The grid's fewest steps are
the first step at which a terminal node is reached, and the grid's plan is the best arrival within
``floor(budget · fewest)`` steps (1.10, ``paper_ik_safe``'s budget factor, on the grid's own fewest steps, which are
above the continuous fewest: a step must end on a grid point at a grid q2) and the env's ``max_steps``: exact on
the grid
(``tests/test_optimal.py`` checks it against the enumeration of every step sequence on small grids, undiscounted
and discounted). Without the budget the undiscounted optimum would crawl: progress pays 200 over the segment
whatever the pace, and a slower motion costs less effort.

**Candidates.** The grid cannot hold ``paper_ik``'s and ``paper_ik_safe``'s motions (their steps end anywhere on the
line, at any q2), so :meth:`~OptimalProfilePlanner.plan` also takes whole motions as candidates:
:class:`OptimalTracker` rolls both trackers out on the analytic model at every reset (:func:`rollout`, their own
code, the env's integrator) and the plan is the best of the grid's optimum and the candidates that arrive (whatever their
steps: they are the trackers the plan is compared with; the budget bounds the grid's own motion), all scored by the
same exact return (:meth:`~OptimalProfilePlanner.motion_return`). So the tracker's return is at least both of
theirs on every task — by construction, not because the grid contains their motions — and
:attr:`OptimalPlan.source` says which motion won.

**Following it** (:class:`OptimalTracker`): every step targets the plan's next state exactly,
``a = (q_plan[k + 1] − q) / step`` (q1 the short way, clipped to [−1, 1]) — its pace as well as its profile — so on
the analytic backend the episode is the planned motion and its return the plan's :attr:`OptimalPlan.return_` to
round-off. An arm without a plan (none on the grid, no candidate arrives), or past its plan's last step, steps as
``paper_ik`` does.

Units: joints [rad, mm, rad, mm], lengths mm, time in control steps.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from sph4_env.arm import PAPER_ARM, ArmSpec, short_way
from sph4_env.backends.analytic import AnalyticBackend
from sph4_env.kinematics import forward, forward_single
from sph4_env.reward import RewardWeights, reward_terms_single, segment_state_single, total_reward
from sph4_env.singular import Catalogue
from sph4_env.tasks import Task

from .base import Tracker
from .paper_ik import PaperIKTracker, closed_loop_tracker
from .safe import SafeProfilePlanner, SafeTracker

__all__ = ["CANDIDATES", "MAX_STEPS", "OptimalPlan", "OptimalProfilePlanner", "OptimalTracker", "rollout"]

#: The trackers :class:`OptimalTracker` rolls out as candidate motions by default.
CANDIDATES = ("paper_ik", "paper_ik_safe")
#: The episode's step limit (``gymnasium.make``'s ``max_episode_steps``): no plan is longer.
MAX_STEPS = 200
#: Nodes this close (mm) to the success ball's surface are not used: round-off must not decide an arrival.
BALL_SLACK = 1e-7
#: A step may move a joint by its step size times this (round-off: a grid's q2 positions ``step_2`` apart differ
#: by a hair more or less than ``step_2``; the env clips the action to 1, which moves the joint by round-off).
RATIO_SLACK = 1.0 + 1e-12


@dataclass(frozen=True)
class OptimalPlan:
    """A planned motion: the joints ``q`` (T + 1, 4) [rad, mm, rad, mm] after each of its T = ``steps`` control steps
    (``q[0]`` the start) and their tip's distance ``t`` (T + 1,) mm along the segment; ``return_`` its episode return
    (undiscounted, every term, :meth:`OptimalProfilePlanner.motion_return`) and ``discounted_return`` (with the
    planner's ``report_gamma``; ``nan`` without); ``fewest_steps`` the fewest of any motion the planner saw
    (the grid's and the candidates') and ``horizon`` the budget's steps; ``source`` ``"grid"`` or the candidate's
    name; ``grid_return`` the programme's value, the grid optimum's return (discounted by ``gamma`` where the objective
    is; ``nan`` without a grid path within the horizon) and
    ``candidate_returns`` each candidate's (``nan``: it did not arrive within the horizon)."""

    q: np.ndarray
    t: np.ndarray
    return_: float
    discounted_return: float
    steps: int
    fewest_steps: int
    horizon: int
    source: str
    grid_return: float
    candidate_returns: dict[str, float] = field(default_factory=dict)


class OptimalProfilePlanner(SafeProfilePlanner):
    """The plan of the module docstring for one segment at a time.

    Args:
        step_size: Joint motion of a full action in one control period (4,) [rad, mm, rad, mm].
        weights: The env's reward weights.
        spec: The arm.
        points: Intervals of the segment (>= 1).
        q2_grid: Slide positions per point (>= 2).
        budget: The grid's plan may take this many times the grid's fewest steps (>= 1).
        success_tolerance: The env's success ball (mm, > 0).
        max_steps: The episode's step limit (>= 1).
        azimuth_split: Extra points cut the line's azimuth into pieces of ``step_1 / azimuth_split`` (>= 1).
        gamma: The objective's discount (in (0, 1]; ``None``: undiscounted).
        report_gamma: The discount of the plan's ``discounted_return`` (default ``gamma``).
        cat: The singular catalogue (default: the arm's).
    """

    def __init__(self, step_size: Sequence[float], weights: RewardWeights, spec: ArmSpec = PAPER_ARM, *,
                 points: int = 64, q2_grid: int = 81, budget: float = 1.10, success_tolerance: float = 2.0,
                 max_steps: int = MAX_STEPS, azimuth_split: int = 4, gamma: float | None = None,
                 report_gamma: float | None = None, cat: Catalogue | None = None):
        super().__init__(step_size, spec, points=points, q2_grid=q2_grid, budget=budget, cat=cat)
        for name, value, ok, allowed in (
                ("success_tolerance", success_tolerance, success_tolerance > 0, "> 0 mm"),
                ("max_steps", max_steps, isinstance(max_steps, (int, np.integer)) and max_steps >= 1,
                 "an integer >= 1"),
                ("azimuth_split", azimuth_split, azimuth_split >= 1, ">= 1"),
                ("gamma", gamma, gamma is None or 0.0 < gamma <= 1.0, "in (0, 1] or None"),
                ("report_gamma", report_gamma, report_gamma is None or 0.0 < report_gamma <= 1.0,
                 "in (0, 1] or None")):
            if not ok:
                raise ValueError(f"{name} = {value!r} must be {allowed}")
        self.weights, self.success_tolerance, self.max_steps = weights, float(success_tolerance), int(max_steps)
        self.azimuth_split = int(azimuth_split)
        self.gamma = None if gamma is None else float(gamma)
        self.report_gamma = self.gamma if report_gamma is None else float(report_gamma)
        self._range = spec.upper_array - spec.lower_array
        self._limited = list(spec.limited_joints)
        #: q2 grid positions one step can move.
        self.q2_shift = math.floor(self.step[1] / (self._range[1] / (self.q2_grid - 1)) + 1e-9)
        self._backend = AnalyticBackend(spec, self.step)

    # ------------------------------------------------------------------ the reward's terms
    def penalty(self, q: np.ndarray) -> np.ndarray:
        """The per-step proximity penalty ``w_sing · singular + w_lim · limit`` (…,) of joints ``q`` (…, 4) inside
        their ranges (:func:`sph4_env.reward.reward_terms_single`'s two terms, as positive costs)."""
        w = self.weights
        singular = np.square(np.maximum(0.0, 1.0 - self.catalogue.distance(q) / w.singular_margin))
        limit = np.zeros(q.shape[:-1])
        for j in self._limited:
            m = np.minimum(q[..., j] - self._lo[j], self._hi[j] - q[..., j]) / self._range[j]
            limit += np.square(np.maximum(0.0, 1.0 - m / w.limit_margin))
        return w.singular * singular + w.limit * limit

    def effort(self, dq: np.ndarray) -> np.ndarray:
        """The action cost ``w_act · mean(a²)`` (…,) of the step that moves the joints by ``dq`` (…, 4) (q1 already
        the short way): ``a = dq / step``."""
        return self.weights.action * np.sum(np.square(dq / self.step), axis=-1) / 4.0

    # ------------------------------------------------------------------ the graph
    def grid(self, q_initial: np.ndarray, q_goal: np.ndarray) -> dict[str, np.ndarray]:
        """The nodes: ``s`` (P,) the points' fractions of the segment (increasing, 0 and 1 among them), ``t`` (P,)
        mm along it, ``length`` (mm), ``q`` (P, 2, K, 4) joints (branch 0 front, 1 back; inside the ranges),
        ``usable`` (P, 2, K) bool, ``terminal`` (P,) bool (inside the success ball), ``penalty`` (P, 2, K)
        (:meth:`penalty`), the points' ``xyz`` (P, 3) mm and ``q4_max`` (P,) (the largest usable q4, mm).

        The points are the ``points + 1`` equally spaced ones and, where the line passes near the z-axis (q1 turns
        fast), those that cut the azimuth into pieces of at most ``step_1 / azimuth_split``: a step there covers a
        small stretch of the line, and equal spacing alone would leave no step that advances."""
        spec = self.spec
        start, end = forward(q_initial, spec=spec), forward(q_goal, spec=spec)
        length = float(np.linalg.norm(end - start))
        fine = np.linspace(0.0, 1.0, 8192 + 1)
        xy = start[:2] + fine[:, None] * (end - start)[:2]
        azimuth = np.unwrap(np.arctan2(xy[:, 1], xy[:, 0]))
        swept = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(azimuth)))])
        piece = self.step[0] / self.azimuth_split
        marks = np.arange(piece, swept[-1], piece)
        extra = np.interp(marks, swept, fine)
        s = np.unique(np.concatenate([np.linspace(0.0, 1.0, self.points + 1), extra]))
        s = s[np.r_[True, np.diff(s) > 1e-12]]
        s[-1] = 1.0
        p = start + s[:, None] * (end - start)
        grid = np.linspace(self._lo[1], self._hi[1], self.q2_grid)
        q, valid, _ = self._solve(p, grid, clip=True)  # (P, 2, K, 4)
        q[..., 1:] = np.clip(q[..., 1:], self._lo[1:], self._hi[1:])  # round-off at the stops
        valid &= (np.hypot(p[:, 0], p[:, 1]) > 1e-9)[:, None, None]  # on the z-axis q1 is free: no node
        goal_distance = length * (1.0 - s)
        terminal = goal_distance <= self.success_tolerance - BALL_SLACK
        outside = goal_distance > self.success_tolerance + BALL_SLACK
        usable = valid & (terminal | outside)[:, None, None]
        return {"s": s, "t": s * length, "length": length, "q": q, "usable": usable, "terminal": terminal,
                "penalty": np.where(usable, self.penalty(q), np.inf), "xyz": p,
                "q4_max": np.where(usable, q[..., 3], -np.inf).max(axis=(1, 2))}

    def _pairs(self, g: dict[str, np.ndarray], d: int) -> np.ndarray:
        """The points i (R,) whose point i + d a step can reach at all, by conditions on the points alone: the tip
        moves at most ``Δ2 + Δ4 + r (Δ1 + Δ3)`` (r = q4 + d4 at most), its height at most ``Δ2 + Δ4 + r Δ3`` and its
        distance from the z-axis at most ``Δ4 + r Δ3`` in one step (necessary, not sufficient)."""
        m = len(g["s"]) - 1
        i = np.arange(m + 1 - d)
        j = i + d
        step, spec, p = self.step, self.spec, g["xyz"]
        r = np.maximum(g["q4_max"][i], g["q4_max"][j]) + spec.d4 + step[3]
        chord = (g["t"][j] - g["t"][i])
        dz = np.abs(p[j, 2] - p[i, 2])
        drho = np.abs(np.hypot(p[j, 0], p[j, 1]) - np.hypot(p[i, 0], p[i, 1]))
        slack = 1e-9
        with np.errstate(invalid="ignore"):
            ok = ((chord <= step[1] + step[3] + r * (step[0] + step[2]) + slack)
                  & (dz <= step[1] + step[3] + r * step[2] + slack) & (drho <= step[3] + r * step[2] + slack))
        return i[ok & ~g["terminal"][i] & np.isfinite(r)]

    def edges(self, g: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every step between grid nodes (:meth:`grid` ``g``) inside the speed box, from a non-terminal node: flat
        node indices ``src``, ``dst`` (E,) (node ``((i · 2) + branch) · K + position``), sorted by ``dst``, and the
        step's undiscounted ``reward`` (E,) without the success bonus."""
        q, usable, pen = g["q"], g["usable"], g["penalty"]
        m, k, w = len(g["s"]) - 1, self.q2_grid, self.q2_shift
        step = self.step
        far = step[1] + step[3] + (max(float(g["q4_max"].max()), 0.0) + self.spec.d4 + step[3]) * (step[0] + step[2])
        width = 2 * w + 1
        pad_q = np.full((m + 1, 2, k + 2 * w, 4), np.nan)
        pad_q[:, :, w:w + k] = q
        pad_ok = np.zeros((m + 1, 2, k + 2 * w), dtype=bool)
        pad_ok[:, :, w:w + k] = usable
        win_q = np.stack([pad_q[:, :, o:o + k] for o in range(width)], axis=3)  # (M + 1, 2, K, W, 4)
        win_ok = np.stack([pad_ok[:, :, o:o + k] for o in range(width)], axis=3)  # (M + 1, 2, K, W)
        win_pen = np.where(win_ok, np.stack([np.pad(pen, ((0, 0), (0, 0), (w, w)),
                                                    constant_values=np.inf)[:, :, o:o + k]
                                             for o in range(width)], axis=3), np.inf)
        shift = np.arange(width) - w
        source_ok = usable & ~g["terminal"][:, None, None]
        srcs, dsts, rewards = [], [], []
        for d in range(m + 1):
            rows = self._pairs(g, d)
            if not len(rows):
                if d and np.min(g["t"][d:] - g["t"][:m + 1 - d]) > far:
                    break  # no step covers this much of the line anywhere
                continue
            for b_from in (0, 1):
                for b_to in (0, 1):
                    dq1 = short_way(q[rows + d, b_to, 0, 0] - q[rows, b_from, 0, 0])
                    near = np.abs(dq1) <= step[0]
                    r = rows[near]
                    if not len(r):
                        continue
                    dq = win_q[r + d, b_to] - q[r, b_from][:, :, None, :]  # (R, K, W, 4)
                    dq[..., 0] = dq1[near][:, None, None]
                    with np.errstate(invalid="ignore"):
                        ratio = np.max(np.abs(dq) / step, axis=-1)
                        ok = (ratio <= RATIO_SLACK) & win_ok[r + d, b_to] & source_ok[r, b_from][:, :, None]
                    ri, ai, si = np.nonzero(ok)
                    if not len(ri):
                        continue
                    i = r[ri]
                    srcs.append((i * 2 + b_from) * k + ai)
                    dsts.append(((i + d) * 2 + b_to) * k + ai + shift[si])
                    rewards.append(-win_pen[i + d, b_to, ai, si] - self.effort(dq[ri, ai, si])
                                   + self.weights.progress * (g["s"][i + d] - g["s"][i]))
        if not srcs:
            return {"src": np.zeros(0, np.intp), "dst": np.zeros(0, np.intp), "reward": np.zeros(0)}
        src, dst, reward = np.concatenate(srcs), np.concatenate(dsts), np.concatenate(rewards)
        order = np.argsort(dst, kind="stable")
        return {"src": src[order], "dst": dst[order], "reward": reward[order]}

    def first_steps(self, g: dict[str, np.ndarray], q_initial: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The steps from the start ``q_initial`` (4,): the flat nodes (F,) one step reaches and their rewards (F,)
        (undiscounted, without the success bonus)."""
        dq = g["q"] - q_initial
        dq[..., 0] = short_way(dq[..., 0])
        ok = g["usable"] & (np.max(np.abs(dq) / self.step, axis=-1) <= RATIO_SLACK)
        reward = -g["penalty"] - self.effort(dq) + self.weights.progress * g["s"][:, None, None]
        flat = np.flatnonzero(ok.reshape(-1))
        return flat, reward.reshape(-1)[flat]

    # ------------------------------------------------------------------ the exact return of a motion
    def motion_return(self, q: np.ndarray, start: Sequence[float] | None = None, end: Sequence[float] | None = None,
                      gamma: float | None = None) -> dict:
        """The episode of the playback of the motion ``q`` (T + 1, 4) (``q[0]`` the start) on the analytic backend:
        every step the action ``(q[k + 1] − q_now) / step`` (q1 the short way, clipped to [−1, 1], as
        :class:`OptimalTracker` commands it), integrated by the env's own backend and scored by the env's own
        kernels (:func:`~sph4_env.reward.segment_state_single`, :func:`~sph4_env.reward.reward_terms_single`), on the
        segment ``start → end`` (mm; default FK of ``q[0]`` and of the last state); it stops on arrival, at the
        motion's end or at ``max_steps``.

        Returns:
            ``return`` (undiscounted), ``discounted`` (by ``gamma``; ``nan`` without), ``steps``, ``success``
            (bool) and ``terms`` (the return's terms, :data:`sph4_env.reward.REWARD_TERMS`).
        """
        q = np.asarray(q, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 4 or len(q) < 1 or not np.all(np.isfinite(q)):
            raise ValueError(f"a motion is (T + 1, 4) finite joints, got shape {q.shape}")
        spec, w = self.spec, self.weights
        start = np.asarray(forward(q[0], spec=spec) if start is None else start, dtype=np.float64)
        end = np.asarray(forward(q[-1], spec=spec) if end is None else end, dtype=np.float64)
        axis = end - start
        length = float(np.sqrt(np.sum(axis * axis)))
        line = (start.tolist(), (axis / length).tolist(), end.tolist(), length)
        backend = self._backend
        backend.reset(q[0])
        now = q[0].copy()
        progress0 = segment_state_single(forward_single(now.tolist(), spec), *line)[2]
        total = discounted = 0.0
        terms = dict.fromkeys(("deviation", "singular", "limit", "action", "progress", "success"), 0.0)
        success, steps = False, 0
        for k in range(min(len(q) - 1, self.max_steps)):
            action = np.clip(spec.joint_difference(q[k + 1], now) / self.step, -1.0, 1.0).tolist()
            joints, tip = backend.advance(action)
            now = np.array(joints)
            dev, _, progress, _, goal_distance = segment_state_single(tip, *line)
            success = goal_distance <= self.success_tolerance
            step_terms = reward_terms_single(w, spec, joints, action, dev,
                                             self.catalogue.distance_single(joints, check=False),
                                             progress - progress0, success)
            progress0 = progress
            r = total_reward(step_terms)
            total += r
            discounted += (1.0 if gamma is None else gamma ** k) * r
            for name, value in step_terms.items():
                terms[name] += value
            steps = k + 1
            if success:
                break
        return {"return": total, "discounted": discounted if gamma is not None else math.nan, "steps": steps,
                "success": bool(success), "terms": terms}

    # ------------------------------------------------------------------ the plan
    def plan(self, q_initial: Sequence[float], q_goal: Sequence[float],
             candidates: Mapping[str, np.ndarray] | None = None, *, start: Sequence[float] | None = None,
             end: Sequence[float] | None = None, horizon: int | None = None) -> OptimalPlan:
        """The plan for the segment ``FK(q_initial) → FK(q_goal)`` (joints (4,) [rad, mm, rad, mm]; or the env's
        ``start``, ``end`` (3,) mm where given).

        Args:
            candidates: Whole motions ``{name: (T + 1, 4) joints}`` from ``q_initial`` (a tracker's episode,
                :func:`rollout`) to compare with the grid's optimum by the same exact return.
            horizon: The grid's step budget (default ``floor(budget ·`` the grid's fewest steps ``)``): the bound
                report (:mod:`agents.evaluation.return_bounds`) plans a finer grid within a coarser plan's.

        Raises:
            ValueError: no grid path and no candidate reaches the goal within the budget (or a bad input).
        """
        q_initial, q_goal = np.asarray(q_initial, np.float64), np.asarray(q_goal, np.float64)
        for name, value in (("q_initial", q_initial), ("q_goal", q_goal)):
            if value.shape != (4,) or not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be 4 finite joints [rad, mm, rad, mm], got {value!r}")
        start = forward(q_initial, spec=self.spec) if start is None else np.asarray(start, np.float64)
        end = forward(q_goal, spec=self.spec) if end is None else np.asarray(end, np.float64)
        scored = {name: self.motion_return(c, start, end, self.gamma) for name, c in (candidates or {}).items()}
        fewest_candidate = min((r["steps"] for r in scored.values() if r["success"]), default=math.inf)
        if horizon is not None and not (isinstance(horizon, (int, np.integer)) and 1 <= horizon <= self.max_steps):
            raise ValueError(f"horizon = {horizon!r} must be an integer in [1, max_steps = {self.max_steps}]")
        path, grid_value, fewest_grid = self._grid_optimum(q_initial, q_goal, horizon)
        fewest = min(fewest_grid, fewest_candidate)
        if not math.isfinite(fewest):
            raise ValueError("no exact motion along this segment reaches the goal within the joint ranges "
                             "(none on the grid, no candidate)")
        if horizon is None:
            own = fewest_grid if math.isfinite(fewest_grid) else fewest_candidate
            horizon = min(self.max_steps, math.floor(self.budget * own + 1e-9))
        objective = "return" if self.gamma is None else "discounted"
        motions = {}
        if path is not None:
            motions["grid"] = (path, self.motion_return(path, start, end, self.gamma))
        for name, c in (candidates or {}).items():
            r = scored[name]
            if r["success"]:  # whatever its steps: the trackers the plan is compared with
                motions[name] = (np.asarray(c, np.float64)[:r["steps"] + 1], r)
        if not motions:
            raise ValueError("no exact motion along this segment reaches the goal within the budget")
        source = max(motions, key=lambda n: motions[n][1][objective])  # ties: the grid's (first)
        q, r = motions[source]
        report = (self.motion_return(q, start, end, self.report_gamma)["discounted"]
                  if self.report_gamma is not None else math.nan)
        axis = end - start
        t = (forward(q, spec=self.spec) - start) @ (axis / np.linalg.norm(axis))
        return OptimalPlan(q, t, r["return"], report, r["steps"], int(fewest), horizon, source, grid_value,
                           {n: (motions[n][1]["return"] if n in motions else math.nan) for n in scored})

    def _grid_optimum(self, q_initial: np.ndarray, q_goal: np.ndarray,
                      horizon: int | None = None) -> tuple[np.ndarray | None, float, float]:
        """The programme on the grid: the best motion (T + 1, 4) (``None``: no grid path), its value (the return
        by the programme's own sums, success included; discounted with ``gamma``) and the grid's fewest steps
        (``inf``: none within ``max_steps``, or within ``horizon``); the horizon is ``horizon`` or else ``budget`` ×
        the grid's fewest steps (and ``max_steps``)."""
        g = self.grid(q_initial, q_goal)
        e = self.edges(g)
        first, first_reward = self.first_steps(g, q_initial)
        n = g["usable"].size
        k_nodes = self.q2_grid
        terminal = np.flatnonzero(np.repeat(g["terminal"], 2 * k_nodes) & g["usable"].reshape(-1))
        src, dst, reward = e["src"], e["dst"], e["reward"]
        starts = np.flatnonzero(np.r_[True, dst[1:] != dst[:-1]]) if len(dst) else np.zeros(0, np.intp)
        targets = dst[starts]
        segment = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(dst)]))
        gamma = 1.0 if self.gamma is None else self.gamma
        w_succ = self.weights.success
        value = np.full(n, -np.inf)
        value[first] = first_reward
        back: list[np.ndarray] = []
        best, best_at = -np.inf, None
        fewest_grid = math.inf
        limit = self.max_steps if horizon is None else int(horizon)
        k = 1
        while True:
            arrived = value[terminal] + gamma ** (k - 1) * w_succ
            if len(arrived) and np.isfinite(arrived).any():
                if not math.isfinite(fewest_grid):
                    fewest_grid = k
                    if horizon is None:
                        limit = min(limit, math.floor(self.budget * k + 1e-9))
                j = int(np.argmax(arrived))
                if arrived[j] > best:
                    best, best_at = float(arrived[j]), (k, int(terminal[j]))
            if k >= limit or not len(src) or not np.isfinite(value).any():
                break
            cand = value[src] + gamma ** k * reward
            top = np.maximum.reduceat(cand, starts)
            new = np.full(n, -np.inf)
            new[targets] = top
            hit = np.flatnonzero((cand == top[segment]) & (cand > -np.inf))
            seg = segment[hit]
            keep = np.r_[True, seg[1:] != seg[:-1]] if len(seg) else np.zeros(0, bool)
            arg = np.full(n, -1, dtype=np.intp)
            arg[targets[seg[keep]]] = hit[keep]
            back.append(arg)
            value = new
            k += 1
        if best_at is None:
            return None, math.nan, math.inf
        steps, node = best_at
        nodes = [node]
        for arg in reversed(back[:steps - 1]):
            nodes.append(int(src[arg[nodes[-1]]]))
        q_flat = g["q"].reshape(-1, 4)
        path = np.concatenate([q_initial[None, :], q_flat[nodes[::-1]]])
        return path, best, fewest_grid

    def margin_bounds(self, q_initial: Sequence[float], q_goal: Sequence[float], *, path: bool = True) -> dict[str, float]:
        """:meth:`SafeProfilePlanner.margin_bounds` (the singular margin an exact tracker can keep) at the bottleneck
        planner's own defaults: a property of the segment and the speed box, not of this planner's objective."""
        return SafeProfilePlanner(self.step, self.spec, budget=self.budget,
                                  cat=self.catalogue).margin_bounds(q_initial, q_goal, path=path)


def rollout(tracker: Tracker, task: Task, step_size: Sequence[float], spec: ArmSpec = PAPER_ARM, *,
            success_tolerance: float = 2.0, max_steps: int = MAX_STEPS) -> np.ndarray:
    """The joints (T + 1, 4) of a one-arm ``tracker``'s episode on ``task`` on the analytic model: its actions
    (clipped to [−1, 1] as the env clips them) integrated by the env's own backend, until the tip is within
    ``success_tolerance`` (mm) of the goal or ``max_steps``. The tracker is reset to the task (its state is lost)."""
    backend = AnalyticBackend(spec, step_size)
    q0 = np.asarray(task.q_initial, dtype=np.float64)
    backend.reset(q0)
    tracker.reset([0], [task])
    end = np.asarray(task.end, dtype=np.float64)
    out = [q0.copy()]
    q = q0
    for _ in range(int(max_steps)):
        action = np.clip(np.asarray(tracker.act(q[None, :])[0], dtype=np.float64), -1.0, 1.0).tolist()
        joints, tip = backend.advance(action)
        q = np.array(joints)
        out.append(q)
        if math.dist(tip, end) <= success_tolerance:
            break
    return np.array(out)


class OptimalTracker(Tracker):
    """``paper_ik_optimal``: the planned motion (:class:`OptimalProfilePlanner`) played back step by step.

    Args:
        params: The env's :class:`~sph4_env.params.EnvParams` (its reward weights are the objective's).
        num_envs: N.
        points, q2_grid, budget, gamma, report_gamma: The planner's (``report_gamma`` defaults to 0.99,
            ``ppo.gamma`` of ``configs/ppo.yaml``).
        candidates: Trackers whose motions the plan compares with the grid's optimum (a subset of
            :data:`CANDIDATES`; rolled out at every reset).
        max_steps: The episode's step limit.
        clik_options, ``**options``: As :class:`~agents.trackers.paper_ik.PaperIKTracker`'s (the law of arms
            without a plan, and the ``paper_ik`` candidate's).
    """

    name = "paper_ik_optimal"
    steers_by = "joints"

    def __init__(self, params, num_envs: int = 1, *, points: int = 64, q2_grid: int = 81, budget: float = 1.10,
                 gamma: float | None = None, report_gamma: float | None = 0.99,
                 candidates: Sequence[str] = CANDIDATES, max_steps: int = MAX_STEPS,
                 clik_options: dict | None = None, **options):
        unknown = [c for c in candidates if c not in CANDIDATES]
        if unknown:
            raise ValueError(f"candidates {unknown} are not among {list(CANDIDATES)}")
        self.num_envs, self.params = int(num_envs), params
        self.planner = OptimalProfilePlanner(params.step_size, params.reward_weights, params.arm, points=points,
                                             q2_grid=q2_grid, budget=budget, success_tolerance=params.success_tolerance,
                                             max_steps=max_steps, gamma=gamma, report_gamma=report_gamma)
        self.law = closed_loop_tracker(params, self.num_envs, clik_options, **options)
        self._candidates: dict[str, Tracker] = {}
        for c in candidates:
            self._candidates[c] = (PaperIKTracker(params, 1, clik_options=clik_options, **options)
                                   if c == "paper_ik" else SafeTracker(params, 1, budget=budget))
        self.step = np.asarray(params.step_size, dtype=np.float64)
        #: (N, max_steps + 1, 4) the planned joints per step; (N,) its steps and the step each arm is at.
        self.plan_q = np.zeros((self.num_envs, self.planner.max_steps + 1, 4))
        self.plan_steps = np.zeros(self.num_envs, dtype=np.intp)
        self.at = np.zeros(self.num_envs, dtype=np.intp)
        #: (N,) the plans' returns (undiscounted, every term; ``nan`` without a plan) and discounted by
        #: ``report_gamma``; the index of each plan's source in ``("grid", *candidates)`` (-1: none).
        self.planned_return = np.full(self.num_envs, np.nan)
        self.planned_discounted_return = np.full(self.num_envs, np.nan)
        self.sources = ("grid", *self._candidates)
        self.plan_source = np.full(self.num_envs, -1, dtype=np.intp)
        #: The last plan of each arm (``None``: none) and the candidates' motions it was chosen among, for reports.
        self.plans: list[OptimalPlan | None] = [None] * self.num_envs
        self.candidate_motions: list[dict[str, np.ndarray]] = [{} for _ in range(self.num_envs)]
        #: (N,) seconds of the last reset's candidate rollouts and of its plan (the programme and the scoring).
        self.rollout_seconds = np.zeros(self.num_envs)
        self.plan_seconds = np.zeros(self.num_envs)

    def reset(self, idx: Sequence[int], tasks: Sequence[Task]) -> None:
        idx = np.asarray(idx, dtype=np.intp).reshape(-1)
        q0 = np.array([t.q_initial for t in tasks]).reshape(-1, 4)
        q1 = np.array([t.q_goal for t in tasks]).reshape(-1, 4)
        self.law.reset(idx, q0, q1)
        p = self.params
        for k, task in zip(idx, tasks):
            t0 = time.perf_counter()
            candidates = {name: rollout(tracker, task, p.step_size, p.arm, success_tolerance=p.success_tolerance,
                                        max_steps=self.planner.max_steps)
                          for name, tracker in self._candidates.items()}
            t1 = time.perf_counter()
            try:
                plan = self.planner.plan(task.q_initial, task.q_goal, candidates, start=task.start, end=task.end)
            except ValueError:  # no exact motion arrives: paper_ik's law
                plan = None
            self.rollout_seconds[k], self.plan_seconds[k] = t1 - t0, time.perf_counter() - t1
            self.plans[k], self.candidate_motions[k] = plan, candidates
            self.at[k] = 0
            if plan is None:
                self.plan_steps[k] = 0
                self.planned_return[k] = self.planned_discounted_return[k] = np.nan
                self.plan_source[k] = -1
            else:
                self.plan_q[k, :plan.steps + 1] = plan.q
                self.plan_steps[k] = plan.steps
                self.planned_return[k], self.planned_discounted_return[k] = plan.return_, plan.discounted_return
                self.plan_source[k] = self.sources.index(plan.source)

    def act(self, q: np.ndarray) -> np.ndarray:
        """Actions (N, 4): towards the plan's next state exactly (the arms on a plan), ``paper_ik``'s law (the
        others)."""
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.num_envs, 4):
            raise ValueError(f"q must have shape ({self.num_envs}, 4), got {q.shape}")
        on = self.at < self.plan_steps
        rows = np.arange(self.num_envs)
        target = self.plan_q[rows, np.minimum(self.at + 1, self.planner.max_steps)]
        action = np.clip(self.params.arm.joint_difference(target, q) / self.step, -1.0, 1.0)
        if not on.all():
            action = np.where(on[:, None], action, self.law.act(q))
        self.at = np.where(on, self.at + 1, self.at)
        return action
