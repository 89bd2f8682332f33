"""The task-space action mode (``action_mode="task"``): (line speed, q2 rate) mapped to joint commands by the
paper's closed-form inverse kinematics.

A task-space action is 2 numbers in [-1, 1]:

* ``a[0]``, the speed along the segment as a fraction of the fastest speed the joint-speed box allows at the
  current point (each joint at most ``joint_speeds[j] · control_period`` per step); negative is back towards the
  segment's start (the action space stays symmetric; the reward's progress term pays for going back);
* ``a[1]``, the rate of the redundant slide q2 as a fraction of its speed.

:class:`TaskSpaceMap` maps them, for N arms at once (rows: joints (4, N)), from the joints the arm steers by (the
analytic backend's joints; on MuJoCo the settled joints, the servo targets less the design's gravity sag, as the
``paper_ik_servo`` tracker steers), to joint-velocity fractions (4, N), the env's ordinary joint action:

1. *Where the tip is on the line.* ``t_now``: the projection of FK(q) on the segment, clipped to [0, L].
2. *The fastest speed at that point*: the closed-form IK's rates along the segment with q2 held, ``dq_j/ds`` for
   q1, q3 and q4, give the first-order bound ``s_max = min_j Δ_j / |dq_j/ds|`` mm per step (capped by the tip's
   largest travel in a step, ``(r + Δ4)(Δ1 + Δ3) + Δ2 + Δ4``), corrected :data:`CORRECTIONS` times by the exact IK: ``s_max``
   divided by the largest joint motion (in steps ``Δ_j``) that the exact step of ``s_max`` needs (exact where the
   joints move linearly along the step; the full-speed step then has its fastest joint within ~1 % of its speed).
3. *The target.* ``t = clip(t_now + λ a0 s_max, 0, L)`` and ``q2 = clip(q2_now + λ a1 Δ2, q2 limits)`` (a q2 at its
   limit is held there); the joints are eq. 23–26 (:func:`closed_form`) at the target point and that q2, on the
   arm's branch: the one whose q1 is nearest the current q1 (the current branch off the z-axis; where the
   segment crosses the axis the other branch continues with q1 unchanged, as the paper's planner switches).
4. *Scaled down together.* ``λ = 1`` unless the target's joints leave the speed box (the first-order bound's
   error, or a q2 rate that the elevation or the radial slide cannot follow) or the joint box (q3 or q4 out of
   range: the point is unreachable at that q2); then ``λ`` is the largest feasible value found by
   :data:`ROUNDS` rounds of a :data:`GRID`-point search on [0, 1] (resolution ``GRID**-ROUNDS``). Scaling both
   together keeps the commanded direction in the (line, q2) plane, moves continuously with the action and never
   leaves the line; bisecting only the line speed would keep an infeasible q2 rate that stalls the line, and
   holding q2 would override the action. Where the point ahead cannot be reached at any q2 near the current one
   the arm waits (λ → 0) on the line: the policy's q2 rate is what moves it on.
5. *Off the line* (MuJoCo: the settled joints start a sag below the line, and the sag changes between steps;
   encoder noise): ``λ = 0`` is the nearest point of the line at the current q2; if even that leaves the speed
   box or the joint box, its joints clipped into the joint box are commanded anyway, and the env's clipping of
   the joint action moves towards them as fast as the box allows.

The applied joint action is ``joint_difference(q_target, q) / Δ`` clipped to [-1, 1] as every joint action is: on
the analytic backend the joints land on the target exactly (to round-off), so the tip stays on the line.

Units: joints [rad, mm, rad, mm]; lengths mm.
"""

from __future__ import annotations

import math

import numpy as np

from .arm import N_JOINTS, ArmSpec, short_way
from .kinematics import forward_rows

__all__ = ["ACTION_MODES", "CORRECTIONS", "GRID", "ROUNDS", "TASK_ACTION_SIZE", "TaskSpaceMap", "check_action_mode", "closed_form"]

#: ``action_mode`` values: joint-velocity fractions (4,), or task space's (line speed, q2 rate) (2,).
ACTION_MODES = ("joints", "task")
#: The task-space action's size: the speed along the line and the rate of q2.
TASK_ACTION_SIZE = 2
#: Points of each round of the search for the largest feasible scale λ, and rounds (resolution GRID**-ROUNDS).
GRID, ROUNDS = 16, 3
#: Corrections of the first-order fastest speed by the exact IK (module docstring, step 2).
CORRECTIONS = 2
#: Slack on the speed and joint boxes against round-off (rad or mm).
SLACK = 1e-9
#: A point closer than this to the z-axis (mm) is on it: q1 is free there.
AXIS_TOL = 1e-9


