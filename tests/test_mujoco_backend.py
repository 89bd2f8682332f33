"""MuJoCo backend: the MjSpec model against the closed-form kinematics, the spec driving the model, joint
limits under full commands, determinism, servo tracking and gravity sag, rendering, bad input."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede the first `import mujoco`

import math

import mujoco
import numpy as np
import pytest

from sph4_env.arm import PAPER_ARM, ArmSpec
from sph4_env.backends.mujoco import (
    DEFAULT_JOINT_SPEEDS,
    DEFAULT_PARAMS,
    MujocoBackend,
    MujocoParams,
    MujocoRenderer,
    RenderingUnavailableError,
    build_model,
)
from sph4_env.kinematics import forward

TO_SI = np.array([1.0, 1e-3, 1.0, 1e-3])
OTHER_ARM = ArmSpec(
    d1=55.0,
    d4=12.0,
    lower=(-math.pi, 10.0, -math.pi / 3, 5.0),
    upper=(math.pi, 250.0, 2 * math.pi / 3, 150.0),
)
# Limit tolerances, measured with the default parameters (10 ms timestep, see test_limits_hold_*): a slide
# driven into a stop at full speed passes it by at most ~1.55 mm (q2 with the carriage's weight on it), the
# elevation by ~0.07°; the 2 ms / 10 ms-lag variant by ~0.25 mm and ~0.002°.
SLIDE_TOL_MM = 2.0
REVOLUTE_TOL = math.radians(0.1)
#: The stiffer variant the docs name (2 ms steps, 10 ms servo lag) and its tolerances (mm, rad).
FINE = {"timestep": 0.002, "params": MujocoParams(servo_lag=0.01)}
FINE_TOL = (0.5, math.radians(0.02))
VARIANTS = {"default": ({}, (SLIDE_TOL_MM, REVOLUTE_TOL)), "fine": (FINE, FINE_TOL)}


def random_joints(rng: np.random.Generator, spec: ArmSpec, n: int) -> np.ndarray:
    q = rng.uniform(spec.lower_array, spec.upper_array, (n, 4))
    q[:, 0] = rng.uniform(-4 * math.pi, 4 * math.pi, n)  # q1 is continuous: any angle
    return q


def site_positions(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    site = model.site("tip").id
    out = np.empty((len(q), 3))
    for k, qk in enumerate(q):
        data.qpos[:] = qk * TO_SI
        mujoco.mj_kinematics(model, data)
        out[k] = data.site_xpos[site] * 1e3
    return out


# ---------------------------------------------------------------------------------------------- kinematics
def test_tip_site_is_the_closed_form_forward_kinematics():
    model = build_model()
    q = random_joints(np.random.default_rng(0), PAPER_ARM, 1000)
    np.testing.assert_allclose(site_positions(model, q), forward(q), rtol=0, atol=1e-6)


def test_the_spec_drives_the_model():
    model = build_model(OTHER_ARM)
    q = random_joints(np.random.default_rng(1), OTHER_ARM, 300)
    tips = site_positions(model, q)
    np.testing.assert_allclose(tips, forward(q, spec=OTHER_ARM), rtol=0, atol=1e-6)
    assert np.abs(tips - forward(q)).max() > 10.0  # not the paper's arm
    # joints are q1..q4 in qpos order; ranges in MuJoCo units equal the spec's limits; q1 has none
    assert [model.joint(i).name for i in range(4)] == ["q1", "q2", "q3", "q4"]
    np.testing.assert_array_equal(model.jnt_qposadr, [0, 1, 2, 3])
    np.testing.assert_array_equal(model.jnt_limited, [0, 1, 1, 1])
    for i in (1, 2, 3):
        np.testing.assert_allclose(model.jnt_range[i], np.array([OTHER_ARM.lower[i], OTHER_ARM.upper[i]]) * TO_SI[i],
                                   rtol=0, atol=1e-15)
        np.testing.assert_allclose(model.actuator_actrange[i], model.jnt_range[i], rtol=0, atol=0)
    assert not model.actuator_actlimited[0]
    # other geometry, other inertias, other gains
    paper = build_model()
    assert not np.allclose(model.actuator_gainprm[:, 0], paper.actuator_gainprm[:, 0])


def test_paper_model_ranges_units_and_servos():
    model = build_model()
    np.testing.assert_allclose(model.jnt_range[1:], [[0.0, 0.4], [math.radians(-75), math.pi], [0.0, 0.4]],
                               rtol=0, atol=1e-15)
    assert model.nu == model.na == 4
    speeds = np.asarray(DEFAULT_JOINT_SPEEDS) * TO_SI
    np.testing.assert_allclose(model.actuator_ctrlrange, np.stack([-speeds, speeds], axis=1), rtol=1e-15)
    assert model.actuator_forcelimited.all() and model.actuator_ctrllimited.all()
    assert (model.actuator_forcerange[:, 1] > 0).all()
    assert (model.geom_contype == 0).all() and (model.geom_conaffinity == 0).all()  # visual geometry only
    assert model.opt.gravity[2] == pytest.approx(-9.81)
    assert model.body("carriage").mass[0] == pytest.approx(1.0)


def test_default_speeds_are_the_envs():
    from sph4_env.env import DEFAULT_JOINT_SPEEDS as ENV_SPEEDS

    assert tuple(DEFAULT_JOINT_SPEEDS) == tuple(ENV_SPEEDS)


# ---------------------------------------------------------------------------------------------- backend
def test_frame_skip_and_control_period():
    assert MujocoBackend().frame_skip == 5  # 0.05 s control period at the 10 ms timestep
    assert MujocoBackend(control_period=0.02, timestep=0.001).frame_skip == 20
    with pytest.raises(ValueError, match=r"control_period = 0.051 s must be a whole multiple .* timestep = 0.01"):
        MujocoBackend(control_period=0.051)
    with pytest.raises(ValueError, match="control_period"):
        MujocoBackend(control_period=0.001, timestep=0.002)


def test_reset_sets_joints_targets_and_tip():
    b = MujocoBackend()
    q = np.array([math.radians(100), 120.0, math.radians(110), 30.0])
    b.reset(q)
    np.testing.assert_allclose(b.joints(), q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.targets(), q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.tip(), forward(q), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(b.joint_velocities(), 0.0)
    assert b.time == 0.0


def test_state_accessors_return_copies():
    b = MujocoBackend()
    b.reset(np.array([0.5, 100.0, 0.2, 100.0]))
    q, tip, tgt = b.joints(), b.tip(), b.targets()
    for arr, field in ((q, b.data.qpos), (tip, b.data.site_xpos), (tgt, b.data.act)):
        assert arr.dtype == np.float64 and not np.shares_memory(arr, field)
    q[:] = 0.0
    tip[:] = 0.0
    assert b.joints()[1] == pytest.approx(100.0) and b.tip()[2] != 0.0


def test_advance_is_step_with_plain_floats():
    # the env's per-step call: the same physics as step(), the state as joints()/tip() give it, bit for bit
    a, b = MujocoBackend(), MujocoBackend()
    for backend in (a, b):
        backend.reset(np.array([3.0, 100.0, 0.2, 100.0]))
    for action in ([1.0, 0.5, -0.3, 1.0], [1.0, -1.0, 0.7, -0.2]):  # q1 passes 2*pi: wrapped alike
        q, tip = a.advance(action)
        b.step(np.array(action))
        assert q == b.joints().tolist() and list(tip) == b.tip().tolist()
        assert all(type(v) is float for v in (*q, *tip))
    assert a.data.qpos.tobytes() == b.data.qpos.tobytes()


def test_targets_integrate_the_velocity_commands():
    b = MujocoBackend()
    q0 = np.array([6.0, 200.0, 0.3, 200.0])
    b.reset(q0)
    a = np.array([1.0, -0.5, 0.25, 1.0])
    b.step(a)
    step = a * np.asarray(DEFAULT_JOINT_SPEEDS) * b.control_period
    np.testing.assert_allclose(b.raw_targets(), q0 + step, rtol=0, atol=1e-9)
    for _ in range(9):
        b.step(a)
    np.testing.assert_allclose(b.raw_targets(), q0 + 10 * step, rtol=0, atol=1e-9)
    # q1 target and angle are unwrapped inside; joints()/targets() report them in [lower, lower + 2π)
    assert b.raw_targets()[0] > 2 * math.pi and b.raw_joints()[0] > 2 * math.pi
    assert 0.0 <= b.joints()[0] < 2 * math.pi and 0.0 <= b.targets()[0] < 2 * math.pi
    assert b.joints()[0] == pytest.approx(b.raw_joints()[0] - 2 * math.pi, abs=1e-12)
    # the tip site is current after a step (mj_step leaves kinematics one substep behind)
    np.testing.assert_allclose(b.tip(), forward(b.joints()), rtol=0, atol=1e-9)


def test_deterministic():
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1, 1, (150, 4))
    q0 = np.array([1.0, 150.0, 0.4, 250.0])
    b1, b2 = MujocoBackend(), MujocoBackend()
    runs = []
    for b in (b1, b2, b1):  # two backends, and the first one again after a reset
        b.reset(q0)
        states = []
        for a in actions:
            b.step(a)
            states.append(np.concatenate([b.joints(), b.targets(), b.tip()]))
        runs.append(np.array(states))
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])


@pytest.mark.parametrize(
    ("q0", "action", "joint", "bound"),
    [
        # q4 against its lower stop with the arm vertical: the servo and gravity both push into it
        ((0.0, 200.0, math.pi / 2, 5.0), (0, 0, 0, -1), 3, "lower"),
        ((0.0, 200.0, 0.0, 390.0), (0, 0, 0, 1), 3, "upper"),
        ((0.0, 8.0, 0.0, 200.0), (0, -1, 0, 0), 1, "lower"),
        ((0.0, 390.0, 0.0, 200.0), (0, 1, 0, 0), 1, "upper"),
        # q3 = 180° is the arm horizontal backwards: gravity turns it past the stop
        ((0.0, 200.0, math.pi - 0.1, 300.0), (0, 0, 1, 0), 2, "upper"),
        ((0.0, 200.0, math.radians(-70.0), 300.0), (0, 0, -1, 0), 2, "lower"),
    ],
)
@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_limits_hold_while_pushing_into_them(q0, action, joint, bound, variant):
    kwargs, (slide_tol, revolute_tol) = VARIANTS[variant]
    b = MujocoBackend(**kwargs)
    b.reset(np.array(q0))
    tol = revolute_tol if joint == 2 else slide_tol
    lo, hi = PAPER_ARM.lower[joint], PAPER_ARM.upper[joint]
    worst = -math.inf
    for _ in range(60):  # 3 s at full command into the stop
        b.step(np.array(action, dtype=np.float64))
        q = b.joints()[joint]
        worst = max(worst, lo - q if bound == "lower" else q - hi)
        assert lo <= b.targets()[joint] <= hi  # the target itself never leaves the box
    assert worst <= tol
    assert b.targets()[joint] == (lo if bound == "lower" else hi)  # the target sits at the stop
    assert abs(b.joints()[joint] - b.targets()[joint]) < tol  # ... and the joint at the target


def test_limits_hold_under_bang_bang_commands():
    b = MujocoBackend()
    b.reset(np.array([1.0, 200.0, 0.5, 200.0]))
    rng = np.random.default_rng(3)
    worst = np.zeros(4)
    for _ in range(400):
        b.step(rng.choice([-1.0, 1.0], 4))
        q = b.joints()
        worst = np.maximum(worst, np.maximum(PAPER_ARM.lower_array - q, q - PAPER_ARM.upper_array))
    assert worst[1] <= SLIDE_TOL_MM and worst[3] <= SLIDE_TOL_MM and worst[2] <= REVOLUTE_TOL


def test_bang_bang_commands_stay_within_the_force_limits():
    b = MujocoBackend()
    m, d = b.model, b.data
    ctrl_scale = np.asarray(DEFAULT_JOINT_SPEEDS) * TO_SI
    rng = np.random.default_rng(5)
    worst = np.zeros(4)
    b.reset(np.array([1.0, 200.0, 0.0, 380.0]))
    for _ in range(200):
        d.ctrl[:] = rng.choice([-1.0, 1.0], 4) * ctrl_scale  # what step() writes, read back every substep
        for _ in range(b.frame_skip):
            mujoco.mj_step(m, d)
            worst = np.maximum(worst, np.abs(d.actuator_force) / m.actuator_forcerange[:, 1])
    assert worst.max() < 0.95  # measured ≈ 0.65-0.83: the servos never saturate on env commands
    assert worst.min() > 0.2  # ... and the limits are not absurdly loose


def test_servo_tracks_a_ramp_with_the_designed_lag():
    b = MujocoBackend()
    b.reset(np.array([0.0, 100.0, 0.0, 100.0]))
    tau = b.params.servo_lag
    for _ in range(6):  # 0.3 s at full speed: transients have died out
        b.step(np.array([1.0, 0.0, 0.0, 1.0]))
    lag = b.raw_targets() - b.raw_joints()
    # measured after the substep that moved the target: (τ - dt)·v at steady state (no gravity on q1, q4 here)
    expected = (tau - b.timestep) * np.asarray(DEFAULT_JOINT_SPEEDS)
    assert lag[0] == pytest.approx(expected[0], rel=0.05)
    assert lag[3] == pytest.approx(expected[3], rel=0.05)
    assert lag[3] < 3.5 and math.degrees(lag[0]) < 1.5  # mm, degrees (25 ms servo, 10 ms steps)


def test_servo_settles_on_its_target_with_a_small_gravity_sag():
    b = MujocoBackend()
    b.reset(np.array([0.3, 100.0, 0.0, 300.0]))
    for _ in range(8):  # move the targets, then hold them for 1.5 s
        b.step(np.array([0.5, 0.5, 0.0, 0.5]))
    for _ in range(30):
        b.step(np.zeros(4))
    err = b.raw_targets() - b.raw_joints()
    assert abs(err[0]) < 1e-9  # no gravity load about the vertical q1 axis
    # q2 carries carriage, arm and rod (1.8 kg): it sags below its target by load / kp (hand computed)
    load = 9.81 * (DEFAULT_PARAMS.carriage_mass + DEFAULT_PARAMS.arm_mass + DEFAULT_PARAMS.rod_mass)  # N
    assert err[1] == pytest.approx(load / b.model.actuator_gainprm[1, 0] * 1e3, rel=0.02)  # mm
    assert 0.05 < err[1] < 2.0
    # q3 horizontal with the rod out: a measurable droop, far below a degree
    assert math.radians(0.005) < err[2] < math.radians(0.2)
    assert abs(err[3]) < 0.01  # q4 horizontal: no gravity along it
    sag = forward(b.targets()) - b.tip()
    assert 0.1 < sag[2] < 4.0  # the tip hangs below where the targets put it, mm (measured 2.16)
    np.testing.assert_allclose(b.joint_velocities(), 0.0, atol=1e-6)


@pytest.mark.parametrize("q0", [[0.3, 100.0, 0.0, 300.0], [4.0, 350.0, 1.2, 50.0], [1.0, 200.0, -1.3, 380.0]])
def test_the_settled_joints_are_where_the_physics_comes_to_rest(q0):
    """GravitySag's fitted model against the physics: after a move and 1.5 s of zero commands the joints stand
    exactly where ``settled_joints`` said they would (targets less sag); moving, it is where they will settle.
    (Away from the stops: a joint resting on one has part of its load carried by the stop.)"""
    b = MujocoBackend()
    b.reset(np.array(q0))
    for _ in range(8):
        b.step(np.array([0.5, -0.5, 0.3, -0.5]))
    predicted = b.settled_joints()  # said while the arm still moves
    assert np.abs(predicted - b.joints()).max() > 0.5  # (it does move: lag and sag are not zero)
    for _ in range(30):
        b.step(np.zeros(4))
    np.testing.assert_allclose(b.settled_joints(), b.joints(), atol=1e-7)
    np.testing.assert_allclose(predicted, b.joints(), atol=0.02)  # the sag differs by the move still to come


def test_a_heavier_plant_keeps_the_design_gains_and_sags_by_its_weight():
    """``plant_mass_scale``: the parts weigh 1.5x, the servo gains and the sag compensation stay the design's, so
    the plant settles 1.5x as far below its target on q2 as the design's model predicts."""
    design, heavy = MujocoBackend(), MujocoBackend(params=MujocoParams(plant_mass_scale=1.5))
    np.testing.assert_allclose(heavy.model.body_mass[1:], 1.5 * design.model.body_mass[1:], rtol=1e-12)
    np.testing.assert_array_equal(heavy.model.actuator_gainprm, design.model.actuator_gainprm)
    np.testing.assert_array_equal(heavy.gravity_sag.coef, design.gravity_sag.coef)
    heavy.reset(np.array([0.3, 100.0, 0.0, 300.0]))
    for _ in range(30):
        heavy.step(np.zeros(4))
    sag_design = heavy.gravity_sag(heavy.joints())[1]
    true_sag = heavy.targets()[1] - heavy.joints()[1]
    assert true_sag == pytest.approx(1.5 * sag_design, rel=1e-6)
    with pytest.raises(ValueError, match="plant_mass_scale = 0.0 must be > 0"):
        MujocoParams(plant_mass_scale=0.0)


