"""The arm as a MuJoCo model, built in code with ``mujoco.MjSpec`` (:func:`build_spec`, :func:`build_model`).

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

Physical parameters (:class:`.MujocoParams`, all documented there) are what the kinematic spec does not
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
  turn). :meth:`.MujocoBackend.reset` starts it from the given q1; it drifts by at most
  ``joint_speed · t``, which keeps double precision far below 1e-9 rad for any episode length in use.
* A pure velocity servo would let gravity creep the slides down while the command is zero.
* ``actearly`` is on: the force uses the activation of the end of the substep (no one-step delay).

Gains (computed per spec by :func:`build_spec`, see :class:`.MujocoParams`): with ``τ = servo_lag``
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
model differs by a time shift of about ``0.8·dt`` (the documentation's MuJoCo page has the figures).
``build_model(timestep=0.002, params=MujocoParams(servo_lag=0.01))`` (the env's
``mujoco_options={"timestep": 0.002, "servo_lag": 0.01}``) is the stiffer, 2.5× slower variant: lag 2 mm /
0.9°, sag 0.2 mm, stops passed by ≤ 0.25 mm. Soft stops: at the default a joint driven into a stop at full speed
passes it by up to ~1.5 mm (q2 with the carriage's weight on it) or 0.07° (q3) before the constraint pushes it
back (the constraint's time constant is clamped to 2·dt).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from ...arm import DEFAULT_JOINT_SPEEDS, JOINT_NAMES, N_JOINTS, PAPER_ARM, REVOLUTE, ArmSpec
from .params import DEFAULT_PARAMS, DEFAULT_TIMESTEP, RGBA, TIP_SITE, TO_SI, MujocoParams

__all__ = ["build_model", "build_spec"]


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
            (:class:`.MujocoParams`).
        payload_geom: Give the rod its payload geom even when ``params.payload_mass`` is 0, so that models of plants
            with and without a payload have the same sizes (``mujoco.batch`` runs such models side by side).

    Returns:
        A spec whose ``compile()`` gives the model of :func:`build_model` (the spec compiles once inside,
        to measure the inertias the gains are tuned to).

    Raises:
        TypeError: if ``arm`` is not an :class:`~sph4_env.arm.ArmSpec`.
        ValueError: for a spec the builder cannot realise (``d4 + q4_min ≤ 0``), a bad timestep or bad
            joint speeds, a servo lag (the design's or the plant's) under twice the timestep or too long for the
            joints' damping, each naming the value and the allowed range.
    """
    speeds = np.asarray(joint_speeds, dtype=np.float64)
    _check_buildable(arm, timestep, speeds, params)
    layout = _Layout.of(arm, params.width_fraction)
    si_speeds = speeds * TO_SI
    spec = _new_spec(timestep, layout)
    _add_scene(spec, layout)
    rod = _add_links(spec, arm, params, layout)
    gains = _tune_servos(spec.compile(), arm, params, si_speeds)
    _add_servos(spec, arm, gains, si_speeds, layout)
    _depart_from_design(spec, params, gains, rod, layout, payload_geom)
    return spec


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


def _check_buildable(arm: ArmSpec, timestep: float, speeds: np.ndarray, params: MujocoParams) -> None:
    """Raise ValueError, naming the value and the allowed range, for what the builder cannot realise: the arm, the
    timestep (s), the joint speeds (4,) [rad/s, mm/s, rad/s, mm/s] and the servo lags of the design and the plant."""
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
    if params.servo_lag < 2.0 * timestep:
        raise ValueError(f"servo_lag = {params.servo_lag!r} s must be >= 2 x timestep = {2.0 * timestep!r} s: the "
                         "servo's position gain is integrated explicitly and loses accuracy, then stability, beyond "
                         "that")
    lag = params.servo_lag * params.plant_lag_scale  # the plant's servos: the same rule holds for what they really do
    if lag < 2.0 * timestep:
        raise ValueError(f"plant_lag_scale = {params.plant_lag_scale!r} makes the servos' lag servo_lag x "
                         f"plant_lag_scale = {lag:.4g} s, which must be >= 2 x timestep = {2.0 * timestep:.4g} s "
                         f"(plant_lag_scale >= {2.0 * timestep / params.servo_lag:.4g} at servo_lag "
                         f"{params.servo_lag!r} s): the servo's position gain is integrated explicitly and loses "
                         "accuracy, then stability, beyond that")


