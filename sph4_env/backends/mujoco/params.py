"""The MuJoCo backend's constants and physical parameters (:class:`MujocoParams`, :data:`DEFAULT_PARAMS`).

What the kinematic :class:`~sph4_env.arm.ArmSpec` leaves open (masses, armature, damping, servo lag, force margin)
and what a plant departs from its design in (the plant fields of :mod:`sph4_env.plants`), the default timestep and
control period, the SI conversion of the joints, the name of the tip site and the colours of the model and its
overlays. Nothing here calls MuJoCo (importing it through the package loads ``mujoco``, as any of the package's
modules does); :mod:`~sph4_env.backends.mujoco.model` turns the parameters into a model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from ...arm import REVOLUTE
from ...plants import MODEL_PLANT_FIELDS, PLANT_FIELDS, check_plant_field

__all__ = ["DEFAULT_CONTROL_PERIOD", "DEFAULT_PARAMS", "DEFAULT_TIMESTEP", "FROM_SI", "RGBA", "TIP_SITE", "TO_SI",
           "MujocoParams"]

#: Physics timestep, s (Reacher-v5's).
DEFAULT_TIMESTEP = 0.01
#: Seconds per env step (5 physics steps at the default timestep).
DEFAULT_CONTROL_PERIOD = 0.05

#: Internal unit -> MuJoCo unit, per joint (4,) (rad -> rad, mm -> m).
TO_SI = np.array([1.0 if rev else 1e-3 for rev in REVOLUTE])
#: MuJoCo unit -> internal unit, per joint (4,).
FROM_SI = np.array([1.0 if rev else 1e3 for rev in REVOLUTE])
#: The site at the tip of the rod: :func:`sph4_env.kinematics.forward` of the joints.
TIP_SITE = "tip"

#: Colours (RGBA, 0-1) of the model's parts (:mod:`~sph4_env.backends.mujoco.model`) and of the renderer's
#: overlays (:mod:`~sph4_env.backends.mujoco.render`).
RGBA = {
    "pedestal": (0.35, 0.35, 0.38, 1.0),
    "turret": (0.45, 0.45, 0.52, 1.0),
    "carriage": (0.90, 0.55, 0.15, 1.0),
    "arm": (0.16, 0.35, 0.67, 1.0),
    "rod": (0.75, 0.78, 0.82, 1.0),
    "tip": (0.85, 0.10, 0.10, 1.0),
    "payload": (0.30, 0.30, 0.30, 1.0),
    "line": (0.15, 0.65, 0.25, 0.9),
    "goal": (0.05, 0.45, 0.10, 1.0),
    "trace": (0.85, 0.15, 0.15, 1.0),
}


@dataclass(frozen=True)
class MujocoParams:
    """Physical parameters of the simulated arm that the kinematic :class:`~sph4_env.arm.ArmSpec` leaves open.

    Masses are a desktop arm of the paper's size (about 0.9 m tall and 0.43 m reach): aluminium column and
    carriage, a light sleeve and a hollow rod. Inertias follow from these masses on the parts' shapes.

    Args:
        turret_mass: Base and vertical column turning with q1, kg (a cylinder on the z-axis).
        carriage_mass: Carriage sliding on the column (q2), kg (a box centred on the q3 pivot).
        arm_mass: Elevation housing turning with q3, kg (a cylinder along the arm, behind and up to
            ``d4 + q4_min`` in front of the pivot).
        rod_mass: Telescoping rod (q4), kg (a cylinder ending at the tip, as long as the q4 stroke).
        revolute_armature: Reflected rotor inertia added to q1 and q3, kg m².
        prismatic_armature: Reflected rotor inertia of the slide drives added to q2 and q4, kg.
        revolute_damping: Viscous friction of q1 and q3, N m s/rad.
        prismatic_damping: Viscous friction of q2 and q4, N s/m.
        servo_lag: τ, s: the ramp lag ``(kv + b)/kp`` of every servo; sets the gains
            (:mod:`~sph4_env.backends.mujoco.model`, "Gains"). Must be at least twice the physics timestep.
        force_margin: Factor on the continuous-time force estimate of a full-speed reversal, giving
            ``forcerange`` (the discrete servo needs up to ~2.5x the estimate:
            :mod:`~sph4_env.backends.mujoco.model`).
        width_fraction: Cosmetic: thickness of the parts relative to the arm's overall size
            ``d1 + d4 + (q2 range) + (q4 range)`` (only looks, and the inertias through the shapes).
        plant_mass_scale: Factor on every part's mass (and so its inertia) applied *after* the servos are tuned
            and :class:`.GravitySag` is fitted: a plant heavier or lighter than the design its controller knows,
            for robustness tests (``mujoco_options={"plant_mass_scale": 1.5}``). 1 = the design.
        payload_mass: A point mass at the tip, kg (a sphere on the tip site), added after the tuning like
            ``plant_mass_scale``: a tool or a part the design did not carry. 0 = none.
        plant_damping_scale: Factor on every joint's viscous damping, after the tuning. 1 = the design.
        plant_frictionloss: Dry (Coulomb) friction of every joint as a fraction of its servo's force limit, after
            the tuning (MuJoCo's ``frictionloss``). 0 = none (the design has none).
        plant_lag_scale: The servos' actual lag over the lag ``servo_lag`` their gains were tuned for: the gains
            become ``kp / s²`` and ``(kv + b) / s − b`` (the same critically damped servo, ``s`` times slower), and
            the static sag grows by ``s²`` while the controller's :class:`.GravitySag` stays the design's. 1 = the
            design. The lag it gives, ``servo_lag · s``, obeys ``servo_lag``'s rule (at least twice the timestep).
        encoder_noise_deg, encoder_noise_mm: Standard deviation of the joint encoders' Gaussian noise, degrees
            (q1, q3) and mm (q2, q4): what a controller measures, not what moves (the env applies it; the reward
            and the metrics read the true state). 0 = exact encoders.
        observation_delay: Env steps by which the measured joints lag the true ones (0 or 1). 0 = none.

    The plant fields (``plant_*``, ``payload_mass``, the encoder and the delay) are what a real arm's differs from
    its design in; :meth:`design` is the same parameters without them, what a controller knows.

    Raises:
        ValueError: on a non-finite value, a mass, lag, margin or width ≤ 0, a negative armature, damping,
            payload, friction or noise, or a delay other than 0 or 1.
    """

    turret_mass: float = 2.0
    carriage_mass: float = 1.0
    arm_mass: float = 0.5
    rod_mass: float = 0.3
    revolute_armature: float = 0.005
    prismatic_armature: float = 0.1
    revolute_damping: float = 0.05
    prismatic_damping: float = 2.0
    servo_lag: float = 0.025
    force_margin: float = 3.0
    width_fraction: float = 0.04
    plant_mass_scale: float = 1.0
    payload_mass: float = 0.0
    plant_damping_scale: float = 1.0
    plant_frictionloss: float = 0.0
    plant_lag_scale: float = 1.0
    encoder_noise_deg: float = 0.0
    encoder_noise_mm: float = 0.0
    observation_delay: int = 0

    def __post_init__(self) -> None:
        positive = {"turret_mass", "carriage_mass", "arm_mass", "rod_mass", "servo_lag", "force_margin",
                    "width_fraction"}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in PLANT_FIELDS:  # the plant fields' rules are the plants module's
                check_plant_field(f.name, value)
                continue
            if not math.isfinite(value):
                raise ValueError(f"MujocoParams.{f.name} = {value!r} must be finite")
            if f.name in positive and value <= 0:
                raise ValueError(f"MujocoParams.{f.name} = {value!r} must be > 0")
            if f.name not in positive and value < 0:
                raise ValueError(f"MujocoParams.{f.name} = {value!r} must be >= 0")

    def design(self) -> MujocoParams:
        """The same parameters without what the plant departs from its design in (a controller's model)."""
        return replace(self, **PLANT_FIELDS)

    @property
    def is_design(self) -> bool:
        """Whether the plant is its design (no plant field off its default)."""
        return all(getattr(self, f) == v for f, v in PLANT_FIELDS.items())

    @property
    def model_is_design(self) -> bool:
        """Whether the plant's MuJoCo model is its design's (the sensor fields aside)."""
        return all(getattr(self, f) == PLANT_FIELDS[f] for f in MODEL_PLANT_FIELDS)

    @property
    def sensor_noise(self) -> np.ndarray:
        """The encoders' noise std per joint (4,) in internal units [rad, mm, rad, mm]."""
        rad, mm = math.radians(self.encoder_noise_deg), self.encoder_noise_mm
        return np.array([rad if rev else mm for rev in REVOLUTE])


#: The design of the paper's arm (every plant field at its design value).
DEFAULT_PARAMS = MujocoParams()