# ---------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "arm",
    [
        ArmSpec(d4=0.0),  # the tip would sit on the q3 pivot at q4 = 0
        ArmSpec(d4=10.0, lower=(0.0, 0.0, -1.0, -20.0), upper=(2 * math.pi, 400.0, math.pi, 400.0)),
    ],
)
def test_unrealisable_spec_is_a_value_error(arm):
    with pytest.raises(ValueError, match=r"d4 \+ q4_min = .* must be > 0"):
        build_model(arm)


def test_bad_arguments_are_value_errors():
    with pytest.raises(ValueError, match="timestep"):
        build_model(timestep=-0.001)
    with pytest.raises(ValueError, match="joint_speeds"):
        build_model(joint_speeds=(1.0, 0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match=r"MujocoParams.rod_mass = 0"):
        MujocoParams(rod_mass=0.0)
    with pytest.raises(ValueError, match="servo_lag"):
        build_model(params=MujocoParams(servo_lag=1.0, prismatic_damping=50.0))
    with pytest.raises(ValueError, match=r"servo_lag = 0.015 s must be >= 2 x timestep = 0.02 s"):
        build_model(params=MujocoParams(servo_lag=0.015))  # too stiff for the 10 ms step
    b = MujocoBackend()
    with pytest.raises(ValueError, match="q4"):
        b.reset(np.array([0.0, 100.0, 0.0, 500.0]))
    b.reset(np.array([0.0, 100.0, 0.0, 100.0]))
    before = b.joints()
    with pytest.raises(ValueError, match="finite"):
        b.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="action"):
        b.step(np.zeros(3))
    np.testing.assert_array_equal(b.joints(), before)


