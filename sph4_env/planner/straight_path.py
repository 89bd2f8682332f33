"""The paper's geometric straight-path generator (the straight-path paper, eq. 21–34), batched.

Given an initial and a goal configuration, the generator divides the Cartesian segment from
``FK(q_initial)`` to ``FK(q_goal)`` into ``n_div`` steps and computes the joints at each of the
``n_div + 1`` points from the geometry of the arm, without a general inverse kinematics:

* points (eq. 21–22): ``X_k = X_initial + ΔX · k / n_div``, ``k = 0 … n_div`` (the paper's
  ``k: 1 → n_d`` with ``t = (k − 1)/n_d`` lists one point fewer than its own tables, which have
  ``n_d + 1`` rows from ``t = 0`` to ``t = 1``; the tables are followed);
* q1 (eq. 23): the quadrant rules are ``atan2(y, x)`` in [0°, 360°);
* q2 (eq. 24): linear from q2_initial to q2_goal;
* q3 (eq. 25) and q4 (eq. 26) from the height ``h = z − (q2 + d1)`` of the point above the q3 pivot and
  its distance ``d = hypot(x, y)`` from the z-axis: ``q4 = hypot(h, d) − d4``;
* q4 < 0 correction (eq. 27): ``q4 = 0`` and ``q2 = z − sqrt(d4² − d²) − d1``, then eq. 25 again;
* branch logic (eq. 25, 28, 29): the back branch (arm folded over the z-axis, q3 > 90°) when the initial
  configuration is one; q1 turned by 180° wherever q3 > 90° (eq. 28); and, when Δq3 < 0, a point whose
  q3 would increase over the previous point's is switched to the front branch (eq. 29);
* workspace-exit test and re-planning (eq. 30–34): when the path leaves the workspace, q3_initial is
  replaced so that the new line is tangent to the semicircle of radius d4 about the lowest q3 pivot
  (q2 = q4 = 0), trying the smaller correction q3iS first and then q3iB (the paper's I_test).

Reconstructions (the OCR'd copy is garbled in eq. 25, 27, 29, 31, 32 and in the exit test):

* **Eq. 25** prints three cases whose operators are lost. Read from Fig. 5 and the printed rows:
  front ``q3 = atan2(h, d)`` (``+atan|h/d|`` above the pivot, ``−atan|h/d|`` below, the first and third
  printed cases), and ``q3 = π − atan2(h, d)`` on the back branch. The printed condition
  "``(q3)_1 ≠ q3_initial``" identifies the back branch: the front formula applied to the first point
  does not give back q3_initial exactly when q3_initial > 90°. First printed case: row 1 is
  180° − 70° = 110°.
* **Eq. 27** is printed under "For (q3)_k < 0"; the text around it and the second printed case
  (rows 3–5: q4 = 0, q2 = 73.5553, 95.6200, 118.2252) show the condition is ``(q4)_k < 0``.
* **Eq. 29** prints ``atan|…|`` (absolute value); the switch it describes is to the front branch,
  ``atan2(h, d)`` with its sign (the absolute value would put a point below the pivot above it). With
  the back branch for every point when q3_initial > 90° and this switch, the first printed case's rows
  2–11 (front, decreasing q3) reproduce: row 2's back value 116.6° exceeds row 1's 110° and Δq3 < 0.
* **Exit test**: ``x² + y² − (z − d1)² < d4²`` is read as ``x² + y² + (z − d1)² < d4²`` — the point
  inside the ball of radius d4 about the lowest pivot (0, 0, d1), which the text calls the semicircle
  q2 = q4 = 0 of the workspace boundary.
* **Eq. 31**: ``α1 = asin(d4 / D_g)`` (the angle at the goal between the goal–pivot line and the
  tangent to the d4 circle; "−(−1)/sin" is the garbled ``sin⁻¹``), ``α2 = acos((D_p² + D_g² − D_i²) /
  (2 D_p D_g))`` (law of cosines in the triangle initial tip – goal tip – pivot).
* **Eq. 32** prints ``(D_i + D_cg)`` and ``D_gg``: the new initial tip lies on the tangent from the goal,
  beyond the tangent point by ``D_ci``, so its distance from the goal is ``D_ci + D_cg``:
  ``AD² = D_p² + (D_ci + D_cg)² − 2 D_p (D_ci + D_cg) cos(α1 ± α2)`` (B: +, S: −).
* **Eq. 33–34** as printed: ``q3B = acos((2 D_i² − AD_B²) / (2 D_i²))`` (the angle the initial arm turns
  about its pivot to move its tip from A to D), ``q3iB = q3i + sign(Δq3) q3B``; same for S.
  Arguments of acos/asin are clamped to [−1, 1]: the construction assumes the initial and goal tips and
  the lowest pivot lie in one plane at the pivot's distances D_i, D_g, which holds only approximately
  when q1 or q2 differ between the configurations.
* On the z-axis itself (d = 0) eq. 23 leaves q1 undefined (atan2(0, 0)); the previous point's q1 is kept
  there (or the next point's for the first), so that a point on the axis adds no spurious turn.

Units: joint vectors are internal ``[q1 rad, q2 mm, q3 rad, q4 mm]``; Cartesian mm. The CLI
(``python -m sph4_env.planner``) speaks the paper's units (degrees for q1, q3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..arm import JOINT_NAMES, LIMIT_TOLERANCE, PAPER_ARM, REVOLUTE, ArmSpec, short_way
from ..kinematics import forward

__all__ = ["MAX_N_DIV", "BatchPlan", "Plan", "plan", "plan_batch", "plan_report"]

#: The most subintervals a plan may have: memory grows with n_div (about 0.3 kB per point, 50× that for
#: :func:`plan_report`); the paper's tables have 10–20, the env's plans 20.
MAX_N_DIV = 100_000
_AXIS_EPS = 1e-9  # mm: a point this close to the z-axis is on it (q1 undefined there)
_COINCIDENT_EPS = 1e-9  # mm: endpoints closer than this describe no segment


@dataclass(frozen=True)
class BatchPlan:
    """Plans for B tasks at once (arrays; see :func:`plan_batch`).

    Attributes:
        points: (B, n+1, 3) path points on the (possibly re-planned) segment, mm.
        q: (B, n+1, 4) joints at each point, internal units; q1 in [0, 2π).
        tip: (B, n+1, 3) FK of ``q`` (the paper's verification columns x_t, y_t, z_t), mm.
        feasible: (B,) every joint of every point inside its range.
        replanned: (B,) the exit test fired and q3_initial was replaced.
        q3_new: (B,) the replacement q3_initial (rad), NaN where not re-planned.
        q_initial: (B, 4) the initial configuration actually used (re-planned q3 where replanned).
        q_goal: (B, 4) the goal configuration.
        bad_point: (B,) index of the first point with a joint out of range, −1 where feasible.
        bad_joint: (B,) that joint's index (0–3), −1 where feasible.
    """

    points: np.ndarray
    q: np.ndarray
    tip: np.ndarray
    feasible: np.ndarray
    replanned: np.ndarray
    q3_new: np.ndarray
    q_initial: np.ndarray
    q_goal: np.ndarray
    bad_point: np.ndarray
    bad_joint: np.ndarray


@dataclass(frozen=True)
class Plan:
    """One task's plan (see :func:`plan`); arrays as in :class:`BatchPlan` without the batch axis."""

    points: np.ndarray
    q: np.ndarray
    tip: np.ndarray
    feasible: bool
    replanned: bool
    q3_new: float | None
    q_initial: np.ndarray
    q_goal: np.ndarray
    reason: str | None

    @property
    def n_div(self) -> int:
        return len(self.q) - 1

    def rows_paper_units(self) -> list[dict[str, float]]:
        """Table-2-style rows: x, y, z (path point), q1…q4 (deg, mm, deg, mm), xt, yt, zt (FK of q)."""
        q_paper = ArmSpec.to_paper_units(self.q)
        rows = []
        for p, qp, t in zip(self.points, q_paper, self.tip):
            row = {"x": p[0], "y": p[1], "z": p[2]}
            row.update({name: v for name, v in zip(JOINT_NAMES, qp)})
            row.update({"xt": t[0], "yt": t[1], "zt": t[2]})
            rows.append({k: float(v) for k, v in row.items()})
        return rows

    def to_json(self) -> dict:
        return {
            "replanned": self.replanned,
            "q3_new": None if self.q3_new is None else math.degrees(self.q3_new),
            "q_initial": [float(v) for v in ArmSpec.to_paper_units(self.q_initial)],
            "feasible": self.feasible,
            "reason": self.reason,
            "rows": self.rows_paper_units(),
        }


# ============================================================================================ validation
def _validate_task(q_initial: np.ndarray, q_goal: np.ndarray, n_div: int, spec: ArmSpec) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(n_div, bool) or not isinstance(n_div, (int, np.integer)) or n_div < 1:
        raise ValueError(f"n_div = {n_div!r} must be an integer >= 1")
    if n_div > MAX_N_DIV:
        raise ValueError(f"n_div = {n_div!r} is above the limit {MAX_N_DIV:,} (a plan's memory grows with it)")
    q_initial = spec.validate_joints(q_initial, name="q_initial")
    q_goal = spec.validate_joints(q_goal, name="q_goal")
    gap = np.linalg.norm(forward(q_goal, spec=spec) - forward(q_initial, spec=spec), axis=-1)
    if np.any(gap <= _COINCIDENT_EPS):
        idx = int(np.flatnonzero(np.atleast_1d(gap <= _COINCIDENT_EPS))[0])
        raise ValueError(
            f"q_initial and q_goal put the tip at the same point (task {idx}: distance "
            f"{float(np.atleast_1d(gap)[idx]):.3g} mm, must be > {_COINCIDENT_EPS} mm): there is no segment to follow"
        )
    return q_initial, q_goal


# ============================================================================================ the method
def _joints_on_segment(q_initial: np.ndarray, q_goal: np.ndarray, n_div: int, spec: ArmSpec):
    """Eq. 21–29 for B tasks: (points, q, exit) with exit (B,) the eq. 30 workspace-exit test."""
    x_i = forward(q_initial, spec=spec)  # (B, 3)
    x_g = forward(q_goal, spec=spec)
    t = np.arange(n_div + 1) / n_div  # (n+1,)
    points = x_i[:, None, :] + (x_g - x_i)[:, None, :] * t[None, :, None]  # (B, n+1, 3)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    d = np.hypot(x, y)

    # q1, eq. 23 (the quadrant rules: atan2 in q1's range, [0, 2π) for the paper's arm); on the axis keep the
    # neighbour's value.
    q1 = spec.wrap_joint(0, np.arctan2(y, x))
    on_axis = d < _AXIS_EPS
    if on_axis.any():
        q1 = _fill_axis(q1, on_axis)

    # q2, eq. 24.
    q2 = q_initial[:, None, 1] + (q_goal - q_initial)[:, None, 1] * t[None, :]
    h = z - (q2 + spec.d1)

    # Branch: back for every point when the initial configuration is one (q3_initial > 90°).
    back = (q_initial[:, 2] > math.pi / 2)[:, None]

    def q3_of(height):
        front = np.arctan2(height, d)
        return np.where(back, math.pi - front, front), front

    q3, q3_front = q3_of(h)
    q4 = np.hypot(h, d) - spec.d4

    # Eq. 27: q4 < 0 -> q4 = 0, q2 from the d4 circle (pivot below the point), eq. 25 again.
    short = q4 < 0
    if short.any():
        rise = np.sqrt(np.maximum(spec.d4**2 - d**2, 0.0))
        q2 = np.where(short, z - rise - spec.d1, q2)
        h = np.where(short, rise, h)
        q3, q3_front = q3_of(h)
        q4 = np.where(short, 0.0, q4)

    # Eq. 29: with Δq3 < 0, a point whose q3 rises over the previous point's switches to the front branch.
    falling = (q_goal[:, 2] - q_initial[:, 2]) < 0
    if np.any(falling & back[:, 0]):
        q3 = q3.copy()
        for k in range(1, n_div + 1):
            rise_k = falling & (q3[:, k] > q3[:, k - 1])
            q3[:, k] = np.where(rise_k, q3_front[:, k], q3[:, k])

    # Eq. 28: q1 turned by 180° wherever the arm is folded over the axis.
    q1 = np.where(q3 > math.pi / 2, spec.wrap_joint(0, q1 - math.pi), q1)
    q = np.stack([q1, q2, q3, q4], axis=-1)

    # Eq. 30 preamble: the workspace-exit test.
    lowest_pivot_ball = x**2 + y**2 + (z - spec.d1) ** 2 < spec.d4**2
    rising = (q_goal[:, 2] - q_initial[:, 2]) > 0
    below_base = back & rising[:, None] & (z < spec.d1)
    exit_ = np.any(below_base | (q3 < spec.lower[2] - LIMIT_TOLERANCE) | lowest_pivot_ball, axis=1)
    return points, q, exit_


def _fill_axis(q1: np.ndarray, on_axis: np.ndarray) -> np.ndarray:
    """Replace q1 at on-axis points by the previous point's (the first off-axis point's for a leading run)."""
    q1 = q1.copy()
    n = q1.shape[1]
    for k in range(1, n):
        q1[:, k] = np.where(on_axis[:, k], q1[:, k - 1], q1[:, k])
    leading = np.logical_and.accumulate(on_axis, axis=1)
    for k in range(n - 2, -1, -1):
        q1[:, k] = np.where(leading[:, k], q1[:, k + 1], q1[:, k])
    return q1


def _violations(q: np.ndarray, spec: ArmSpec) -> tuple[np.ndarray, np.ndarray]:
    """First out-of-range (point, joint) per task, −1 where none; q1 is continuous and never out."""
    lower = spec.lower_array - LIMIT_TOLERANCE
    upper = spec.upper_array + LIMIT_TOLERANCE
    bad = ((q < lower) | (q > upper)) & spec.limited_mask  # (B, n+1, 4)
    any_bad = bad.reshape(bad.shape[0], -1)
    first = np.where(any_bad.any(axis=1), np.argmax(any_bad, axis=1), -1)
    point = np.where(first >= 0, first // 4, -1)
    joint = np.where(first >= 0, first % 4, -1)
    return point, joint


def _new_q3_initial(q_initial: np.ndarray, q_goal: np.ndarray, spec: ArmSpec) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 30–34: the two replacement values (q3iS, q3iB) of q3_initial, each (B,)."""
    x_i = forward(q_initial, spec=spec)
    x_g = forward(q_goal, spec=spec)
    d4 = spec.d4
    d_p = np.linalg.norm(x_g - x_i, axis=-1)
    d_i = d4 + q_initial[:, 3]
    d_g = d4 + q_goal[:, 3]
    d_ci = np.sqrt(np.maximum(d_i**2 - d4**2, 0.0))
    d_cg = np.sqrt(np.maximum(d_g**2 - d4**2, 0.0))
    alpha1 = np.arcsin(np.clip(d4 / d_g, -1.0, 1.0))
    alpha2 = np.arccos(np.clip((d_p**2 + d_g**2 - d_i**2) / (2 * d_p * d_g), -1.0, 1.0))
    reach = d_ci + d_cg
    ad_b2 = d_p**2 + reach**2 - 2 * d_p * reach * np.cos(alpha1 + alpha2)
    ad_s2 = d_p**2 + reach**2 - 2 * d_p * reach * np.cos(alpha1 - alpha2)
    q3_b = np.arccos(np.clip((2 * d_i**2 - ad_b2) / (2 * d_i**2), -1.0, 1.0))
    q3_s = np.arccos(np.clip((2 * d_i**2 - ad_s2) / (2 * d_i**2), -1.0, 1.0))
    sign = np.sign(q_goal[:, 2] - q_initial[:, 2])
    return q_initial[:, 2] + sign * q3_s, q_initial[:, 2] + sign * q3_b


def plan_batch(q_initial: np.ndarray, q_goal: np.ndarray, n_div: int, *, spec: ArmSpec = PAPER_ARM) -> BatchPlan:
    """Plan B straight paths at once with the paper's method (vectorized over tasks and points).

    Args:
        q_initial: (B, 4) or (4,) initial configurations, internal units, inside the joint limits.
        q_goal: same shape, goal configurations.
        n_div: number of subintervals n_d (>= 1); every plan has n_div + 1 points.

    Returns:
        A :class:`BatchPlan`. Infeasible tasks are flagged (``feasible`` False, ``bad_point``,
        ``bad_joint``), never NaN: their joints are the values the method computed.

    Raises:
        ValueError: joints outside limits or non-finite, n_div < 1 or not an integer, or coincident
            endpoints (the tip at the same point).
    """
    q_initial = np.atleast_2d(np.asarray(q_initial, dtype=np.float64))
    q_goal = np.atleast_2d(np.asarray(q_goal, dtype=np.float64))
    if q_initial.shape != q_goal.shape or q_initial.ndim != 2:
        raise ValueError(f"q_initial {q_initial.shape} and q_goal {q_goal.shape} must both be (B, 4) or (4,)")
    q_initial, q_goal = _validate_task(q_initial, q_goal, n_div, spec)
    q_initial = spec.wrap(q_initial)
    q_goal = spec.wrap(q_goal)

    points, q, exit_ = _joints_on_segment(q_initial, q_goal, n_div, spec)
    bad_point, bad_joint = _violations(q, spec)
    used = q_initial.copy()
    q3_new = np.full(len(q_initial), np.nan)
    replanned = np.zeros(len(q_initial), dtype=bool)

    if exit_.any():
        # Re-plan the tasks whose path leaves the workspace: q3iS first, then q3iB (the paper's I_test).
        idx = np.flatnonzero(exit_)
        q3_s, q3_b = _new_q3_initial(q_initial[idx], q_goal[idx], spec)
        pending = np.ones(len(idx), dtype=bool)
        for candidate in (q3_s, q3_b):
            trial = q_initial[idx].copy()
            trial[:, 2] = candidate
            in_range = (candidate >= spec.lower[2] - LIMIT_TOLERANCE) & (candidate <= spec.upper[2] + LIMIT_TOLERANCE)
            ok_start = in_range & pending
            if not ok_start.any():
                continue
            sub = np.flatnonzero(ok_start)
            trial_sub = trial[sub]
            trial_sub[:, 2] = np.clip(trial_sub[:, 2], spec.lower[2], spec.upper[2])  # round-off at a limit only
            p2, q_2, _ = _joints_on_segment(trial_sub, q_goal[idx[sub]], n_div, spec)
            bp, _ = _violations(q_2, spec)
            good = bp < 0
            take = idx[sub[good]]
            points[take], q[take] = p2[good], q_2[good]
            bad_point[take], bad_joint[take] = -1, -1
            used[take] = trial_sub[good]
            q3_new[take] = trial_sub[good, 2]
            replanned[take] = True
            pending[sub[good]] = False
        # Tasks that could not be re-planned keep the original path and its violation.
    tip = forward(q, spec=spec)
    return BatchPlan(points=points, q=q, tip=tip, feasible=bad_point < 0, replanned=replanned, q3_new=q3_new,
                     q_initial=used, q_goal=q_goal, bad_point=bad_point, bad_joint=bad_joint)


def plan(q_initial: Sequence[float], q_goal: Sequence[float], n_div: int, *, spec: ArmSpec = PAPER_ARM) -> Plan:
    """Plan one straight path (internal units). See :func:`plan_batch`; adds a human-readable ``reason``."""
    q_initial = np.asarray(q_initial, dtype=np.float64)
    q_goal = np.asarray(q_goal, dtype=np.float64)
    if q_initial.shape != (4,) or q_goal.shape != (4,):
        raise ValueError(f"q_initial {q_initial.shape} and q_goal {q_goal.shape} must have shape (4,)")
    b = plan_batch(q_initial[None], q_goal[None], n_div, spec=spec)
    reason = None
    if not b.feasible[0]:
        k, j = int(b.bad_point[0]), int(b.bad_joint[0])
        value = b.q[0, k, j]
        shown = f"{math.degrees(value):.4f}°" if REVOLUTE[j] else f"{value:.4f} mm"
        reason = (f"{JOINT_NAMES[j]} = {shown} at point {k} of {b.q.shape[1] - 1} (t = {k / (b.q.shape[1] - 1):.3f}) "
                  f"is outside the allowed range {spec.describe_range(j)}")
        reason += "; re-planning q3_initial (q3iS, then q3iB) did not help" if _exit_fired(b, spec) else ""
    return Plan(points=b.points[0], q=b.q[0], tip=b.tip[0], feasible=bool(b.feasible[0]),
                replanned=bool(b.replanned[0]), q3_new=None if not b.replanned[0] else float(b.q3_new[0]),
                q_initial=b.q_initial[0], q_goal=b.q_goal[0], reason=reason)


def _exit_fired(b: BatchPlan, spec: ArmSpec) -> bool:
    return bool(_joints_on_segment(b.q_initial[:1], b.q_goal[:1], b.q.shape[1] - 1, spec)[2][0])


# ============================================================================================ report
def plan_report(p: Plan, *, spec: ArmSpec = PAPER_ARM, substeps: int = 50) -> dict:
    """What the plan does to a real arm: joint steps, q2 reversals, singular approach, interpolation error.

    Returns a dict (paper units) with ``max_joint_step`` (per joint, the largest change between
    consecutive points; q1 wrapped to the shorter way round), ``max_joint_step_at`` (its interval index),
    ``q2_reversals`` (points where q2 moves against the sign of Δq2 — caused by the q4 correction),
    ``singular_min_distance`` (per minimal catalogue set, the smallest normalized distance over the
    joints linearly interpolated between points) and ``max_interp_deviation_mm`` (the largest distance of
    the tip from the segment when the joints move linearly between consecutive points, ``substeps`` per
    interval).
    """
    from ..singular import catalogue  # the catalogue is only needed for the report

    q = p.q
    steps = np.diff(q, axis=0)
    steps[:, 0] = short_way(steps[:, 0])
    abs_steps = np.abs(steps)
    step_paper = ArmSpec.to_paper_units(abs_steps)
    dq2_sign = np.sign(p.q_goal[1] - p.q_initial[1])
    reversals = int(np.sum(np.sign(steps[:, 1]) * dq2_sign < 0)) if dq2_sign != 0 else 0
    nominal = abs(p.q_goal[1] - p.q_initial[1]) / p.n_div
    q2_jump = float(abs_steps[:, 1].max() / nominal) if nominal > 0 else None

    s = np.linspace(0.0, 1.0, substeps + 1)[:-1]
    interp = q[:-1, None, :] + steps[:, None, :] * s[None, :, None]  # shortest-way q1 interpolation
    interp = np.concatenate([interp.reshape(-1, 4), q[-1:]], axis=0)
    interp = spec.wrap(interp)
    inside = np.all(((interp >= spec.lower_array - 1e-9) & (interp <= spec.upper_array + 1e-9)) | ~spec.limited_mask, axis=1)
    tips = forward(interp, spec=spec)
    a, b = p.points[0], p.points[-1]
    deviation = _distance_to_segment(tips, a, b)

    cat = catalogue(spec)
    per_set = {}
    valid = interp[inside]
    for i, st in enumerate(cat.sets):
        if st.implied_by is not None:
            continue
        name = st.paper or "new: " + ", ".join(f"{k}={v:g}" for k, v in st.fixed_paper_units().items())
        d = np.zeros(len(valid))
        for j, v in st.fixed.items():
            off = valid[:, j] - v
            if spec.continuous[j]:
                off = short_way(off)
            d += (off / spec.range_array[j]) ** 2
        per_set[f"#{i} {name}"] = float(np.sqrt(d.min())) if len(d) else None
    return {
        "max_joint_step": {name: float(v) for name, v in zip(JOINT_NAMES, step_paper.max(axis=0))},
        "max_joint_step_at": {name: int(v) for name, v in zip(JOINT_NAMES, abs_steps.argmax(axis=0))},
        "q2_reversals": reversals,
        "q2_max_step_over_nominal": q2_jump,
        "singular_min_distance": per_set,
        "max_interp_deviation_mm": float(deviation.max()),
        "interp_leaves_limits": bool(not inside.all()),
    }


def _distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (mm) from points (..., 3) to the closed segment from a to b."""
    ab = b - a
    t = np.clip(((p - a) @ ab) / float(ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)
