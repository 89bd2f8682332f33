"""Kinematics of the 4-DOF spherical arm: forward, differential and inverse, batched in numpy.

Every function takes arrays of any leading shape ``(...)`` and a keyword ``spec`` (an
:class:`~sph4_env.arm.ArmSpec`, default :data:`~sph4_env.arm.PAPER_ARM`); no link length or limit is
written here. Units are the package's internal ones: joint vectors ``[q1 rad, q2 mm, q3 rad, q4 mm]``,
Cartesian coordinates in mm.

Denavit–Hartenberg parameters (standard convention, ``T = Rz(θ) Tz(d) Tx(a) Rx(α)``):

====  ===========  ===========  ===  =====
link  θ            d            a    α
====  ===========  ===========  ===  =====
1     q1           d1           0    0°
2     0            q2           0    +90°
3     q3 + 90°     0            0    +90°
4     0            q4 + d4      0    0°
====  ===========  ===========  ===  =====

Reconstructed from the paper (its OCR copy is garbled in places):

* Table 1 lists ``q3`` in a stray sixth column of link 3's row and shows no θ offset. The printed
  ``T_3^2 = [[-s3, 0, c3, 0], [c3, 0, s3, 0], [0, 1, 0, 0]]`` (eq. 3) is reproduced only with
  ``θ3 = q3 + 90°`` and ``α3 = +90°``: ``cos(q3 + 90°) = -s3``, ``sin(q3 + 90°) = c3``. With that
  offset the product of eq. 1–4 equals the printed ``T_4^0`` (eq. 5) element by element, and its last
  column equals the position vector of eq. 19; the tests check all of this.
* Eq. 8 reads ``q3 = atan2(r31, -r33)``, which contradicts the two lines printed beside it
  (``r31 = cos q3``, ``r33 = sin q3``) and eq. 5. The consistent form ``q3 = atan2(r33, r31)`` is used.
* Eq. 9 and eq. 10 each give ``q4`` from one of ``px``, ``py`` and fail where ``cos q1`` resp.
  ``sin q1`` vanishes. They are combined here as the least-squares solution over both,
  ``q4 + d4 = (px r13 + py r23) / (r13² + r23²)``, which equals either equation wherever it is defined
  (``r13 = c1 c3``, ``r23 = s1 c3``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .arm import JOINT_NAMES, LIMIT_TOLERANCE, N_JOINTS, PAPER_ARM, REVOLUTE, ArmSpec

__all__ = [
    "BRANCHES",
    "POSE_SINGULAR_TOL",
    "IKSolution",
    "dh_matrix",
    "dh_parameters",
    "dh_table",
    "forward",
    "forward_pose",
    "forward_rows",
    "forward_single",
    "inverse_pose",
    "inverse_position",
    "jacobian",
    "manipulability",
    "min_singular_value",
    "null_direction",
    "unreachable_reason",
]

#: Branches of :func:`inverse_position`: ``"front"`` (q3 ≤ 90°, arm on the point's side of the z-axis)
#: and ``"back"`` (q3 ≥ 90°, base turned by 180° and the arm folded over the top).
BRANCHES: tuple[str, ...] = ("front", "back")

#: :func:`inverse_pose` refuses poses with ``|cos q3|`` at or below this: there ``q2`` and ``q4`` both move
#: the tip along z and cannot be told apart (and ``q4 + d4`` divides by ``cos² q3``).
POSE_SINGULAR_TOL = 1e-7

_HALF_PI = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------------------------------- helpers
def _joints(q: ArrayLike, spec: ArmSpec, name: str = "q") -> np.ndarray:
    """``q`` as a float64 array (..., 4); any finite value allowed (no limit check).

    The cheap test runs first; the detailed message of ``spec.validate_joints`` is built only on failure,
    so the hot path pays for one ``isfinite`` and nothing else.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 0 or q.shape[-1] != N_JOINTS or not np.isfinite(q).all():
        spec.validate_joints(q, name=name, check_limits=False)  # raises with joint, value and range
    return q


