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
   range: the point is unreachable at that q2); then ``λ`` comes from up to :data:`SECANTS` secant steps on the
   speed box (the root of ``max_j |Δq_j(λ)| / Δ_j = MARGIN``, first through λ = 0, then through the last two
   guesses) where one of them is feasible, else from :data:`BISECTIONS` bisections of [0, 1] (feasible at 0 on the line; the boundary found is the largest λ where
   feasibility is monotone along the step, which a step of a few millimetres is). Scaling both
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

The map is written twice, as every kernel of the env is: :meth:`TaskSpaceMap.target` on rows of numpy arrays (the
vector env's) and :meth:`TaskSpaceMap.target_single` in plain floats (the single env's: numpy on one arm costs ~10x
the arithmetic); the same steps in the same order, so the two agree to round-off (``tests/test_task_mode.py``).

Units: joints [rad, mm, rad, mm]; lengths mm.
"""

from __future__ import annotations

import math

import numpy as np

from .arm import N_JOINTS, ArmSpec, short_way
from .kinematics import forward_rows, forward_single

__all__ = ["ACTION_MODES", "BISECTIONS", "CORRECTIONS", "MARGIN", "SECANTS", "TASK_ACTION_SIZE", "TaskSpaceMap", "check_action_mode", "closed_form"]

#: ``action_mode`` values: joint-velocity fractions (4,), or task space's (line speed, q2 rate) (2,).
ACTION_MODES = ("joints", "task")
#: The task-space action's size: the speed along the line and the rate of q2.
TASK_ACTION_SIZE = 2
#: Bisections of the scale λ where the full step is not feasible (resolution 2**-BISECTIONS of the step).
BISECTIONS = 12
#: Secant steps of the scale λ towards the speed box before bisecting, and the margin they aim inside it by.
SECANTS, MARGIN = 4, 1.0 - 1e-7
#: Corrections of the first-order fastest speed by the exact IK (module docstring, step 2).
CORRECTIONS = 2
#: Slack on the speed and joint boxes against round-off (rad or mm).
SLACK = 1e-9
#: A point closer than this to the z-axis (mm) is on it: q1 is free there.
AXIS_TOL = 1e-9
_TWO_PI = 2.0 * math.pi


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
        # the scalar path's constants, plain floats
        self._step = [float(v) for v in step_size]
        self._bounds = [(j, float(lo), float(hi), not c)
                        for j, (lo, hi, c) in enumerate(zip(arm.lower, arm.upper, arm.continuous))]

    def _travel(self, q4):
        """The tip's largest travel in one step (mm) at the radial slide ``q4``, as the closed-loop tracker bounds it."""
        step = self._step
        return (q4 + self.arm.d4 + step[3]) * (step[0] + step[2]) + step[1] + step[3]

    # ------------------------------------------------------------------ rows (the vector env)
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
        tip = np.stack(forward_rows(q, self.arm))  # (3, N)
        t_now = np.clip(np.sum((tip - start) * direction, axis=0), 0.0, length)
        line = (start, direction, length)
        s_max = self._fastest(q, start + t_now * direction, direction)
        n = q.shape[1]
        ones, zeros = np.ones(n), np.zeros(n)
        for _ in range(CORRECTIONS):  # the bound rescaled by the largest joint motion its exact step needs
            probe, _ = self._solve(q, ones, s_max, zeros, t_now, line, box=False)
            need = (np.abs(self._difference(probe, q)) / self.step).max(axis=0)
            s_max = np.where(need > 1e-12, s_max / np.maximum(need, 1e-12), s_max)
        dt = action[0] * s_max  # mm along the line at λ = 1
        dq2 = action[1] * self.step[1, 0]  # mm of q2 at λ = 1
        q_new, ok = self._solve(q, ones, dt, dq2, t_now, line)
        if ok.all():
            return q_new, ones
        rest = np.flatnonzero(~ok)  # the rest is for the rows whose full step is not feasible only
        sub = (q[:, rest], dt[rest], dq2[rest], t_now[rest], tuple(v[..., rest] for v in line))
        lam = ones.copy()
        lam[rest] = self._scale(*sub, q_new[:, rest])
        q_new[:, rest] = self._solve(sub[0], lam[rest], *sub[1:], box=False)[0]
        return q_new, lam

    def _scale(self, q, dt, dq2, t_now, line, q_full) -> np.ndarray:
        """The feasible scales λ (k,) of rows whose full step (joints ``q_full`` (4, k)) is not feasible: secant steps
        on the speed box, then bisection where none is feasible (module docstring, step 4)."""
        n = q.shape[1]
        # the speed box's secant on the largest joint motion (in steps): first through λ = 0, then the last two
        prev, need_prev = np.ones(n), self._need(q_full, q)
        guess = np.where(need_prev > 0.0, np.minimum(MARGIN / np.maximum(need_prev, 1e-300), 1.0), 0.0)
        guess_ok = np.zeros(n, dtype=bool)
        for k in range(SECANTS):
            g_new, now_ok = self._solve(q, guess, dt, dq2, t_now, line)
            guess_ok = guess_ok | now_ok
            if guess_ok.all() or k == SECANTS - 1:
                break
            need = self._need(g_new, q)
            moves = ~guess_ok & (need != need_prev)
            step = np.where(moves, (MARGIN - need) * (guess - prev) / np.where(moves, need - need_prev, 1.0), 0.0)
            prev, need_prev = np.where(moves, guess, prev), np.where(moves, need, need_prev)
            guess = np.where(moves, np.clip(guess + step, 0.0, 1.0), guess)
        lam = np.where(guess_ok, guess, 0.0)
        rest = np.flatnonzero(~guess_ok)
        if len(rest):
            q, dt, dq2, t_now = q[:, rest], dt[rest], dq2[rest], t_now[rest]
            line = tuple(v[..., rest] for v in line)
            lo, hi = np.zeros(len(rest)), np.ones(len(rest))
            for _ in range(BISECTIONS):
                mid = 0.5 * (lo + hi)
                _, mid_ok = self._solve(q, mid, dt, dq2, t_now, line)
                lo, hi = np.where(mid_ok, mid, lo), np.where(mid_ok, hi, mid)
            lam[rest] = lo
        return lam

    def _need(self, q_to: np.ndarray, q_from: np.ndarray) -> np.ndarray:
        """The largest joint motion (N,) from ``q_from`` to ``q_to`` (4, N), in steps ``Δ_j`` (≤ 1: in the speed box)."""
        return (np.abs(self._difference(q_to, q_from)) / self.step).max(axis=0)

    def _difference(self, q_to: np.ndarray, q_from: np.ndarray) -> np.ndarray:
        """``q_to − q_from`` (4, N) with q1 the short way round."""
        d = q_to - q_from
        for j in np.flatnonzero(~self._limited):
            d[j] = short_way(d[j])
        return d

    def _fastest(self, q: np.ndarray, point: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """The first-order fastest speed (N,) mm per step along ``direction`` (3, N) at ``point`` (3, N) with q2
        held: ``min_j Δ_j / |dq_j/ds|`` over q1, q3, q4 of the closed form, capped by the tip's largest travel."""
        x, y, z = point
        dx, dy, dz = direction
        rho = np.hypot(x, y)
        off_axis = rho > AXIS_TOL
        safe = np.where(off_axis, rho, 1.0)
        h = z - q[1] - self.arm.d1
        r2 = np.maximum(rho * rho + h * h, 1e-300)
        drho = np.where(off_axis, (x * dx + y * dy) / safe, np.hypot(dx, dy))
        rates = np.stack([np.where(off_axis, (x * dy - y * dx) / (safe * safe), 0.0),
                          (rho * dz - h * drho) / r2, (rho * drho + h * dz) / np.sqrt(r2)])  # q1, q3, q4
        with np.errstate(divide="ignore"):
            bound = np.where(rates != 0.0, self.step[[0, 2, 3]] / np.abs(rates), np.inf).min(axis=0)
        return np.minimum(bound, self._travel(q[3]))

    def _solve(self, q, lam, dt, dq2, t_now, line, box: bool = True):
        """The closed-form joints (4, N) at scales ``lam`` (N,), clipped into the joint box, and whether each is
        feasible (N,): inside the joint box and (``box``) inside the speed box of ``q`` (4, N)."""
        arm = self.arm
        start, direction, length = line
        t = np.clip(t_now + lam * dt, 0.0, length)
        q2 = np.clip(q[1] + lam * dq2, self._lo[1, 0], self._hi[1, 0])
        x, y, z = start + t * direction
        rho = np.hypot(x, y)
        azimuth = np.arctan2(y, x)
        on_axis = rho < AXIS_TOL
        # the branch whose q1 is nearest the current one (on the z-axis: the current branch, q1 unchanged)
        back = np.where(on_axis, q[2] > 0.5 * math.pi,
                        np.abs(short_way(azimuth + math.pi - q[0])) < np.abs(short_way(azimuth - q[0])))
        q1 = azimuth + np.where(back, math.pi, 0.0)
        if arm.continuous[0]:
            q1 = arm.wrap_joint(0, q1)
        q1 = np.where(on_axis, q[0], q1)
        _, q3, q4 = closed_form(rho, z, z - q2 - arm.d1, back, arm)
        q_new = np.stack([q1, q2, q3, q4])  # (4, N)
        limited = self._limited[:, None]
        ok = (~limited | ((q_new >= self._lo - SLACK) & (q_new <= self._hi + SLACK))).all(axis=0)
        q_new = np.where(limited, np.clip(q_new, self._lo, self._hi), q_new)  # round-off at the stops
        if box:
            ok &= (np.abs(self._difference(q_new, q)) <= self.step + SLACK).all(axis=0)
        return q_new, ok

    # ------------------------------------------------------------------ one arm in plain floats (the single env)
    def joint_action_single(self, q: list[float], a0: float, a1: float, line) -> list[float]:
        """:meth:`joint_action` for one arm in plain floats: the joint-velocity fractions (4,) for the task-space
        action ``(a0, a1)`` (clipped, finite) from the joints ``q`` (4,), on ``line`` = ``(start (3,), direction
        (3,), end (3,), length)`` (the task's ``line0``)."""
        target, _ = self.target_single(q, a0, a1, line)
        out = []
        for j, step in enumerate(self._step):
            d = target[j] - q[j]
            if j == 0 and self.arm.continuous[0]:
                d = (d + math.pi) % _TWO_PI - math.pi
            v = d / step
            out.append(-1.0 if v < -1.0 else (min(v, 1.0)))
        return out

    def target_single(self, q: list[float], a0: float, a1: float, line) -> tuple[list[float], float]:
        """:meth:`target` for one arm in plain floats: the commanded joints (4,) and the scale λ."""
        start, direction, _, length = line
        tip = forward_single(q, self.arm)
        t_now = sum((tip[i] - start[i]) * direction[i] for i in range(3))
        t_now = 0.0 if t_now < 0.0 else (min(t_now, length))
        s_max = self._fastest_single(q, [start[i] + t_now * direction[i] for i in range(3)], direction)
        for _ in range(CORRECTIONS):
            probe, _ = self._solve_single(q, 1.0, s_max, 0.0, t_now, line, box=False)
            need = max(abs(self._difference_single(probe, q, j)) / self._step[j] for j in range(N_JOINTS))
            if need > 1e-12:
                s_max = s_max / need
        dt, dq2 = a0 * s_max, a1 * self._step[1]
        q_new, ok = self._solve_single(q, 1.0, dt, dq2, t_now, line)
        if ok:
            return q_new, 1.0
        prev, need_prev = 1.0, self._need_single(q_new, q)
        guess = min(MARGIN / need_prev, 1.0) if need_prev > 0.0 else 0.0
        for k in range(SECANTS):
            q_new, ok = self._solve_single(q, guess, dt, dq2, t_now, line)
            if ok:
                return q_new, guess
            if k == SECANTS - 1:
                break
            need = self._need_single(q_new, q)
            if need == need_prev:
                break
            step = (MARGIN - need) * (guess - prev) / (need - need_prev)
            prev, need_prev = guess, need
            guess = guess + step
            guess = 0.0 if guess < 0.0 else (min(guess, 1.0))
        lo, hi = 0.0, 1.0
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            if self._solve_single(q, mid, dt, dq2, t_now, line)[1]:
                lo = mid
            else:
                hi = mid
        return self._solve_single(q, lo, dt, dq2, t_now, line, box=False)[0], lo

    def _need_single(self, q_to, q_from) -> float:
        """:meth:`_need` for one arm."""
        return max(abs(self._difference_single(q_to, q_from, j)) / self._step[j] for j in range(N_JOINTS))

    def _difference_single(self, q_to, q_from, j: int) -> float:
        d = q_to[j] - q_from[j]
        if self.arm.continuous[j]:
            d = (d + math.pi) % _TWO_PI - math.pi
        return d

    def _fastest_single(self, q, point, direction) -> float:
        """:meth:`_fastest` for one arm."""
        x, y, z = point
        dx, dy, dz = direction
        rho = math.hypot(x, y)
        h = z - q[1] - self.arm.d1
        r2 = max(rho * rho + h * h, 1e-300)
        if rho > AXIS_TOL:
            drho = (x * dx + y * dy) / rho
            rate1 = (x * dy - y * dx) / (rho * rho)
        else:
            drho, rate1 = math.hypot(dx, dy), 0.0
        bound = math.inf
        for rate, step in ((rate1, self._step[0]), ((rho * dz - h * drho) / r2, self._step[2]),
                           ((rho * drho + h * dz) / math.sqrt(r2), self._step[3])):
            if rate != 0.0:
                bound = min(bound, step / abs(rate))
        return min(bound, self._travel(q[3]))

    def _solve_single(self, q, lam, dt, dq2, t_now, line, box: bool = True):
        """:meth:`_solve` for one arm: ``(joints (4,), feasible)``."""
        arm = self.arm
        start, direction, _, length = line
        t = t_now + lam * dt
        t = 0.0 if t < 0.0 else (min(t, length))
        _, lo2, hi2, _ = self._bounds[1]
        q2 = q[1] + lam * dq2
        q2 = lo2 if q2 < lo2 else (min(q2, hi2))
        x, y, z = (start[i] + t * direction[i] for i in range(3))
        rho = math.hypot(x, y)
        if rho < AXIS_TOL:
            back, q1 = q[2] > 0.5 * math.pi, q[0]
        else:
            azimuth = math.atan2(y, x)
            back = abs((azimuth + math.pi - q[0] + math.pi) % _TWO_PI - math.pi) \
                < abs((azimuth - q[0] + math.pi) % _TWO_PI - math.pi)
            q1 = azimuth + (math.pi if back else 0.0)
            if arm.continuous[0]:
                q1 = arm.wrap_joint(0, q1)
        h = z - q2 - arm.d1
        elevation = math.atan2(h, rho)
        q_new = [q1, q2, math.pi - elevation if back else elevation, math.hypot(rho, h) - arm.d4]
        ok = True
        for j, lo, hi, limited in self._bounds:
            v = q_new[j]
            if limited:
                if v < lo - SLACK or v > hi + SLACK:
                    ok = False
                q_new[j] = lo if v < lo else (min(v, hi))
        if box and ok:
            ok = all(abs(self._difference_single(q_new, q, j)) <= self._step[j] + SLACK for j in range(N_JOINTS))
        return q_new, ok
