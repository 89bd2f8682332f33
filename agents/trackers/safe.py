"""``paper_ik_safe``: the paper's exact closed loop with its redundant joint planned away from the singular sets.

On the line the tip fixes (x, y, z) but not how its height is split between the slide q2 and the elevation and
extension q3, q4 (eq. 23–26: for a point and a q2 the rest is closed form on either branch). ``paper_ik``
moves q2 uniformly towards the goal's most centred value (eq. 24's rule); this tracker moves it along the profile
that keeps the catalogue's distance (:meth:`sph4_env.singular.Catalogue.distance`) largest.

**The plan** (:class:`SafeProfilePlanner`, at every reset). The segment is cut into ``points`` intervals; at each
point a grid of ``q2_grid`` slide positions over q2's range, on both branches, gives a node (its joints in closed
form, kept where q3 and q4 are inside their ranges) with its distance ``d``. The episode's start is its one node
at point 0. Moving between nodes of neighbouring points takes ``max_j |Δq_j| / step_j`` control steps (the
speed box: every joint at most its step per step; q1 the short way); branches connect only where the segment
crosses the z-axis. An edge is also checked inside (:meth:`SafeProfilePlanner.edge_interiors`): the closed loop
moves the tip along the line between the two points with the slide linear between the two nodes' q2, so the
distance at a few points in between counts too, and an edge between the two sides of the q3 pivot where the
line is too close to the z-axis for the tip to pass from one to the other (no exact motion joins them) is not
taken. Over this layered graph
the planner solves

    maximise   min over the path's nodes after the start, and its edges' interiors, of d
    subject to the path's steps ≤ ``budget`` × the fewest steps any path needs,

exactly on the grid, by bisection on the threshold: for a threshold τ the fewest-steps path through nodes and
edge interiors with ``d ≥ τ`` is a shortest path on a layered graph (one min-plus product per point), so the
largest feasible τ among the nodes' distances is found in ``log2(#distinct d)`` shortest paths, and then among
the interiors' values between it and the next; the path kept is the fewest-steps one at that τ. It is the
optimum of the problem on the grid (``tests/test_safe.py`` checks it against brute force on small grids).

**Following it** (:class:`PlannedProfileLoop`). The closed loop is :class:`~agents.trackers.paper_ik.ClosedLoopTracker`
— every step to the farthest point of the segment one step can reach exactly, inside the corridor that leads to
the goal — with two changes: the redundant joint's preferred value at a point is the planned q2 there (linear
between the plan's points) instead of eq. 24's uniform profile, and a step only targets points where the plan's
height is admissible in the step's box (within ``band`` mm), so the arm does not outrun its plan into a
configuration the plan avoids. An arm that cannot stay on its plan (no such point ahead) steps as ``paper_ik``
does and is drawn back by the profile; a segment the grid has no path for is followed as ``paper_ik`` follows it.
The tracker is exact wherever ``paper_ik`` is.

Units: joints [rad, mm, rad, mm], the distance normalized (the catalogue's), steps of the control period.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sph4_env.arm import PAPER_ARM, ArmSpec, short_way
from sph4_env.kinematics import forward
from sph4_env.singular import Catalogue, catalogue
from sph4_env.tasks import Task

from .base import Tracker
from .paper_ik import AXIS_TOL, ClosedLoopTracker, closed_loop_tracker

__all__ = ["PlannedProfileLoop", "SafePlan", "SafeProfilePlanner", "SafeTracker"]


@dataclass(frozen=True)
class SafePlan:
    """A planned path: per point of the segment (M + 1,) its distance along it ``t`` (mm), the slide ``q2``
    (mm), the ``branch`` (0 front, 1 back), the joints ``q`` (M + 1, 4) and their catalogue ``distance``;
    ``bottleneck`` (its smallest distance after the start), ``steps`` (its step count by the speed box) and
    ``fewest_steps`` (the fastest path's)."""

    t: np.ndarray
    q2: np.ndarray
    branch: np.ndarray
    q: np.ndarray
    distance: np.ndarray
    bottleneck: float
    steps: float
    fewest_steps: float


class SafeProfilePlanner:
    """The plan of the module docstring for one segment at a time.

    Args:
        step_size: Joint motion of a full action in one control period (4,) [rad, mm, rad, mm].
        spec: The arm.
        points: Intervals of the segment (>= 1).
        q2_grid: Slide positions per point (>= 2).
        budget: The plan's steps may be this many times the fewest (>= 1).
        interior_steps: An edge's interior is checked at this many minus one points (>= 1; 1: nodes only).
        start_steps: The same for the edges from the start (>= 1).
        cat: The singular catalogue (default: the arm's).
    """

    def __init__(self, step_size: Sequence[float], spec: ArmSpec = PAPER_ARM, *, points: int = 64,
                 q2_grid: int = 161, budget: float = 1.10, interior_steps: int = 4, start_steps: int = 16,
                 cat: Catalogue | None = None):
        for name, value, ok, allowed in (("points", points, points >= 1, ">= 1"),
                                         ("q2_grid", q2_grid, q2_grid >= 2, ">= 2"),
                                         ("budget", budget, budget >= 1.0, ">= 1"),
                                         ("interior_steps", interior_steps, interior_steps >= 1, ">= 1"),
                                         ("start_steps", start_steps, start_steps >= 1, ">= 1")):
            if not ok:
                raise ValueError(f"{name} = {value!r} must be {allowed}")
        self.step = np.asarray(step_size, dtype=np.float64).reshape(4)
        self.spec, self.points, self.q2_grid, self.budget = spec, int(points), int(q2_grid), float(budget)
        self.interior_steps, self.start_steps = int(interior_steps), int(start_steps)
        self.catalogue = cat if cat is not None else catalogue(spec)
        self._lo, self._hi = spec.lower_array, spec.upper_array

    # ------------------------------------------------------------------ the graph
    def nodes(self, q_initial: np.ndarray, q_goal: np.ndarray) -> dict[str, np.ndarray]:
        """The graph's nodes: ``t`` (M + 1,) mm, ``q`` (M + 1, V, 4) joints, ``valid`` (M + 1, V) and ``distance``
        (M + 1, V) (``-inf`` where invalid), ``branch`` (M + 1, V) (0 front, 1 back), ``crossing`` (M,) bool (the
        piece after point i meets the z-axis), ``points`` (M + 1, 3) mm and the slide ``grid`` (K,) mm. V = 2 · K
        nodes per point (node ``b · K + j``: branch b, grid position j); at point 0 only node 0, the start (its own
        joints and branch), is valid."""
        spec = self.spec
        start, end = forward(q_initial, spec=spec), forward(q_goal, spec=spec)
        m, k = self.points, self.q2_grid
        s = np.linspace(0.0, 1.0, m + 1)
        p = start + s[:, None] * (end - start)  # (M + 1, 3)
        grid = np.linspace(self._lo[1], self._hi[1], k)
        q, valid, distance = self._solve(p, grid)
        q, valid, distance = q.reshape(m + 1, 2 * k, 4), valid.reshape(m + 1, 2 * k), distance.reshape(m + 1, 2 * k)
        q[0, 0], valid[0] = q_initial, np.arange(2 * k) == 0  # the start, as it is
        distance[0] = -np.inf
        distance[0, 0] = self.catalogue.distance(np.clip(q_initial, self._lo, self._hi))
        rho, azimuth = np.hypot(p[:, 0], p[:, 1])[:, None], np.arctan2(p[:, 1], p[:, 0])[:, None]
        a, d = p[:-1, :2], np.diff(p[:, :2], axis=0)
        u = np.clip(-np.einsum("mi,mi->m", a, d) / np.maximum(np.einsum("mi,mi->m", d, d), 1e-300), 0.0, 1.0)
        crossing = np.linalg.norm(a + u[:, None] * d, axis=-1) < 1e-6
        branch = np.tile(np.repeat([0, 1], k), (m + 1, 1))
        branch[0, 0] = 1 if abs(short_way(q_initial[0] - azimuth[0, 0])) > 0.5 * math.pi and rho[0, 0] > AXIS_TOL else 0
        return {"t": s * np.linalg.norm(end - start), "q": q, "valid": valid, "distance": distance,
                "branch": branch, "crossing": crossing, "points": p, "grid": grid}

    def _solve(self, p: np.ndarray, q2: np.ndarray, *, clip: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eq. 23–26 at points ``p`` (P, 3) mm for slide positions ``q2`` (P, K) or (K,) mm, on both branches:
        joints (P, 2, K, 4), ``valid`` (P, 2, K) (q2–q4 inside their ranges) and the catalogue distance
        (P, 2, K): ``-inf`` where invalid, or with ``clip`` that of the joints clipped into their ranges."""
        spec = self.spec
        q2 = np.broadcast_to(q2, (p.shape[0], np.shape(q2)[-1]))
        rho = np.hypot(p[:, 0], p[:, 1])[:, None]  # (P, 1)
        h = p[:, 2:3] - spec.d1 - q2  # (P, K)
        elevation = np.arctan2(h, rho)
        azimuth = np.arctan2(p[:, 1], p[:, 0])[:, None]
        q = np.empty((p.shape[0], 2, q2.shape[1], 4))
        q[:, 0, :, 0], q[:, 1, :, 0] = azimuth, azimuth + math.pi
        q[:, :, :, 1] = q2[:, None, :]
        q[:, 0, :, 2], q[:, 1, :, 2] = elevation, math.pi - elevation
        q[:, :, :, 3] = (np.hypot(rho, h) - spec.d4)[:, None, :]
        q[..., 0] = spec.wrap(q)[..., 0]
        valid = np.all((q[..., 1:] >= self._lo[1:] - 1e-9) & (q[..., 1:] <= self._hi[1:] + 1e-9), axis=-1)
        if clip:
            return q, valid, self.catalogue.distance(np.clip(q, self._lo, self._hi))
        distance = np.full(valid.shape, -np.inf)
        distance[valid] = self.catalogue.distance(np.clip(q[valid], self._lo, self._hi))
        return q, valid, distance

    def edge_interiors(self, g: dict[str, np.ndarray], i: int) -> np.ndarray:
        """The smallest distance (V, V) inside each edge of interval ``i`` of the graph ``g`` (:meth:`nodes`), as
        the closed loop moves along it: the tip on the line from point i to point i + 1, the slide linear between
        the two nodes' q2, the rest in closed form on their branch (clipped into the joint ranges, where the loop
        bends its slide a little to stay inside them), at ``interior_steps - 1`` evenly spaced interior points
        (``start_steps - 1`` from the start, where the arm often moves its slide far at one point of the line;
        there only a dip below both ends counts, ``+inf`` otherwise, since the start itself is not the plan's).

        ``-inf`` (the edge is not taken) between nodes on the two sides of the q3 pivot (heights h = z − d1 − q2
        of opposite signs) where the whole piece is closer to the z-axis than d4 + q4_min: the tip can pass from
        one side to the other only at h = 0, which needs ρ ≥ d4 + q4_min (q4 = ρ − d4 there), and ρ is largest
        at a piece's ends. ``+inf`` (nothing to check) between branches (they meet on the z-axis only) and from
        invalid nodes.

        On the uniform q2 grid the slide at interior fraction j / S between grid nodes a and b is
        ``lo + ((S − j) a + j b) Δ / S``: a point of a grid S times finer, so the interior of all V² edges costs
        S · (S (K − 1) + 1) closed-form solutions, not S · K²."""
        k, p = self.q2_grid, g["points"]
        spec = self.spec
        out = np.full((2 * k, 2 * k), np.inf)
        rho_max = max(math.hypot(*p[i, :2]), math.hypot(*p[i + 1, :2]))
        no_switch = rho_max < spec.d4 + self._lo[3]
        side_to = p[i + 1, 2] - spec.d1 - g["grid"] >= 0.0  # (K,) the nodes' side of the pivot at point i + 1
        if i == 0:  # from the start: its q2 to each node's, on the start's branch
            steps = self.start_steps
            s = np.arange(1, steps) / steps
            q2 = (1.0 - s)[:, None] * g["q"][0, 0, 1] + s[:, None] * g["grid"][None, :]  # (S - 1, K)
            _, _, d = self._solve(p[0] + s[:, None] * (p[1] - p[0]), q2, clip=True)
            b0 = int(g["branch"][0, 0])
            row = d[:, b0, :].min(axis=0) if steps > 1 else np.full(k, np.inf)
            # the start is where it is (often inside the margin itself): only a dip below both ends counts, or
            # every path's bottleneck would be the start's neighbourhood and the plan would maximise nothing
            ends = np.minimum(g["distance"][0, 0], g["distance"][1, b0 * k:(b0 + 1) * k])
            row[row >= ends] = np.inf
            if no_switch:
                row[side_to != (p[0, 2] - spec.d1 - g["q"][0, 0, 1] >= 0.0)] = -np.inf
            out[0, b0 * k:(b0 + 1) * k] = row
            return out
        steps = self.interior_steps
        s = np.arange(1, steps) / steps
        fine = np.linspace(self._lo[1], self._hi[1], steps * (k - 1) + 1)
        _, _, d = self._solve(p[i] + s[:, None] * (p[i + 1] - p[i]), fine, clip=True)  # (S - 1, 2, fine)
        a, b = np.arange(k)[:, None], np.arange(k)[None, :]
        side_from = p[i, 2] - spec.d1 - g["grid"] >= 0.0
        for beta in (0, 1):
            rows = slice(beta * k, (beta + 1) * k)
            inner = np.full((k, k), np.inf)
            for j in range(1, steps):
                np.minimum(inner, d[j - 1, beta][(steps - j) * a + j * b], out=inner)
            if no_switch:
                inner[side_from[:, None] != side_to[None, :]] = -np.inf
            out[rows, rows] = inner
        return out

    def edge_steps(self, q_from: np.ndarray, q_to: np.ndarray, branch_from: np.ndarray, branch_to: np.ndarray,
                   crossing: bool) -> np.ndarray:
        """Steps (V, V) from each node ``q_from`` (V, 4) on ``branch_from`` (V,) to each ``q_to`` (V, 4) on
        ``branch_to`` (V,): ``max_j |Δq_j| / step_j`` (q1 the short way); ``inf`` between branches unless the piece
        ``crossing`` meets the z-axis."""
        # q1 takes a value per branch at a point (three with the start): its term from the distinct values only,
        # the other joints' as outer differences, so no (V, V, 4) temporary (the planner's hot loop)
        u_from, i_from = np.unique(q_from[:, 0], return_inverse=True)
        u_to, i_to = np.unique(q_to[:, 0], return_inverse=True)
        q1_steps = np.abs(short_way(u_to[None, :] - u_from[:, None])) / self.step[0]
        steps = q1_steps[i_from[:, None], i_to[None, :]]
        for j in (1, 2, 3):
            term = np.abs(np.subtract.outer(q_from[:, j], q_to[:, j]))
            term /= self.step[j]
            np.maximum(steps, term, out=steps)
        if not crossing:
            steps[branch_from[:, None] != branch_to[None, :]] = np.inf
        return steps

    def _fewest(self, edges: list[np.ndarray], allowed: np.ndarray, interiors: list[np.ndarray] | None = None,
                threshold: float = -np.inf) -> tuple[float, list[int]]:
        """The fewest-steps path through ``allowed`` nodes (M + 1, V) and, with ``interiors``, edges whose interior
        keeps a distance ``>= threshold``: its steps and node per point."""
        cost = np.where(allowed[0], 0.0, np.inf)
        back = []
        for i, e in enumerate(edges):
            total = cost[:, None] + e  # (V, V)
            if interiors is not None:
                total[interiors[i] < threshold] = np.inf
            arg = np.argmin(total, axis=0)
            cost = np.where(allowed[i + 1], total[arg, np.arange(total.shape[1])], np.inf)
            back.append(arg)
        end = int(np.argmin(cost))
        best = float(cost[end])
        path = [end]
        for arg in reversed(back):
            path.append(int(arg[path[-1]]))
        return best, path[::-1]

    def _largest_feasible(self, candidates: np.ndarray, feasible) -> int:
        """The largest index of sorted ``candidates`` where ``feasible(value)`` holds, given that it holds at 0 and
        is monotone (a higher threshold only removes nodes and edges)."""
        lo, hi = 0, len(candidates) - 1
        while lo < hi:
            mid = (lo + hi + 1) // 2
            lo, hi = (mid, hi) if feasible(candidates[mid]) else (lo, mid - 1)
        return lo

    def plan(self, q_initial: Sequence[float], q_goal: Sequence[float]) -> SafePlan:
        """The plan for the segment ``FK(q_initial) → FK(q_goal)`` (joints (4,) [rad, mm, rad, mm]).

        The path's bottleneck is over its nodes after the start and the interiors of its edges
        (:meth:`edge_interiors`); an edge with no exact motion inside is not taken."""
        q_initial, q_goal = np.asarray(q_initial, np.float64), np.asarray(q_goal, np.float64)
        g = self.nodes(q_initial, q_goal)
        q, valid, distance = g["q"], g["valid"], g["distance"]
        edges = [self.edge_steps(q[i], q[i + 1], g["branch"][i], g["branch"][i + 1], bool(g["crossing"][i]))
                 for i in range(self.points)]
        interiors = [self.edge_interiors(g, i) for i in range(self.points)]
        for e, inner in zip(edges, interiors):
            e[inner == -np.inf] = np.inf
        fewest, _ = self._fewest(edges, valid)
        if not math.isfinite(fewest):  # a joint range cuts the segment off on the grid
            raise ValueError("no path on the grid follows this segment within the joint ranges")
        budget = self.budget * fewest

        def feasible(threshold: float) -> bool:
            allowed = valid & (distance >= threshold)
            allowed[0] = valid[0]
            return self._fewest(edges, allowed, interiors, threshold)[0] <= budget

        # the bottleneck is a node's distance or an edge interior's: bisect on the nodes' (few), then on the
        # interiors' between that node value and the next (the V² · M interior values are too many to sort)
        nodes_d = np.unique(distance[1:][valid[1:]])
        below = np.concatenate([[-np.inf], nodes_d])  # a path's bottleneck can be an interior below every node
        i = self._largest_feasible(below, feasible)
        upper = below[i + 1] if i + 1 < len(below) else np.inf
        inner = np.unique(np.concatenate([x[(x > below[i]) & (x < upper)] for x in interiors]))
        threshold = below[i]
        if len(inner):
            j = self._largest_feasible(np.concatenate([[below[i]], inner]), feasible)
            threshold = inner[j - 1] if j > 0 else below[i]
        allowed = valid & (distance >= threshold)
        allowed[0] = valid[0]
        steps, path = self._fewest(edges, allowed, interiors, threshold)
        rows = np.arange(self.points + 1)
        chosen = q[rows, path]
        inside = min((interiors[r][path[r], path[r + 1]] for r in range(self.points)), default=np.inf)
        bottleneck = min(float(distance[rows, path][1:].min()), float(inside))
        return SafePlan(g["t"], chosen[:, 1], g["branch"][rows, path], chosen, distance[rows, path], bottleneck, steps,
                        fewest)

    def margin_bounds(self, q_initial: Sequence[float], q_goal: Sequence[float], *, path: bool = True) -> dict[str, float]:
        """How much singular margin the segment allows an exact tracker (on the grid): ``pointwise`` the smallest
        over its points (after the start) of the best distance at each (any q2, either branch; no continuity, no
        start, no pace: a few ms), and with ``path`` also ``path``, the best bottleneck of an exact path from the
        task's own start, continuous inside the speed box and within ``budget`` × the fewest steps (:meth:`plan`'s:
        a fraction of a second; 0 where no exact path from the start exists). No tracker on the line keeps a larger
        episode minimum than ``pointwise``, nor one at that pace than ``path`` (to the grid's resolution);
        ``path`` <= ``pointwise``."""
        g = self.nodes(np.asarray(q_initial, np.float64), np.asarray(q_goal, np.float64))
        bounds = {"pointwise": float(g["distance"][1:].max(axis=1).min())}
        if path:
            try:
                bounds["path"] = self.plan(q_initial, q_goal).bottleneck
            except ValueError:  # no exact path from this start at all: no margin kept
                bounds["path"] = 0.0
        return bounds


class SafeTracker(Tracker):
    """``paper_ik_safe``: :class:`~agents.trackers.paper_ik.ClosedLoopTracker` with the planned q2 profile.

    Args:
        params: The env's :class:`~sph4_env.params.EnvParams`.
        num_envs: N.
        points, q2_grid, budget: The planner's (:class:`SafeProfilePlanner`).
        clik_options, ``**options``: As :class:`~agents.trackers.paper_ik.PaperIKTracker`'s.
    """

    name = "paper_ik_safe"
    steers_by = "joints"

    def __init__(self, params, num_envs: int = 1, *, points: int = 64, q2_grid: int = 161, budget: float = 1.10,
                 clik_options: dict | None = None, **options):
        self.num_envs = int(num_envs)
        self.planner = SafeProfilePlanner(params.step_size, params.arm, points=points, q2_grid=q2_grid,
                                          budget=budget)
        self.law = closed_loop_tracker(params, self.num_envs, clik_options, cls=PlannedProfileLoop,
                                       plan_points=points, **options)
        #: (N,) the plans' bottlenecks (the smallest planned distance after the start).
        self.bottleneck = np.zeros(self.num_envs)

    def reset(self, idx: Sequence[int], tasks: Sequence[Task]) -> None:
        idx = np.asarray(idx, dtype=np.intp).reshape(-1)
        q0 = np.array([t.q_initial for t in tasks]).reshape(-1, 4)
        q1 = np.array([t.q_goal for t in tasks]).reshape(-1, 4)
        self.law.reset(idx, q0, q1)
        for k, a, b in zip(idx, q0, q1):
            try:
                plan = self.planner.plan(a, b)
            except ValueError:  # no path on the grid: paper_ik's own profile
                plan = None
            self.law.planned[k] = plan is not None
            if plan is not None:
                self.law.plan_q2[k] = plan.q2
            self._keep(k, plan)

    def _keep(self, k: int, plan) -> None:
        """What a subclass records of arm ``k``'s plan (``None``: no path on the grid): here its bottleneck."""
        self.bottleneck[k] = np.nan if plan is None else plan.bottleneck

    def act(self, q: np.ndarray) -> np.ndarray:
        return self.law.act(q)


class PlannedProfileLoop(ClosedLoopTracker):
    """The closed loop whose redundant joint prefers a planned q2 (:attr:`plan_q2`: per arm, at ``P + 1`` evenly
    spaced points of its segment, linear between them) instead of eq. 24's uniform profile.

    Args:
        *args, ``**kwargs``: :class:`~agents.trackers.paper_ik.ClosedLoopTracker`'s.
        plan_points: P, the plan's intervals (>= 1).
        band: How far (mm) the plan's height may lie outside a step's admissible heights for the step to count
            as on the plan (>= 0).
    """

    def __init__(self, *args, plan_points: int = 48, band: float = 2.0, **kwargs):
        super().__init__(*args, **kwargs)
        for name, value, ok, allowed in (("plan_points", plan_points, plan_points >= 1, ">= 1"),
                                         ("band", band, band >= 0, ">= 0 mm")):
            if not ok:
                raise ValueError(f"{name} = {value!r} must be {allowed}")
        #: (N, P + 1) mm: the planned slide positions (set them after :meth:`reset`).
        self.plan_q2 = np.zeros((self.num_envs, int(plan_points) + 1))
        #: (N,) bool: the arms that follow a plan (the others ``paper_ik``'s profile).
        self.planned = np.zeros(self.num_envs, dtype=bool)
        self.band = float(band)
        self._follow = np.zeros(self.num_envs, dtype=bool)

    def _on_plan(self, q: np.ndarray, t_now: np.ndarray, t: np.ndarray, f: dict) -> np.ndarray:
        """(N, K) bool: the points ``t`` where the plan's height (within ``band`` mm) is admissible in the step."""
        h_plan = (self._points(t)[..., 2] - self.spec.d1 - self._profile(q, t_now, t))[..., None, None]
        return (f["valid"] & (h_plan >= f["lo"] - self.band) & (h_plan <= f["hi"] + self.band)).any(axis=(-1, -2))

    def _grid_targetable(self, q: np.ndarray, t_now: np.ndarray, t: np.ndarray, f: dict) -> np.ndarray:
        # which arms can stay on their plan this step (some point ahead where it is admissible): decided once on
        # the scan grid, so that the bisection of the edge asks the same question as the grid did
        self._follow = self.planned & self._on_plan(q, t_now, t, f).any(axis=1)
        return self._targetable(q, t_now, t, f)

    def _targetable(self, q: np.ndarray, t_now: np.ndarray, t: np.ndarray, f: dict) -> np.ndarray:
        """An arm that can stay on its plan targets only points where it does; one that cannot (off its plan)
        any point, as ``paper_ik``, and is drawn back to the plan by the profile."""
        anywhere = f["valid"].any(axis=(-1, -2))
        return np.where(self._follow[:, None], self._on_plan(q, t_now, t, f), anywhere)

    def _profile(self, q: np.ndarray, t_now: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The planned slide positions (N, K) mm at ``t`` (N, K) mm (``paper_ik``'s for an arm without a plan)."""
        m = self.plan_q2.shape[1] - 1
        x = np.clip(t / np.maximum(self._length, 1e-12)[:, None], 0.0, 1.0) * m  # (N, K) in plan intervals
        i = np.minimum(np.floor(x).astype(np.intp), m - 1)
        w = x - i
        rows = np.arange(self.num_envs)[:, None]
        planned = (1.0 - w) * self.plan_q2[rows, i] + w * self.plan_q2[rows, i + 1]
        return np.where(self.planned[:, None], planned, super()._profile(q, t_now, t))