# ---------------------------------------------------------------------------------------------- rendering
def test_renders_a_frame_with_line_and_trace():
    b = MujocoBackend()
    b.reset(np.array([math.radians(100), 120.0, math.radians(110), 30.0]))
    trace = [b.tip()]
    for _ in range(40):
        b.step(np.array([-0.5, -0.3, -0.6, 0.5]))
        trace.append(b.tip())
    trace = np.array(trace)
    try:
        renderer = MujocoRenderer(b.model)
    except RenderingUnavailableError as exc:  # only when no GL context can be made at all
        pytest.skip(str(exc))
    with renderer:
        whole = renderer.draw(b.data, trace[0], trace[-1], trace)
        renderer.frame_points(np.concatenate([trace, [[0.0, 0.0, 0.0]]]))
        plain = renderer.draw(b.data, trace[0], trace[0], np.empty((0, 3)))
        frame = renderer.draw(b.data, trace[0], trace[-1] + np.array([50.0, 0.0, 0.0]), trace)
        n_geom, max_geom = renderer.scene.ngeom, renderer.scene.maxgeom
        with pytest.raises(ValueError, match="points_mm"):
            renderer.frame_points(np.empty((0, 3)))
    for img in (whole, frame):
        assert img.shape == (480, 480, 3) and img.dtype == np.uint8
        assert len(np.unique(img.reshape(-1, 3), axis=0)) > 200
    assert not np.array_equal(whole, frame)  # zoomed in
    assert len(trace) + 2 <= n_geom < max_geom  # model geoms, then segment, its ends and the trace
    assert np.any(frame != plain, axis=-1).sum() > 500  # the segment and the trace are drawn
    r, g, bl = (frame[..., i].astype(int) for i in range(3))
    assert ((r > 100) & (r > 2 * g) & (r > 2 * bl)).sum() > 100  # the red trace (and tip)
    assert ((g > 60) & (g > 1.5 * r) & (g > 1.5 * bl)).sum() > 100  # the green segment


def test_the_native_batch_below_mujoco_4_is_one_import_error_naming_the_version(monkeypatch):
    import gymnasium as gym
    import mujoco

    monkeypatch.setattr(mujoco, "__version__", "3.10.0")  # a MuJoCo 3 that still finds 4's mujoco/batch.py
    with pytest.raises(ImportError, match=r"needs MuJoCo >= 4\.0 \(this is MuJoCo 3\.10\.0\).*vectorization_mode='sync'"):
        gym.make_vec("Sph4StraightPath-v0", num_envs=2, backend="mujoco")
