"""Closed-loop inverse kinematics (CLIK) trackers for the straight-segment task.

The task is the one the env poses: move the tip along the straight segment from ``FK(q_initial)`` to
``FK(q_goal)`` and arrive at ``FK(q_goal)``. Only the tip *position* is the goal; the arm has one redundant
degree of freedom (4 joints, 3 task coordinates), so the final configuration need not equal ``q_goal``.

Use :func:`track` for a whole rollout (arrays and a :class:`ClikSummary`), or :class:`ClikController` as a
policy (``reset(q_initial, q_goal)``, then ``act(q)`` / ``act_normalized(q)`` once per control period).

Laws. Three classical laws of the lecture (``seeds/kinematic-singularities-lecture.md``), all acting on the
desired tip velocity ``v = ẋ_d + K e`` with ``e = x_d − x``:

``"pinv"``
    ``q̇ = J⁺ v`` — the pseudo-inverse with error feedback (SVD, singular values below
    ``pinv_rcond · σ_max`` truncated). Exact to first order away from singular sets; near them the rates grow
    like 1/σ_min and only the saturation bounds them. *On* a singular set the lost direction is truncated:
    a demand purely in that direction is ignored, so the arm stalls there (the lecture's "stuck").
``"transpose"``
    ``q̇ = α Jᵀ v`` — the Jacobian transpose. The lecture's law is ``Jᵀ K e``; here the feed-forward ``ẋ_d`` is
    added (a moving reference then needs no standing lag) and the scalar step ``α = ⟨v, A v⟩ / |A v|²`` with
    ``A = J Jᵀ`` (Buss 2004) is the best multiple of ``A v`` for ``v``: the law is scale-free (no gain to tune
    per arm size) and ``|J q̇| ≤ |v|``. It never divides by a singular value, so it cannot blow up; but the tip
    moves along ``A v``, not ``v``, and A squares the conditioning of J, so it lags and leaves the line in the
    weak direction (tangential, near the z-axis) and converges slowly there.
``"dls"``
    ``q̇ = Jᵀ (J Jᵀ + λ² I)⁻¹ v`` — damped least squares with the variable damping of Nakamura & Hanafusa /
    Chiaverini: ``λ² = λ_max² (1 − (σ_min/ε)²)`` for ``σ_min < ε``, else 0, with ``σ_min`` the smallest singular
    value of the rate-weighted Jacobian (below). The damping grows from σ_min rather than from the catalogue
    distance because σ_min is what amplifies the task velocity (``|J⁺| = 1/σ_min``), it is continuous, and it
    bounds the gain (``σ/(σ² + λ²) ≤ 1/(2λ)``); the catalogue distance is dominated by sets that exist only
    *at* joint limits (types 2 and 3), where the full Jacobian has full rank and damping would only cost
    accuracy. Those sets are damped exactly when they matter: with a joint locked on its limit (below) σ_min is
    taken over the remaining columns. Away from singular sets DLS equals pinv.

Rate weighting. J mixes units (mm/rad for q1, q3; mm/mm for q2, q4), so the minimum-norm rates of a plain
pseudo-inverse would depend on the choice of radians and millimetres. Every law is applied to the
rate-weighted Jacobian ``J̃ = J W``, ``W = diag(max_joint_speed)``: the unknown is the normalized rate
``u = W⁻¹ q̇`` (the env's action in ``[−1, 1]⁴``), every singular value is a tip speed in mm/s at full normalized
effort, and ``λ_max`` and ``ε`` are in mm/s too.

Redundancy. The null space of J is spanned, for every q of this arm, by (see :func:`null_direction`)::

    m(q) = (0, −r, cos q3, r sin q3),    r = q4 + d4

— the slide goes down while the elevation and extension keep the tip still; q1 never takes part; it is smooth
through ``q3 = 90°``. For full-rank J the weighted projector ``I − J̃⁺J̃`` equals ``m̃ m̃ᵀ / |m̃|²`` with
``m̃ = W⁻¹ m``, and the secondary motion is the lecture's ``q̇₀ = (I − J⁺J) k0 ∇w`` in the rate-weighted metric::

    u₀ = k0 (I − J̃⁺J̃) W ∇w(q),        k0 = null_gain in s

with the secondary objective (dimensionless, to be *maximized*)::

    w(q) = singular_weight · d(q) − limit_weight · Σ_{limited j} ((q_j − mid_j) / range_j)²

where ``d`` is :meth:`sph4_env.singular.Catalogue.distance_single` (the package's normalized distance to the
nearest singular set, 0 … ≈0.65) and the sum keeps the limited joints near the middle of their ranges. The
centering term is differentiated analytically, ``d`` by central finite differences (step ``1e-6 · range_j``):
it is a minimum over sets, piecewise smooth, and used as a black box this module stays right if the metric
changes.

Saturation (the controller's own; user input is never clipped, it is validated):

1. The task part ``u_task`` is scaled uniformly by ``min(1, 1/max_j |u_task_j|)``: its direction — hence the
   direction in which the tip moves — is kept and every ``|q̇_j| ≤ max_joint_speed_j``.
2. The null-space part fills only the headroom left: it is scaled by the largest ``β ∈ [0, 1]`` that keeps every
   joint within its speed limit, so the secondary objective never slows the tip.
3. Lock and re-solve: a limited joint whose step ``q_j + q̇_j dt`` would cross its limit is given
   ``q̇_j = (limit − q_j)/dt`` (it stops on the limit) and the task is solved again with the other joints, so
   the redundancy takes over its share instead of the tip leaving the line (repeated while another joint
   would cross). With a joint locked there is no null space left, and u₀ is dropped for that step.
   q1 is continuous and never locked; :func:`track` wraps it into the spec's range.

Reference. ``reference="clock"`` (the default): the desired tip moves along the segment with a trapezoidal
speed profile (cruise speed ``cartesian_speed`` mm/s, acceleration ``cartesian_accel`` mm/s²; triangular if the
segment is too short to reach the cruise speed) over a duration T, then rests at the goal. It runs on the clock
(``t = k dt``); where the rates saturate, the tip falls behind along the line and catches up afterwards.

``reference="projection"``: no clock. The desired point is the tip's own projection onto the segment,
``x_d = x_start + s û`` with ``s = clip((x − x_start)·û, 0, L)``, and the desired speed along the line depends only
on the distance left, ``ṡ_d = min(cartesian_speed, sqrt(2 · cartesian_accel · (L − s)), gain · (L − s))`` (brake so
as to stop at the goal; the last term makes the approach proportional). The feedback ``K e`` then acts across the
line only (and towards the goal once the tip is past an end). The action is a function of the joints and the
segment alone — the same state gets the same action at any time — which is what an expert for imitation
(DAgger labels of states the learner visits) needs: everything it uses is in the env's observation.

The arm near ``q3 = 90°``. The tip's distance from the z-axis is ``ρ = r |cos q3|`` with ``r ≥ d4 > 0``, so the
type-1 singular set is exactly the set of configurations with the tip *on the z-axis*: no null-space motion can
leave it while the tip is there, and a segment through the axis must pass through it. There q1 stops moving
the tip and the lost direction is the tangential one; σ_min of J̃ is about ``ρ · max_speed_q1``. A segment that
passes the axis at a small distance δ needs q1 to turn by ≈ 180° within a few δ of travel (q1 rate ≈ v/δ):
pinv keeps the tip on the line and slows it down, DLS lets it cut across near the axis (deviation of the order
of δ; the arm may come out on the other branch), the transpose barely moves tangentially at all. Two
consequences for whoever samples tasks: the sign of ``cos q3`` (front branch q3 < 90°, back branch q3 > 90°)
can change only where the tip crosses the axis, so a segment that does not meet the axis must be reachable on
the branch it starts on — pointwise reachability by *some* configuration is not enough; and on the back branch
``q3 ≤ 180°`` keeps the tip at or above the q3 pivot.

Units: joints ``[q1 rad, q2 mm, q3 rad, q4 mm]``, joint rates ``[rad/s, mm/s, rad/s, mm/s]``, Cartesian mm.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from sph4_env import kinematics as kin
from sph4_env.arm import DEFAULT_JOINT_SPEEDS, JOINT_NAMES, N_JOINTS, PAPER_ARM, ArmSpec
from sph4_env.params import DEFAULT_CONTROL_PERIOD, EnvParams
from sph4_env.singular import catalogue

__all__ = [
    "DEFAULT_MAX_JOINT_SPEED",
    "METHODS",
    "REFERENCES",
    "ClikBatch",
    "ClikConfig",
    "ClikController",
    "ClikResult",
    "ClikStep",
    "ClikSummary",
    "SegmentReference",
    "controller_for_task",
    "null_direction",
    "segment_deviation",
    "track",
]

#: The tracking laws, see the module docstring.
METHODS: tuple[str, ...] = ("pinv", "transpose", "dls")
#: How the desired tip point is chosen, see "Reference" in the module docstring.
REFERENCES: tuple[str, ...] = ("clock", "projection")
#: Default joint speed limits ``(q1 rad/s, q2 mm/s, q3 rad/s, q4 mm/s)``.
DEFAULT_MAX_JOINT_SPEED = DEFAULT_JOINT_SPEEDS  # the env's limits: CLIK and the env move the arm alike
#: Start and goal tips closer than this (mm) do not define a segment.
COINCIDENT_TOL = 1e-9
#: Central finite-difference step for ∇w, as a fraction of each joint's range.
FD_STEP = 1e-6
#: A normalized rate counts as crossing a limit's rate only beyond this: the null-space headroom puts a joint
#: exactly on its speed limit (±1), where round-off of 1e-16 must not read as a limit crossing and lock it.
RATE_TOL = 1e-12
#: Null-motion components (normalized rate) below this are round-off of zero (see :func:`_headroom`).
NULL_TOL = 1e-12
#: Extra time (s) :func:`track` allows after ``2 T`` before it gives up (see ``max_steps``).
SETTLE_TIME = 10.0

_UNITS = ("rad/s", "mm/s", "rad/s", "mm/s")


def _positive(name: str, value: float, unit: str, *, allow_zero: bool = False) -> float:
    """``value`` as a float, or a ValueError naming it and the allowed range."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} must be a real number") from None
    ok = math.isfinite(value) and (value >= 0.0 if allow_zero else value > 0.0)
    if not ok:
        allowed = "[0, inf)" if allow_zero else "(0, inf)"
        raise ValueError(f"{name} = {value!r}{' ' + unit if unit else ''} is outside the allowed range {allowed}")
    return value