def _finite(name: str, value: ArrayLike, unit: str) -> np.ndarray:
    """``value`` as float64, raising a ValueError naming the first non-finite element."""
    arr = np.asarray(value, dtype=np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        unit = f" {unit}" if unit else ""
        raise ValueError(f"{name}{list(idx) if idx else ''} = {float(arr[idx])!r}{unit} is not finite")
    return arr


def _revolute_into_range(angle: np.ndarray, joint: int, spec: ArmSpec) -> np.ndarray:
    """Choose, per element, the representative of ``angle`` (mod 2π) that the spec reports.

    Continuous joints are wrapped into ``[lower, lower + 2π)`` (as ``ArmSpec.wrap``). For a joint with
    stops an angle already inside its range is kept; one outside is shifted by a multiple of 2π only if
    that brings it inside, else the value of the formula is kept, so an unreachable angle is reported as
    computed, not disguised.
    """
    lo, hi = spec.lower[joint], spec.upper[joint]
    wrapped = lo + np.mod(angle - lo, _TWO_PI)
    if spec.continuous[joint]:
        # np.mod can round up to exactly 2π for tiny negative arguments; keep the half-open interval.
        return np.where(wrapped >= lo + _TWO_PI, lo, wrapped)
    inside = (angle >= lo - LIMIT_TOLERANCE) & (angle <= hi + LIMIT_TOLERANCE)
    return np.where(inside | (wrapped > hi + LIMIT_TOLERANCE), angle, wrapped)


def _limit_violations(q: np.ndarray, spec: ArmSpec) -> tuple[np.ndarray, np.ndarray]:
    """``(below, above)`` masks of shape (..., 4): limited joints outside their range beyond the tolerance."""
    lower = spec.lower_array - LIMIT_TOLERANCE
    upper = spec.upper_array + LIMIT_TOLERANCE
    limited = spec.limited_mask
    return (q < lower) & limited, (q > upper) & limited


# ---------------------------------------------------------------------------------------------- DH
def dh_matrix(theta: ArrayLike, d: ArrayLike, a: ArrayLike, alpha: ArrayLike) -> np.ndarray:
    """Standard Denavit–Hartenberg link transform ``Rz(θ) Tz(d) Tx(a) Rx(α)``.

    Args:
        theta: Joint angle θ, rad, any shape.
        d: Offset along the previous z axis, mm.
        a: Length along the new x axis, mm.
        alpha: Twist about the new x axis, rad.

    The four arguments broadcast against each other to a common shape ``(...)``.

    Returns:
        Homogeneous transforms of shape (..., 4, 4), float64.

    Raises:
        ValueError: if an argument is not finite or the shapes do not broadcast.
    """
    theta, d, a, alpha = (
        _finite(n, v, u)
        for n, v, u in (("theta", theta, "rad"), ("d", d, "mm"), ("a", a, "mm"), ("alpha", alpha, "rad"))
    )
    try:
        theta, d, a, alpha = np.broadcast_arrays(theta, d, a, alpha)
    except ValueError as exc:
        raise ValueError(
            f"dh_matrix: shapes {theta.shape}, {d.shape}, {a.shape}, {alpha.shape} do not broadcast"
        ) from exc
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros(theta.shape + (4, 4))
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st * ca
    T[..., 0, 2] = st * sa
    T[..., 0, 3] = a * ct
    T[..., 1, 0] = st
    T[..., 1, 1] = ct * ca
    T[..., 1, 2] = -ct * sa
    T[..., 1, 3] = a * st
    T[..., 2, 1] = sa
    T[..., 2, 2] = ca
    T[..., 2, 3] = d
    T[..., 3, 3] = 1.0
    return T


def dh_parameters(q: ArrayLike, *, spec: ArmSpec = PAPER_ARM) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """DH parameters ``(theta, d, a, alpha)`` of the four links for joints ``q`` (..., 4).

    Each returned array has shape (..., 4), the last axis running over links 1–4; θ and α in rad, d and a
    in mm (see the module docstring for the table, including the +90° offset on θ3).
    """
    q = _joints(q, spec)
    zero = np.zeros(q.shape[:-1])
    theta = np.stack([q[..., 0], zero, q[..., 2] + _HALF_PI, zero], axis=-1)
    d = np.stack([zero + spec.d1, q[..., 1], zero, q[..., 3] + spec.d4], axis=-1)
    a = np.zeros(q.shape)
    alpha = np.broadcast_to(np.array([0.0, _HALF_PI, _HALF_PI, 0.0]), q.shape)
    return theta, d, a, alpha


def dh_table(q: ArrayLike, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """The link transforms ``T_1^0, T_2^1, T_3^2, T_4^3`` of eq. 1–4.

    Args:
        q: Joints (..., 4) [rad, mm, rad, mm]; any finite values.

    Returns:
        Array of shape (..., 4, 4, 4): ``[..., i, :, :]`` is the transform of link ``i + 1`` (0-based ``i``),
        translations in mm.
    """
    return dh_matrix(*dh_parameters(q, spec=spec))


def forward_pose(q: ArrayLike, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """Pose ``T_4^0`` of the end-effector frame (eq. 5): the product of the four DH transforms.

    Args:
        q: Joints (..., 4) [rad, mm, rad, mm]; any finite values.

    Returns:
        Homogeneous transforms (..., 4, 4); translation in mm.
    """
    links = dh_table(q, spec=spec)
    return links[..., 0, :, :] @ links[..., 1, :, :] @ links[..., 2, :, :] @ links[..., 3, :, :]


# ---------------------------------------------------------------------------------------------- FK and Jacobian
def forward(q: ArrayLike, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """Tip position, closed form of eq. 19.

    ``[(q4 + d4) c1 c3, (q4 + d4) s1 c3, (q4 + d4) s3 + q2 + d1]``, equal to ``forward_pose(q)[..., :3, 3]``.

    Args:
        q: Joints (..., 4) [rad, mm, rad, mm]; any finite values (no limit check).

    Returns:
        Positions (..., 3) in mm, a new array.

    Raises:
        ValueError: if ``q`` is not (..., 4) or has a non-finite entry.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape == (N_JOINTS,):
        # One configuration (the env's step): arithmetic on Python floats is ~2.5x faster than on 0-d
        # arrays. The trigonometry stays in numpy's ufuncs so both paths give the same bits.
        _, q2, _, q4 = values = q.tolist()
        if not all(map(math.isfinite, values)):
            spec.validate_joints(q, check_limits=False)  # raises, naming the joint
        (c1, c3), (s1, s3) = np.cos(q[0::2]).tolist(), np.sin(q[0::2]).tolist()
        r = q4 + spec.d4
        return np.array([r * c3 * c1, r * c3 * s1, r * s3 + q2 + spec.d1])
    q = _joints(q, spec)
    r = q[..., 3] + spec.d4
    c3 = np.cos(q[..., 2])
    rc3 = r * c3
    out = np.empty(q.shape[:-1] + (3,))
    out[..., 0] = rc3 * np.cos(q[..., 0])
    out[..., 1] = rc3 * np.sin(q[..., 0])
    out[..., 2] = r * np.sin(q[..., 2]) + q[..., 1] + spec.d1
    return out


def forward_single(q: Sequence[float], spec: ArmSpec = PAPER_ARM) -> tuple[float, float, float]:
    """:func:`forward` of one configuration of plain floats, as a tuple of floats (mm): no checks.

    The env's per-step path, where numpy calls on 4-vectors would cost more than the arithmetic. It uses
    ``math.cos``/``math.sin``, which may differ from numpy's in the last bit.
    """
    q1, q2, q3, q4 = q
    r = q4 + spec.d4
    c3 = math.cos(q3)
    return (r * math.cos(q1) * c3, r * math.sin(q1) * c3, r * math.sin(q3) + q2 + spec.d1)


def forward_rows(q: np.ndarray, spec: ArmSpec = PAPER_ARM) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`forward` of N configurations given as rows (4, N) (structure of arrays): ``(x, y, z)``, rows (N,)
    in mm; no checks.

    The native vector env's per-step path: every operation runs on contiguous rows, and the caller keeps its
    joints finite and inside the box. The same arithmetic as :func:`forward`, the same bits.
    """
    q1, q2, q3, q4 = q
    r = q4 + spec.d4
    rc3 = r * np.cos(q3)
    return rc3 * np.cos(q1), rc3 * np.sin(q1), r * np.sin(q3) + q2 + spec.d1


def jacobian(q: ArrayLike, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """Position Jacobian ``∂x/∂q`` of eq. 20.

    Args:
        q: Joints (..., 4) [rad, mm, rad, mm]; any finite values.

    Returns:
        Array (..., 3, 4): rows x, y, z; columns q1, q2, q3, q4. Revolute columns (q1, q3) are in mm/rad,
        prismatic columns (q2, q4) in mm/mm.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape == (N_JOINTS,):  # one configuration: Python floats, numpy trigonometry (see forward)
        values = q.tolist()
        if not all(map(math.isfinite, values)):
            spec.validate_joints(q, check_limits=False)
        (c1, c3), (s1, s3) = np.cos(q[0::2]).tolist(), np.sin(q[0::2]).tolist()
        r = values[3] + spec.d4
        rc3, rs3 = r * c3, r * s3
        return np.array(
            [[-rc3 * s1, 0.0, -rs3 * c1, c1 * c3], [rc3 * c1, 0.0, -rs3 * s1, s1 * c3], [0.0, 1.0, rc3, s3]]
        )
    q = _joints(q, spec)
    r = q[..., 3] + spec.d4
    c1, s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
    c3, s3 = np.cos(q[..., 2]), np.sin(q[..., 2])
    rc3, rs3 = r * c3, r * s3
    J = np.zeros(q.shape[:-1] + (3, 4))
    J[..., 0, 0] = -rc3 * s1
    J[..., 1, 0] = rc3 * c1
    J[..., 2, 1] = 1.0
    J[..., 0, 2] = -rs3 * c1
    J[..., 1, 2] = -rs3 * s1
    J[..., 2, 2] = rc3
    J[..., 0, 3] = c1 * c3
    J[..., 1, 3] = s1 * c3
    J[..., 2, 3] = s3
    return J


def manipulability(q: ArrayLike, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """Yoshikawa manipulability ``sqrt(det(J Jᵀ))`` of the position Jacobian, in closed form.

    By Cauchy–Binet ``det(J Jᵀ)`` is the sum of the squared 3×3 minors of J. With ``r = q4 + d4`` the
    minors over the column triples are (derived by hand, checked against numpy in the tests)::

        (q1, q2, q3): -r² c3 s3     (q1, q2, q4): r c3²
        (q1, q3, q4):  r² c3        (q2, q3, q4): 0

    so ``det(J Jᵀ) = r² c3² (r² (1 + s3²) + c3²)``. It vanishes only at ``cos q3 = 0`` (arm vertical) or
    ``r = 0``.

    Args:
        q: Joints (..., 4) [rad, mm, rad, mm]; any finite values.

    Returns:
        Array (...), ≥ 0. The columns mix units, so the value is a sum of mm² and mm⁴ terms under a root:
        compare it only between configurations of one spec.
    """
    q = _joints(q, spec)
    r = q[..., 3] + spec.d4
    c3, s3 = np.cos(q[..., 2]), np.sin(q[..., 2])
    r2 = r * r
    return np.abs(r * c3) * np.sqrt(r2 * (1.0 + s3 * s3) + c3 * c3)


def null_direction(q: ArrayLike, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """A vector spanning the null space of the position Jacobian, ``m = (0, −r, cos q3, r sin q3)``.

    Derivation: the null vector of a 3×4 matrix is its generalized cross product
    ``n_j = (−1)ʲ det(J without column j)``; the minors of eq. 20 (see
    :func:`manipulability`) give ``n = r c3 · (0, −r, c3, r s3)``. Dividing by ``r c3``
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


def min_singular_value(q: ArrayLike, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """Smallest singular value of the position Jacobian (batched ``np.linalg.svd``).

    Args:
        q: Joints (..., 4) [rad, mm, rad, mm]; any finite values.

    Returns:
        Array (...), ≥ 0, in the mixed units of J (mm/rad or mm/mm per column).
    """
    return np.linalg.svd(jacobian(q, spec=spec), compute_uv=False)[..., -1]


# ---------------------------------------------------------------------------------------------- inverse
def inverse_pose(T: ArrayLike, *, spec: ArmSpec = PAPER_ARM, singular_tol: float = POSE_SINGULAR_TOL) -> np.ndarray:
    """Joints from a full end-effector pose, paper eq. 7–11.

    ``q1 = atan2(r12, -r22)``, ``q3 = atan2(r33, r31)``, ``q4 + d4 = (px r13 + py r23) / (r13² + r23²)``
    and ``q2 = pz - (q4 + d4) s3 - d1``. The pose is taken to be one this arm can reach (a 4-DOF arm
    reaches a 4-parameter family of poses); only the elements named here are read.

    q1 is reported in the spec's range (wrapped into ``[lower, lower + 2π)`` for a continuous q1); q3 is
    shifted by 2π only where that puts it inside its range. The result is not checked against the limits.

    Args:
        T: Homogeneous transforms (..., 4, 4), translation in mm.
        singular_tol: Smallest accepted ``|cos q3|`` (see :data:`POSE_SINGULAR_TOL`).

    Returns:
        Joints (..., 4) [rad, mm, rad, mm].

    Raises:
        ValueError: if ``T`` is not (..., 4, 4) or not finite, or where ``|cos q3| <= singular_tol``
            (q3 = ±90°: q2 and q4 then both move the tip along z and are not separable from the pose).
    """
    T = np.asarray(T, dtype=np.float64)
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise ValueError(f"T must have shape (..., 4, 4), got {T.shape}")
    _finite("T", T, "")
    r12, r22 = T[..., 0, 1], T[..., 1, 1]
    r13, r23 = T[..., 0, 2], T[..., 1, 2]
    r31, r33 = T[..., 2, 0], T[..., 2, 2]
    px, py, pz = T[..., 0, 3], T[..., 1, 3], T[..., 2, 3]

    c3_sq = r13 * r13 + r23 * r23  # = cos² q3 for a pose of this arm
    singular = c3_sq <= singular_tol * singular_tol
    if singular.any():
        idx = tuple(int(i) for i in np.argwhere(singular)[0])
        where = f" at batch index {list(idx)}" if idx else ""
        raise ValueError(
            f"inverse_pose: |cos q3| = {math.sqrt(float(c3_sq[idx])):.3g} <= {singular_tol:g}{where}: at q3 = 90° "
            "the slide q2 and the extension q4 both move the tip along z, so they cannot be separated from the pose"
        )
    q = np.empty(T.shape[:-2] + (4,))
    q[..., 0] = _revolute_into_range(np.arctan2(r12, -r22), 0, spec)
    q3 = np.arctan2(r33, r31)
    reach = (px * r13 + py * r23) / c3_sq  # q4 + d4, least squares over eq. 9 and eq. 10
    q[..., 1] = pz - reach * np.sin(q3) - spec.d1
    q[..., 2] = _revolute_into_range(q3, 2, spec)
    q[..., 3] = reach - spec.d4
    return q


class IKSolution(NamedTuple):
    """Result of :func:`inverse_position`.

    Attributes:
        q: Joints (..., 4) float64 [rad, mm, rad, mm]; always finite, also where unreachable.
        reachable: Bool (...): ``True`` where every limited joint of ``q`` lies inside the spec's range
            (within ``arm.LIMIT_TOLERANCE``). :func:`unreachable_reason` says why where it is ``False``.
    """

    q: np.ndarray
    reachable: np.ndarray


def inverse_position(x: ArrayLike, q2: ArrayLike, *, spec: ArmSpec = PAPER_ARM, branch: str = "front") -> IKSolution:
    """Position-only inverse kinematics for a given slide position ``q2`` (the paper's eq. 23–26).

    With ``h = z - q2 - d1`` (height above the q3 pivot) and ``ρ = hypot(x, y)``:
    ``q4 = hypot(ρ, h) - d4`` on both branches, and

    * ``"front"``: ``q1 = atan2(y, x)``, ``q3 = atan2(h, ρ)`` (so ``q3 ∈ [-90°, 90°]``);
    * ``"back"``:  ``q1 = atan2(y, x) + π``, ``q3 = π - atan2(h, ρ)`` (``q3 ≥ 90°``, the arm folded over
      the z-axis).

    q1 is reported in the spec's range (wrapped for a continuous q1). On the z-axis (``ρ = 0``) q1 is
    arbitrary: ``spec.lower[0]`` is returned on the front branch and that plus π (wrapped) on the back
    branch. At the q3 pivot itself (``ρ = h = 0``) q3 is arbitrary too (0 front, π back) and ``q4 = -d4``.

    Args:
        x: Tip positions (..., 3) in mm.
        q2: Slide positions in mm, any shape broadcastable with ``x[..., 0]``.
        branch: ``"front"`` or ``"back"``.

    Returns:
        :class:`IKSolution` with ``q`` of shape (B..., 4) and ``reachable`` of shape (B...), where ``B`` is
        the broadcast of ``x.shape[:-1]`` and ``q2.shape``. Nothing is clipped: out-of-range joints are
        returned as computed and flagged in ``reachable``.

    Raises:
        ValueError: on an unknown branch, ``x`` not of shape (..., 3), non-finite input, or shapes that
            do not broadcast.
    """
    if branch not in BRANCHES:
        raise ValueError(f"branch = {branch!r} is not one of {list(BRANCHES)}")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 0 or x.shape[-1] != 3:
        raise ValueError(f"x must have shape (..., 3) [mm], got {x.shape}")
    _finite("x", x, "mm")
    q2 = _finite("q2", q2, "mm")
    try:
        shape = np.broadcast_shapes(x.shape[:-1], q2.shape)
    except ValueError as exc:
        raise ValueError(f"q2 of shape {q2.shape} does not broadcast with x of shape {x.shape}") from exc

    px, py = x[..., 0], x[..., 1]
    h = x[..., 2] - q2 - spec.d1
    rho = np.hypot(px, py)
    # atan2(0, 0) = 0, so on the axis q1 falls back to 0 + lower = spec.lower[0] after the shift below.
    azimuth = np.where(rho > 0.0, np.arctan2(py, px), spec.lower[0])
    elevation = np.arctan2(h, rho)
    if branch == "back":
        azimuth = azimuth + math.pi
        elevation = math.pi - elevation

    q = np.empty(shape + (4,))
    q[..., 0] = _revolute_into_range(azimuth, 0, spec)
    q[..., 1] = q2
    q[..., 2] = _revolute_into_range(elevation, 2, spec)
    q[..., 3] = np.hypot(rho, h) - spec.d4
    below, above = _limit_violations(q, spec)
    return IKSolution(q=q, reachable=~(below | above).any(axis=-1))


def unreachable_reason(solution: IKSolution | ArrayLike, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """Say which joint leaves which range, per configuration.

    Args:
        solution: An :class:`IKSolution` or a joint array (..., 4) [rad, mm, rad, mm].

    Returns:
        Array of Python strings, shape (...): ``""`` where every limited joint is inside its range, else one
        clause per offending joint joined by ``"; "``, e.g.
        ``"q4 = -12 mm < 0 mm: point closer than d4 + q4_min = 30 mm to the q3 pivot at this q2"``.
    """
    q = solution.q if isinstance(solution, IKSolution) else solution
    q = _joints(q, spec)
    below, above = _limit_violations(q, spec)
    near = spec.d4 + spec.lower[3]
    far = spec.d4 + spec.upper[3]
    why_below = (
        "base angle below its stop",
        "slide below its lower stop",
        "point too far below the q3 pivot for this branch at this q2",
        f"point closer than d4 + q4_min = {near:.6g} mm to the q3 pivot at this q2",
    )
    why_above = (
        "base angle beyond its stop",
        "slide beyond its upper stop",
        "elevation beyond the upper stop on this branch at this q2",
        f"point farther than d4 + q4_max = {far:.6g} mm from the q3 pivot at this q2",
    )
    out = np.full(q.shape[:-1], "", dtype=object)
    for idx in np.argwhere((below | above).any(axis=-1)):
        idx = tuple(idx)
        clauses = []
        for j in range(N_JOINTS):
            if below[idx + (j,)]:
                clauses.append(
                    f"{JOINT_NAMES[j]} = {_value(j, q[idx + (j,)])} < {_value(j, spec.lower[j])}: {why_below[j]}"
                )
            elif above[idx + (j,)]:
                clauses.append(
                    f"{JOINT_NAMES[j]} = {_value(j, q[idx + (j,)])} > {_value(j, spec.upper[j])}: {why_above[j]}"
                )
        out[idx] = "; ".join(clauses)
    return out


def _value(joint: int, value: float) -> str:
    """A joint value in the paper's units with its unit (degrees for revolute joints)."""
    if REVOLUTE[joint]:
        return f"{math.degrees(float(value)):.6g}°"
    return f"{float(value):.6g} mm"