@dataclass(frozen=True)
class _Layout:
    """Where the parts go, SI (m): the joint limits and the sizes and heights that follow from the arm."""

    lo: np.ndarray  #: lower joint limits (4,) [rad, m, rad, m]
    hi: np.ndarray  #: upper joint limits (4,)
    d1: float  #: height of the q3 pivot at q2 = 0
    d4: float  #: the tip's distance from the pivot at q4 = 0
    reach: float  #: the largest tip distance from the pivot
    near: float  #: the smallest tip distance from the pivot (> 0, checked)
    stroke: float  #: the q4 stroke
    size: float  #: the arm's overall size ``d1 + d4 + (q2 range) + (q4 range)``
    w: float  #: the parts' thickness (``width_fraction · size``)
    z_pivot_lo: float  #: the pivot's lowest height
    z_pivot_hi: float  #: the pivot's highest height
    z_floor: float  #: the floor's height, below the lowest tip position
    z_top: float  #: the column's top

    @classmethod
    def of(cls, arm: ArmSpec, width_fraction: float) -> _Layout:
        """The layout of ``arm`` (internal units) with parts ``width_fraction`` of its size thick."""
        lo, hi = np.asarray(arm.lower) * TO_SI, np.asarray(arm.upper) * TO_SI
        reach = (arm.d4 + arm.upper[3]) * 1e-3
        size = (arm.d1 + arm.d4 + (arm.upper[1] - arm.lower[1]) + (arm.upper[3] - arm.lower[3])) * 1e-3
        w = width_fraction * size
        d1 = arm.d1 * 1e-3
        z_pivot_lo, z_pivot_hi = d1 + lo[1], d1 + hi[1]
        return cls(lo=lo, hi=hi, d1=d1, d4=arm.d4 * 1e-3, reach=reach, near=(arm.d4 + arm.lower[3]) * 1e-3,
                   stroke=hi[3] - lo[3], size=size, w=w, z_pivot_lo=z_pivot_lo, z_pivot_hi=z_pivot_hi,
                   z_floor=min(0.0, z_pivot_lo - reach) - w, z_top=max(0.0, z_pivot_hi) + 1.5 * w)


def _new_spec(timestep: float, layout: _Layout) -> mujoco.MjSpec:
    """An empty spec with the model's compiler settings, physics options (``timestep`` s), offscreen buffer and
    statistics (the framing :class:`.MujocoRenderer` starts from)."""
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
    spec.stat.center = [0.0, 0.0, 0.5 * (layout.z_pivot_lo + layout.z_pivot_hi)]
    spec.stat.extent = 0.5 * (layout.z_pivot_hi - layout.z_pivot_lo) + layout.reach
    return spec


def _visual(body: mujoco.MjsBody, **kw) -> mujoco.MjsGeom:
    """A geom of ``body`` that never collides (contype = conaffinity = 0)."""
    return body.add_geom(contype=0, conaffinity=0, **kw)


def _add_scene(spec: mujoco.MjSpec, layout: _Layout) -> None:
    """The world's light, sky, floor and the pedestal under the base (visual, no mass)."""
    world, w, reach, z_floor = spec.worldbody, layout.w, layout.reach, layout.z_floor
    world.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                    pos=[0.0, 0.0, layout.z_top + layout.size], dir=[0.3, 0.2, -1.0], diffuse=[0.6, 0.6, 0.6],
                    castshadow=False)
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.96, 0.96, 0.94], rgb2=[0.72, 0.78, 0.86], width=64, height=384)
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.88, 0.88, 0.86], rgb2=[0.80, 0.80, 0.78], width=64, height=64)
    floor_mat = spec.add_material(name="floor", texrepeat=[4.0, 4.0])
    floor_mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    _visual(world, name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[0.0, 0.0, z_floor],
            size=[reach + 2 * w, reach + 2 * w, 0.05], material="floor")
    _visual(world, name="pedestal", type=mujoco.mjtGeom.mjGEOM_CYLINDER, fromto=[0.0, 0.0, z_floor, 0.0, 0.0, 0.0],
            size=[1.2 * w, 0, 0], rgba=RGBA["pedestal"])