# ============================================================================================ config
@dataclass(frozen=True)
class ClikConfig:
    """Parameters of the CLIK trackers (internal units; see the module docstring for the laws).

    Args:
        method: ``"pinv"``, ``"transpose"`` or ``"dls"``.
        gain: Error-feedback gain K, 1/s (> 0). Discrete stability needs ``gain · dt < 2``; it is not
            enforced (the saturation keeps the rates bounded anyway) but ``gain · dt ≤ 0.5`` is advisable.
        dt: Control period, s (> 0). :meth:`ClikController.act` advances the reference by ``dt`` per call, so
            it must equal the period at which the caller applies the returned rates.
        max_joint_speed: Speed limits ``(q1 rad/s, q2 mm/s, q3 rad/s, q4 mm/s)``, each > 0. Also the weights
            ``W`` of the rate-weighted Jacobian and the scale of the normalized action.
        cartesian_speed: Cruise speed of the reference along the segment, mm/s (> 0).
        cartesian_accel: Acceleration of the trapezoidal profile, mm/s² (> 0).
        damping: λ_max of the DLS law, mm/s (> 0; only read by ``"dls"``).
        damping_threshold: ε, mm/s (> 0): DLS damping starts when σ_min of J̃ drops below it.
        null_gain: k0, s (≥ 0; 0 switches the null-space motion off).
        singular_weight: Weight of the catalogue distance in w (≥ 0).
        limit_weight: Weight of the joint-centering term in w (≥ 0).
        pinv_rcond: ``"pinv"`` treats singular values below ``pinv_rcond · σ_max`` as zero (> 0): the
            truncation of ``numpy.linalg.pinv``, only there to avoid dividing by zero.
        goal_tolerance: The tip counts as arrived within this distance of the goal, mm (> 0).
        reference: ``"clock"`` (trapezoidal profile in time) or ``"projection"`` (desired point = the tip's
            projection onto the segment, speed from the distance left: a time-invariant feedback law).

    Raises:
        ValueError: naming the field, its value and the allowed range.
    """

    method: Literal["pinv", "transpose", "dls"] = "dls"
    gain: float = 10.0
    dt: float = DEFAULT_CONTROL_PERIOD
    max_joint_speed: tuple[float, float, float, float] = DEFAULT_MAX_JOINT_SPEED
    cartesian_speed: float = 100.0
    cartesian_accel: float = 200.0
    damping: float = 5.0
    damping_threshold: float = 10.0
    null_gain: float = 0.5
    singular_weight: float = 1.0
    limit_weight: float = 1.0
    pinv_rcond: float = 1e-9
    goal_tolerance: float = 1.0
    reference: Literal["clock", "projection"] = "clock"

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method = {self.method!r} is not one of {list(METHODS)}")
        if self.reference not in REFERENCES:
            raise ValueError(f"reference = {self.reference!r} is not one of {list(REFERENCES)}")
        for name, unit in (("gain", "1/s"), ("dt", "s"), ("cartesian_speed", "mm/s"),
                           ("cartesian_accel", "mm/s²"), ("damping", "mm/s"), ("damping_threshold", "mm/s"),
                           ("pinv_rcond", ""), ("goal_tolerance", "mm")):
            object.__setattr__(self, name, _positive(name, getattr(self, name), unit))
        for name in ("null_gain", "singular_weight", "limit_weight"):
            object.__setattr__(self, name, _positive(name, getattr(self, name), "", allow_zero=True))
        speeds = tuple(self.max_joint_speed)
        if len(speeds) != N_JOINTS:
            raise ValueError(f"max_joint_speed must have {N_JOINTS} entries {_UNITS}, got {self.max_joint_speed!r}")
        object.__setattr__(self, "max_joint_speed", tuple(
            _positive(f"max_joint_speed[{JOINT_NAMES[j]}]", v, _UNITS[j]) for j, v in enumerate(speeds)))


