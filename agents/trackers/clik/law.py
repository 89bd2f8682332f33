"""The CLIK laws: :class:`ClikController` (one arm, either reference, with diagnostics) and :class:`ClikBatch`
(N arms, the projection reference). The laws, the rate weighting, the redundancy and the saturation are
documented in :mod:`agents.trackers.clik`.

Units: joints [rad, mm, rad, mm], joint rates [rad/s, mm/s, rad/s, mm/s], Cartesian mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from sph4_env import kinematics as kin
from sph4_env.arm import N_JOINTS, PAPER_ARM, ArmSpec
from sph4_env.kinematics import null_direction
from sph4_env.params import EnvParams
from sph4_env.singular import catalogue

from .config import ClikConfig
from .reference import COINCIDENT_TOL, SegmentReference

__all__ = ["ClikBatch", "ClikController", "ClikStep", "controller_for_task"]

#: Central finite-difference step for ∇w, as a fraction of each joint's range.
FD_STEP = 1e-6
#: A normalized rate counts as crossing a limit's rate only beyond this: the null-space headroom puts a joint
#: exactly on its speed limit (±1), where round-off of 1e-16 must not read as a limit crossing and lock it.
RATE_TOL = 1e-12
#: Null-motion components (normalized rate) below this are round-off of zero (see :func:`_headroom`).
NULL_TOL = 1e-12


@dataclass(frozen=True)
class ClikStep:
    """Diagnostics of one :meth:`ClikController.act` call.

    Attributes:
        t: Reference time of the call, s.
        x: Tip position (3,), mm.
        x_desired: Reference position (3,), mm.
        error: ``|x_desired − x|``, mm.
        sigma_min: Smallest singular value of the rate-weighted Jacobian J̃ (of its free columns when a joint
            is locked; 0 with fewer than three free), mm/s.
        damping: λ used (0 unless ``"dls"`` near a singularity), mm/s.
        task_scale: Uniform factor applied to the task rates (1 = unsaturated).
        null_scale: Factor applied to the null-space rates (1 = all of ``k0 ∇w`` fitted).
        limit_locked: Per joint, whether it was held so as to stop at a joint limit (and the task re-solved
            without it), (4,) bool.
    """

    t: float
    x: np.ndarray
    x_desired: np.ndarray
    error: float
    sigma_min: float
    damping: float
    task_scale: float
    null_scale: float
    limit_locked: np.ndarray


class _ClikLaw:
    """What :class:`ClikController` and :class:`ClikBatch` both read: the config, the arm, the rate weights, the
    limits and their middles, the finite-difference steps of the objective, the singular catalogue."""

    def __init__(self, config: ClikConfig, spec: ArmSpec):
        self.config, self.spec = config, spec
        self._w = np.array(config.max_joint_speed)
        self._lower, self._upper = spec.lower_array, spec.upper_array
        self._limited = np.asarray(spec.limited_mask)
        self._mid = 0.5 * (self._lower + self._upper)
        self._range = np.asarray(spec.range_array)
        self._fd_step = FD_STEP * self._range
        self._catalogue = catalogue(spec)


class ClikController(_ClikLaw):
    """Step-wise CLIK tracker of one straight segment, usable as a policy.

    Call :meth:`reset` with the segment's configurations, then :meth:`act` (joint rates) or
    :meth:`act_normalized` (the same divided by ``max_joint_speed``, in ``[−1, 1]⁴``) once per control
    period ``config.dt`` with the arm's current joints; each call advances the reference clock by ``dt``.
    The controller is deterministic and keeps no state besides the clock and the segment.

    Args:
        config: :class:`ClikConfig`.
        spec: The arm.

    Example::

        ctrl = ClikController(ClikConfig(method="dls"))
        ctrl.reset(q0, q1)
        for _ in range(n):
            q = spec.wrap(q + ctrl.act(q) * ctrl.config.dt)
    """

    def __init__(self, config: ClikConfig | None = None, spec: ArmSpec = PAPER_ARM):
        super().__init__(config if config is not None else ClikConfig(), spec)
        self._reference: SegmentReference | None = None
        self._t = 0.0
        self._k = 0
        self.last_step: ClikStep | None = None

    # ------------------------------------------------------------------ episode
    def reset(self, q_initial: ArrayLike, q_goal: ArrayLike) -> SegmentReference:
        """Start a new segment from ``FK(q_initial)`` to ``FK(q_goal)`` and reset the clock to 0.

        Args:
            q_initial, q_goal: Joints (4,) [rad, mm, rad, mm] inside the spec's limits.

        Returns:
            The :class:`SegmentReference` the controller will follow.

        Raises:
            ValueError: if a configuration is not (4,), not finite or outside the limits, or if the two tips
                lie within :data:`COINCIDENT_TOL` mm of each other.
        """
        q_initial = self.checked_joints(q_initial, "q_initial")
        q_goal = self.checked_joints(q_goal, "q_goal")
        x0, x1 = kin.forward(q_initial, spec=self.spec), kin.forward(q_goal, spec=self.spec)
        gap = float(np.linalg.norm(x1 - x0))
        if not gap > COINCIDENT_TOL:
            raise ValueError(f"q_initial and q_goal put the tip {gap:.3g} mm apart (at {np.round(x0, 6).tolist()} mm): "
                             f"the segment needs a length > {COINCIDENT_TOL:g} mm")
        self._reference = SegmentReference(x0, x1, self.config.cartesian_speed, self.config.cartesian_accel)
        self._k = 0
        self._t = 0.0
        self.last_step = None
        return self._reference

    def checked_joints(self, q: ArrayLike, name: str) -> np.ndarray:
        """``q`` (4,) as float64, q1 wrapped; ``ValueError`` naming ``name``, the joint and its range if it is not
        4 finite values inside the limits."""
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (N_JOINTS,):
            raise ValueError(f"{name} must have shape ({N_JOINTS},) [q1 rad, q2 mm, q3 rad, q4 mm], got {q.shape}")
        return self.spec.wrap(self.spec.validate_joints(q, name=name))

    @property
    def reference(self) -> SegmentReference:
        """The current segment's reference (after :meth:`reset`)."""
        if self._reference is None:
            raise RuntimeError("call reset(q_initial, q_goal) before using the controller")
        return self._reference

    @property
    def time(self) -> float:
        """Reference time of the next :meth:`act` call, s."""
        return self._t

    # ------------------------------------------------------------------ policy
    def act(self, q: ArrayLike) -> np.ndarray:
        """Joint rates (4,) [rad/s, mm/s, rad/s, mm/s] for joints ``q`` (4,); advances the clock by ``dt``.

        Every ``|q̇_j| ≤ max_joint_speed_j`` and ``q + q̇ dt`` stays inside the limits of limited joints
        (see "Saturation" in the module docstring). ``q`` is expected inside the joint box (the caller keeps
        it there); it is checked for shape and finiteness only. Diagnostics are left in :attr:`last_step`.
        """
        ref = self.reference
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (N_JOINTS,):
            raise ValueError(f"q must have shape ({N_JOINTS},) [q1 rad, q2 mm, q3 rad, q4 mm], got {q.shape}")
        if not np.isfinite(q).all():
            self.spec.validate_joints(q, check_limits=False)  # raises, naming the joint and its value
        t = self._t
        if self.config.reference == "projection":
            x_d, v_d = self.projected_reference(kin.forward(q, spec=self.spec))
        else:
            x_d, v_d = ref.at(t)
        qdot, step = self._command(q, t, x_d, v_d)
        self.last_step = step
        self._k += 1
        self._t = self._k * self.config.dt  # no accumulated round-off in the clock
        return qdot

    def act_normalized(self, q: ArrayLike) -> np.ndarray:
        """:meth:`act` divided by ``max_joint_speed``: the normalized action in ``[−1, 1]⁴``."""
        return self.act(q) / self._w

    def projected_reference(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``reference="projection"``: desired point (3,) mm and velocity (3,) mm/s for the tip at ``x`` (3,)."""
        ref, cfg = self.reference, self.config
        s = min(max(float((x - ref.x_start) @ ref.direction), 0.0), ref.length)
        left = ref.length - s
        speed = min(cfg.cartesian_speed, math.sqrt(2.0 * cfg.cartesian_accel * left), cfg.gain * left)
        return ref.x_start + s * ref.direction, speed * ref.direction

    # ------------------------------------------------------------------ the law
    def _command(self, q: np.ndarray, t: float, x_d: np.ndarray, v_d: np.ndarray) -> tuple[np.ndarray, ClikStep]:
        cfg, spec, dt = self.config, self.spec, self.config.dt
        x = kin.forward(q, spec=spec)
        e = x_d - x
        v = v_d + cfg.gain * e
        Jw = kin.jacobian(q, spec=spec) * self._w  # J̃ = J W, every column in mm/s
        # Null-space ascent direction for the secondary objective (only used while all four joints are free).
        u_null = None
        if cfg.null_gain > 0.0:
            m = null_direction(q, spec=spec) / self._w  # m̃ = W⁻¹ m spans the null space of J̃
            mm = float(m @ m)
            if mm > 0.0:  # m = 0 only for an arm with d4 = 0 folded onto its pivot
                g = self._w * self._objective_gradient(q)  # W ∇w, 1/s
                u_null = (cfg.null_gain * float(m @ g) / mm) * m

        # Lock-and-re-solve: a joint whose step would cross its limit is held so that it ends on the limit,
        # and the task is solved again with the remaining joints (the redundancy takes over its share).
        locked = np.zeros(N_JOINTS, dtype=bool)
        u_locked = np.zeros(N_JOINTS)
        # Normalized rate that ends the step on each limit (clamped to full speed for a q outside the box).
        lower_rate = np.clip((self._lower - q) / (dt * self._w), -1.0, 1.0)
        upper_rate = np.clip((self._upper - q) / (dt * self._w), -1.0, 1.0)
        # Each pass that does not break locks at least one more joint; with every joint locked nothing is free
        # to cross a limit, so the loop always ends by ``break``.
        for _ in range(N_JOINTS + 1):
            free = ~locked
            u = u_locked.copy()
            u_free, sigma_min, lam = self._solve(Jw[:, free], v - Jw[:, locked] @ u_locked[locked])
            peak = float(np.max(np.abs(u_free))) if u_free.size else 0.0
            task_scale = 1.0 / peak if peak > 1.0 else 1.0
            u[free] = u_free * task_scale
            null_scale = 0.0
            if u_null is not None and free.all():
                null_scale = _headroom(u, u_null)
                u = u + null_scale * u_null
            over = self._limited & free & (u > upper_rate + RATE_TOL)
            under = self._limited & free & (u < lower_rate - RATE_TOL)
            if not (over.any() or under.any()):
                break
            u_locked = np.where(over, upper_rate, np.where(under, lower_rate, u_locked))
            locked |= over | under
        step = ClikStep(t=t, x=x, x_desired=x_d, error=float(np.linalg.norm(e)), sigma_min=sigma_min, damping=lam,
                        task_scale=task_scale, null_scale=null_scale, limit_locked=locked)
        return u * self._w, step

    def _solve(self, Jw: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Normalized task rates for the columns ``Jw`` (3, n) and desired tip velocity ``v`` (3,), mm/s.

        Returns ``(u (n,), σ_min of Jw in mm/s, damping λ in mm/s)``.
        """
        cfg = self.config
        n = Jw.shape[1]
        if n == 0:
            return np.zeros(0), 0.0, 0.0
        U, S, Vt = np.linalg.svd(Jw, full_matrices=False)
        sigma_min = float(S[-1]) if n >= 3 else 0.0  # fewer than 3 columns: rank-deficient by construction
        lam = 0.0
        if cfg.method == "transpose":
            g = Jw.T @ v
            Ag = Jw @ g
            denom = float(Ag @ Ag)
            return ((float(v @ Ag) / denom) * g if denom > 0.0 else np.zeros(n)), sigma_min, lam
        if cfg.method == "pinv":
            inv = np.divide(1.0, S, out=np.zeros_like(S), where=S > cfg.pinv_rcond * S[0])
        else:  # dls, variable damping from the smallest singular value
            eps = cfg.damping_threshold
            lam2 = cfg.damping**2 * (1.0 - (sigma_min / eps) ** 2) if sigma_min < eps else 0.0
            lam = math.sqrt(lam2)
            inv = S / (S * S + lam2)
        return Vt.T @ (inv * (U.T @ v)), sigma_min, lam

    # ------------------------------------------------------------------ secondary objective
    def objective(self, q: ArrayLike) -> float:
        """Secondary objective w(q) (dimensionless, maximized in the null space; see the module docstring)."""
        q = np.asarray(q, dtype=np.float64)
        cfg = self.config
        centered = ((q - self._mid) / self._range)[self._limited]
        w = -cfg.limit_weight * float(centered @ centered)
        if cfg.singular_weight:
            w += cfg.singular_weight * self._catalogue.distance_single(q)
        return w

    def _objective_gradient(self, q: np.ndarray) -> np.ndarray:
        """∇w (4,) per joint unit (1/rad or 1/mm).

        The centering term is differentiated analytically; the catalogue distance by central finite differences
        (step ``FD_STEP · range_j``). The q1 component of the distance gradient is left at 0: the null direction
        has no q1 component (:func:`null_direction`), so it would be projected away.
        """
        cfg = self.config
        grad = np.where(self._limited, -2.0 * cfg.limit_weight * (q - self._mid) / self._range**2, 0.0)
        if cfg.singular_weight:
            distance = self._catalogue.distance_single
            values = q.tolist()
            for j in range(1, N_JOINTS):
                h = float(self._fd_step[j])
                plus, minus = list(values), list(values)
                plus[j] += h
                minus[j] -= h
                grad[j] += cfg.singular_weight * (distance(plus) - distance(minus)) / (2.0 * h)
        return grad


class ClikBatch(_ClikLaw):
    """The law of :class:`ClikController` for N arms at once, with the projection reference (no clock).

    ``reference="projection"`` makes the command a function of the joints and the segment alone, so one
    object serves N sub-envs in any phase of their episodes (what batched imitation needs): :meth:`reset`
    sets the segments of some of them, :meth:`act` / :meth:`act_normalized` command all of them. Every step
    of :meth:`ClikController._command` is done on (N, ...) arrays: locked joints are zero columns of J̃ (the
    same minimum-norm solution as the reduced matrix), and the lock-and-re-solve passes run on a mask of the
    arms not yet settled. The commands equal the single controller's to round-off (tested to 1e-9).

    Args:
        config: :class:`ClikConfig` with ``reference="projection"``.
        num_envs: N.
        spec: The arm.
    """

    def __init__(self, config: ClikConfig, num_envs: int, spec: ArmSpec = PAPER_ARM):
        if config.reference != "projection":
            raise ValueError(f"ClikBatch needs reference='projection' (no clock per arm), got {config.reference!r}")
        super().__init__(config, spec)
        self.num_envs = int(num_envs)
        self._x_start = np.zeros((self.num_envs, 3))
        self._direction = np.zeros((self.num_envs, 3))
        self._length = np.zeros(self.num_envs)

    def reset(self, idx: ArrayLike, q_initial: ArrayLike, q_goal: ArrayLike) -> None:
        """Segments ``FK(q_initial) → FK(q_goal)`` (k, 4) for arms ``idx`` (k,), as :meth:`ClikController.reset`.

        Raises:
            ValueError: a configuration outside the limits, or two tips closer than :data:`COINCIDENT_TOL`.
        """
        idx = np.asarray(idx, dtype=np.intp).reshape(-1)
        q0 = self.spec.wrap(self.spec.validate_joints(np.asarray(q_initial, dtype=np.float64).reshape(-1, 4),
                                                      name="q_initial"))
        q1 = self.spec.wrap(self.spec.validate_joints(np.asarray(q_goal, dtype=np.float64).reshape(-1, 4),
                                                      name="q_goal"))
        x0, x1 = kin.forward(q0, spec=self.spec), kin.forward(q1, spec=self.spec)
        delta = x1 - x0
        length = np.linalg.norm(delta, axis=-1)
        if not np.all(length > COINCIDENT_TOL):
            k = int(np.argmin(length))
            raise ValueError(f"arm {int(idx[k])}: q_initial and q_goal put the tip {length[k]:.3g} mm apart: the "
                             f"segment needs a length > {COINCIDENT_TOL:g} mm")
        self._x_start[idx], self._direction[idx], self._length[idx] = x0, delta / length[:, None], length

    def act_normalized(self, q: ArrayLike) -> np.ndarray:
        """:meth:`act` divided by ``max_joint_speed``: the normalized actions (N, 4) in ``[−1, 1]``."""
        return self.act(q) / self._w

    def act(self, q: ArrayLike) -> np.ndarray:
        """Joint rates (N, 4) [rad/s, mm/s, rad/s, mm/s] for joints ``q`` (N, 4) inside the box."""
        cfg, spec, dt, w = self.config, self.spec, self.config.dt, self._w
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.num_envs, N_JOINTS):
            raise ValueError(f"q must have shape ({self.num_envs}, {N_JOINTS}), got {q.shape}")
        x = kin.forward(q, spec=spec)
        s = np.clip(np.einsum("ni,ni->n", x - self._x_start, self._direction), 0.0, self._length)
        left = self._length - s
        speed = np.minimum(np.minimum(cfg.cartesian_speed, np.sqrt(2.0 * cfg.cartesian_accel * left)), cfg.gain * left)
        x_d = self._x_start + s[:, None] * self._direction
        v = speed[:, None] * self._direction + cfg.gain * (x_d - x)
        Jw = kin.jacobian(q, spec=spec) * w  # (N, 3, 4), every column in mm/s
        n = self.num_envs
        u_null, has_null = np.zeros((n, N_JOINTS)), np.zeros(n, dtype=bool)
        if cfg.null_gain > 0.0:
            m = null_direction(q, spec=spec) / w
            mm = np.einsum("nj,nj->n", m, m)
            has_null = mm > 0.0
            g = w * self._objective_gradient(q)
            coef = np.divide(cfg.null_gain * np.einsum("nj,nj->n", m, g), mm, out=np.zeros(n), where=has_null)
            u_null = coef[:, None] * m
        locked = np.zeros((n, N_JOINTS), dtype=bool)
        u_locked = np.zeros((n, N_JOINTS))
        lower_rate = np.clip((self._lower - q) / (dt * w), -1.0, 1.0)
        upper_rate = np.clip((self._upper - q) / (dt * w), -1.0, 1.0)
        result = np.zeros((n, N_JOINTS))
        rows = np.arange(n)  # the arms not yet settled: each pass solves only for them
        for _ in range(N_JOINTS + 1):
            free, held = ~locked[rows], np.where(locked[rows], u_locked[rows], 0.0)
            rhs = v[rows] - np.einsum("nij,nj->ni", Jw[rows], held)
            u_free = self._solve(Jw[rows] * free[:, None, :], rhs, free.sum(axis=1))
            peak = np.max(np.abs(u_free), axis=1)
            task_scale = np.where(peak > 1.0, 1.0 / np.maximum(peak, 1.0), 1.0)  # uniform: the tip's direction kept
            u = np.where(free, u_free * task_scale[:, None], u_locked[rows])
            null = has_null[rows] & free.all(axis=1)
            if null.any():
                u = u + np.where(null, _headroom_batch(u, u_null[rows]), 0.0)[:, None] * u_null[rows]
            over = self._limited & free & (u > upper_rate[rows] + RATE_TOL)
            under = self._limited & free & (u < lower_rate[rows] - RATE_TOL)
            crossing = (over | under).any(axis=1)
            result[rows[~crossing]] = u[~crossing]
            if not crossing.any():
                break
            over, under, rows = over[crossing], under[crossing], rows[crossing]
            u_locked[rows] = np.where(over, upper_rate[rows], np.where(under, lower_rate[rows], u_locked[rows]))
            locked[rows] |= over | under
        return result * w

    def _solve(self, Jw: np.ndarray, v: np.ndarray, n_free: np.ndarray) -> np.ndarray:
        """:meth:`ClikController._solve` for (N, 3, 4) matrices with the locked columns zeroed: rates (N, 4)."""
        cfg = self.config
        if cfg.method == "transpose":
            g = np.einsum("nij,ni->nj", Jw, v)
            Ag = np.einsum("nij,nj->ni", Jw, g)
            denom = np.einsum("ni,ni->n", Ag, Ag)
            scale = np.divide(np.einsum("ni,ni->n", v, Ag), denom, out=np.zeros(len(v)), where=denom > 0.0)
            return scale[:, None] * g
        U, S, Vt = np.linalg.svd(Jw, full_matrices=False)
        if cfg.method == "pinv":
            inv = np.divide(1.0, S, out=np.zeros_like(S), where=S > cfg.pinv_rcond * S[:, :1])
        else:  # dls, variable damping from the smallest singular value (0 with fewer than 3 free columns)
            sigma_min = np.where(n_free >= 3, S[:, -1], 0.0)
            eps = cfg.damping_threshold
            lam2 = np.where(sigma_min < eps, cfg.damping**2 * (1.0 - (sigma_min / eps) ** 2), 0.0)
            inv = S / (S * S + lam2[:, None])
        return np.einsum("nki,nk->ni", Vt, inv * np.einsum("nik,ni->nk", U, v))

    def _objective_gradient(self, q: np.ndarray) -> np.ndarray:
        """:meth:`ClikController._objective_gradient` for (N, 4) joints."""
        cfg = self.config
        grad = np.where(self._limited, -2.0 * cfg.limit_weight * (q - self._mid) / self._range**2, 0.0)
        if cfg.singular_weight:
            distance = self._catalogue.distance_rows
            rows = q.T
            for j in range(1, N_JOINTS):
                h = float(self._fd_step[j])
                plus, minus = rows.copy(), rows.copy()
                plus[j] += h
                minus[j] -= h
                grad[:, j] += cfg.singular_weight * (distance(plus) - distance(minus)) / (2.0 * h)
        return grad


