"""The CLIK trackers' parameters (:class:`ClikConfig`) and the names of their laws and references.

Units: joint rates [rad/s, mm/s, rad/s, mm/s], Cartesian mm, times s. The laws are documented in
:mod:`agents.trackers.clik`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from sph4_env.arm import DEFAULT_JOINT_SPEEDS, JOINT_NAMES, N_JOINTS
from sph4_env.params import DEFAULT_CONTROL_PERIOD

__all__ = ["DEFAULT_MAX_JOINT_SPEED", "METHODS", "REFERENCES", "ClikConfig"]

#: The tracking laws, see the module docstring.
METHODS: tuple[str, ...] = ("pinv", "transpose", "dls")
#: How the desired tip point is chosen, see "Reference" in the module docstring.
REFERENCES: tuple[str, ...] = ("clock", "projection")
#: Default joint speed limits ``(q1 rad/s, q2 mm/s, q3 rad/s, q4 mm/s)``.
DEFAULT_MAX_JOINT_SPEED = DEFAULT_JOINT_SPEEDS  # the env's limits: CLIK and the env move the arm alike

_UNITS = ("rad/s", "mm/s", "rad/s", "mm/s")


def positive_float(name: str, value: float, unit: str, *, allow_zero: bool = False) -> float:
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
            object.__setattr__(self, name, positive_float(name, getattr(self, name), unit))
        for name in ("null_gain", "singular_weight", "limit_weight"):
            object.__setattr__(self, name, positive_float(name, getattr(self, name), "", allow_zero=True))
        speeds = tuple(self.max_joint_speed)
        if len(speeds) != N_JOINTS:
            raise ValueError(f"max_joint_speed must have {N_JOINTS} entries {_UNITS}, got {self.max_joint_speed!r}")
        object.__setattr__(self, "max_joint_speed", tuple(
            positive_float(f"max_joint_speed[{JOINT_NAMES[j]}]", v, _UNITS[j]) for j, v in enumerate(speeds)))
