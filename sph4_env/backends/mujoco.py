"""MuJoCo backend: the spherical arm as a dynamic model, built in code with ``mujoco.MjSpec``.

The model is generated from an :class:`~sph4_env.arm.ArmSpec` (no XML file, no copied numbers):

==========  ========================  ===========================================================
body        joint                     what it is
==========  ========================  ===========================================================
pedestal    (fixed, world)            stand under the base; reaches below the lowest tip position
turret      ``q1`` hinge about +z     base and vertical column, turning with q1 (unlimited)
carriage    ``q2`` slide along +z     block on the column; its origin is the q3 pivot at
                                      ``(0, 0, d1 + q2)``
arm         ``q3`` hinge about −y     elevation housing (sleeve); at ``q3 = 0`` the arm points along
                                      the turret's +x (the q1 direction), ``q3 = +90°`` points up
rod         ``q4`` slide along +x     telescoping rod; the ``tip`` site sits at ``x = d4`` in its
                                      frame, i.e. ``q4 + d4`` from the pivot along the arm
==========  ========================  ===========================================================

so the ``tip`` site is exactly :func:`sph4_env.kinematics.forward` (paper eq. 19).

Units. The package's internal units (``[q1 rad, q2 mm, q3 rad, q4 mm]``, Cartesian mm) at this module's
interface; SI inside MuJoCo (metres, kg, s, rad; ``spec.compiler.degree = False``). Slides are converted
mm <-> m on every read and write.

Physical parameters (:class:`MujocoParams`, all documented there) are what the kinematic spec does not
say: masses (turret 2 kg, carriage 1 kg, sleeve 0.5 kg, rod 0.3 kg — a desktop arm of about 0.9 m),
reflected rotor inertia (armature), viscous joint damping, gravity (on, −9.81 m/s² along z). Inertias
come from the shapes: each body's mass sits on one primitive (cylinder or box) whose size follows from
the spec, and MuJoCo computes the inertia of that primitive. All geoms are visual (no contacts): the
stops are the joint limits.

Actuation: integrated-velocity servos
-------------------------------------
One ``intvelocity`` actuator per joint (MuJoCo's shortcut: an integrator activation plus position
feedback). The control is a **velocity** (``ctrl = action · joint_speed``, rad/s or m/s, ``ctrlrange =
±joint_speed``); the activation ``act`` integrates it and is the **position target** of a PD servo
``force = kp (act − q) − kv q̇``, clamped to ``±forcerange`` (``forcelimited``). Why this rather than a
plain position or velocity servo:

* The env's action *is* a joint-velocity command; integrating it into a target is exactly what the
  analytic backend does with the joints themselves, so the target sequence equals the analytic
  backend's joint sequence (up to floating-point round-off: the sum is accumulated over substeps).
* The target ramps linearly inside each control period (one ``mj_step(m, d, frame_skip)`` call, no
  Python loop), so the servo is not hit by a staircase of 10 mm steps every 50 ms.
* For limited joints ``actrange`` = joint range (``actlimited``): the target stops at the mechanical
  stop, like the analytic backend's joints. For the continuous q1 ``actlimited`` is off, so its target
  is the **unwrapped** angle (hinges are not wrapped by MuJoCo: a target of 2π + 0.1 means one more
  turn). :meth:`MujocoBackend.reset` starts it from the given q1; it drifts by at most
  ``joint_speed · t``, which keeps double precision far below 1e-9 rad for any episode length in use.
* A pure velocity servo would let gravity creep the slides down while the command is zero.
* ``actearly`` is on: the force uses the activation of the end of the substep (no one-step delay).

Gains (computed per spec by :func:`build_spec`, see :class:`MujocoParams`): with ``τ = servo_lag``
and ``I_j`` the largest joint-space inertia of joint j over the workspace (diagonal of the mass
matrix incl. armature, from a grid of configurations), ``kp_j = 4 I_j / τ²`` and ``kv_j = τ kp_j − b_j``
(``b_j`` the joint damping). Every joint then has the same ramp lag ``(kv + b)/kp = τ`` (default
25 ms: 5 mm at 200 mm/s, 2.25° at 90°/s, *the same time delay on all joints*, so a coordinated motion
lags along its path rather than off it; read after a physics step, target − joint is ``(τ − dt)·v``
because the target has already made that step), critical damping at the worst-case inertia and
overdamping elsewhere. Gravity sag is ``load/kp``; for a slide carrying only its own load it is ``g τ²/4`` scaled
by ``m/(m + armature)`` (≈ 1.45 mm on q2 by default). Force limits:
``forcerange_j = force_margin · (G_j + I_j a_j)`` with ``G_j`` the largest gravity load over the grid and
``a_j = 2 v_j ω / e`` (``ω = 2/τ``) the peak acceleration a continuous-time critically damped servo needs
when a full-speed command reverses. At ``ω·dt = 0.8`` (dt = 10 ms) the discrete servo's peak force exceeds
that estimate (by up to about 2.5× under random ±1 commands: the figures are in the documentation's MuJoCo
page), so ``force_margin = 3.0`` keeps every env command, bang-bang included, clear of the limit; only harder
demands (e.g. a slide started against a load) saturate.

Timestep: 10 ms (Reacher-v5's), 5 physics steps per 0.05 s control period. The servo bandwidth is what
bounds the timestep: the position gain is integrated explicitly, so ``ω·dt`` must stay well below 2
(``servo_lag ≥ 2·timestep`` is enforced). Against a 0.5 ms reference with the same parameters the 10 ms
model differs by a time shift of about ``0.8·dt`` (the documentation's MuJoCo page has the figures). ``build_model(timestep=0.002, params=MujocoParams(servo_lag=0.01))``
(the env's ``mujoco_options={"timestep": 0.002, "servo_lag": 0.01}``) is the stiffer, 2.5× slower
variant: lag 2 mm / 0.9°, sag 0.2 mm, stops passed by ≤ 0.25 mm. Soft stops: at the default a joint
driven into a stop at full speed passes it by up to ~1.5 mm (q2 with the carriage's weight on it) or
0.07° (q3) before the constraint pushes it back (the constraint's time constant is clamped to 2·dt).

Rendering: :class:`MujocoRenderer` makes the OpenGL context only when it is constructed (importing this
module touches no GL). Headless, set ``MUJOCO_GL=egl`` (or ``osmesa``) *before* ``mujoco`` is first
imported: ``import mujoco`` picks its GL backend from that variable once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Self

import mujoco
import numpy as np

from ..arm import DEFAULT_JOINT_SPEEDS, JOINT_NAMES, N_JOINTS, PAPER_ARM, REVOLUTE, ArmSpec
from ..plants import MODEL_PLANT_FIELDS, PLANT_FIELDS, check_plant_field

__all__ = [
    "DEFAULT_JOINT_SPEEDS",
    "DEFAULT_PARAMS",
    "GravitySag",
    "MujocoBackend",
    "MujocoBatch",
    "MujocoMixture",
    "MujocoParams",
    "MujocoPool",
    "MujocoRenderer",
    "RenderingUnavailableError",
    "build_model",
    "build_spec",
]

DEFAULT_TIMESTEP = 0.01  # s
DEFAULT_CONTROL_PERIOD = 0.05  # s

#: Internal unit -> MuJoCo unit, per joint (rad -> rad, mm -> m).
_TO_SI = np.array([1.0 if rev else 1e-3 for rev in REVOLUTE])
#: MuJoCo unit -> internal unit, per joint.
_FROM_SI = np.array([1.0 if rev else 1e3 for rev in REVOLUTE])
_BODY_NAMES = ("turret", "carriage", "arm", "rod")
TIP_SITE = "tip"

_RGBA = {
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
        servo_lag: τ, s: the ramp lag ``(kv + b)/kp`` of every servo; sets the gains (module docstring).
            Must be at least twice the physics timestep.
        force_margin: Factor on the continuous-time force estimate of a full-speed reversal, giving
            ``forcerange`` (the discrete servo needs up to ~2.5x the estimate: module docstring).
        width_fraction: Cosmetic: thickness of the parts relative to the arm's overall size
            ``d1 + d4 + (q2 range) + (q4 range)`` (only looks, and the inertias through the shapes).
        plant_mass_scale: Factor on every part's mass (and so its inertia) applied *after* the servos are tuned
            and :class:`GravitySag` is fitted: a plant heavier or lighter than the design its controller knows,
            for robustness tests (``mujoco_options={"plant_mass_scale": 1.5}``). 1 = the design.
        payload_mass: A point mass at the tip, kg (a sphere on the tip site), added after the tuning like
            ``plant_mass_scale``: a tool or a part the design did not carry. 0 = none.
        plant_damping_scale: Factor on every joint's viscous damping, after the tuning. 1 = the design.
        plant_frictionloss: Dry (Coulomb) friction of every joint as a fraction of its servo's force limit, after
            the tuning (MuJoCo's ``frictionloss``). 0 = none (the design has none).
        plant_lag_scale: The servos' actual lag over the lag ``servo_lag`` their gains were tuned for: the gains
            become ``kp / s²`` and ``(kv + b) / s − b`` (the same critically damped servo, ``s`` times slower), and
            the static sag grows by ``s²`` while the controller's :class:`GravitySag` stays the design's. 1 = the design.
            The lag it gives, ``servo_lag · s``, obeys ``servo_lag``'s rule (at least twice the timestep).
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


DEFAULT_PARAMS = MujocoParams()


# ============================================================================================== model
def _check_buildable(arm: ArmSpec, timestep: float, speeds: np.ndarray) -> None:
    """Raise ValueError, naming the value and the allowed range, for what the builder cannot realise."""
    if not isinstance(arm, ArmSpec):
        raise TypeError(f"arm must be an ArmSpec, got {type(arm).__name__}")
    if not (math.isfinite(timestep) and 0 < timestep <= 0.1):
        raise ValueError(f"timestep = {timestep!r} s must be finite and in (0, 0.1] s")
    if speeds.shape != (N_JOINTS,) or not np.all(np.isfinite(speeds) & (speeds > 0)):
        raise ValueError(f"joint_speeds = {speeds.tolist()!r} must be 4 finite values > 0 (rad/s, mm/s, rad/s, mm/s)")
    near = arm.d4 + arm.lower[3]
    if not near > 0:
        raise ValueError(
            f"d4 + q4_min = {arm.d4:g} + {arm.lower[3]:g} = {near:g} mm must be > 0: the telescoping rod's tip "
            "cannot retract into the q3 pivot (allowed: d4 > -q4_min)"
        )


def _grid(arm: ArmSpec) -> np.ndarray:
    """Configurations (n, 4), internal units, that bracket the joint-space inertia and the gravity load."""
    lo3, hi3 = (arm.lower[2], arm.upper[2]) if not arm.continuous[2] else (-math.pi, math.pi)
    q3 = np.concatenate([np.linspace(lo3, hi3, 13), [v for v in (0.0, math.pi / 2, -math.pi / 2, math.pi)
                                                     if lo3 <= v <= hi3]])
    q4 = np.array([arm.lower[3], arm.upper[3]])
    g3, g4 = np.meshgrid(q3, q4, indexing="ij")
    q = np.zeros((g3.size, N_JOINTS))
    q[:, 0] = arm.lower[0]
    q[:, 1] = arm.lower[1]
    q[:, 2] = g3.ravel()
    q[:, 3] = g4.ravel()
    return q


def build_spec(
    arm: ArmSpec = PAPER_ARM,
    *,
    timestep: float = DEFAULT_TIMESTEP,
    joint_speeds: Sequence[float] = DEFAULT_JOINT_SPEEDS,
    params: MujocoParams = DEFAULT_PARAMS,
    payload_geom: bool = False,
) -> mujoco.MjSpec:
    """The arm as an ``mujoco.MjSpec`` (bodies, joints, geoms, ``tip`` site, servos with tuned gains).

    Args:
        arm: Link lengths and joint limits (internal units: rad, mm).
        timestep: Physics step, s.
        joint_speeds: Full-action speeds [rad/s, mm/s, rad/s, mm/s]: the servos' velocity-command range,
            and (with the inertias) their force limits.
        params: Masses, armature, damping, servo lag, and how the plant departs from that design
            (:class:`MujocoParams`).
        payload_geom: Give the rod its payload geom even when ``params.payload_mass`` is 0, so that models of plants
            with and without a payload have the same sizes (``mujoco.batch`` runs such models side by side).

    Returns:
        A spec whose ``compile()`` gives the model of :func:`build_model` (the spec compiles once inside,
        to measure the inertias the gains are tuned to).

    Raises:
        ValueError: for a spec the builder cannot realise (``d4 + q4_min ≤ 0``), a bad timestep or bad
            joint speeds, each naming the value and the allowed range.
    """
    speeds = np.asarray(joint_speeds, dtype=np.float64)
    _check_buildable(arm, timestep, speeds)
    if params.servo_lag < 2.0 * timestep:
        raise ValueError(f"servo_lag = {params.servo_lag!r} s must be >= 2 x timestep = {2.0 * timestep!r} s: the "
                         "servo's position gain is integrated explicitly and loses accuracy, then stability, beyond that")
    lag = params.servo_lag * params.plant_lag_scale  # the plant's servos: the same rule holds for what they really do
    if lag < 2.0 * timestep:
        raise ValueError(f"plant_lag_scale = {params.plant_lag_scale!r} makes the servos' lag servo_lag x plant_lag_scale "
                         f"= {lag:.4g} s, which must be >= 2 x timestep = {2.0 * timestep:.4g} s (plant_lag_scale >= "
                         f"{2.0 * timestep / params.servo_lag:.4g} at servo_lag {params.servo_lag!r} s): the servo's "
                         "position gain is integrated explicitly and loses accuracy, then stability, beyond that")
    si_speeds = speeds * _TO_SI
    lo_si = np.asarray(arm.lower) * _TO_SI
    hi_si = np.asarray(arm.upper) * _TO_SI
    d1, d4 = arm.d1 * 1e-3, arm.d4 * 1e-3
    reach = (arm.d4 + arm.upper[3]) * 1e-3  # largest tip distance from the pivot
    near = (arm.d4 + arm.lower[3]) * 1e-3  # smallest tip distance from the pivot (> 0, checked)
    stroke = hi_si[3] - lo_si[3]
    size = (arm.d1 + arm.d4 + (arm.upper[1] - arm.lower[1]) + (arm.upper[3] - arm.lower[3])) * 1e-3
    w = params.width_fraction * size
    z_pivot_lo, z_pivot_hi = d1 + lo_si[1], d1 + hi_si[1]
    z_floor = min(0.0, z_pivot_lo - reach) - w
    z_top = max(0.0, z_pivot_hi) + 1.5 * w

    spec = mujoco.MjSpec()
    spec.modelname = "sph4_arm"
    spec.compiler.degree = False  # every angle below is in radians
    spec.compiler.autolimits = True
    spec.option.timestep = timestep
    spec.option.gravity = [0.0, 0.0, -9.81]
    # implicitfast integrates the servos' kv (and joint damping) implicitly: stable at these stiff gains.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Every geom is visual (contype = conaffinity = 0): skipping collision detection saves ~20 % per step.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 1280
    spec.stat.center = [0.0, 0.0, 0.5 * (z_pivot_lo + z_pivot_hi)]
    spec.stat.extent = 0.5 * (z_pivot_hi - z_pivot_lo) + reach

    def visual(body, **kw):
        """A geom that never collides (contype = conaffinity = 0)."""
        return body.add_geom(contype=0, conaffinity=0, **kw)

    def massless(body, **kw):
        return visual(body, mass=0.0, **kw)

    cyl, box = mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_BOX
    world = spec.worldbody
    world.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[0.0, 0.0, z_top + size],
                    dir=[0.3, 0.2, -1.0], diffuse=[0.6, 0.6, 0.6], castshadow=False)
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.96, 0.96, 0.94], rgb2=[0.72, 0.78, 0.86], width=64, height=384)
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.88, 0.88, 0.86], rgb2=[0.80, 0.80, 0.78], width=64, height=64)
    floor_mat = spec.add_material(name="floor", texrepeat=[4.0, 4.0])
    floor_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    visual(world, name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0.0, 0.0, z_floor],
           size=[reach + 2 * w, reach + 2 * w, 0.05], material="floor")
    visual(world, name="pedestal", type=cyl, fromto=[0.0, 0.0, z_floor, 0.0, 0.0, 0.0], size=[1.2 * w, 0, 0],
           rgba=_RGBA["pedestal"])

    def joint(body, i: int, axis):
        kind = mujoco.mjtJoint.mjJNT_HINGE if REVOLUTE[i] else mujoco.mjtJoint.mjJNT_SLIDE
        j = body.add_joint(name=JOINT_NAMES[i], type=kind, axis=list(axis),
                           damping=params.revolute_damping if REVOLUTE[i] else params.prismatic_damping,
                           armature=params.revolute_armature if REVOLUTE[i] else params.prismatic_armature)
        if arm.continuous[i]:
            j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        else:
            j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            j.range = [lo_si[i], hi_si[i]]
        return j

    # q1: turret (base disc, massless, and the column, which carries the turret's mass)
    turret = world.add_body(name="turret")
    joint(turret, 0, (0.0, 0.0, 1.0))
    massless(turret, name="base", type=cyl, fromto=[0.0, 0.0, 0.0, 0.0, 0.0, 0.4 * w], size=[2.5 * w, 0, 0],
             rgba=_RGBA["turret"])
    visual(turret, name="column", type=cyl, fromto=[0.0, 0.0, min(0.0, z_pivot_lo - w), 0.0, 0.0, z_top],
           size=[0.45 * w, 0, 0], mass=params.turret_mass, rgba=_RGBA["turret"])

    # q2: carriage, its origin on the z-axis at height d1 (+ q2): the q3 pivot
    carriage = turret.add_body(name="carriage", pos=[0.0, 0.0, d1])
    joint(carriage, 1, (0.0, 0.0, 1.0))
    visual(carriage, name="carriage", type=box, size=[0.9 * w, 0.9 * w, 1.1 * w], mass=params.carriage_mass,
           rgba=_RGBA["carriage"])

    # q3: elevation about -y, so a positive q3 turns +x (the arm) towards +z
    sleeve = carriage.add_body(name="arm")
    joint(sleeve, 2, (0.0, -1.0, 0.0))
    visual(sleeve, name="sleeve", type=cyl, fromto=[-3.0 * w, 0.0, 0.0, near, 0.0, 0.0], size=[0.38 * w, 0, 0],
           mass=params.arm_mass, rgba=_RGBA["arm"])

    # q4: rod along the arm, its tip at d4 (+ q4) from the pivot
    rod = sleeve.add_body(name="rod")
    joint(rod, 3, (1.0, 0.0, 0.0))
    visual(rod, name="rod", type=cyl, fromto=[d4 - stroke, 0.0, 0.0, d4, 0.0, 0.0], size=[0.22 * w, 0, 0],
           mass=params.rod_mass, rgba=_RGBA["rod"])
    rod.add_site(name=TIP_SITE, type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[d4, 0.0, 0.0], size=[0.32 * w, 0, 0],
                 rgba=_RGBA["tip"])

    # --- tune the servos to the compiled inertias (module docstring, "Gains")
    model = spec.compile()
    inertia, load = _inertia_and_load(model, arm)
    tau = params.servo_lag
    damping = np.array([params.revolute_damping if rev else params.prismatic_damping for rev in REVOLUTE])
    kp = 4.0 * inertia / tau**2
    kv = tau * kp - damping
    if np.any(kv < 0):
        j = int(np.argmax(kv < 0))
        raise ValueError(f"servo_lag = {tau!r} s is too long for joint {JOINT_NAMES[j]}'s damping {damping[j]!r}: "
                         f"needs servo_lag < 4 I / b = {4 * inertia[j] / damping[j]:.4g} s")
    omega = 2.0 / tau
    force = params.force_margin * (load + inertia * 2.0 * si_speeds * omega / math.e)
    for i in range(N_JOINTS):
        act = spec.add_actuator(name=f"servo_{JOINT_NAMES[i]}", target=JOINT_NAMES[i],
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_intvelocity(kp=float(kp[i]), kv=float(kv[i]))
        act.actearly = True
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-si_speeds[i], si_speeds[i]]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-force[i], force[i]]
        if arm.continuous[i]:
            act.actlimited = mujoco.mjtLimited.mjLIMITED_FALSE  # unwrapped target
        else:
            act.actlimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.actrange = [lo_si[i], hi_si[i]]
    _depart_from_design(spec, params, kp, kv, damping, force, rod, d4, w, payload_geom)
    return spec


def _depart_from_design(spec: mujoco.MjSpec, params: MujocoParams, kp: np.ndarray, kv: np.ndarray,
                        damping: np.ndarray, force: np.ndarray, rod, d4: float, w: float, payload_geom: bool) -> None:
    """The plant fields of ``params``, applied to the spec after the servos are tuned to the design: the plant
    departs from what its controller (the gains, :class:`GravitySag`) was made for."""
    if params.plant_mass_scale != 1.0:
        for geom in spec.geoms:
            geom.mass *= params.plant_mass_scale
    if params.payload_mass > 0 or payload_geom:  # a point-like mass on the tip site
        rod.add_geom(name="payload", type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[d4, 0.0, 0.0], size=[0.5 * w, 0, 0],
                     mass=params.payload_mass, contype=0, conaffinity=0, rgba=_RGBA["payload"])
    if params.plant_damping_scale != 1.0 or params.plant_frictionloss > 0:
        for i, name in enumerate(JOINT_NAMES):
            j = spec.joint(name)
            j.damping = np.asarray(j.damping) * params.plant_damping_scale  # MuJoCo 4: a polynomial, scaled whole
            j.frictionloss = float(params.plant_frictionloss * force[i])
    if params.plant_lag_scale != 1.0:
        s = params.plant_lag_scale
        kv_plant = (kv + damping) / s - damping
        if np.any(kv_plant < 0):
            j = int(np.argmax(kv_plant < 0))
            raise ValueError(f"plant_lag_scale = {s!r} is too slow for joint {JOINT_NAMES[j]}'s damping: its servo would "
                             f"need a negative velocity gain (at most {(kv[j] + damping[j]) / damping[j]:.4g})")
        for i, name in enumerate(JOINT_NAMES):
            spec.actuator(f"servo_{name}").set_to_intvelocity(kp=float(kp[i] / s**2), kv=float(kv_plant[i]))


def _inertia_and_load(model: mujoco.MjModel, arm: ArmSpec) -> tuple[np.ndarray, np.ndarray]:
    """Largest diagonal of the mass matrix (incl. armature) and largest |gravity load| per joint, SI units."""
    data = mujoco.MjData(model)
    qm = np.zeros((model.nv, model.nv))
    inertia = np.zeros(N_JOINTS)
    load = np.zeros(N_JOINTS)
    for q in _grid(arm):
        data.qpos[:] = q * _TO_SI
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, qm)
        inertia = np.maximum(inertia, np.diag(qm))
        load = np.maximum(load, np.abs(data.qfrc_bias))  # = gravity at zero velocity
    return inertia, load


class GravitySag:
    """The static gravity sag of every servo at a configuration: ``qfrc_bias(q, q̇ = 0) / kp``, internal units.

    At rest a servo holds its joint where ``kp (target − q) = gravity load``, so the joint settles
    ``load / kp`` below (or beside) its target: 1.45 mm on q2, configuration-dependent on q3 and q4. The loads
    of this arm are exactly ``C · [1, cos q3, sin q3, q4 cos q3, q4 sin q3]`` (q1 turns about the vertical and
    q2 slides along it, so neither changes them; every centre of mass sits at a fixed point of the elevation
    frame, the rod's shifted by q4). ``C`` is fitted once to MuJoCo's own ``qfrc_bias`` at 64 random configurations
    and checked at 32 more, so a model whose loads leave that basis fails here instead of compensating wrongly.
    It is the servo's sag: a joint resting on a mechanical stop has part of its load carried by the stop.

    Args:
        model: A model compiled by :func:`build_model`.
        arm: Its arm (the joint ranges to fit over).

    Raises:
        RuntimeError: if the loads are not in the basis (fit error above 1e-9 of the largest load).
    """

    def __init__(self, model: mujoco.MjModel, arm: ArmSpec):
        data = mujoco.MjData(model)
        rng = np.random.default_rng(0)
        lo = np.where(arm.continuous, -math.pi, arm.lower)
        hi = np.where(arm.continuous, math.pi, arm.upper)

        def loads(q: np.ndarray) -> np.ndarray:  # joints (k, 4) [rad, mm] -> gravity loads (k, 4) [N m, N]
            out = np.empty_like(q)
            for k, qk in enumerate(q):
                data.qpos[:] = qk * _TO_SI
                data.qvel[:] = 0.0
                mujoco.mj_forward(model, data)
                out[k] = data.qfrc_bias[:N_JOINTS]
            return out

        fit_q = rng.uniform(lo, hi, size=(64, N_JOINTS))
        probe_q = rng.uniform(lo, hi, size=(32, N_JOINTS))
        fit_loads = loads(fit_q)
        coef, *_ = np.linalg.lstsq(self._basis(fit_q.T).T, fit_loads, rcond=None)
        error = np.abs(self._basis(probe_q.T).T @ coef - loads(probe_q)).max()
        scale = max(np.abs(fit_loads).max(), 1e-12)
        if error > 1e-9 * scale:
            raise RuntimeError(f"the model's gravity loads leave the basis [1, cos q3, sin q3, q4 cos q3, q4 sin q3] "
                               f"by {error:.3g} (largest load {scale:.3g}): GravitySag cannot compensate this model")
        kp = model.actuator_gainprm[:N_JOINTS, 0]
        #: (4, 5): sag per basis function, internal units (rad, mm) per joint.
        self.coef = (coef / kp).T * _FROM_SI[:, None]

    @staticmethod
    def _basis(q: np.ndarray) -> np.ndarray:
        """(5, ...) basis functions of joints ``q`` (4, ...) [rad, mm, rad, mm]."""
        c, s, r = np.cos(q[2]), np.sin(q[2]), q[3]
        return np.stack([np.ones_like(c), c, s, r * c, r * s])

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """Sag (4, ...) [rad, mm, rad, mm] at joints ``q`` (4, ...): where the joint settles is target − sag."""
        return np.tensordot(self.coef, self._basis(np.asarray(q, dtype=np.float64)), axes=1)


def build_model(
    arm: ArmSpec = PAPER_ARM,
    *,
    timestep: float = DEFAULT_TIMESTEP,
    joint_speeds: Sequence[float] = DEFAULT_JOINT_SPEEDS,
    params: MujocoParams = DEFAULT_PARAMS,
    payload_geom: bool = False,
) -> mujoco.MjModel:
    """Compile the MuJoCo model of ``arm`` (see :func:`build_spec` for the arguments and errors).

    The model's joints ``q1..q4`` (qpos order = joint order; slides in metres), actuators ``servo_q1..q4``
    (intvelocity: ``ctrl`` in rad/s or m/s, ``act`` the position target) and site ``tip``.
    """
    return build_spec(arm, timestep=timestep, joint_speeds=joint_speeds, params=params,
                      payload_geom=payload_geom).compile()


# ============================================================================================== backend
class MujocoBackend:
    """Dynamic simulation of the arm: velocity commands -> servo targets -> MuJoCo physics.

    Args:
        arm: The arm (internal units rad, mm).
        control_period: Seconds per :meth:`step` (one env step).
        joint_speeds: Full-action speeds [q1 rad/s, q2 mm/s, q3 rad/s, q4 mm/s].
        timestep: Physics step, s. ``frame_skip = round(control_period / timestep)`` physics steps make one
            :meth:`step`; ``control_period`` must be that multiple of ``timestep`` within 1e-9 s.
        params: Physical parameters (:class:`MujocoParams`).

    Attributes:
        model, data: The ``mujoco.MjModel`` and ``mujoco.MjData`` (for rendering; read, do not keep views).
        frame_skip: Physics steps per :meth:`step`.

    Raises:
        ValueError: on a control period that is not a positive multiple of the timestep, and on the
            errors of :func:`build_spec`.

    All state accessors return new arrays in internal units; the same :meth:`reset` and actions give
    bit-identical states (MuJoCo is deterministic on one thread).
    """

    name = "mujoco"

    def __init__(
        self,
        arm: ArmSpec = PAPER_ARM,
        control_period: float = DEFAULT_CONTROL_PERIOD,
        joint_speeds: Sequence[float] = DEFAULT_JOINT_SPEEDS,
        timestep: float = DEFAULT_TIMESTEP,
        *,
        params: MujocoParams = DEFAULT_PARAMS,
        payload_geom: bool = False,
    ):
        if not (math.isfinite(control_period) and control_period > 0):
            raise ValueError(f"control_period = {control_period!r} s must be finite and > 0")
        if not (math.isfinite(timestep) and timestep > 0):
            raise ValueError(f"timestep = {timestep!r} s must be finite and > 0")
        frame_skip = round(control_period / timestep)
        if frame_skip < 1 or abs(frame_skip * timestep - control_period) > 1e-9:
            raise ValueError(
                f"control_period = {control_period!r} s must be a whole multiple (>= 1) of timestep = {timestep!r} s "
                f"within 1e-9 s (nearest: {max(frame_skip, 1)} x {timestep!r} s = {max(frame_skip, 1) * timestep!r} s)"
            )
        self.arm = arm
        self.control_period = float(control_period)
        self.timestep = float(timestep)
        self.frame_skip = int(frame_skip)
        self.joint_speeds = np.array(joint_speeds, dtype=np.float64)
        self.params = params
        self.model = build_model(arm, timestep=timestep, joint_speeds=self.joint_speeds, params=params,
                                 payload_geom=payload_geom)
        self.data = mujoco.MjData(self.model)
        self._ctrl_scale = self.joint_speeds * _TO_SI  # action -> ctrl (rad/s, m/s)
        self._ctrl_scale_list = self._ctrl_scale.tolist()
        self._from_si_list = _FROM_SI.tolist()
        self._site = self.model.site(TIP_SITE).id
        self._lo = np.asarray(arm.lower)
        self._hi = np.asarray(arm.upper)
        self._limited = arm.limited_mask
        self._wrap = [i for i in range(N_JOINTS) if arm.continuous[i]]
        self._badqacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        #: The servos' static gravity sag (:class:`GravitySag`) of the design (what a controller knows, not the
        #: plant: :meth:`MujocoParams.design`).
        design = self.model if params.model_is_design else build_model(
            arm, timestep=timestep, joint_speeds=self.joint_speeds, params=params.design())
        self.gravity_sag = GravitySag(design, arm)
        #: The plant's own sag (an oracle's knowledge: :meth:`plant_settled_joints`).
        self.plant_sag = self.gravity_sag if params.model_is_design else GravitySag(self.model, arm)
        self.reset(np.clip(np.zeros(N_JOINTS), self._lo, self._hi))

    @classmethod
    def from_options(cls, arm: ArmSpec, control_period: float, joint_speeds: Sequence[float],
                     options: dict | None = None, *, payload_geom: bool = False) -> MujocoBackend:
        """The backend of an env's ``mujoco_options``: ``timestep`` (s) and fields of :class:`MujocoParams`
        (``payload_geom``: as :func:`build_spec`'s).

        Raises:
            ValueError: on an unknown option (listing the valid ones) and on the errors of the constructor.
        """
        options = dict(options or {})
        timestep = options.pop("timestep", DEFAULT_TIMESTEP)
        valid = ["timestep", *MujocoParams.__dataclass_fields__]
        unknown = sorted(set(options) - set(valid))
        if unknown:
            raise ValueError(f"unknown mujoco_options {unknown}; valid: {valid}")
        return cls(arm, control_period=control_period, joint_speeds=tuple(joint_speeds), timestep=float(timestep),
                   params=MujocoParams(**options), payload_geom=payload_geom)

    # ------------------------------------------------------------------ commands
    def reset(self, q) -> None:
        """Put the arm at rest at ``q`` (4,) [rad, mm, rad, mm], with the servo targets at ``q``.

        The MjData is reset first (time, warm starts), so a reset followed by the same actions reproduces a
        run bit for bit. q1 is taken as given (unwrapped); a limited joint must lie in its range (round-off
        up to ``arm.LIMIT_TOLERANCE`` is clipped to the limit).

        Raises:
            ValueError: if ``q`` is not 4 finite values or a limited joint is out of range (naming it).
        """
        q = self.arm.validate_joints(np.asarray(q, dtype=np.float64).reshape(-1), name="q")
        if q.shape != (N_JOINTS,):
            raise ValueError(f"q must have shape ({N_JOINTS},), got {q.shape}")
        q = np.where(self._limited, np.clip(q, self._lo, self._hi), q)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q * _TO_SI
        d.act[:] = d.qpos
        mujoco.mj_forward(m, d)

    def step(self, action) -> None:
        """Advance one control period under the velocity command ``action`` (4,), fractions of ``joint_speeds``.

        The servo targets move by ``action · joint_speeds · control_period`` (linearly over the period;
        limited joints' targets stop at the limits; q1's is unwrapped), then ``frame_skip`` physics steps
        run. Actions are expected in [-1, 1] (the env clips); larger ones are clamped by the actuators'
        ``ctrlrange``.

        Raises:
            ValueError: if ``action`` is not 4 finite values (the state is then untouched).
            RuntimeError: if MuJoCo reports a diverged simulation (bad accelerations).
        """
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (N_JOINTS,) or not np.isfinite(a).all():
            raise ValueError(f"action must be {N_JOINTS} finite values in [-1, 1], got {action!r}")
        self.advance(a.tolist())

    def advance(self, action: list[float]) -> tuple[list[float], tuple[float, float, float]]:
        """:meth:`step` for a caller that has already checked the action (the env's per-step call).

        Args:
            action: 4 finite plain floats, fractions of ``joint_speeds`` (not checked here).

        Returns:
            ``(q, tip)``: the joints after the step as a list [rad, mm, rad, mm] (q1 wrapped, as
            :meth:`joints`) and the tip as a tuple (mm, as :meth:`tip`), plain floats — new objects.

        Raises:
            RuntimeError: if MuJoCo reports a diverged simulation (bad accelerations).
        """
        # Plain floats in and out: each numpy call on a 4-vector costs ~0.5-2 µs, a third of the
        # non-physics cost of an env step (scripts/bench.py --only mujoco).
        m, d = self.model, self.data
        d.ctrl[:] = [a * c for a, c in zip(action, self._ctrl_scale_list)]
        mujoco.mj_step(m, d, self.frame_skip)
        # mj_step leaves positions derived (site_xpos, xpos) one substep behind qpos: bring them to the state.
        mujoco.mj_kinematics(m, d)
        if d.warning[self._badqacc].number:
            raise RuntimeError(f"MuJoCo simulation diverged (bad qacc at t = {d.time:.4f} s); call reset()")
        q = [v * f for v, f in zip(d.qpos.tolist(), self._from_si_list)]
        for i in self._wrap:
            q[i] = self.arm.wrap_joint(i, q[i])
        x, y, z = d.site_xpos[self._site].tolist()
        return q, (x * 1e3, y * 1e3, z * 1e3)

    # ------------------------------------------------------------------ state
    def joints(self) -> np.ndarray:
        """Joint positions (4,) float64 [rad, mm, rad, mm], continuous joints (q1) wrapped into
        ``[lower, lower + 2π)`` as the analytic backend reports them; a new array."""
        return self.arm.wrap(self.raw_joints())

    def raw_joints(self) -> np.ndarray:
        """:meth:`joints` with MuJoCo's unwrapped hinge angle for q1 (compare it with :meth:`raw_targets`)."""
        return self.data.qpos[:N_JOINTS] * _FROM_SI

    def joint_velocities(self) -> np.ndarray:
        """Joint velocities (4,) float64 [rad/s, mm/s, rad/s, mm/s], a new array."""
        return self.data.qvel[:N_JOINTS] * _FROM_SI

    def targets(self) -> np.ndarray:
        """Servo position targets (4,) float64 [rad, mm, rad, mm], q1 wrapped as in :meth:`joints`; a new array."""
        return self.arm.wrap(self.raw_targets())

    def raw_targets(self) -> np.ndarray:
        """:meth:`targets` with q1 unwrapped (MuJoCo's own value)."""
        return self.data.act[:N_JOINTS] * _FROM_SI

    def settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """Where the joints come to rest if the commands stop now (4,) [rad, mm, rad, mm]: the servo targets less
        the design's static gravity sag (:class:`GravitySag`) at the joints ``q`` (default: the simulated ones;
        the env passes what its encoders read), q1 wrapped. A new array."""
        return self.targets() - self.gravity_sag(self.joints() if q is None else np.asarray(q, dtype=np.float64))

    def plant_settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """:meth:`settled_joints` with the plant's own sag instead of the design's: what only an oracle that knows
        the plant (its masses, payload and servo gains) can compute; the same as :meth:`settled_joints` on the
        design plant."""
        return self.targets() - self.plant_sag(self.joints() if q is None else np.asarray(q, dtype=np.float64))

    @property
    def encoder_noise(self) -> np.ndarray:
        """The encoders' noise std per joint (4,) [rad, mm, rad, mm] (zeros: exact)."""
        return self.params.sensor_noise

    @property
    def observation_delay(self) -> int:
        """Env steps by which the encoders' reading lags the joints (0 or 1)."""
        return self.params.observation_delay

    def tip(self) -> np.ndarray:
        """Position (3,) of the ``tip`` site in mm (world frame), a new array."""
        return self.data.site_xpos[self._site] * 1e3

    def actuator_forces(self) -> np.ndarray:
        """Servo forces (4,) after limiting, SI units [N m, N, N m, N], a new array."""
        return self.data.actuator_force[:N_JOINTS].copy()

    @property
    def time(self) -> float:
        """Simulated time since the last reset, s."""
        return float(self.data.time)

    @property
    def ctrl_scale(self) -> np.ndarray:
        """Action fraction -> actuator control, per joint (4,) [rad/s, m/s, rad/s, m/s] (a copy)."""
        return self._ctrl_scale.copy()

    def plant_state(self, k: int = 0) -> tuple[MujocoBackend, mujoco.MjData]:
        """The backend of arm ``k``'s plant (this one: ``k`` is 0) and the MjData holding its state, to read (or to
        copy the state from, ``mj_getState``): what an oracle that rolls the true plant forward needs
        (``agents.trackers.mpc``); the batch classes give the same for their sub-envs."""
        if k != 0:
            raise IndexError(f"a single backend has one arm (k = 0), not k = {k}")
        return self, self.data

    # ------------------------------------------------------------------ rendering
    def make_renderer(self) -> MujocoRenderer:
        """A :class:`MujocoRenderer` of this model (creates the OpenGL context)."""
        return MujocoRenderer(self.model)

    def draw(self, renderer: MujocoRenderer, line_start, line_end, trace) -> np.ndarray:
        """A frame of the current simulation state with the segment and the tip's trace (mm)."""
        return renderer.draw(self.data, line_start, line_end, trace)


class MujocoBatch:
    """N copies of a :class:`MujocoBackend`'s model stepped together by ``mujoco.batch.Batch`` (MuJoCo 4).

    The native vector env's MuJoCo path: one call steps every simulation (on ``nthread`` threads), and
    state goes in and out as (joint, N) arrays. Same model, same servo semantics and bit-identical physics
    as N single backends driven alike (tested).

    Args:
        backend: A :class:`MujocoBackend` whose model, frame skip and joint speeds are used (its own
            MjData is not touched).
        num_envs: N.
        nthread: Threads of the batch (0: all CPUs). About 2x faster physics on 2 cores than one thread
            (``scripts/bench.py --only mujoco``, ``mujoco_batch_speedup``).

    Raises:
        ImportError: if this MuJoCo has no ``mujoco.batch`` (before MuJoCo 4).
    """

    name = "mujoco"

    def __init__(self, backend: MujocoBackend, num_envs: int, nthread: int = 0):
        import mujoco.batch as mjbatch  # MuJoCo >= 4

        self.model = backend.model
        self.num_envs = int(num_envs)
        self.frame_skip = backend.frame_skip
        self._batch = mjbatch.Batch(self.model, self.num_envs, nthread=nthread, persistent=True)
        self._qpos = self._batch.bind("qpos")  # (N, 4) live views of the simulations' rows
        self._act = self._batch.bind("act")
        self._ctrl = self._batch.bind("ctrl")
        self.arm = backend.arm
        self._ctrl_scale = backend.ctrl_scale[:, None]  # (4, 1): action fraction -> ctrl (rad/s, m/s)
        self._lo = np.asarray(backend.arm.lower)[:, None]
        self._hi = np.asarray(backend.arm.upper)[:, None]
        self._limited = np.asarray(backend.arm.limited_mask)
        self.gravity_sag = backend.gravity_sag
        self.backends = [backend]  # the plants; sub-env k runs plants[plant_of[k]]
        self.plant_of = np.zeros(self.num_envs, dtype=np.intp)

    def reset(self, idx: np.ndarray, q: np.ndarray) -> None:
        """Put simulations ``idx`` (k,) at rest at ``q`` (4, k) [rad, mm, rad, mm], servo targets at ``q``.

        As :meth:`MujocoBackend.reset` (time, warm starts and activations cleared) but not re-validated: the
        caller gives configurations inside the limits (round-off is clipped).
        """
        idx = np.asarray(idx, dtype=np.int64)
        q = np.where(self._limited[:, None], np.clip(q, self._lo, self._hi), q)
        self._batch.reset(ids=idx, stage=mujoco.mjtStage.mjSTAGE_NONE)
        si = (q * _TO_SI[:, None]).T
        self._qpos[idx] = si
        self._act[idx] = si
        self._batch.forward(ids=idx)

    def step(self, action: np.ndarray, idx: np.ndarray | None = None) -> None:
        """One control period for simulations ``idx`` (all if None) under ``action`` (4, N) fractions of the speeds.

        Raises:
            RuntimeError: if a simulation diverged (MuJoCo's message for the first one).
        """
        self._ctrl[:] = (action * self._ctrl_scale).T
        self._batch.step(ids=idx, nstep=self.frame_skip, stage=mujoco.mjtStage.mjSTAGE_POS)
        status = self._batch.status
        if status.any():
            k = int(np.flatnonzero(status)[0])
            raise RuntimeError(f"MuJoCo simulation {k} failed: {self._batch.error(k) or 'status ' + str(status[k])}")

    def joints(self, out: np.ndarray | None = None) -> np.ndarray:
        """Joints (4, N) [rad, mm, rad, mm], q1 wrapped as :meth:`MujocoBackend.joints`: a new array, or
        written into ``out``."""
        q = self.arm.wrap_rows(self._qpos.T * _FROM_SI[:, None])
        if out is None:
            return q
        out[...] = q
        return out

    def settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """Where the joints come to rest if the commands stop now (4, N): the servo targets less the gravity sag
        at the joints ``q`` (4, N; default: read now), as :meth:`MujocoBackend.settled_joints`. A new array."""
        if q is None:
            q = self.joints()
        target = self.arm.wrap_rows(self._act.T * _FROM_SI[:, None])
        return target - self.gravity_sag(q)

    def targets(self) -> np.ndarray:
        """The servo targets (4, N) [rad, mm, rad, mm], q1 wrapped; a new array."""
        return self.arm.wrap_rows(self._act.T * _FROM_SI[:, None])

    def plant_settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """:meth:`settled_joints` with each sub-env's plant's own sag (an oracle's knowledge), (4, N)."""
        if q is None:
            q = self.joints()
        out = self.arm.wrap_rows(self._act.T * _FROM_SI[:, None])
        for p, backend in enumerate(self.backends):
            mine = self.plant_of == p
            if mine.any():
                out[:, mine] -= backend.plant_sag(q[:, mine])
        return out

    def encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """Each sub-env's encoder noise std (4, N) [rad, mm, rad, mm] and observation delay (N,) int."""
        noise = np.stack([b.encoder_noise for b in self.backends])[self.plant_of].T
        delay = np.array([b.observation_delay for b in self.backends], dtype=np.intp)[self.plant_of]
        return noise, delay

    def data(self, k: int) -> mujoco.MjData:
        """Simulation ``k``'s whole MjData (a copy: for rendering or inspection)."""
        return self._batch.get_data(k)

    def plant_state(self, k: int) -> tuple[MujocoBackend, mujoco.MjData]:
        """Sub-env ``k``'s plant (its :class:`MujocoBackend`: model, frame skip, control scale) and a copy of its
        MjData, as :meth:`MujocoBackend.plant_state`."""
        return self.backends[int(self.plant_of[k])], self.data(k)

    #: The MjData state fields a step depends on (the rest is derived from them).
    STATE_FIELDS = ("time", "qpos", "qvel", "act", "qacc_warmstart", "ctrl")

    def get_state(self) -> dict[str, np.ndarray]:
        """Copies of every simulation's state, ``{field: (N, ...)}`` (:attr:`STATE_FIELDS`)."""
        return {name: np.array(self._batch.bind(name)) for name in self.STATE_FIELDS}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`get_state`; the derived quantities are recomputed (``mj_forward``)."""
        for name in self.STATE_FIELDS:
            self._batch.bind(name)[:] = state[name]
        self._batch.forward()


class MujocoMixture:
    """Sub-envs spread over several plants (domain randomisation): sub-env ``k`` simulates plant ``k mod P``.

    Each plant is a :class:`MujocoBatch` of its own model (``mujoco.batch.Batch`` steps one model); this class
    routes the batch interface — ``reset``, ``step``, ``joints``, ``settled_joints``, ``get_state`` /
    ``set_state``, ``data`` — to them by sub-env index, so the vector env above sees one batch. Interleaving
    (rather than blocks) keeps the plants mixed in any prefix of the sub-envs.

    Args:
        backends: One :class:`MujocoBackend` per plant (same arm, control period and joint speeds).
        num_envs: N ≥ P.
        nthread: As :class:`MujocoBatch`, for each plant's batch.
    """

    name = "mujoco"

    def __init__(self, backends: Sequence[MujocoBackend], num_envs: int, nthread: int = 0):
        plants = len(backends)
        if plants < 1 or num_envs < plants:
            raise ValueError(f"num_envs = {num_envs} must be >= the number of plants ({plants}) and there must be one")
        self.num_envs = int(num_envs)
        #: Sub-env indices of each plant, (n_p,) each.
        self.members = [np.arange(p, self.num_envs, plants) for p in range(plants)]
        self.parts = [MujocoBatch(b, len(m), nthread=nthread) for b, m in zip(backends, self.members)]
        self._plant = np.arange(self.num_envs) % plants  # sub-env -> plant
        self._local = np.arange(self.num_envs) // plants  # sub-env -> its row in the plant's batch

    def _split(self, idx: np.ndarray | None):
        """Per plant: (its batch, the plant's members among ``idx``, their local rows); all if ``idx`` is None."""
        if idx is None:
            for part, members in zip(self.parts, self.members):
                yield part, members, None
            return
        idx = np.asarray(idx, dtype=np.int64)
        for p, part in enumerate(self.parts):
            mine = idx[self._plant[idx] == p]
            if len(mine):
                yield part, mine, self._local[mine]

    def reset(self, idx: np.ndarray, q: np.ndarray) -> None:
        """As :meth:`MujocoBatch.reset`: simulations ``idx`` (k,) at rest at ``q`` (4, k)."""
        idx = np.asarray(idx, dtype=np.int64)
        column = {int(k): j for j, k in enumerate(idx)}
        for part, mine, local in self._split(idx):
            part.reset(local, q[:, [column[int(k)] for k in mine]])

    def step(self, action: np.ndarray, idx: np.ndarray | None = None) -> None:
        """As :meth:`MujocoBatch.step`: ``action`` (4, N) for all sub-envs, simulations ``idx`` stepped."""
        for part, mine, local in self._split(idx):
            if idx is None:
                part.step(action[:, mine])
            else:
                sub = np.zeros((N_JOINTS, part.num_envs))
                sub[:, local] = action[:, mine]
                part.step(sub, local)

    def joints(self, out: np.ndarray | None = None) -> np.ndarray:
        """Joints (4, N) [rad, mm, rad, mm], as :meth:`MujocoBatch.joints`."""
        q = np.empty((N_JOINTS, self.num_envs)) if out is None else out
        for part, members in zip(self.parts, self.members):
            q[:, members] = part.joints()
        return q

    def settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """As :meth:`MujocoBatch.settled_joints`, each plant with its own (design) sag model."""
        q = self.joints() if q is None else q
        out = np.empty((N_JOINTS, self.num_envs))
        for part, members in zip(self.parts, self.members):
            out[:, members] = part.settled_joints(q[:, members])
        return out

    def targets(self) -> np.ndarray:
        """As :meth:`MujocoBatch.targets`."""
        out = np.empty((N_JOINTS, self.num_envs))
        for part, members in zip(self.parts, self.members):
            out[:, members] = part.targets()
        return out

    def plant_settled_joints(self, q: np.ndarray | None = None) -> np.ndarray:
        """As :meth:`MujocoBatch.plant_settled_joints`, each plant with its own true sag."""
        q = self.joints() if q is None else q
        out = np.empty((N_JOINTS, self.num_envs))
        for part, members in zip(self.parts, self.members):
            out[:, members] = part.plant_settled_joints(q[:, members])
        return out

    def encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`MujocoBatch.encoders`."""
        noise, delay = np.zeros((N_JOINTS, self.num_envs)), np.zeros(self.num_envs, dtype=np.intp)
        for part, members in zip(self.parts, self.members):
            noise[:, members], delay[members] = part.encoders()
        return noise, delay

    def data(self, k: int) -> mujoco.MjData:
        """Sub-env ``k``'s MjData (a copy)."""
        return self.parts[int(self._plant[k])].data(int(self._local[k]))

    def plant_state(self, k: int) -> tuple[MujocoBackend, mujoco.MjData]:
        """As :meth:`MujocoBatch.plant_state`."""
        return self.parts[int(self._plant[k])].plant_state(int(self._local[k]))

    def get_state(self) -> dict[str, dict[str, np.ndarray]]:
        """``{"plant<p>": that plant's MujocoBatch.get_state()}``."""
        return {f"plant{p}": part.get_state() for p, part in enumerate(self.parts)}

    def set_state(self, state: dict[str, dict[str, np.ndarray]]) -> None:
        """Restore :meth:`get_state`."""
        for p, part in enumerate(self.parts):
            part.set_state(state[f"plant{p}"])


class MujocoPool(MujocoBatch):
    """N simulations over a pool of plants, each sub-env on the plant it drew at its episode's start.

    The plants' models come from one spec with other parameters (:func:`build_spec`; with a payload in the pool,
    every model has the payload geom), so ``mujoco.batch`` runs them side by side (``Batch.set_models``);
    :meth:`assign` moves sub-envs to other plants (the vector env draws them from its RNG at every episode
    start). The design's sag model is shared: the pool's plants differ only in their plant fields.

    Args:
        backends: One :class:`MujocoBackend` per plant (same arm, control period, joint speeds and design).
        num_envs: N.
        nthread: As :class:`MujocoBatch`.
        plants: The plant fields each backend was built with (``mujoco_options`` keys), one dict per backend, for
            :attr:`plants`; default: each backend's plant fields off the design.
    """

    def __init__(self, backends: Sequence[MujocoBackend], num_envs: int, nthread: int = 0, *,
                 plants: Sequence[Mapping] | None = None):
        if not backends:
            raise ValueError("a plant pool needs at least one plant")
        super().__init__(backends[0], num_envs, nthread)
        self.backends = list(backends)
        if plants is None:
            plants = [{f: getattr(b.params, f) for f, v in PLANT_FIELDS.items() if getattr(b.params, f) != v}
                      for b in self.backends]
        if len(plants) != len(self.backends):
            raise ValueError(f"{len(plants)} plant dicts for {len(self.backends)} plants")
        #: The pool's plants: the plant fields of each (dicts, mujoco_options keys).
        self.pool = [dict(p) for p in plants]
        self._models = [b.model for b in self.backends]
        self._batch.set_models([self._models[0]] * self.num_envs)

    def assign(self, idx: np.ndarray, plants: np.ndarray) -> None:
        """Sub-envs ``idx`` (k,) run on pool plants ``plants`` (k,) from now on (before their reset)."""
        plants = np.asarray(plants, dtype=np.intp)
        if plants.size and (plants.min() < 0 or plants.max() >= len(self.backends)):
            raise ValueError(f"plant indices must be in [0, {len(self.backends)}), got {plants.tolist()}")
        self.plant_of[np.asarray(idx, dtype=np.intp)] = plants
        self._batch.set_models([self._models[p] for p in self.plant_of])

    @property
    def plants(self) -> list[dict]:
        """Each sub-env's plant now (N dicts of plant fields; copies)."""
        return [dict(self.pool[p]) for p in self.plant_of]

    def get_state(self) -> dict:
        return {**super().get_state(), "plant_of": self.plant_of.copy()}

    def set_state(self, state: dict) -> None:
        self.assign(np.arange(self.num_envs), state["plant_of"])
        super().set_state({k: v for k, v in state.items() if k != "plant_of"})


# ============================================================================================== rendering
class RenderingUnavailableError(RuntimeError):
    """No OpenGL context could be created for MuJoCo's renderer."""


class MujocoRenderer:
    """Offscreen frames of a model built by :func:`build_model`, plus the target segment and the tip trace.

    A free camera frames the whole workspace (a capsule of radius ``d4 + q4_max`` around the pivot's path
    on the z-axis), computed from the model's ``stat`` (set by :func:`build_spec` from the arm's reach);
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
            data: The MjData to show (its kinematics must be current, as after :meth:`MujocoBackend.step`).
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
        self._add(scene, cap, _RGBA["line"], a, b, 0.5 * w)
        self._add(scene, sphere, _RGBA["line"], a, None, 1.6 * w)
        self._add(scene, sphere, _RGBA["goal"], b, None, 1.6 * w)
        trace = np.asarray(trace_mm, dtype=np.float64).reshape(-1, 3) * 1e-3
        if len(trace) >= 2:
            room = scene.maxgeom - scene.ngeom
            if room > 0:
                idx = np.unique(np.linspace(0, len(trace) - 1, min(len(trace), room + 1)).round().astype(int))
                for p, q in zip(trace[idx[:-1]], trace[idx[1:]]):
                    if np.any(p != q):
                        self._add(scene, cap, _RGBA["trace"], p, q, 0.6 * w)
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
