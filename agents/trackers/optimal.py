"""``paper_ik_optimal``: the paper's exact closed loop with its redundant joint planned for the env's own return.

``paper_ik_safe`` (:mod:`agents.trackers.safe`) plans q2 (and the branch) to keep the catalogue's distance
largest, a bottleneck. This tracker plans over the same layered graph (the segment's points × a q2 grid × both
branches, the speed box, edges checked inside) for the objective the env scores: the sum over the control steps
of the path of the per-step reward of :func:`sph4_env.reward.reward_terms_single`, under the reward weights of
the env it is built for,

    − w_sing · max(0, 1 − d / singular_margin)² − w_lim · Σ_j max(0, 1 − m_j / limit_margin)² − w_act · mean(a²)
    + w_prog · Δprogress  (+ w_succ on arrival)

The deviation term is zero on the exact motion, and the progress (200 over the segment) and success terms are the
same for every path that arrives, so undiscounted they do not choose between paths (they are added to the plan's
:attr:`OptimalPlan.return_` so that it reads as an episode's return). With a discount γ (``gamma``, e.g.
``ppo.gamma`` of ``configs/ppo.yaml``) they are discounted by when they come, and do choose.

**Time** is part of the state. An edge of the graph takes ``k`` time units of ``1 / resolution`` control steps, at
least ``ceil(resolution · max_j |Δq_j| / step_j)`` (the speed box), and spreads its joint motion evenly over its
``τ = k / resolution`` steps: the action is ``a_j = Δq_j / (τ · step_j)`` (q1 the short way) on each, an action cost
of ``w_act · Σ_j (Δq_j / step_j)² / (4 τ)`` for the edge. The proximity penalties of an edge are ``τ`` times their
mean over ``samples`` evenly spaced fractions ``j / samples`` (j = 1 … samples, the end node included; the start
node is not counted, the env scores the joints after a step) of the motion the closed loop makes along it: the
tip linear on the line between the two points, q2 linear between the two nodes, q3 and q4 in closed form on their
branch (:meth:`SafeProfilePlanner._solve`, clipped into the ranges; between branches, where a crossing allows it,
the mean of the two nodes'). That is the env's sum over the joints after each step only where an edge takes as
many whole steps as it has samples; otherwise it is a Riemann sum of the penalty's time integral (of which the env's
per-step sum is another, with step 1) (the planner's defaults cut the segment finer than a step's travel, so an edge's τ
is mostly a fraction of a step, and samples are the fixed fractions above, not the steps' own positions).

The plan maximises the path's return subject to its time ≤ ``budget`` × the fewest units any path needs (1.10, as
``paper_ik_safe``'s): a resource-constrained longest path, solved exactly on the grid by dynamic programming over
(point, node, time used). An edge never takes more than its fewest units plus the budget's slack (no path could),
so one layer costs ``(slack + 1)`` gathers of (time × V × V). Without a time term the undiscounted optimum would
crawl — the action cost falls as 1 / τ and the progress does not care when it comes — so the budget is what keeps
the plan at about the loop's pace; inside it, slower edges pay for their smaller actions with τ times the
penalties where the arm is inside a margin.

**Following it**: :class:`~agents.trackers.safe.PlannedProfileLoop` with the plan's q2 profile, as ``paper_ik_safe``
(every step to the farthest point of the segment a step reaches exactly, on its plan). The loop does not slow to
the plan's pace: it moves as fast as the speed box allows, as ``paper_ik`` and ``paper_ik_safe`` do.

Units: joints [rad, mm, rad, mm], time in control steps (the plan's in units of 1 / ``resolution``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sph4_env.arm import PAPER_ARM, ArmSpec, short_way
from sph4_env.reward import RewardWeights
from sph4_env.singular import Catalogue

from .paper_ik import closed_loop_tracker
from .safe import PlannedProfileLoop, SafeProfilePlanner, SafeTracker

__all__ = ["GoalReachingLoop", "OptimalPlan", "OptimalProfilePlanner", "OptimalTracker"]


@dataclass(frozen=True)
class OptimalPlan:
    """A planned path: per point of the segment (M + 1,) ``t`` (mm), ``q2`` (mm), ``branch``, the joints ``q``
    (M + 1, 4) and ``time`` (steps from the start to the point); ``return_`` its return (the objective's sum plus
    progress and success, undiscounted) and ``discounted_return`` (with ``gamma``; ``nan`` without), ``steps`` its
    time (steps) and ``fewest_steps`` the fastest path's (both on the planner's time grid)."""

    t: np.ndarray
    q2: np.ndarray
    branch: np.ndarray
    q: np.ndarray
    time: np.ndarray
    return_: float
    discounted_return: float
    steps: float
    fewest_steps: float


class OptimalProfilePlanner(SafeProfilePlanner):
    """The plan of the module docstring for one segment at a time.

    Args:
        step_size: Joint motion of a full action in one control period (4,) [rad, mm, rad, mm].
        weights: The env's reward weights.
        spec: The arm.
        points: Intervals of the segment (>= 1).
        q2_grid: Slide positions per point (>= 2).
        budget: The plan's time may be this many times the fewest (>= 1).
        resolution: Time units per control step (>= 1).
        samples: Penalty samples per edge (>= 1; the end node is the last). ``paper_ik_safe``'s interior check
            uses the same points.
        start_samples: The same for the edges from the start (>= 1).
        gamma: The discount of the objective (in (0, 1]; ``None``: undiscounted).
        report_gamma: The discount the plan's ``discounted_return`` is reported with (default ``gamma``).
        cat: The singular catalogue (default: the arm's).
    """

    def __init__(self, step_size: Sequence[float], weights: RewardWeights, spec: ArmSpec = PAPER_ARM, *,
                 points: int = 32, q2_grid: int = 41, budget: float = 1.10, resolution: int = 2, samples: int = 4,
                 start_samples: int = 8, gamma: float | None = None, report_gamma: float | None = None,
                 cat: Catalogue | None = None):
        super().__init__(step_size, spec, points=points, q2_grid=q2_grid, budget=budget, interior_steps=samples,
                         start_steps=start_samples, cat=cat)
        for name, value, ok, allowed in (
                ("resolution", resolution, resolution >= 1, ">= 1"),
                ("gamma", gamma, gamma is None or 0.0 < gamma <= 1.0, "in (0, 1] or None"),
                ("report_gamma", report_gamma, report_gamma is None or 0.0 < report_gamma <= 1.0,
                 "in (0, 1] or None")):
            if not ok:
                raise ValueError(f"{name} = {value!r} must be {allowed}")
        self.weights, self.resolution = weights, int(resolution)
        self.gamma = None if gamma is None else float(gamma)
        self.report_gamma = self.gamma if report_gamma is None else float(report_gamma)
        self._range = spec.upper_array - spec.lower_array
        self._limited = list(spec.limited_joints)

    # ------------------------------------------------------------------ the reward's terms
    def penalty(self, q: np.ndarray) -> np.ndarray:
        """The per-step proximity penalty ``w_sing · singular + w_lim · limit`` (…,) of joints ``q`` (…, 4) clipped
        into their ranges (:func:`sph4_env.reward.reward_terms_single`'s two terms, as positive costs)."""
        w = self.weights
        qc = np.clip(q, self._lo, self._hi)
        singular = np.square(np.maximum(0.0, 1.0 - self.catalogue.distance(qc) / w.singular_margin))
        limit = np.zeros(qc.shape[:-1])
        for j in self._limited:
            m = np.minimum(qc[..., j] - self._lo[j], self._hi[j] - qc[..., j]) / self._range[j]
            limit += np.square(np.maximum(0.0, 1.0 - m / w.limit_margin))
        return w.singular * singular + w.limit * limit

    def edge_penalties(self, g: dict[str, np.ndarray], i: int) -> np.ndarray:
        """The mean per-step proximity penalty (V, V) over each edge of interval ``i`` of the graph ``g``
        (:meth:`nodes`): at fractions ``j / S`` (j = 1 … S; S ``samples``, ``start_samples`` from the start) of
        the closed loop's motion, the last the end node; between branches the mean of the two nodes'. Entries
        from or to invalid nodes are meaningless (those edges are not taken)."""
        k, p = self.q2_grid, g["points"]
        end = np.where(g["valid"][i + 1], self.penalty(g["q"][i + 1]), np.inf)  # (V,)
        here = np.where(g["valid"][i], self.penalty(g["q"][i]), np.inf)
        out = 0.5 * (here[:, None] + end[None, :])  # between branches
        if i == 0:
            steps = self.start_steps
            s = np.arange(1, steps) / steps
            q2 = (1.0 - s)[:, None] * g["q"][0, 0, 1] + s[:, None] * g["grid"][None, :]  # (S - 1, K)
            b0 = int(g["branch"][0, 0])
            q, _, _ = self._solve(p[0] + s[:, None] * (p[1] - p[0]), q2, clip=True)
            inner = self.penalty(q[:, b0]).sum(axis=0) if steps > 1 else np.zeros(k)  # (K,)
            out[0, b0 * k:(b0 + 1) * k] = (inner + end[b0 * k:(b0 + 1) * k]) / steps
            return out
        steps = self.interior_steps
        s = np.arange(1, steps) / steps
        fine = np.linspace(self._lo[1], self._hi[1], steps * (k - 1) + 1)
        q, _, _ = self._solve(p[i] + s[:, None] * (p[i + 1] - p[i]), fine, clip=True)  # (S - 1, 2, fine, 4)
        pen = self.penalty(q)  # (S - 1, 2, fine)
        a, b = np.arange(k)[:, None], np.arange(k)[None, :]
        for beta in (0, 1):
            rows = slice(beta * k, (beta + 1) * k)
            total = np.broadcast_to(end[rows][None, :], (k, k)).copy()
            for j in range(1, steps):
                total += pen[j - 1, beta][(steps - j) * a + j * b]
            out[rows, rows] = total / steps
        return out

    def edge_effort(self, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
        """``w_act · Σ_j (Δq_j / step_j)² / 4`` (V, V) between nodes ``q_from`` (V, 4) and ``q_to`` (V, 4) (q1 the
        short way): an edge of τ steps costs this over τ in action."""
        dq = q_to[None, :, :] - q_from[:, None, :]
        dq[..., 0] = short_way(dq[..., 0])
        return self.weights.action * np.sum(np.square(dq / self.step), axis=-1) / 4.0

    def graph(self, q_initial: np.ndarray, q_goal: np.ndarray) -> dict:
        """The graph :meth:`plan` solves: :meth:`nodes`' ``g`` and per interval (lists of M) ``units`` (V, V) the
        fewest time units of each edge (``inf``: not taken), ``effort`` (:meth:`edge_effort`) and ``penalty``
        (:meth:`edge_penalties`)."""
        g = self.nodes(q_initial, q_goal)
        q, valid = g["q"], g["valid"]
        units, effort, penalty = [], [], []
        for i in range(self.points):
            steps = self.edge_steps(q[i], q[i + 1], g["branch"][i], g["branch"][i + 1], bool(g["crossing"][i]))
            steps[self.edge_interiors(g, i) == -np.inf] = np.inf
            steps[~valid[i][:, None] | ~valid[i + 1][None, :]] = np.inf
            u = np.where(np.isfinite(steps), np.maximum(np.ceil(self.resolution * steps - 1e-9), 1.0), np.inf)
            units.append(u)
            effort.append(self.edge_effort(q[i], q[i + 1]))
            penalty.append(self.edge_penalties(g, i))
        return {"g": g, "units": units, "effort": effort, "penalty": penalty}

    def edge_reward(self, effort: np.ndarray, penalty: np.ndarray, units: np.ndarray) -> np.ndarray:
        """The undiscounted reward of edges taking ``units`` time units (without progress):
        ``−effort / τ − penalty · τ``, τ = units / resolution."""
        tau = units / self.resolution
        return -effort / tau - penalty * tau

    def _discount(self, gamma: float | None, start_units: np.ndarray, units: np.ndarray) -> np.ndarray:
        """Σ of γ^i over the steps of an edge from ``start_units`` for ``units`` (as steps, the geometric sum's
        closed form); τ without a discount."""
        tau, t0 = units / self.resolution, start_units / self.resolution
        if gamma is None or gamma == 1.0:
            return np.broadcast_to(tau, np.broadcast(t0, tau).shape)
        return gamma ** t0 * (1.0 - gamma ** tau) / (1.0 - gamma)

    def path_return(self, h: dict, nodes: Sequence[int], units: Sequence[int], gamma: float | None = None) -> float:
        """The return of the path through ``nodes`` (M + 1,) whose edges take ``units`` (M,) time units, on the graph
        ``h`` (:meth:`graph`): progress and success included, discounted by ``gamma`` (``None``: not)."""
        w, m = self.weights, self.points
        total, t = 0.0, 0
        for i in range(m):
            a, b, k = nodes[i], nodes[i + 1], units[i]
            tau = k / self.resolution
            rate = -h["effort"][i][a, b] / tau ** 2 - h["penalty"][i][a, b] + w.progress / m / tau  # per step
            total += rate * float(self._discount(gamma, np.float64(t), np.float64(k)))
            t += k
        last = t / self.resolution - 1.0
        return total + w.success * (1.0 if gamma is None else gamma ** last)

    # ------------------------------------------------------------------ the plan
    def plan(self, q_initial: Sequence[float], q_goal: Sequence[float]) -> OptimalPlan:  # type: ignore[override]
        """The plan for the segment ``FK(q_initial) → FK(q_goal)`` (joints (4,) [rad, mm, rad, mm]).

        Raises:
            ValueError: no path on the grid follows the segment within the joint ranges.
        """
        q_initial, q_goal = np.asarray(q_initial, np.float64), np.asarray(q_goal, np.float64)
        h = self.graph(q_initial, q_goal)
        g, m = h["g"], self.points
        fewest, _ = self._fewest(h["units"], g["valid"])
        if not math.isfinite(fewest):
            raise ValueError("no path on the grid follows this segment within the joint ranges")
        fewest = round(fewest)  # a sum of whole units
        horizon = math.floor(self.budget * fewest + 1e-9)
        slack = horizon - fewest
        w, gamma, n = self.weights, self.gamma, horizon + 1
        times = np.arange(n)
        value = np.full((n, g["q"].shape[1]), -np.inf)
        value[0, 0] = 0.0
        back = []
        for i in range(m):
            rows = np.flatnonzero(np.isfinite(value).any(axis=0))  # sources reached
            cols = np.flatnonzero(g["valid"][i + 1])
            units = h["units"][i][np.ix_(rows, cols)]
            effort, penalty = h["effort"][i][np.ix_(rows, cols)], h["penalty"][i][np.ix_(rows, cols)]
            best = np.full((n, len(cols)), -np.inf)
            arg_a = np.zeros((n, len(cols)), dtype=np.intp)
            arg_k = np.zeros((n, len(cols)), dtype=np.intp)
            src_value = value[:, rows]  # (n, R)
            ok = np.isfinite(units)
            u0 = np.where(ok, units, 1).astype(np.intp)  # 1 where not taken: masked below
            for e in range(slack + 1):
                k = u0 + e  # (R, C)
                tau = k / self.resolution
                rate = np.where(ok, -effort / tau ** 2 - penalty, 0.0) + w.progress / m / tau  # per step
                src = times[:, None, None] - k[None]  # (n, R, C)
                fine = ok[None] & (src >= 0)
                srcc = np.where(fine, src, 0)
                cand = src_value[srcc, np.arange(len(rows))[None, :, None]]
                cand = np.where(fine, cand + rate[None] * self._discount(gamma, srcc, k[None]), -np.inf)
                a = np.argmax(cand, axis=1)  # (n, C)
                got = np.take_along_axis(cand, a[:, None, :], axis=1)[:, 0, :]
                better = got > best
                best[better], arg_a[better], arg_k[better] = got[better], rows[a[better]], k[a, np.arange(len(cols))][better]
            value = np.full_like(value, -np.inf)
            value[:, cols] = best
            back.append((cols, arg_a, arg_k))
        last = times / self.resolution - 1.0
        success = w.success * (np.ones(n) if gamma is None else gamma ** last)
        final = value + success[:, None]
        t_end, node = np.unravel_index(int(np.argmax(final)), final.shape)
        if not np.isfinite(final[t_end, node]):
            raise ValueError("no path on the grid follows this segment within the joint ranges")
        nodes, units = [int(node)], []
        t = int(t_end)
        for cols, arg_a, arg_k in reversed(back):
            c = int(np.flatnonzero(cols == nodes[-1])[0])
            k = int(arg_k[t, c])
            nodes.append(int(arg_a[t, c]))
            units.append(k)
            t -= k
        nodes, units = nodes[::-1], units[::-1]
        rows = np.arange(m + 1)
        chosen = g["q"][rows, nodes]
        time = np.concatenate([[0.0], np.cumsum(units)]) / self.resolution
        undiscounted = self.path_return(h, nodes, units)
        discounted = (self.path_return(h, nodes, units, self.report_gamma) if self.report_gamma is not None
                      else math.nan)
        return OptimalPlan(g["t"], chosen[:, 1], g["branch"][rows, nodes], chosen, time, undiscounted, discounted,
                           time[-1], fewest / self.resolution)

    def margin_bounds(self, q_initial: Sequence[float], q_goal: Sequence[float], *, path: bool = True) -> dict[str, float]:
        """:meth:`SafeProfilePlanner.margin_bounds` (the singular margin an exact tracker can keep): a property of the
        segment and the speed box, not of this planner's objective, so it is the bottleneck planner's."""
        return SafeProfilePlanner(self.step, self.spec, points=self.points, q2_grid=self.q2_grid, budget=self.budget,
                                  interior_steps=self.interior_steps, start_steps=self.start_steps,
                                  cat=self.catalogue).margin_bounds(q_initial, q_goal, path=path)


class OptimalTracker(SafeTracker):
    """``paper_ik_optimal``: :class:`~agents.trackers.safe.PlannedProfileLoop` with the return-optimal q2 profile.

    Args:
        params: The env's :class:`~sph4_env.params.EnvParams` (its reward weights are the objective's).
        num_envs: N.
        points, q2_grid, budget, resolution, samples, gamma, report_gamma: The planner's
            (:class:`OptimalProfilePlanner`; ``report_gamma`` defaults to 0.99, ``ppo.gamma`` of
            ``configs/ppo.yaml``).
        clik_options, ``**options``: As :class:`~agents.trackers.paper_ik.PaperIKTracker`'s.
    """

    name = "paper_ik_optimal"
    steers_by = "joints"

    def __init__(self, params, num_envs: int = 1, *, points: int = 32, q2_grid: int = 41, budget: float = 1.10,
                 resolution: int = 2, samples: int = 4, gamma: float | None = None, report_gamma: float | None = 0.99,
                 clik_options: dict | None = None, **options):
        self.num_envs = int(num_envs)
        self.planner = OptimalProfilePlanner(params.step_size, params.reward_weights, params.arm, points=points,
                                             q2_grid=q2_grid, budget=budget, resolution=resolution,
                                             samples=samples, gamma=gamma, report_gamma=report_gamma)
        self.law = closed_loop_tracker(params, self.num_envs, clik_options, cls=GoalReachingLoop,
                                       plan_points=points, **{"goal_tolerance": params.success_tolerance, **options})
        #: (N,) the plans' returns (undiscounted, progress and success included; ``nan`` without a plan).
        self.planned_return = np.zeros(self.num_envs)
        #: (N,) the same discounted by ``report_gamma``.
        self.planned_discounted_return = np.zeros(self.num_envs)

    def _keep(self, k: int, plan) -> None:
        """Arm ``k``'s planned returns (``nan`` without a plan); the reset itself is ``paper_ik_safe``'s."""
        if plan is None:
            self.planned_return[k] = self.planned_discounted_return[k] = np.nan
        else:
            self.planned_return[k], self.planned_discounted_return[k] = plan.return_, plan.discounted_return


class GoalReachingLoop(PlannedProfileLoop):
    """:class:`~agents.trackers.safe.PlannedProfileLoop` whose last step lands on the goal.

    The episode ends when the tip comes within the success tolerance of the goal, so a last step that lands short
    of it, inside the ball, forgoes the progress it leaves (up to 200 × tolerance / length, more than a plan's
    whole action cost): progress and success are the same for every path only if the last step lands on the goal.
    So the goal itself is targetable wherever a step reaches it exactly, whether or not the plan's height is
    admissible there, and the points inside the ball short of the goal are not targeted by an arm that has a point
    outside the ball to advance to (one that has none steps into the ball exactly rather than leave the line).

    Args:
        *args, ``**kwargs``: :class:`~agents.trackers.safe.PlannedProfileLoop`'s.
        goal_tolerance: The env's success tolerance (mm, >= 0).
    """

    def __init__(self, *args, goal_tolerance: float = 2.0, **kwargs):
        super().__init__(*args, **kwargs)
        if not goal_tolerance >= 0:
            raise ValueError(f"goal_tolerance = {goal_tolerance!r} must be >= 0 mm")
        self.goal_tolerance = float(goal_tolerance)
        self._avoid = np.zeros(self.num_envs, dtype=bool)

    def _short(self, t: np.ndarray, f: dict) -> tuple[np.ndarray, np.ndarray]:
        """(N, K) bool: the points ``t`` that are the goal with an admissible height, and those inside the ball short
        of it."""
        length = self._length[:, None]
        at_goal = (t >= length - 1e-9) & f["valid"].any(axis=(-1, -2))
        return at_goal, (t > length - self.goal_tolerance) & ~at_goal

    def _grid_targetable(self, q: np.ndarray, t_now: np.ndarray, t: np.ndarray, f: dict) -> np.ndarray:
        # the ball short of the goal is avoided only by arms that have a point to step to (one that advances)
        # outside it: an arm with none steps into it exactly, as PlannedProfileLoop does, rather than fall back
        self._avoid = np.zeros(self.num_envs, dtype=bool)
        ok = super()._grid_targetable(q, t_now, t, f)
        masked = ok & ~self._short(t, f)[1]
        self._avoid = (masked & (t > t_now[:, None] + self.min_advance)).any(axis=1)
        return np.where(self._avoid[:, None], masked, ok)

    def _targetable(self, q: np.ndarray, t_now: np.ndarray, t: np.ndarray, f: dict) -> np.ndarray:
        at_goal, short = self._short(t, f)
        ok = super()._targetable(q, t_now, t, f) | at_goal
        return np.where(self._avoid[:, None], ok & ~short, ok)
