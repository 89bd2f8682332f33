"""Which segments the arm can follow from their start without leaving the line: reachability per branch.

The sign of cos q3 (the front branch, q3 < 90°, or the back branch, q3 > 90°) changes only where the tip is on
the z-axis, so a segment that does not meet the axis must be reachable on the branch it starts on: pointwise
reachability by *some* configuration is not enough. :func:`reachable_on_branch` answers it for points in closed
form, :func:`trackable` for whole segments. The task sampler's ``trackable_only`` filter and the evaluation's
held-out sets read it. Units: joints [rad, mm, rad, mm]; points mm.
"""

from __future__ import annotations

import math

import numpy as np

from .arm import PAPER_ARM, ArmSpec

__all__ = ["TRACK_POINTS", "reachable_on_branch", "trackable"]


#: Points of the segment tested by :func:`trackable` (a gap shorter than 1/64 of the segment can be missed).
TRACK_POINTS = 65


def reachable_on_branch(points: np.ndarray, back: np.ndarray, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """Whether the tip can be at ``points`` (..., 3) mm with cos q3 of the sign ``back`` (...) gives (bool).

    The front branch is q3 in [q3_min, 90°], the back branch [90°, q3_max] (tip behind the column as seen
    from q1). In the vertical half-plane of the point, at distance ρ from the z-axis and height ``h = z − d1 − q2``
    above the q3 pivot, the tip needs ``r = √(ρ² + h²)`` in [d4 + q4_min, d4 + q4_max] and the angle
    ``atan2(h, ±ρ)`` in the branch's q3 range; q2 slides h over ``[z − d1 − q2_max, z − d1 − q2_min]``. Solved
    per point in closed form: the annulus gives ``|h|`` in [a, b], the angle limit a lower bound on h
    (``h ≥ ρ tan q3_min`` in front; ``h ≥ ρ tan(180° − q3_max)`` behind), and the point is reachable if one of
    the two h intervals meets the slide's. Needs q3_min > −90° and 90° ≤ q3_max ≤ 180° (the paper's arm:
    −75°, 180°); another spec is a ``ValueError``.
    """
    lo, hi = spec.lower_array, spec.upper_array
    if not (-math.pi / 2 < lo[2] and math.pi / 2 <= hi[2] <= math.pi):
        raise ValueError(f"reachable_on_branch needs q3 limits with q3_min > -90 deg and 90 <= q3_max <= 180 deg, "
                         f"got [{math.degrees(lo[2]):g}, {math.degrees(hi[2]):g}] deg")
    p = np.asarray(points, dtype=np.float64)
    rho = np.hypot(p[..., 0], p[..., 1])
    r_min, r_max = spec.d4 + lo[3], spec.d4 + hi[3]
    a = np.sqrt(np.maximum(r_min**2 - rho**2, 0.0))
    b = np.sqrt(np.maximum(r_max**2 - rho**2, 0.0))
    h_angle = np.where(back, rho * math.tan(math.pi - hi[2]) if hi[2] < math.pi else 0.0, rho * math.tan(lo[2]))
    h_lo = p[..., 2] - spec.d1 - hi[1]
    h_hi = p[..., 2] - spec.d1 - lo[1]
    floor = np.maximum(h_lo, h_angle)
    upper_half = np.maximum(floor, a) <= np.minimum(h_hi, b)
    lower_half = np.maximum(floor, -b) <= np.minimum(h_hi, -a)
    return (rho <= r_max) & (upper_half | lower_half)


def trackable(q_initial: np.ndarray, start: np.ndarray, end: np.ndarray, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """Whether the segments from ``start`` to ``end`` (K, 3) mm can be followed from ``q_initial`` (K, 4): (K,) bool.

    The sign of cos q3 changes only where the tip is on the z-axis (type-1 singular set, ``ρ = r |cos q3|`` with
    r ≥ d4 > 0), which a sampled segment almost never meets; so every point of the segment must be reachable on
    the branch q_initial is on (:func:`reachable_on_branch`, at :data:`TRACK_POINTS` points).
    """
    back = np.cos(np.asarray(q_initial, dtype=np.float64)[:, 2]) < 0.0
    t = np.linspace(0.0, 1.0, TRACK_POINTS)[None, :, None]
    points = start[:, None, :] + t * (end - start)[:, None, :]
    return reachable_on_branch(points, back[:, None], spec=spec).all(axis=1)