# ============================================================================================ reference
class SegmentReference:
    """Trapezoidal time scaling along the straight segment from ``x_start`` to ``x_goal``.

    ``s(t)`` (arc length, mm) accelerates at ``accel`` to ``speed``, cruises and decelerates to rest at the
    goal; if the segment is shorter than ``speed² / accel`` the profile is triangular with peak speed
    ``sqrt(length · accel)``. ``x_d = x_start + s û``, ``ẋ_d = ṡ û``; for ``t ≥ duration`` the reference rests
    at the goal, for ``t < 0`` at the start.

    Args:
        x_start, x_goal: Tip positions (3,), mm; at least :data:`COINCIDENT_TOL` apart.
        speed: Cruise speed, mm/s (> 0).
        accel: Acceleration, mm/s² (> 0).
    """

    def __init__(self, x_start: ArrayLike, x_goal: ArrayLike, speed: float, accel: float):
        self.x_start = np.array(x_start, dtype=np.float64).reshape(3)
        self.x_goal = np.array(x_goal, dtype=np.float64).reshape(3)
        delta = self.x_goal - self.x_start
        self.length = float(np.linalg.norm(delta))
        if not self.length > COINCIDENT_TOL:
            raise ValueError(f"segment length = {self.length!r} mm: start and goal tips must be more than "
                             f"{COINCIDENT_TOL:g} mm apart")
        self.direction = delta / self.length
        self.speed = _positive("speed", speed, "mm/s")
        self.accel = _positive("accel", accel, "mm/s²")
        if self.length >= self.speed**2 / self.accel:
            self.peak_speed = self.speed
            self.ramp_time = self.speed / self.accel
            self.duration = self.length / self.speed + self.ramp_time
        else:
            self.peak_speed = math.sqrt(self.length * self.accel)
            self.ramp_time = self.peak_speed / self.accel
            self.duration = 2.0 * self.ramp_time
        for a in (self.x_start, self.x_goal, self.direction):
            a.setflags(write=False)

    def progress(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Arc length ``s`` (mm) and speed ``ṡ`` (mm/s) at times ``t`` (any shape, s)."""
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.duration)
        a, tr, T, vp = self.accel, self.ramp_time, self.duration, self.peak_speed
        t_dec = T - t
        s = np.where(t < tr, 0.5 * a * t**2,
                     np.where(t_dec < tr, self.length - 0.5 * a * t_dec**2, 0.5 * a * tr**2 + vp * (t - tr)))
        sdot = np.where(t < tr, a * t, np.where(t_dec < tr, a * t_dec, vp))
        return s, sdot

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sample` for one time ``t`` (s): position (3,) mm and velocity (3,) mm/s (scalar fast path)."""
        t = min(max(float(t), 0.0), self.duration)
        a, tr, vp = self.accel, self.ramp_time, self.peak_speed
        t_dec = self.duration - t
        if t < tr:
            s, sdot = 0.5 * a * t * t, a * t
        elif t_dec < tr:
            s, sdot = self.length - 0.5 * a * t_dec * t_dec, a * t_dec
        else:
            s, sdot = 0.5 * a * tr * tr + vp * (t - tr), vp
        return self.x_start + s * self.direction, sdot * self.direction

    def sample(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Desired tip position (..., 3) in mm and velocity (..., 3) in mm/s at times ``t`` (...), s."""
        s, sdot = self.progress(t)
        return self.x_start + s[..., None] * self.direction, sdot[..., None] * self.direction


# ============================================================================================ geometry helpers
def null_direction(q: ArrayLike, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """A vector spanning the null space of the position Jacobian, ``m = (0, −r, cos q3, r sin q3)``.

    Derivation: the null vector of a 3×4 matrix is its generalized cross product
    ``n_j = (−1)ʲ det(J without column j)``; the minors of eq. 20 (see
    :func:`sph4_env.kinematics.manipulability`) give ``n = r c3 · (0, −r, c3, r s3)``. Dividing by ``r c3``
    leaves a vector that is smooth and nonzero wherever ``r > 0`` (its norm is ≥ r ≥ d4), also at ``q3 = 90°`` where
    it is one of the two null directions (the other is q1 alone).

    Args:
        q: Joints (..., 4) [rad, mm, rad, mm]; any finite values.

    Returns:
        Array (..., 4) in the joints' units per unit of the free parameter (``J @ m = 0``).
    """
    q = np.asarray(q, dtype=np.float64)
    r = q[..., 3] + spec.d4
    out = np.zeros(q.shape)
    out[..., 1] = -r
    out[..., 2] = np.cos(q[..., 2])
    out[..., 3] = r * np.sin(q[..., 2])
    return out


def segment_deviation(x: ArrayLike, a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Distance (mm) from points ``x`` (..., 3) to the closed segment from ``a`` to ``b`` (each (3,)), shape (...)."""
    x = np.asarray(x, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    ab = np.asarray(b, dtype=np.float64) - a
    s = np.clip(((x - a) @ ab) / float(ab @ ab), 0.0, 1.0)
    return np.linalg.norm(x - (a + s[..., None] * ab), axis=-1)


# ============================================================================================ controller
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


def _set_law_constants(law, config: ClikConfig, spec: ArmSpec) -> None:
    """What :class:`ClikController` and :class:`ClikBatch` both read: the config, the arm, the rate weights, the
    limits and their middles, the finite-difference steps of the objective, the singular catalogue."""
    law.config, law.spec = config, spec
    law._w = np.array(config.max_joint_speed)
    law._lower, law._upper = spec.lower_array, spec.upper_array
    law._limited = np.asarray(spec.limited_mask)
    law._mid = 0.5 * (law._lower + law._upper)
    law._range = np.asarray(spec.range_array)
    law._fd_step = FD_STEP * law._range
    law._catalogue = catalogue(spec)


class ClikController:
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
        _set_law_constants(self, config if config is not None else ClikConfig(), spec)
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
        q_initial = self._validate(q_initial, "q_initial")
        q_goal = self._validate(q_goal, "q_goal")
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

    def _validate(self, q: ArrayLike, name: str) -> np.ndarray:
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
            x_d, v_d = self._projected_reference(kin.forward(q, spec=self.spec))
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

    def _projected_reference(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


class ClikBatch:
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
        _set_law_constants(self, config, spec)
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


# ============================================================================================ rollout
@dataclass(frozen=True)
class ClikSummary:
    """Figures of one :func:`track` run (mm, s; ratios dimensionless).

    Attributes:
        method: The law used.
        success: Final tip within ``goal_tolerance`` of the goal.
        final_error: Final distance of the tip from the goal, mm.
        max_deviation, mean_deviation: Of the tip from the closed segment over the run, mm.
        max_error: Largest distance of the tip from the reference, mm.
        max_rate_ratio: ``max_k,j |q̇_j| / max_joint_speed_j`` (≤ 1 by construction).
        min_singular_distance: Smallest catalogue distance along the run (dimensionless).
        steps: Number of control steps taken.
        time: Time of the last sample, s.
        duration: Duration T of the reference, s.
    """

    method: str
    success: bool
    final_error: float
    max_deviation: float
    mean_deviation: float
    max_error: float
    max_rate_ratio: float
    min_singular_distance: float
    steps: int
    time: float
    duration: float

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ClikResult:
    """A :func:`track` run, sampled at the control instants ``t_k = k dt``, ``k = 0 … n−1``.

    Attributes:
        t: Times (n,), s.
        q: Joints (n, 4) [rad, mm, rad, mm], q1 wrapped into the spec's range.
        x: Tip positions (n, 3), mm.
        x_desired: Reference positions (n, 3), mm (``reference="projection"``: each tip's projection).
        deviation: Distance of the tip from the closed segment (n,), mm.
        error: Distance of the tip from the reference (n,), mm.
        joint_rates: Commanded rates (n−1, 4) [rad/s, mm/s, rad/s, mm/s]; ``q[k+1] = wrap(q[k] + dt · rates[k])``.
        singular_distance: Catalogue distance of each ``q`` (n,), dimensionless.
        success: Final tip within ``config.goal_tolerance`` of the goal.
        x_goal: The goal tip (3,), mm.
        config: The configuration used.
        duration: Duration T of the reference, s.
    """

    t: np.ndarray
    q: np.ndarray
    x: np.ndarray
    x_desired: np.ndarray
    deviation: np.ndarray
    error: np.ndarray
    joint_rates: np.ndarray
    singular_distance: np.ndarray
    success: bool
    x_goal: np.ndarray
    config: ClikConfig
    duration: float

    @property
    def rate_ratio(self) -> np.ndarray:
        """``|joint_rates| / max_joint_speed`` (n−1, 4)."""
        return np.abs(self.joint_rates) / np.array(self.config.max_joint_speed)

    @property
    def summary(self) -> ClikSummary:
        """The run's figures (:class:`ClikSummary`)."""
        return ClikSummary(
            method=self.config.method,
            success=self.success,
            final_error=float(np.linalg.norm(self.x[-1] - self.x_goal)),
            max_deviation=float(self.deviation.max()),
            mean_deviation=float(self.deviation.mean()),
            max_error=float(self.error.max()),
            max_rate_ratio=float(self.rate_ratio.max()) if len(self.joint_rates) else 0.0,
            min_singular_distance=float(self.singular_distance.min()),
            steps=len(self.joint_rates),
            time=float(self.t[-1]),
            duration=self.duration,
        )


def track(
    q_initial: ArrayLike,
    q_goal: ArrayLike,
    config: ClikConfig | None = None,
    spec: ArmSpec = PAPER_ARM,
    max_steps: int | None = None,
) -> ClikResult:
    """Track the segment ``FK(q_initial) → FK(q_goal)`` with a :class:`ClikController`.

    The joints are integrated with explicit Euler at ``config.dt`` (``q ← wrap(q + q̇ dt)``, the plain kinematic
    model). The run stops at the first sample with ``t ≥ T`` (any time, with ``reference="projection"``) and the
    tip within ``goal_tolerance`` of the goal (success), or after ``max_steps`` steps (success only if the last
    sample is within tolerance).

    Args:
        q_initial, q_goal: Joints (4,) [rad, mm, rad, mm] inside the limits; only ``FK(q_goal)`` is the goal.
        config: :class:`ClikConfig` (default: DLS with the defaults).
        spec: The arm.
        max_steps: Step budget (≥ 1); default ``ceil((2 T + SETTLE_TIME) / dt)``.

    Returns:
        :class:`ClikResult`.

    Raises:
        ValueError: for bad configurations (see :meth:`ClikController.reset`) or ``max_steps < 1``.
    """
    controller = ClikController(config, spec)
    cfg = controller.config
    q = controller._validate(q_initial, "q_initial")
    reference = controller.reset(q, q_goal)
    if max_steps is None:
        max_steps = math.ceil((2.0 * reference.duration + SETTLE_TIME) / cfg.dt)
    elif isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps = {max_steps!r} must be an integer in [1, inf)")
    x_goal = reference.x_goal
    projected = cfg.reference == "projection"
    qs, xs, rates = [q], [kin.forward(q, spec=spec)], []
    tol2 = cfg.goal_tolerance**2
    for k in range(max_steps):
        gap = xs[-1] - x_goal
        on_time = projected or k * cfg.dt >= reference.duration  # a projection reference has no clock to wait for
        if on_time and float(gap @ gap) <= tol2:
            break
        qdot = controller.act(q)
        q = spec.wrap(q + qdot * cfg.dt)
        rates.append(qdot)
        qs.append(q)
        xs.append(kin.forward(q, spec=spec))
    q_arr, x_arr = np.array(qs), np.array(xs)
    t = np.arange(len(qs)) * cfg.dt
    if projected:
        x_d = np.array([controller._projected_reference(x)[0] for x in x_arr])
    else:
        x_d, _ = reference.sample(t)
    return ClikResult(
        t=t,
        q=q_arr,
        x=x_arr,
        x_desired=x_d,
        deviation=segment_deviation(x_arr, reference.x_start, x_goal),
        error=np.linalg.norm(x_arr - x_d, axis=-1),
        joint_rates=np.array(rates).reshape(-1, N_JOINTS),
        singular_distance=catalogue(spec).distance(q_arr),
        success=bool(np.linalg.norm(x_arr[-1] - x_goal) <= cfg.goal_tolerance),
        x_goal=x_goal.copy(),
        config=cfg,
        duration=reference.duration,
    )
