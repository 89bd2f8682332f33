"""Where the CLIK trackers want the tip: the trapezoidal reference along the segment, and the segment distance.

Units: Cartesian mm, times s.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .config import positive_float

__all__ = ["COINCIDENT_TOL", "SegmentReference", "segment_deviation"]

#: Start and goal tips closer than this (mm) do not define a segment.
COINCIDENT_TOL = 1e-9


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
        self.speed = positive_float("speed", speed, "mm/s")
        self.accel = positive_float("accel", accel, "mm/s²")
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


def segment_deviation(x: ArrayLike, a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Distance (mm) from points ``x`` (..., 3) to the closed segment from ``a`` to ``b`` (each (3,)), shape (...)."""
    x = np.asarray(x, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    ab = np.asarray(b, dtype=np.float64) - a
    s = np.clip(((x - a) @ ab) / float(ab @ ab), 0.0, 1.0)
    return np.linalg.norm(x - (a + s[..., None] * ab), axis=-1)
