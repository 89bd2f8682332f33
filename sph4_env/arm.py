"""The arm: one frozen description of the 4-DOF spherical manipulator of the straight-path paper.

Joints (paper, Fig. 1 and Table 1):

====  ==========  =====================  ==============================
name  kind        what it does           paper's range
====  ==========  =====================  ==============================
q1    revolute    base rotation about z  0 … 360°  (continuous: the base
                                         turns fully, 0° and 360° are the
                                         same configuration)
q2    prismatic   vertical slide         0 … 400 mm
q3    revolute    elevation of the arm   −75° … 180°
q4    prismatic   radial extension       0 … 400 mm
====  ==========  =====================  ==============================

with link lengths d1 = d4 = 30 mm.

Units. Inside the package joint vectors are ``[q1 rad, q2 mm, q3 rad, q4 mm]`` and Cartesian
coordinates are millimetres. The paper's units (degrees for q1 and q3) are used only at the user-facing
edges (CLI, task files, reports); :meth:`ArmSpec.from_paper_units` and :meth:`ArmSpec.to_paper_units`
convert between the two.

Everything in the package reads the numbers from an :class:`ArmSpec`; :data:`PAPER_ARM` is the paper's
arm and the only place its numbers are written down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

JOINT_NAMES: tuple[str, ...] = ("q1", "q2", "q3", "q4")
#: ``True`` where the joint is revolute (radians inside, degrees at the edges).
REVOLUTE: tuple[bool, ...] = (True, False, True, False)
N_JOINTS = 4

#: Default maximum joint speeds [q1 rad/s, q2 mm/s, q3 rad/s, q4 mm/s] — what a full action (±1) commands
#: in the env, the CLIK trackers' rate limits and the MuJoCo servos' design speeds.
DEFAULT_JOINT_SPEEDS: tuple[float, float, float, float] = (math.radians(90.0), 200.0, math.radians(90.0), 200.0)

# Joints whose values lie within this distance (rad or mm) outside a limit are accepted as at the limit:
# round-off from a conversion degrees -> radians must not make a printed configuration "out of range".
LIMIT_TOLERANCE = 1e-9
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class ArmSpec:
    """Link lengths and joint limits of the spherical arm (internal units: rad and mm).

    Args:
        d1: Height of the q2 slide's origin above the base frame, mm (DH ``d_1``).
        d4: Length of the arm beyond the q4 slide at ``q4 = 0``, mm (DH offset added to ``q4``).
        lower: Lower joint limits ``(q1 rad, q2 mm, q3 rad, q4 mm)``.
        upper: Upper joint limits, same units.
        continuous: Per joint, ``True`` if the joint has no mechanical stop (only q1 may be: its
            limits then describe the range in which angles are reported, and values are wrapped
            into it instead of being rejected).

    Raises:
        ValueError: on non-finite or negative lengths, empty ranges, or a continuous prismatic joint.
    """

    d1: float = 30.0
    d4: float = 30.0
    lower: tuple[float, float, float, float] = (0.0, 0.0, math.radians(-75.0), 0.0)
    upper: tuple[float, float, float, float] = (2 * math.pi, 400.0, math.pi, 400.0)
    continuous: tuple[bool, bool, bool, bool] = field(default=(True, False, False, False))

    def __post_init__(self) -> None:
        for name in ("d1", "d4"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{name} = {value!r} mm must be finite and >= 0")
        for name in ("lower", "upper", "continuous"):
            if len(getattr(self, name)) != N_JOINTS:
                raise ValueError(f"{name} must have {N_JOINTS} entries, got {getattr(self, name)!r}")
        object.__setattr__(self, "lower", tuple(float(v) for v in self.lower))
        object.__setattr__(self, "upper", tuple(float(v) for v in self.upper))
        object.__setattr__(self, "continuous", tuple(bool(v) for v in self.continuous))
        for i, name in enumerate(JOINT_NAMES):
            lo, hi = self.lower[i], self.upper[i]
            if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
                raise ValueError(
                    f"joint {name}: limits [{_fmt(i, lo)}, {_fmt(i, hi)}] must be finite with lower < upper"
                )
            if self.continuous[i] and not REVOLUTE[i]:
                raise ValueError(f"joint {name} is prismatic and cannot be continuous")
            if self.continuous[i] and hi - lo > 2 * math.pi + LIMIT_TOLERANCE:
                raise ValueError(f"continuous joint {name}: reporting range wider than 360°")

    # ------------------------------------------------------------------ construction and units
    @classmethod
    def from_paper_units(
        cls,
        *,
        d1: float,
        d4: float,
        lower: tuple[float, float, float, float],
        upper: tuple[float, float, float, float],
        continuous: tuple[bool, bool, bool, bool] | None = None,
    ) -> ArmSpec:
        """Build a spec from limits in the paper's units (degrees for q1, q3; mm for q2, q4).

        ``continuous`` defaults to the class default (only q1 continuous).
        """
        extra = {} if continuous is None else {"continuous": tuple(continuous)}
        return cls(
            d1=d1,
            d4=d4,
            lower=tuple(cls.from_paper_joints(np.array(lower, dtype=np.float64))),
            upper=tuple(cls.from_paper_joints(np.array(upper, dtype=np.float64))),
            **extra,
        )

    def paper_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` in the paper's units [deg, mm, deg, mm], each of shape (4,)."""
        return self.to_paper_units(self.lower_array), self.to_paper_units(self.upper_array)

    @cached_property
    def lower_array(self) -> np.ndarray:
        """Lower limits as a read-only float64 array of shape (4,), internal units."""
        return _readonly(np.array(self.lower))

    @cached_property
    def upper_array(self) -> np.ndarray:
        """Upper limits as a read-only float64 array of shape (4,), internal units."""
        return _readonly(np.array(self.upper))

    @cached_property
    def range_array(self) -> np.ndarray:
        """``upper - lower`` per joint, shape (4,), internal units."""
        return _readonly(self.upper_array - self.lower_array)

    @cached_property
    def joint_ranges(self) -> tuple[float, float, float, float]:
        """``upper − lower`` per joint as plain floats [rad, mm, rad, mm] (the scalar kernels' copy of
        :attr:`range_array`)."""
        return tuple(hi - lo for lo, hi in zip(self.lower, self.upper))

    @cached_property
    def limited_joints(self) -> tuple[int, ...]:
        """Indices of the joints with mechanical stops (q2, q3, q4 for the paper's arm; not the continuous q1)."""
        return tuple(j for j, c in enumerate(self.continuous) if not c)

    @cached_property
    def limited_mask(self) -> np.ndarray:
        """``True`` for joints with mechanical stops (all but the continuous ones), shape (4,)."""
        return _readonly(~np.array(self.continuous))

    @property
    def max_reach(self) -> float:
        """Largest distance of the tip from the q3 pivot, mm (``d4 + q4_max``)."""
        return self.d4 + self.upper[3]

    @staticmethod
    def to_paper_units(q: np.ndarray) -> np.ndarray:
        """Internal joint vectors (..., 4) [rad, mm, rad, mm] -> paper units [deg, mm, deg, mm]."""
        q = np.array(q, dtype=np.float64, copy=True)
        q[..., 0] = np.degrees(q[..., 0])
        q[..., 2] = np.degrees(q[..., 2])
        return q

    @staticmethod
    def from_paper_joints(q_paper: np.ndarray) -> np.ndarray:
        """Paper-unit joint vectors (..., 4) [deg, mm, deg, mm] -> internal [rad, mm, rad, mm]."""
        q = np.array(q_paper, dtype=np.float64, copy=True)
        q[..., 0] = np.radians(q[..., 0])
        q[..., 2] = np.radians(q[..., 2])
        return q

    def joint_difference(self, q_to: np.ndarray, q_from: np.ndarray) -> np.ndarray:
        """``q_to - q_from`` (..., 4) with continuous joints (q1) taken the short way round, in [-π, π)."""
        delta = np.asarray(q_to, dtype=np.float64) - np.asarray(q_from, dtype=np.float64)
        for i in np.flatnonzero(self.continuous):
            delta[..., i] = short_way(delta[..., i])
        return delta

    # ------------------------------------------------------------------ checks
    def wrap(self, q: np.ndarray) -> np.ndarray:
        """Return a copy of ``q`` (..., 4) with continuous joints wrapped into ``[lower, lower + 2π)``."""
        q = np.array(q, dtype=np.float64, copy=True)
        for i in np.flatnonzero(self.continuous):
            q[..., i] = self.lower[i] + np.mod(q[..., i] - self.lower[i], 2 * math.pi)
        return q

    def wrap_rows(self, q: np.ndarray) -> np.ndarray:
        """:meth:`wrap` in place on joint rows (4, N) (the vector env's layout); returns ``q``."""
        for i in np.flatnonzero(self.continuous):
            q[i] = self.lower[i] + np.mod(q[i] - self.lower[i], 2 * math.pi)
        return q

    def wrap_joint(self, joint: int, value):
        """One continuous joint's angle (rad; a plain float or an array) wrapped into ``[lower, lower + 2π)``:
        :meth:`wrap` for one joint, for the step paths (on a plain float no numpy call, which costs more than
        the step's arithmetic; Python's ``%`` and ``np.mod`` give the same bits)."""
        lo = self.lower[joint]
        return lo + (value - lo) % _TWO_PI

    def validate_joints(self, q: np.ndarray, *, name: str = "q", check_limits: bool = True) -> np.ndarray:
        """Check a joint array (..., 4) in internal units and return it as float64.

        Raises ``ValueError`` naming the joint, the offending value and the allowed range (in the
        paper's units) when the last axis is not 4 long, a value is not finite, or — with
        ``check_limits`` — a limited joint lies outside its range by more than
        :data:`LIMIT_TOLERANCE`. Continuous joints are never range-checked. Nothing is clipped.
        """
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 0 or q.shape[-1] != N_JOINTS:
            raise ValueError(f"{name} must have shape (..., {N_JOINTS}) [q1 rad, q2 mm, q3 rad, q4 mm], got {q.shape}")
        finite = np.isfinite(q)
        if not finite.all():
            idx = np.argwhere(~finite)[0]
            joint = int(idx[-1])
            raise ValueError(
                f"{name}: joint {JOINT_NAMES[joint]} = {float(q[tuple(idx)])!r} is not finite "
                f"(allowed range {self.describe_range(joint)})"
            )
        if check_limits:
            for i in range(N_JOINTS):
                if self.continuous[i]:
                    continue
                values = q[..., i]
                bad = (values < self.lower[i] - LIMIT_TOLERANCE) | (values > self.upper[i] + LIMIT_TOLERANCE)
                if bad.any():
                    value = float(values[bad].flat[0])
                    raise ValueError(
                        f"{name}: joint {JOINT_NAMES[i]} = {_fmt(i, value)} is outside the allowed range "
                        f"{self.describe_range(i)}"
                    )
        return q

    def describe_range(self, joint: int) -> str:
        """The allowed range of ``joint`` (0-based) in the paper's units, e.g. ``'[-75°, 180°]'``."""
        text = f"[{_fmt(joint, self.lower[joint])}, {_fmt(joint, self.upper[joint])}]"
        return text + (" (continuous)" if self.continuous[joint] else "")


def short_way(angle_difference):
    """An angle difference (rad; a float or an array) wrapped into [-π, π): the short way round.

    The one definition of the idiom: ``(d + π) mod 2π − π`` (Python's ``%`` and ``np.remainder`` give the
    same bits for floats).
    """
    return np.remainder(angle_difference + math.pi, 2.0 * math.pi) - math.pi


def _fmt(joint: int, value: float) -> str:
    """A joint value in the paper's units with its unit, for error messages."""
    if REVOLUTE[joint]:
        return f"{math.degrees(value):.6g}°"
    return f"{value:.6g} mm"


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


#: The arm of the straight-path paper: d1 = d4 = 30 mm, 0 ≤ q1 ≤ 360° (continuous), 0 ≤ q2 ≤ 400 mm,
#: −75° ≤ q3 ≤ 180°, 0 ≤ q4 ≤ 400 mm.
PAPER_ARM = ArmSpec()