def _add_joint(body: mujoco.MjsBody, i: int, axis: tuple[float, float, float], arm: ArmSpec, params: MujocoParams,
               layout: _Layout) -> None:
    """Joint ``i`` of ``body`` along ``axis``: a hinge or a slide with the design's damping and armature, limited
    to its range unless it is continuous."""
    kind = mujoco.mjtJoint.mjJNT_HINGE if REVOLUTE[i] else mujoco.mjtJoint.mjJNT_SLIDE
    j = body.add_joint(name=JOINT_NAMES[i], type=kind, axis=list(axis),
                       damping=params.revolute_damping if REVOLUTE[i] else params.prismatic_damping,
                       armature=params.revolute_armature if REVOLUTE[i] else params.prismatic_armature)
    if arm.continuous[i]:
        j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    else:
        j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.range = [layout.lo[i], layout.hi[i]]


def _add_links(spec: mujoco.MjSpec, arm: ArmSpec, params: MujocoParams, layout: _Layout) -> mujoco.MjsBody:
    """The four moving bodies (module docstring's table), each with its joint and the one geom that carries its mass,
    and the ``tip`` site. Returns the rod's body (where a payload goes)."""
    cyl, box = mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_BOX
    w, d4 = layout.w, layout.d4
    # q1: turret (base disc, massless, and the column, which carries the turret's mass)
    turret = spec.worldbody.add_body(name="turret")
    _add_joint(turret, 0, (0.0, 0.0, 1.0), arm, params, layout)
    _visual(turret, name="base", type=cyl, fromto=[0.0, 0.0, 0.0, 0.0, 0.0, 0.4 * w], size=[2.5 * w, 0, 0], mass=0.0,
            rgba=RGBA["turret"])
    _visual(turret, name="column", type=cyl, fromto=[0.0, 0.0, min(0.0, layout.z_pivot_lo - w), 0.0, 0.0, layout.z_top],
            size=[0.45 * w, 0, 0], mass=params.turret_mass, rgba=RGBA["turret"])

    # q2: carriage, its origin on the z-axis at height d1 (+ q2): the q3 pivot
    carriage = turret.add_body(name="carriage", pos=[0.0, 0.0, layout.d1])
    _add_joint(carriage, 1, (0.0, 0.0, 1.0), arm, params, layout)
    _visual(carriage, name="carriage", type=box, size=[0.9 * w, 0.9 * w, 1.1 * w], mass=params.carriage_mass,
            rgba=RGBA["carriage"])

    # q3: elevation about -y, so a positive q3 turns +x (the arm) towards +z
    sleeve = carriage.add_body(name="arm")
    _add_joint(sleeve, 2, (0.0, -1.0, 0.0), arm, params, layout)
    _visual(sleeve, name="sleeve", type=cyl, fromto=[-3.0 * w, 0.0, 0.0, layout.near, 0.0, 0.0], size=[0.38 * w, 0, 0],
            mass=params.arm_mass, rgba=RGBA["arm"])

    # q4: rod along the arm, its tip at d4 (+ q4) from the pivot
    rod = sleeve.add_body(name="rod")
    _add_joint(rod, 3, (1.0, 0.0, 0.0), arm, params, layout)
    _visual(rod, name="rod", type=cyl, fromto=[d4 - layout.stroke, 0.0, 0.0, d4, 0.0, 0.0], size=[0.22 * w, 0, 0],
            mass=params.rod_mass, rgba=RGBA["rod"])
    rod.add_site(name=TIP_SITE, type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[d4, 0.0, 0.0], size=[0.32 * w, 0, 0],
                 rgba=RGBA["tip"])
    return rod


class _Gains(NamedTuple):
    """The servos' tuning per joint (4,), SI units (module docstring, "Gains")."""

    kp: np.ndarray  #: position gain [N m/rad, N/m]
    kv: np.ndarray  #: velocity gain [N m s/rad, N s/m]
    damping: np.ndarray  #: the design's joint damping b, the same units as kv
    force: np.ndarray  #: force limit [N m, N]