def _headroom_batch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`_headroom` per row: the largest ``β ∈ [0, 1]`` with ``|a + β b| ≤ 1``, (N,)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        limit = np.where(b > NULL_TOL, (1.0 - a) / b, np.where(b < -NULL_TOL, (1.0 + a) / -b, np.inf))
    return np.maximum(np.minimum(1.0, limit.min(axis=1)), 0.0)


def controller_for_task(params: EnvParams, q_initial: ArrayLike, q_goal: ArrayLike, **config) -> ClikController:
    """A :class:`ClikController` for one env task, already :meth:`~ClikController.reset` on it.

    Args:
        params: The env's parameters: its control period is the controller's ``dt``, its joint speeds the
            rate limits (so the normalized action is the env's action), its arm the controller's.
        q_initial, q_goal: The task's configurations (4,) [rad, mm, rad, mm].
        **config: Further :class:`ClikConfig` fields (``method``, ``reference``, ``null_gain``, ...).
    """
    cfg = ClikConfig(dt=params.control_period, max_joint_speed=params.joint_speeds, **config)
    controller = ClikController(cfg, params.arm)
    controller.reset(q_initial, q_goal)
    return controller


def _headroom(a: np.ndarray, b: np.ndarray) -> float:
    """Largest ``β ∈ [0, 1]`` with ``|a_j + β b_j| ≤ 1`` for all j, given ``|a_j| ≤ 1``.

    Components ``|b_j| ≤ NULL_TOL`` are round-off of a zero (e.g. ``r sin q3`` at q3 = 180°) and bound nothing:
    against a joint at full speed they would decide β by the sign of a 1e-16 residue.
    """
    beta = 1.0
    for aj, bj in zip(a.tolist(), b.tolist()):
        if bj > NULL_TOL:
            beta = min(beta, (1.0 - aj) / bj)
        elif bj < -NULL_TOL:
            beta = min(beta, (1.0 + aj) / -bj)
    return max(beta, 0.0)
