"""Closed-loop inverse kinematics (CLIK) trackers for the straight-segment task.

The task is the one the env poses: move the tip along the straight segment from ``FK(q_initial)`` to
``FK(q_goal)`` and arrive at ``FK(q_goal)``. Only the tip *position* is the goal; the arm has one redundant
degree of freedom (4 joints, 3 task coordinates), so the final configuration need not equal ``q_goal``.

Use :func:`track` for a whole rollout (arrays and a :class:`ClikSummary`), :class:`ClikController` as a
policy (``reset(q_initial, q_goal)``, then ``act(q)`` / ``act_normalized(q)`` once per control period), or
:class:`ClikTracker` as the project's batched :class:`~agents.trackers.Tracker`. The parts:
:mod:`~agents.trackers.clik.config` (:class:`ClikConfig`), :mod:`~agents.trackers.clik.reference` (where the tip
should be), :mod:`~agents.trackers.clik.law` (the laws, one arm and N), :mod:`~agents.trackers.clik.rollout`
(:func:`track`), :mod:`~agents.trackers.clik.tracker` (:class:`ClikTracker`).

Laws. Three classical laws of the lecture on singularities and CLIK, all acting on the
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

from .config import DEFAULT_MAX_JOINT_SPEED, METHODS, REFERENCES, ClikConfig
from .law import ClikBatch, ClikController, ClikStep, controller_for_task
from .reference import COINCIDENT_TOL, SegmentReference, segment_deviation
from .rollout import ClikResult, ClikSummary, track
from .tracker import ClikTracker

__all__ = ["COINCIDENT_TOL", "DEFAULT_MAX_JOINT_SPEED", "METHODS", "REFERENCES", "ClikBatch", "ClikConfig",
           "ClikController", "ClikResult", "ClikStep", "ClikSummary", "ClikTracker", "SegmentReference",
           "controller_for_task", "segment_deviation", "track"]
