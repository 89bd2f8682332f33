"""The paper's closed-form IK closed loop: ``paper_ik`` (and ``paper_ik_servo``, steered by the settled joints).

**The closed loop** (:class:`ClosedLoopTracker`). The paper's closed-form IK (eq. 23–27) applied at every
control step, instead of once per plan point, to the farthest point of the segment that one step can reach:

1. *Where a step may go.* One step moves every joint by at most its step size ``Δ_j = joint_speed_j · period``
   and never past its stops: the box ``B = [max(lower, q − Δ), min(upper, q + Δ)]`` (q1 the short way round).
2. *Which points of the segment lie in reach.* For a point of the segment and a slide position q2, eq. 23–26
   give the rest in closed form on either branch: ``q1 = atan2(y, x)`` (front) or ``+ π`` (back),
   ``q3 = atan2(h, ρ)`` (front) or ``π − atan2(h, ρ)`` (back), ``q4 = hypot(ρ, h) − d4``, with
   ``ρ = hypot(x, y)`` and the height over the q3 pivot ``h = z − q2 − d1``. q1 does not depend on q2; q3 is
   monotone in ``h`` and q4 depends on ``|h|`` only; so the heights that put the point inside ``B`` are one
   interval (from the q2 and q3 boxes) cut by the q4 box (``|h|`` in an interval): at most two intervals, one
   on each side of the pivot (``h ≤ 0``, ``h ≥ 0``), computed exactly (:meth:`ClosedLoopTracker.heights`).
3. *The goal's corridor.* Off the z-axis and closer to it than ``d4 + q4_min`` (ρ < 30 mm) the heights split
   in two (``|h| ≥ √(r_min² − ρ²)``): the tip passes either below or above the pivot, and the two sides meet
   again only where ρ ≥ 30 mm. A side can be a dead end (below the pivot, q3 ≥ −75° leaves no room near the
   axis), and a greedy step that takes the side that is fast now is trapped later with q3 and q4 on their
   stops. So at reset the tracker computes, on ``corridor`` points of the segment, the intervals of every
   branch and side over the whole joint ranges and keeps those from which the goal can be reached (backwards
   from the goal; neighbours connect where their intervals overlap, branches only where the segment meets the
   z-axis). A step may only use a side that stays connected ``lookahead`` mm beyond its target point, since
   changing sides takes steps.
4. *The farthest point.* The stretch of the segment from the tip's projection forward, up to the farthest point
   one step could reach at all (``R = (r + Δ4)(Δ1 + Δ3) + Δ2 + Δ4`` bounds the tip's travel), is scanned on
   ``grid`` points; between the last reachable one and the next, ``refine`` bisections find the edge. The goal
   itself is taken whenever it is reachable.
5. *The redundant joint: the paper's rule, re-planned every step.* Eq. 24 moves q2 uniformly from its initial
   to its final value along the path. At the target point the tracker takes the admissible height nearest
   that profile drawn from where it stands: ``q2_now + (t − t_now) / (L − t_now) · (q2_goal − q2_now)``.
   ``q2_goal`` is the goal *point's* most centred slide position (the q2 that minimises
   ``Σ ((q_j − mid_j) / half-range_j)²`` over q2–q4 among the exact solutions there), not the task's
   ``q_goal``: the observation shows the goal point, not q_goal's q2, and the tracker must be a function of
   what a policy sees. At the edge of the reachable stretch the admissible heights are usually a point, so
   the profile decides mostly where the joint-speed box leaves room.

*Branches and the z-axis.* The branch is whatever the box allows: off the z-axis the other branch needs q1 to
turn by π, which no step can, so the tracker stays on the branch it starts on; where the segment crosses the
z-axis (``ρ = 0``: q1 is free and q3 = 90° on both branches) the continuation is the other branch with q1
unchanged, and the box (and the corridor) find it. Near the axis without crossing it q1 must turn fast, so the
tracker slows down there (q1's speed binds), on the line still.

*Where no exact step exists.* If no point ahead is reachable inside the corridor, the step moves the joints
on the line at the tip's own projection (self-motion: q2, with q3 and q4 following) to the height nearest the
corridor ahead — the way back onto a side that leads to the goal. If that does not come nearer either — the
tip is off the line by more than a step can mend (a dynamic backend's lag, a learner's state in DAgger), or
the side it is on is cut off from the goal already (the segment cannot be followed exactly from this start:
the corridor is empty at t = 0 on its side) — the step is the limit-avoiding CLIK law's
(:class:`agents.trackers.clik.ClikBatch`: damped least squares, the projection reference, the joint-centring
null-space motion), which leaves the line a little to get round the stop; the exact steps resume as soon as
one exists. :attr:`ClosedLoopTracker.mode` says which rule moved each arm in the last step (:data:`MODES`).

Everything is a function of the joints and of the segment (its start, its goal point): the tracker labels
any state consistently, which imitation needs (``bc.expert: geometric``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from sph4_env.arm import N_JOINTS, PAPER_ARM, ArmSpec, short_way
from sph4_env.kinematics import forward
from sph4_env.task_space import closed_form
from sph4_env.tasks import Task

from .base import Tracker
from .clik import ClikBatch, ClikConfig

__all__ = ["AXIS_TOL", "MODES", "SLACK", "ClosedLoopTracker", "PaperIKTracker", "closed_loop_tracker"]


#: Slack on boxes and intervals against round-off (rad or mm); the action is clipped to [-1, 1] after it.
SLACK = 1e-9
#: A point closer than this to the z-axis (mm) is on it: q1 is free there.
AXIS_TOL = 1e-9
#: :attr:`ClosedLoopTracker.mode` values: an exact step ahead, an exact self-motion back into the corridor,
#: the CLIK fallback.
MODES = ("exact", "into_corridor", "fallback")
_HALF_PI = 0.5 * math.pi


class ClosedLoopTracker:
    """The paper's closed-form IK as a closed-loop tracker for N arms at once (see the module docstring).

    Args:
        num_envs: N.
        step_size: Joint motion of a full action in one control period (4,) [rad, mm, rad, mm], each > 0.
        fallback: The law of arms with no exact step, a :class:`~agents.trackers.clik.ClikBatch` for the same N whose
            ``max_joint_speed · dt`` equals ``step_size``.
        spec: The arm.
        grid: Points of the scan along the reachable stretch (≥ 2).
        refine: Bisections of the edge after the scan (≥ 0).
        corridor: Intervals of the segment the corridor is computed on at reset (≥ 2).
        lookahead: mm beyond a target point its side of the pivot must stay connected to the goal (≥ 0).
        min_advance: mm along the segment below which a step counts as no progress (≥ 0).

    Raises:
        ValueError: on a value outside the ranges above, or a fallback of another size or speed.
    """

    def __init__(self, num_envs: int, step_size: Sequence[float], fallback: ClikBatch, *, spec: ArmSpec = PAPER_ARM,
                 grid: int = 32, refine: int = 14, corridor: int = 128, lookahead: float = 25.0,
                 min_advance: float = 1e-3):
        self.num_envs, self.spec = int(num_envs), spec
        self.step_size = np.asarray(step_size, dtype=np.float64).reshape(N_JOINTS)
        for name, value, ok, allowed in (("step_size", self.step_size.tolist(), bool(np.all(self.step_size > 0)), "> 0"),
                                         ("grid", grid, grid >= 2, ">= 2"), ("refine", refine, refine >= 0, ">= 0"),
                                         ("corridor", corridor, corridor >= 2, ">= 2"),
                                         ("lookahead", lookahead, lookahead >= 0, ">= 0 mm"),
                                         ("min_advance", min_advance, min_advance >= 0, ">= 0 mm")):
            if not ok:
                raise ValueError(f"{name} = {value} must be {allowed}")
        fallback_step = np.asarray(fallback.config.max_joint_speed) * fallback.config.dt
        if fallback.num_envs != self.num_envs or not np.allclose(fallback_step, self.step_size, rtol=1e-12):
            raise ValueError(f"the fallback law serves {fallback.num_envs} arms with steps {fallback_step.tolist()}; "
                             f"this tracker {self.num_envs} arms with steps {self.step_size.tolist()}")
        self.fallback, self.grid, self.refine, self.corridor = fallback, int(grid), int(refine), int(corridor)
        self.min_advance, self.lookahead = float(min_advance), float(lookahead)
        self._lower, self._upper = spec.lower_array, spec.upper_array
        self._mid, self._half = 0.5 * (self._lower + self._upper), 0.5 * spec.range_array
        self._start = np.zeros((self.num_envs, 3))
        self._axis = np.zeros((self.num_envs, 3))
        self._length = np.ones(self.num_envs)
        self._q2_goal = np.zeros(self.num_envs)
        self._connected = np.ones((self.num_envs, self.corridor + 1, 2, 2), dtype=bool)
        self._corridor_lo = np.zeros((self.num_envs, self.corridor + 1, 2, 2))
        self._corridor_hi = np.zeros((self.num_envs, self.corridor + 1, 2, 2))
        #: (N,) int: the rule that moved each arm in the last :meth:`act`, an index into :data:`MODES`.
        self.mode = np.zeros(self.num_envs, dtype=np.intp)

    # ------------------------------------------------------------------ tasks
    def reset(self, idx: ArrayLike, q_initial: ArrayLike, q_goal: ArrayLike) -> None:
        """Segments ``FK(q_initial) → FK(q_goal)`` (k, 4) [rad, mm, rad, mm] for arms ``idx`` (k,).

        Raises:
            ValueError: as :meth:`ClikBatch.reset` (a configuration outside the limits, a degenerate segment).
        """
        idx = np.asarray(idx, dtype=np.intp).reshape(-1)
        q_initial = np.asarray(q_initial, dtype=np.float64).reshape(-1, N_JOINTS)
        q_goal = np.asarray(q_goal, dtype=np.float64).reshape(-1, N_JOINTS)
        self.fallback.reset(idx, q_initial, q_goal)  # validates both
        start, end = forward(q_initial, spec=self.spec), forward(q_goal, spec=self.spec)
        length = np.linalg.norm(end - start, axis=-1)
        self._start[idx], self._axis[idx], self._length[idx] = start, (end - start) / length[:, None], length
        self._q2_goal[idx] = self._centred_q2(end, q_goal[:, 1])
        self._connected[idx], self._corridor_lo[idx], self._corridor_hi[idx] = self._goal_connected(start, end)

    def _full_heights(self, points: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`heights` of ``points`` (k, M, 3) over the whole joint ranges, q1 free."""
        k = len(points)
        return self.heights(points, np.broadcast_to(self._lower, (k, 4)), np.broadcast_to(self._upper, (k, 4)),
                            np.zeros(k), math.inf)

    def _centred_q2(self, points: np.ndarray, default: np.ndarray, samples: int = 257) -> np.ndarray:
        """The most centred exact slide positions (k,) mm at ``points`` (k, 3) (``default`` where none)."""
        k = len(points)
        f = self._full_heights(points[:, None, :])
        lo, hi, valid = f["lo"], np.maximum(f["hi"], f["lo"]), f["valid"]  # (k, 1, 2, 2)
        lo, hi = np.where(valid, lo, 0.0), np.where(valid, hi, 0.0)
        h = lo[..., None] + (hi - lo)[..., None] * np.linspace(0.0, 1.0, samples)  # (k, 1, 2, 2, S)
        q = self._solutions(points[:, None, :], h, f["q1"])
        cost = np.where(valid[..., None], np.sum(((q[..., 1:] - self._mid[1:]) / self._half[1:]) ** 2, axis=-1),
                        np.inf).reshape(k, -1)
        best = np.argmin(cost, axis=1)
        q2 = q[..., 1].reshape(k, -1)[np.arange(k), best]
        return np.where(np.isfinite(cost[np.arange(k), best]), q2, default)

    def _goal_connected(self, start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(k, M + 1, 2 branches, 2 sides) bool: at each of the corridor's points of the segments ``start`` →
        ``end`` (k, 3), the height intervals from which the goal can be reached without leaving the joint
        ranges (the static corridor, rates ignored), found backwards from the goal; and the intervals' bounds
        (same shape, mm).

        Neighbouring points' intervals connect where they overlap (with the slack of the height's own change
        between them, ``|Δz|``); the branches connect only where the segment meets the z-axis.
        """
        m = self.corridor
        t = np.linspace(0.0, 1.0, m + 1)
        points = start[:, None, :] + t[None, :, None] * (end - start)[:, None, :]
        f = self._full_heights(points)
        lo, hi, valid = f["lo"], f["hi"], f["valid"]  # (k, M + 1, 2, 2)
        slack = np.abs(np.diff(points[..., 2], axis=1)) + SLACK  # (k, M)
        # where the piece between two corridor points meets the z-axis (closest approach of its (x, y))
        a, d = points[:, :-1, :2], np.diff(points[..., :2], axis=1)
        s = np.clip(-np.einsum("kmi,kmi->km", a, d) / np.maximum(np.einsum("kmi,kmi->km", d, d), 1e-300), 0.0, 1.0)
        crosses = np.linalg.norm(a + s[..., None] * d, axis=-1) < 1e-6  # (k, M)
        same_branch = np.eye(2, dtype=bool)[:, None, :, None]  # [b, ·, b', ·]
        connected = np.zeros_like(valid)
        connected[:, m] = valid[:, m]
        for j in range(m - 1, -1, -1):
            ahead = connected[:, j + 1]  # (k, 2, 2)
            overlap = ((lo[:, j, :, :, None, None] <= hi[:, j + 1, None, None, :, :] + slack[:, j, None, None, None, None])
                       & (lo[:, j + 1, None, None, :, :] <= hi[:, j, :, :, None, None] + slack[:, j, None, None, None, None]))
            link = overlap & ahead[:, None, None, :, :] & (same_branch | crosses[:, j, None, None, None, None])
            connected[:, j] = valid[:, j] & link.any(axis=(-1, -2))
        return connected, lo, hi

    # ------------------------------------------------------------------ the step
    def act(self, q: ArrayLike) -> np.ndarray:
        """Normalized actions (N, 4) in [-1, 1] for joints ``q`` (N, 4) [rad, mm, rad, mm] inside the limits."""
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.num_envs, N_JOINTS):
            raise ValueError(f"q must have shape ({self.num_envs}, {N_JOINTS}), got {q.shape}")
        step = self.step_size
        tip = forward(q, spec=self.spec)
        t_now = np.clip(np.einsum("ni,ni->n", tip - self._start, self._axis), 0.0, self._length)  # mm along
        reach = (q[:, 3] + self.spec.d4 + step[3]) * (step[0] + step[2]) + step[1] + step[3]
        t_far = np.minimum(self._length, t_now + reach)
        q_new, exact = self._exact_step(q, t_now, t_far)
        mode = np.where(exact, 0, 2)
        if not exact.all():  # no way ahead inside the corridor: back into it, on the line, where a step can
            q_back, moved = self._into_corridor(q, t_now)
            use = ~exact & moved
            q_new, mode = np.where(use[:, None], q_back, q_new), np.where(use, 1, mode)
        action = self.spec.joint_difference(q_new, q) / step
        if (mode == 2).any():
            action = np.where((mode == 2)[:, None], self.fallback.act_normalized(q), action)
        self.mode = mode
        return np.clip(action, -1.0, 1.0)  # round-off only: both rules stay inside the box by construction

    def _profile(self, q: np.ndarray, t_now: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The preferred slide positions (N, K) mm at ``t`` (N, K) mm along the segments (eq. 24 from here)."""
        left = np.maximum(self._length - t_now, 1e-12)[:, None]
        fraction = np.clip((t - t_now[:, None]) / left, 0.0, 1.0)
        return q[:, 1:2] + fraction * (self._q2_goal - q[:, 1])[:, None]

    def _targetable(self, q: np.ndarray, t_now: np.ndarray, t: np.ndarray, f: dict) -> np.ndarray:
        """(N, K) bool: which points ``t`` (N, K) mm a step may target, given their admissible heights ``f``
        (:meth:`_step_heights`): any with an admissible height (a subclass may ask more of the height)."""
        return f["valid"].any(axis=(-1, -2))

    def _grid_targetable(self, q: np.ndarray, t_now: np.ndarray, t: np.ndarray, f: dict) -> np.ndarray:
        """:meth:`_targetable` on the step's scan grid (before the bisection of its edge): a subclass may decide
        here, once per step, what the bisection then asks."""
        return self._targetable(q, t_now, t, f)

    def _exact_step(self, q: np.ndarray, t_now: np.ndarray, t_far: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The joints (N, 4) of the exact step to the farthest point reachable inside the corridor, and (N,)
        bool where it exists and advances."""
        t_grid = t_now[:, None] + (t_far - t_now)[:, None] * np.linspace(0.0, 1.0, self.grid + 1)  # (N, K+1)
        ok = self._grid_targetable(q, t_now, t_grid, self._step_heights(q, t_grid))
        any_ok = ok.any(axis=1)
        last = np.where(any_ok, self.grid - np.argmax(ok[:, ::-1], axis=1), 0)  # the last reachable grid point
        rows = np.arange(self.num_envs)
        lo, hi = t_grid[rows, last], t_grid[rows, np.minimum(last + 1, self.grid)]
        open_edge = any_ok & (last < self.grid)
        for _ in range(self.refine):  # the edge between it and the next, by bisection
            mid = 0.5 * (lo + hi)
            mid_ok = self._targetable(q, t_now, mid[:, None], self._step_heights(q, mid[:, None]))[:, 0]
            lo, hi = np.where(open_edge & mid_ok, mid, lo), np.where(open_edge & ~mid_ok, mid, hi)
        f = self._step_heights(q, lo[:, None])
        point = self._points(lo[:, None])
        preferred = self._profile(q, t_now, lo[:, None])  # (N, 1)
        h_preferred = (point[..., 2] - self.spec.d1 - preferred)[..., None, None]  # (N, 1, 1, 1)
        h = np.clip(h_preferred, f["lo"], np.maximum(f["hi"], f["lo"]))  # the nearest admissible, per interval
        distance = np.where(f["valid"], np.abs(h - h_preferred), np.inf).reshape(self.num_envs, -1)
        best = np.argmin(distance, axis=1)
        found = np.isfinite(distance[rows, best])
        h = np.where(np.isfinite(h), h, 0.0)
        q_new = self._solutions(point, h[..., None], f["q1"])[..., 0, :].reshape(self.num_envs, -1, N_JOINTS)[rows, best]
        q_new[:, 1:] = np.clip(q_new[:, 1:], self._lower[1:], self._upper[1:])  # round-off at the stops
        q_new[:, 0] = self.spec.wrap(q_new)[:, 0]
        advances = (lo - t_now > self.min_advance) | (lo >= self._length)
        return np.where(found[:, None], q_new, q), any_ok & found & advances

    def _into_corridor(self, q: np.ndarray, t_now: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The exact step that keeps the tip on its projection ``t_now`` (N,) mm and moves the height over the
        pivot nearest to the corridor's intervals at the corridor point that blocks the way ahead (self-motion:
        q2 with q3, q4 following); and (N,) bool where it exists and comes nearer by more than ``SLACK``."""
        rows = np.arange(self.num_envs)
        f = self._step_heights(q, t_now[:, None], in_corridor=False)
        # the corridor point one interval beyond the one that decides here: the one that blocked the way ahead
        ahead = self._ahead((t_now + self._length / self.corridor)[:, None])[:, 0]
        target_lo, target_hi = self._corridor_lo[rows, ahead], self._corridor_hi[rows, ahead]  # (N, 2, 2)
        target_ok = self._connected[rows, ahead]
        # per admissible interval (branch b, side s) and target interval of the same branch (side s'): the
        # admissible height nearest the target, and its distance
        lo, hi = f["lo"][:, 0, :, :, None], np.maximum(f["hi"], f["lo"])[:, 0, :, :, None]  # (N, 2, 2, 1)
        t_lo, t_hi = target_lo[:, :, None, :], target_hi[:, :, None, :]  # (N, 2, 1, 2)
        # disjoint: the admissible end facing the target; overlapping: the target's middle, clipped into the overlap
        middle = np.clip(0.5 * (t_lo + t_hi), np.maximum(lo, t_lo), np.minimum(hi, t_hi))
        h = np.where(hi < t_lo, hi, np.where(lo > t_hi, lo, middle))
        gap = np.maximum(t_lo - h, 0.0) + np.maximum(h - t_hi, 0.0)
        usable = f["valid"][:, 0, :, :, None] & target_ok[:, :, None, :]
        gap = np.where(usable, gap, np.inf).reshape(self.num_envs, -1)
        best = np.argmin(gap, axis=1)
        point = self._points(t_now[:, None])
        tip_height = point[:, 0, 2] - self.spec.d1 - q[:, 1]  # where the height would be without moving q2
        h_now_gap = np.min(np.where(target_ok, np.maximum(target_lo - tip_height[:, None, None], 0.0)
                                    + np.maximum(tip_height[:, None, None] - target_hi, 0.0), np.inf), axis=(1, 2))
        h_best = np.where(np.isfinite(h), h, 0.0).reshape(self.num_envs, -1)[rows, best]
        branch = best // 4
        q1 = f["q1"][rows, 0, branch]
        rho = np.hypot(point[:, 0, 0], point[:, 0, 1])
        q_new = np.stack([q1, *closed_form(rho, point[:, 0, 2], h_best, branch == 1, self.spec)], axis=-1)
        q_new[:, 1:] = np.clip(q_new[:, 1:], self._lower[1:], self._upper[1:])
        q_new[:, 0] = self.spec.wrap(q_new)[:, 0]
        moved = np.isfinite(gap[rows, best]) & (gap[rows, best] < h_now_gap - SLACK)
        return np.where(moved[:, None], q_new, q), moved

    # ------------------------------------------------------------------ the closed form
    def _points(self, t: np.ndarray) -> np.ndarray:
        """Points (N, K, 3) mm of the segments at ``t`` (N, K) mm along them."""
        return self._start[:, None, :] + t[..., None] * self._axis[:, None, :]

    def _ahead(self, t: np.ndarray) -> np.ndarray:
        """The corridor point (N, K) ints that decides at ``t`` (N, K) mm: the first at or beyond ``t`` +
        :attr:`lookahead` (a side of the pivot must stay connected that far: crossing to the other takes steps)."""
        return np.ceil((t + self.lookahead) / self._length[:, None] * self.corridor - 1e-9).astype(np.intp).clip(
            0, self.corridor)

    def _step_heights(self, q: np.ndarray, t: np.ndarray, in_corridor: bool = True) -> dict[str, np.ndarray]:
        """:meth:`heights` of the points ``t`` (N, K) mm along the segments in the one-step box of ``q`` (N, 4);
        with ``in_corridor`` only the intervals connected to the goal at the corridor point ahead."""
        box_lo = np.maximum(self._lower, q - self.step_size)
        box_hi = np.minimum(self._upper, q + self.step_size)
        f = self.heights(self._points(t), box_lo, box_hi, q[:, 0], float(self.step_size[0]))
        if in_corridor:
            ahead = self._ahead(t)
            f["valid"] = f["valid"] & self._connected[np.arange(self.num_envs)[:, None], ahead]
        return f

    def heights(self, p: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray, q1_now: np.ndarray,
                q1_step: float) -> dict[str, np.ndarray]:
        """The heights over the pivot ``h = z − q2 − d1`` (mm) that put points ``p`` inside a box of joints.

        Args:
            p: Points (N, K, 3) mm.
            box_lo, box_hi: The box (N, 4) [rad, mm, rad, mm] of q2–q4 (entry 0 unused).
            q1_now: (N,) rad: q1 may move from it by at most ``q1_step`` rad (``inf``: any q1).

        Returns:
            ``lo``, ``hi`` (N, K, 2 branches [front, back], 2 sides [h ≤ 0, h ≥ 0]) mm: the intervals;
            ``valid`` (same shape, bool): non-empty, and q1 in its box; ``q1`` (N, K, 2) rad: the branch's q1
            (``q1_now`` on the z-axis).
        """
        spec = self.spec
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        rho = np.hypot(x, y)[..., None]  # (N, K, 1)
        on_axis = rho < AXIS_TOL
        # q1: the azimuth (front) or it + π (back); on the z-axis any q1 does, so it stays
        q1_now = np.asarray(q1_now, dtype=np.float64)[:, None, None]
        q1 = np.where(on_axis, q1_now, np.arctan2(y, x)[..., None] + np.array([0.0, math.pi]))
        q1_ok = on_axis | (np.abs(short_way(q1 - q1_now)) <= q1_step + SLACK)
        # the elevation e = atan2(h, ρ) ∈ [-90°, 90°]: front q3 = e, back q3 = π − e, inside q3's box
        q3_lo, q3_hi = box_lo[:, None, None, 2], box_hi[:, None, None, 2]
        e_lo = np.clip(np.concatenate(np.broadcast_arrays(q3_lo, math.pi - q3_hi), axis=-1), -_HALF_PI, _HALF_PI)
        e_hi = np.clip(np.concatenate(np.broadcast_arrays(q3_hi, math.pi - q3_lo), axis=-1), -_HALF_PI, _HALF_PI)
        rho_eff = np.maximum(rho, AXIS_TOL)  # on the axis: h of the sign the elevation's ±90° allows
        h_lo = np.where(e_lo > -_HALF_PI, rho_eff * np.tan(e_lo), -np.inf)
        h_hi = np.where(e_hi < _HALF_PI, rho_eff * np.tan(e_hi), np.inf)
        h_hi = np.where(e_lo <= e_hi + SLACK, h_hi, -np.inf)  # no elevation of this branch in the q3 box
        # the q2 box: h = z − d1 − q2
        base = z - spec.d1
        h_lo = np.maximum(h_lo, (base - box_hi[:, None, 1])[..., None])
        h_hi = np.minimum(h_hi, (base - box_lo[:, None, 1])[..., None])
        # the q4 box: r = hypot(ρ, h) = q4 + d4 ∈ [r_lo, r_hi]  ⇔  |h| ∈ [a_lo, a_hi]
        r_lo = box_lo[:, None, None, 3] + spec.d4
        r_hi = box_hi[:, None, None, 3] + spec.d4
        a_lo = np.sqrt(np.maximum(r_lo ** 2 - rho ** 2, 0.0))
        a_hi = np.where(r_hi + SLACK >= rho, np.sqrt(np.maximum(r_hi ** 2 - rho ** 2, 0.0)), -np.inf)
        lo = np.stack([np.maximum(h_lo, -a_hi), np.maximum(h_lo, a_lo)], axis=-1)
        hi = np.stack([np.minimum(h_hi, -a_lo), np.minimum(h_hi, a_hi)], axis=-1)
        return {"lo": lo, "hi": hi, "valid": (lo <= hi + SLACK) & q1_ok[..., None], "q1": q1}

    def _solutions(self, p: np.ndarray, h: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """Joints (N, K, 2, 2, S, 4) of the points ``p`` (N, K, 3) at heights ``h`` (N, K, 2, 2, S), per
        branch (axis 2) with its ``q1`` (N, K, 2): eq. 23–26 (:func:`sph4_env.task_space.closed_form`, the env's
        task-space action mode's IK)."""
        rho = np.hypot(p[..., 0], p[..., 1])[..., None, None, None]
        q2, q3, q4 = closed_form(rho, p[..., 2][..., None, None, None], h, np.arange(2)[:, None, None] == 1, self.spec)
        return np.stack(np.broadcast_arrays(q1[..., None, None], q2, q3, q4), axis=-1)


def closed_loop_tracker(params, num_envs: int, clik_options: dict | None = None, *,
                        cls: type[ClosedLoopTracker] | None = None, **options) -> ClosedLoopTracker:
    """A :class:`ClosedLoopTracker` (or subclass ``cls``) for envs of :class:`sph4_env.params.EnvParams` ``params``.

    ``clik_options``: further :class:`~agents.trackers.clik.ClikConfig` fields of its fallback (default: the default
    recipe's CLIK expert, null-space gain 2 s and limit weight 5); ``options``: the tracker's own arguments.
    """
    config = ClikConfig(method="dls", reference="projection", dt=params.control_period,
                        max_joint_speed=params.joint_speeds,
                        **{"null_gain": 2.0, "limit_weight": 5.0, **dict(clik_options or {})})
    return (cls or ClosedLoopTracker)(num_envs, params.step_size, ClikBatch(config, num_envs, params.arm),
                                      spec=params.arm, **options)


class PaperIKTracker(Tracker):
    """``paper_ik`` / ``paper_ik_servo``: :class:`ClosedLoopTracker` as a tracker.

    ``paper_ik`` steers by the measured joints; ``paper_ik_servo`` by where they settle (``settled_joints``: under
    MuJoCo the servo targets less the design model's static gravity sag, so the targets run the exact line, the
    lag stays along the path and the sag is fed forward; on the analytic backend the two are the same);
    ``paper_ik_oracle`` by where they settle on the true plant (``plant_settled_joints``: its own sag, an oracle's
    knowledge of the plant).

    Args:
        params: The env's :class:`~sph4_env.params.EnvParams`.
        num_envs: N.
        name: ``"paper_ik"``, ``"paper_ik_servo"`` or ``"paper_ik_oracle"``.
        clik_options: Further :class:`~agents.trackers.clik.ClikConfig` fields of the CLIK fallback.
        **options: :class:`ClosedLoopTracker`'s own arguments (``grid``, ``lookahead``, ...).
    """

    STEERS_BY: ClassVar[dict[str, str]] = {"paper_ik": "joints", "paper_ik_servo": "settled_joints",
                                           "paper_ik_oracle": "plant_settled_joints"}

    def __init__(self, params, num_envs: int = 1, *, name: str = "paper_ik", clik_options: dict | None = None,
                 **options):
        if name not in self.STEERS_BY:
            raise ValueError(f"closed-loop tracker {name!r} is not one of {list(self.STEERS_BY)}")
        self.name, self.steers_by, self.num_envs = name, self.STEERS_BY[name], int(num_envs)
        self.law = closed_loop_tracker(params, self.num_envs, clik_options, **options)

    def reset(self, idx: Sequence[int], tasks: Sequence[Task]) -> None:
        self.law.reset(idx, np.array([t.q_initial for t in tasks]).reshape(-1, 4),
                       np.array([t.q_goal for t in tasks]).reshape(-1, 4))

    def act(self, q: np.ndarray) -> np.ndarray:
        return self.law.act(q)
