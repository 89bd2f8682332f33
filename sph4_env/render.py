"""A small dependency-free renderer for the analytic backend: arm, target line and tip trace.

Why by hand: the env must render headless on a bare install (no display, no GL, no matplotlib), and a
frame must cost milliseconds, not the ~50 ms of a matplotlib figure. The scene is projected
orthographically from a fixed oblique camera and drawn with numpy: thick lines are sampled every half
pixel and stamped as squares. :class:`HumanWindow` shows frames (of either backend) with matplotlib.
"""

from __future__ import annotations

import math

import numpy as np

from .arm import ArmSpec

__all__ = ["ArmRenderer", "HumanWindow"]

BACKGROUND = (245, 245, 240)
COLUMN = (90, 90, 100)
ARM = (40, 90, 170)
SLIDE = (230, 140, 40)
LINE = (40, 160, 60)
TRACE = (200, 40, 40)
GOAL = (20, 120, 20)
FLOOR = (215, 215, 210)


class ArmRenderer:
    """Draws (height, width, 3) uint8 frames of the arm.

    Args:
        spec: the arm (sets the framing: the whole reachable workspace fits the frame).
        size: (height, width) in pixels.
        azimuth_deg, elevation_deg: camera direction.
    """

    def __init__(self, spec: ArmSpec, size: tuple[int, int] = (480, 480), azimuth_deg: float = -60.0,
                 elevation_deg: float = 20.0):
        self.spec = spec
        self.height, self.width = size
        az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
        # Camera basis: right and up vectors of the image plane in world coordinates.
        self._right = np.array([-math.sin(az), math.cos(az), 0.0])
        self._up = np.array([-math.cos(az) * math.sin(el), -math.sin(az) * math.sin(el), math.cos(el)])
        reach = spec.d4 + spec.upper[3]
        top = spec.d1 + spec.upper[1] + reach
        self.frame_points(np.array([[x, y, z] for x in (-reach, reach) for y in (-reach, reach) for z in (-reach, top)]))

    def frame_points(self, points: np.ndarray, margin: float = 0.08) -> None:
        """Fit the view to world points (K, 3) mm (the env frames each task: column, segment, plan)."""
        points = np.asarray(points, dtype=np.float64)
        u, v = points @ self._right, points @ self._up
        span_u, span_v = max(u.max() - u.min(), 1.0), max(v.max() - v.min(), 1.0)
        self._scale = (1 - 2 * margin) * min(self.width / span_u, self.height / span_v)
        self._u0 = (u.max() + u.min()) / 2
        self._v0 = (v.max() + v.min()) / 2

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) mm -> pixel coordinates (..., 2) as (column, row) floats."""
        points = np.asarray(points, dtype=np.float64)
        col = (points @ self._right - self._u0) * self._scale + self.width / 2
        row = self.height / 2 - (points @ self._up - self._v0) * self._scale
        return np.stack([col, row], axis=-1)

    def _polyline(self, frame: np.ndarray, points: np.ndarray, color, width: int) -> None:
        if len(points) < 2:
            if len(points) == 1:
                self._dots(frame, self.project(points), color, width)
            return
        px = self.project(points)
        seg = np.diff(px, axis=0)
        n = np.maximum(np.ceil(np.linalg.norm(seg, axis=1) * 2).astype(int), 1)
        samples = np.concatenate([px[i] + seg[i] * (np.arange(n[i])[:, None] / n[i]) for i in range(len(seg))]
                                 + [px[-1:]])
        self._dots(frame, samples, color, width)

    def _dots(self, frame: np.ndarray, px: np.ndarray, color, width: int) -> None:
        half = width // 2
        cols = np.round(px[:, 0]).astype(int)
        rows = np.round(px[:, 1]).astype(int)
        for dr in range(-half, half + 1):
            for dc in range(-half, half + 1):
                r, c = rows + dr, cols + dc
                ok = (r >= 0) & (r < self.height) & (c >= 0) & (c < self.width)
                frame[r[ok], c[ok]] = color

    def draw(self, q: np.ndarray, line_start: np.ndarray, line_end: np.ndarray, trace: np.ndarray) -> np.ndarray:
        """One frame: floor cross, column, slide carriage, arm, target segment, tip trace and goal."""
        spec = self.spec
        frame = np.empty((self.height, self.width, 3), dtype=np.uint8)
        frame[:] = BACKGROUND
        reach = spec.d4 + spec.upper[3]
        for a, b in (((-reach, 0, 0), (reach, 0, 0)), ((0, -reach, 0), (0, reach, 0))):
            self._polyline(frame, np.array([a, b], dtype=float), FLOOR, 1)
        q1, q2, q3, q4 = (float(v) for v in q)
        pivot = np.array([0.0, 0.0, spec.d1 + q2])
        direction = np.array([math.cos(q1) * math.cos(q3), math.sin(q1) * math.cos(q3), math.sin(q3)])
        tip = pivot + (q4 + spec.d4) * direction
        self._polyline(frame, np.array([[0, 0, 0], [0, 0, spec.d1 + spec.upper[1]]], dtype=float), COLUMN, 5)
        self._polyline(frame, np.array([line_start, line_end], dtype=float), LINE, 3)
        if len(trace):
            self._polyline(frame, np.asarray(trace, dtype=float), TRACE, 2)
        self._polyline(frame, np.array([pivot, pivot + spec.d4 * direction]), SLIDE, 7)
        self._polyline(frame, np.array([pivot, tip]), ARM, 4)
        self._dots(frame, self.project(np.array([line_end], dtype=float)), GOAL, 9)
        self._dots(frame, self.project(tip[None]), TRACE, 7)
        return frame


    def close(self) -> None:
        """Nothing to release (the frame buffers are plain arrays)."""


class HumanWindow:
    """A matplotlib window that shows frames at ``fps`` (``render_mode="human"``, any backend's frames)."""

    def __init__(self):
        self._figure = None
        self._image = None

    def show(self, frame: np.ndarray, fps: float) -> None:
        try:
            import matplotlib.pyplot as plt
        except ImportError as err:  # pragma: no cover - depends on the install
            raise ImportError('render_mode="human" needs matplotlib: pip install "sph4-env[plot]"',
                              name="matplotlib") from err
        if self._figure is None:
            plt.ion()
            self._figure, ax = plt.subplots()
            ax.axis("off")
            self._image = ax.imshow(frame)
        else:
            self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        plt.pause(1.0 / fps)

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None
