"""Offscreen frames of the MuJoCo model (:class:`MujocoRenderer`) with the target segment and the tip's trace.

The OpenGL context is made only when a renderer is constructed (importing this module touches no GL). Headless,
set ``MUJOCO_GL=egl`` (or ``osmesa``) *before* ``mujoco`` is first imported: ``import mujoco`` picks its GL backend
from that variable once; without a context the constructor raises :class:`RenderingUnavailableError`.
"""

from __future__ import annotations

import math
from typing import Self

import mujoco
import numpy as np

from .params import RGBA

__all__ = ["MujocoRenderer", "RenderingUnavailableError"]


class RenderingUnavailableError(RuntimeError):
    """No OpenGL context could be created for MuJoCo's renderer."""


class MujocoRenderer:
    """Offscreen frames of a model built by :func:`.build_model`, plus the target segment and the tip trace.

    A free camera frames the whole workspace (a capsule of radius ``d4 + q4_max`` around the pivot's path
    on the z-axis), computed from the model's ``stat`` (set by :func:`.build_spec` from the arm's reach);
    :meth:`frame_points` zooms onto given points instead (a task), as ``ArmRenderer.frame_points`` does.

    Args:
        model: The compiled model.
        width, height: Frame size in pixels (at most 1280, the model's offscreen buffer).
        azimuth, elevation: Camera direction, degrees (MuJoCo's convention: negative elevation looks down).

    Raises:
        RenderingUnavailableError (a RuntimeError): if no OpenGL context can be made — set ``MUJOCO_GL=egl``
            (or ``osmesa``) before ``mujoco`` is first imported.
    """

    def __init__(self, model: mujoco.MjModel, width: int = 480, height: int = 480, *, azimuth: float = 135.0,
                 elevation: float = -20.0):
        renderer_cls = getattr(mujoco, "Renderer", None)  # mujoco imports its renderer only if OpenGL loads
        if renderer_cls is None:
            raise RenderingUnavailableError(_GL_HINT.format(err="mujoco.Renderer is not available"))
        try:
            self._renderer = renderer_cls(model, height=height, width=width)
        except (mujoco.FatalError, ImportError, OSError, AttributeError, RuntimeError) as exc:
            raise RenderingUnavailableError(_GL_HINT.format(err=f"{type(exc).__name__}: {exc}")) from exc
        self.model = model
        self.width, self.height = width, height
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth = azimuth
        self.camera.elevation = elevation
        self._width_m = 0.5 * float(model.geom("column").size[0])  # line thickness, m
        self.frame_workspace()

    def frame_points(self, points_mm, margin: float = 0.08) -> None:
        """Aim the camera at the bounding sphere of ``points_mm`` (n, 3) (e.g. a task's segment and arm poses).

        ``margin`` enlarges the sphere's radius by that fraction. The direction (azimuth, elevation) stays.
        """
        p = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3) * 1e-3
        if len(p) == 0 or not np.isfinite(p).all():
            raise ValueError(f"points_mm must be a non-empty finite (n, 3) array, got shape {np.shape(points_mm)}")
        lo, hi = p.min(axis=0), p.max(axis=0)
        centre = 0.5 * (lo + hi)
        radius = max(float(np.linalg.norm(p - centre, axis=1).max()), 4.0 * self._width_m) * (1.0 + margin)
        self.camera.lookat[:] = centre
        self.camera.distance = radius / math.sin(0.5 * math.radians(self.model.vis.global_.fovy))

    def frame_workspace(self) -> None:
        """Aim the camera at the whole workspace (the default framing)."""
        self.camera.lookat[:] = self.model.stat.center
        self.camera.distance = 1.05 * self.model.stat.extent / math.sin(0.5 * math.radians(self.model.vis.global_.fovy))

    @property
    def scene(self) -> mujoco.MjvScene:
        """The ``mujoco.MjvScene`` of the last :meth:`draw` (model geoms, then the user geoms it added)."""
        return self._renderer.scene

    def draw(self, data: mujoco.MjData, line_start_mm, line_end_mm, trace_mm) -> np.ndarray:
        """Render ``data``'s state with the segment ``line_start → line_end`` and the tip ``trace``.

        Args:
            data: The MjData to show (its kinematics must be current, as after :meth:`.MujocoBackend.step`).
            line_start_mm, line_end_mm: (3,) segment ends, mm.
            trace_mm: (n, 3) past tip positions, mm (``n`` may be 0); subsampled if the scene runs out of
                geoms.

        Returns:
            (height, width, 3) uint8 frame, a new array.
        """
        r = self._renderer
        r.update_scene(data, camera=self.camera)
        scene = r.scene
        a = np.asarray(line_start_mm, dtype=np.float64) * 1e-3
        b = np.asarray(line_end_mm, dtype=np.float64) * 1e-3
        w = self._width_m
        cap, sphere = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE
        self._add(scene, cap, RGBA["line"], a, b, 0.5 * w)
        self._add(scene, sphere, RGBA["line"], a, None, 1.6 * w)
        self._add(scene, sphere, RGBA["goal"], b, None, 1.6 * w)
        trace = np.asarray(trace_mm, dtype=np.float64).reshape(-1, 3) * 1e-3
        if len(trace) >= 2:
            room = scene.maxgeom - scene.ngeom
            if room > 0:
                idx = np.unique(np.linspace(0, len(trace) - 1, min(len(trace), room + 1)).round().astype(int))
                for p, q in zip(trace[idx[:-1]], trace[idx[1:]]):
                    if np.any(p != q):
                        self._add(scene, cap, RGBA["trace"], p, q, 0.6 * w)
        return r.render()

    @staticmethod
    def _add(scene: mujoco.MjvScene, kind, rgba, p, q, width: float) -> None:
        """Append one user geom (a sphere at ``p``, or a connector ``p → q``) if the scene has room."""
        if scene.ngeom >= scene.maxgeom:
            return
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, kind, np.array([width, width, width]), np.asarray(p, dtype=np.float64),
                            np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32))
        if q is not None:
            mujoco.mjv_connector(g, kind, width, np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64))
        scene.ngeom += 1

    def close(self) -> None:
        """Free the GL context (idempotent)."""
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_GL_HINT = (
    "MuJoCo could not create an OpenGL context ({err}). For headless rendering set the environment variable "
    "MUJOCO_GL=egl (GPU/EGL) or MUJOCO_GL=osmesa (software) before mujoco is first imported."
)