def check_action_mode(action_mode: str) -> str:
    """``action_mode`` if it is one of :data:`ACTION_MODES`, else a ``ValueError`` naming it and them."""
    if not isinstance(action_mode, str) or action_mode not in ACTION_MODES:
        raise ValueError(f"action_mode = {action_mode!r} is not one of {list(ACTION_MODES)}")
    return action_mode


def closed_form(rho, z, h, back, spec: ArmSpec):
    """The paper's eq. 24–26 on a branch: ``(q2, q3, q4)`` of the point at distance ``rho`` from the z-axis and
    height ``z`` (mm) with the tip ``h`` mm above the q3 pivot (``h = z − q2 − d1``); ``back`` (bool) selects the
    back branch (``q3 = π − atan2(h, ρ)``) over the front (``q3 = atan2(h, ρ)``). q1 is the azimuth (front) or it +
    π (back), the caller's. Arrays broadcast (the :mod:`agents` trackers' closed-form IK is this one)."""
    elevation = np.arctan2(h, rho)
    return z - spec.d1 - h, np.where(back, math.pi - elevation, elevation), np.hypot(rho, h) - spec.d4


class TaskSpaceMap:
    """Task-space actions (2, N) → joint-velocity fractions (4, N) for N arms on their segments (module docstring).

    Args:
        arm: The arm.
        step_size: Joint motion of a full joint action in one control period (4,) [rad, mm, rad, mm].
    """

    def __init__(self, arm: ArmSpec, step_size):
        self.arm = arm
        self.step = np.asarray(step_size, dtype=np.float64).reshape(N_JOINTS, 1)
        self._lo = arm.lower_array.reshape(N_JOINTS, 1)
        self._hi = arm.upper_array.reshape(N_JOINTS, 1)
        self._limited = ~np.asarray(arm.continuous, dtype=bool)
        step = self.step[:, 0]
        self._grid = np.linspace(0.0, 1.0, GRID + 1)

        def travel(q4):  # the tip's largest travel in one step (mm), as the closed-loop tracker bounds it
            return (q4 + arm.d4 + step[3]) * (step[0] + step[2]) + step[1] + step[3]

        self._travel = travel

    def joint_action(self, q: np.ndarray, action: np.ndarray, start: np.ndarray, direction: np.ndarray,
                     length: np.ndarray) -> np.ndarray:
        """Joint-velocity fractions (4, N) in [-1, 1] for the task-space actions ``action`` (2, N), clipped to
        [-1, 1] and finite (the caller's checks), from the joints ``q`` (4, N) the arms steer by, on the segments
        ``start`` (3, N) mm, ``direction`` (3, N) unit vectors, ``length`` (N,) mm."""
        target, _ = self.target(q, action, start, direction, length)
        return np.clip(self._difference(target, q) / self.step, -1.0, 1.0)

    def target(self, q: np.ndarray, action: np.ndarray, start: np.ndarray, direction: np.ndarray,
               length: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The joints (4, N) the action commands (inside the joint box) and the scale λ (N,) it was applied with
        (module docstring, steps 1–5)."""
        arm = self.arm
        tip = np.stack(forward_rows(q, arm))  # (3, N)
        t_now = np.clip(np.sum((tip - start) * direction, axis=0), 0.0, length)
        s_max = self._fastest(q, start + t_now * direction, direction)
        for _ in range(CORRECTIONS):  # the bound rescaled by the largest joint motion its exact step needs
            probe, _ = self._solve(q, np.ones((q.shape[1], 1)), s_max, np.zeros(q.shape[1]), t_now, start,
                                   direction, length, box=False)
            need = (np.abs(self._difference(probe[..., 0], q)) / self.step).max(axis=0)
            s_max = np.where(need > 1e-12, s_max / np.maximum(need, 1e-12), s_max)
        dt = action[0] * s_max  # mm along the line at λ = 1
        dq2 = action[1] * self.step[1, 0]  # mm of q2 at λ = 1
        n = q.shape[1]
        lam_lo, lam_hi = np.zeros(n), np.ones(n)
        best = np.zeros(n)
        for _ in range(ROUNDS):  # the largest feasible λ: GRID points between the last feasible one and the next
            lam = lam_lo[:, None] + (lam_hi - lam_lo)[:, None] * self._grid  # (N, G+1)
            _, ok = self._solve(q, lam, dt, dq2, t_now, start, direction, length)
            ok[:, 0] |= lam[:, 0] == 0.0  # λ = 0 is the fallback of step 5 either way
            last = GRID - np.argmax(ok[:, ::-1], axis=1)  # the last feasible grid point (0 if none but the first)
            last = np.where(ok.any(axis=1), last, 0)
            rows = np.arange(n)
            best = lam[rows, last]
            lam_lo, lam_hi = best, lam[rows, np.minimum(last + 1, GRID)]
            if not (last < GRID).any():
                break
        q_new, _ = self._solve(q, best[:, None], dt, dq2, t_now, start, direction, length, box=False)
        return q_new[..., 0], best

    # ------------------------------------------------------------------ internals
    def _difference(self, q_to: np.ndarray, q_from: np.ndarray) -> np.ndarray:
        """``q_to − q_from`` (4, ...) with q1 the short way round."""
        d = q_to - q_from
        for j in np.flatnonzero(~self._limited):
            d[j] = short_way(d[j])
        return d

    def _fastest(self, q: np.ndarray, point: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """The first-order fastest speed (N,) mm per step along ``direction`` (3, N) at ``point`` (3, N) with q2
        held: ``min_j Δ_j / |dq_j/ds|`` over q1, q3, q4 of the closed form, capped by the tip's largest travel."""
        arm = self.arm
        x, y, z = point
        dx, dy, dz = direction
        rho = np.hypot(x, y)
        off_axis = rho > AXIS_TOL
        safe = np.where(off_axis, rho, 1.0)
        h = z - q[1] - arm.d1
        r2 = np.maximum(rho * rho + h * h, 1e-300)
        drho = np.where(off_axis, (x * dx + y * dy) / safe, np.hypot(dx, dy))
        rates = np.stack([np.where(off_axis, (x * dy - y * dx) / (safe * safe), 0.0),
                          (rho * dz - h * drho) / r2, (rho * drho + h * dz) / np.sqrt(r2)])  # q1, q3, q4
        step = self.step[[0, 2, 3]]
        with np.errstate(divide="ignore"):
            bound = np.where(rates != 0.0, step / np.abs(rates), np.inf).min(axis=0)
        return np.minimum(bound, self._travel(q[3]))

    def _solve(self, q, lam, dt, dq2, t_now, start, direction, length, box: bool = True):
        """The closed-form joints (4, N, K) at scales ``lam`` (N, K) and whether each is feasible (N, K): inside the
        joint box and (``box``) inside the speed box of ``q`` (4, N)."""
        arm = self.arm
        t = np.clip(t_now[:, None] + lam * dt[:, None], 0.0, length[:, None])  # (N, K)
        q2 = np.clip(q[1][:, None] + lam * dq2[:, None], self._lo[1], self._hi[1])
        x, y, z = (start[:, :, None] + t[None] * direction[:, :, None])  # (N, K) each
        rho = np.hypot(x, y)
        azimuth = np.arctan2(y, x)
        q1_now = q[0][:, None]
        on_axis = rho < AXIS_TOL
        # the branch whose q1 is nearest the current one (on the z-axis: the current branch, q1 unchanged)
        back = np.where(on_axis, (q[2] > 0.5 * math.pi)[:, None],
                        np.abs(short_way(azimuth + math.pi - q1_now)) < np.abs(short_way(azimuth - q1_now)))
        q1 = np.where(on_axis, q1_now, arm.wrap_joint(0, azimuth + np.where(back, math.pi, 0.0))) \
            if arm.continuous[0] else np.where(on_axis, q1_now, azimuth + np.where(back, math.pi, 0.0))
        _, q3, q4 = closed_form(rho, z, z - q2 - arm.d1, back, arm)
        q_new = np.stack([q1, q2, q3, q4])  # (4, N, K)
        lo, hi = self._lo[:, :, None], self._hi[:, :, None]
        limited = self._limited[:, None, None]
        ok = (~limited | ((q_new >= lo - SLACK) & (q_new <= hi + SLACK))).all(axis=0)
        q_new = np.where(limited, np.clip(q_new, lo, hi), q_new)  # round-off at the stops
        if box:
            ok &= (np.abs(self._difference(q_new, q[:, :, None])) <= self.step[:, :, None] + SLACK).all(axis=0)
        return q_new, ok