def _tune_servos(model: mujoco.MjModel, arm: ArmSpec, params: MujocoParams, si_speeds: np.ndarray) -> _Gains:
    """The gains of the design's servos from the compiled inertias and loads of ``model`` (the links without
    servos), at the joint speeds ``si_speeds`` (4,) [rad/s, m/s, rad/s, m/s]."""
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
    return _Gains(kp, kv, damping, force)


def _add_servos(spec: mujoco.MjSpec, arm: ArmSpec, gains: _Gains, si_speeds: np.ndarray, layout: _Layout) -> None:
    """One ``intvelocity`` servo per joint (module docstring, "Actuation"): the velocity command limited to
    ``±si_speeds``, the force to ``±gains.force``, the target to the joint's range unless the joint is continuous."""
    for i in range(N_JOINTS):
        act = spec.add_actuator(name=f"servo_{JOINT_NAMES[i]}", target=JOINT_NAMES[i],
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_intvelocity(kp=float(gains.kp[i]), kv=float(gains.kv[i]))
        act.actearly = True
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-si_speeds[i], si_speeds[i]]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-gains.force[i], gains.force[i]]
        if arm.continuous[i]:
            act.actlimited = mujoco.mjtLimited.mjLIMITED_FALSE  # unwrapped target
        else:
            act.actlimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.actrange = [layout.lo[i], layout.hi[i]]


def _depart_from_design(spec: mujoco.MjSpec, params: MujocoParams, gains: _Gains, rod: mujoco.MjsBody,
                        layout: _Layout, payload_geom: bool) -> None:
    """The plant fields of ``params``, applied to the spec after the servos are tuned to the design: the plant
    departs from what its controller (the gains, :class:`.GravitySag`) was made for."""
    kp, kv, damping = gains.kp, gains.kv, gains.damping
    if params.plant_mass_scale != 1.0:
        for geom in spec.geoms:
            geom.mass *= params.plant_mass_scale
    if params.payload_mass > 0 or payload_geom:  # a point-like mass on the tip site
        rod.add_geom(name="payload", type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[layout.d4, 0.0, 0.0],
                     size=[0.5 * layout.w, 0, 0], mass=params.payload_mass, contype=0, conaffinity=0,
                     rgba=RGBA["payload"])
    if params.plant_damping_scale != 1.0 or params.plant_frictionloss > 0:
        for i, name in enumerate(JOINT_NAMES):
            j = spec.joint(name)
            j.damping = np.asarray(j.damping) * params.plant_damping_scale  # MuJoCo 4: a polynomial, scaled whole
            j.frictionloss = float(params.plant_frictionloss * gains.force[i])
    if params.plant_lag_scale != 1.0:
        s = params.plant_lag_scale
        kv_plant = (kv + damping) / s - damping
        if np.any(kv_plant < 0):
            j = int(np.argmax(kv_plant < 0))
            raise ValueError(f"plant_lag_scale = {s!r} is too slow for joint {JOINT_NAMES[j]}'s damping: its servo "
                             f"would need a negative velocity gain (at most {(kv[j] + damping[j]) / damping[j]:.4g})")
        for i, name in enumerate(JOINT_NAMES):
            spec.actuator(f"servo_{name}").set_to_intvelocity(kp=float(kp[i] / s**2), kv=float(kv_plant[i]))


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


def _inertia_and_load(model: mujoco.MjModel, arm: ArmSpec) -> tuple[np.ndarray, np.ndarray]:
    """Largest diagonal of the mass matrix (incl. armature) and largest |gravity load| per joint, SI units."""
    data = mujoco.MjData(model)
    qm = np.zeros((model.nv, model.nv))
    inertia = np.zeros(N_JOINTS)
    load = np.zeros(N_JOINTS)
    for q in _grid(arm):
        data.qpos[:] = q * TO_SI
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, qm)
        inertia = np.maximum(inertia, np.diag(qm))
        load = np.maximum(load, np.abs(data.qfrc_bias))  # = gravity at zero velocity
    return inertia, load
