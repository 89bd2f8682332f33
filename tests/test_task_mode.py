"""``action_mode="task"``: (speed along the line, q2 rate) mapped to joint commands by the paper's closed-form IK
(:mod:`sph4_env.task_space`), in the single env and the native vector env, on both backends."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from test_vector_parity import assert_info_equal, assert_obs_equal, assert_step_equal, make_pair

import sph4_env  # noqa: F401 - registers the env
from sph4_env import ENV_ID
from sph4_env.env import Sph4StraightPathEnv
from sph4_env.kinematics import forward
from sph4_env.vector_env import Sph4StraightPathVectorEnv

FULL_SPEED = np.array([1.0, 0.0], dtype=np.float32)
#: Pinned tasks (paper units) whose segment can be followed with q2 held (q2 is the same at both ends).
HELD_Q2_TASKS = [([30, 100, 10, 200], [80, 100, 30, 300]), ([0, 150, 0, 250], [60, 150, 20, 150]),
                 ([45, 200, -20, 300], [120, 200, 40, 200])]


def line_deviation(env, q) -> float:
    """Distance (mm) of FK(q) from the env's segment (the infinite line through it)."""
    start, direction = env.line.start[:, 0], env.line.direction[:, 0]
    v = forward(q, spec=env.arm) - start
    return float(np.linalg.norm(v - np.dot(v, direction) * direction))


@pytest.mark.parametrize(("q_initial", "q_goal"), HELD_Q2_TASKS)
def test_full_speed_along_the_line_stays_on_it_inside_the_speed_box_and_arrives(q_initial, q_goal):
    env = Sph4StraightPathEnv(action_mode="task")
    env.reset(options={"q_initial": q_initial, "q_goal": q_goal})
    step = env.params.step_size
    q = env.joints
    for _ in range(200):
        _, _, terminated, truncated, info = env.step(FULL_SPEED)
        q_next = env.joints
        applied = env.arm.joint_difference(q_next, q) / step
        assert np.all(np.abs(applied) <= 1.0 + 1e-9), applied  # inside the speed box
        assert info["deviation_mm"] <= 1e-6 and line_deviation(env, q_next) <= 1e-6
        if not terminated:  # a full-speed step is the fastest the box allows: some joint at its speed
            assert np.max(np.abs(applied)) >= 0.99, applied
        np.testing.assert_allclose(env.line.previous_action0, applied, atol=1e-9)  # the observation's previous action
        q = q_next
        if terminated:
            break
    assert terminated and not truncated and info["is_success"]


def test_the_mapping_is_the_exact_ik_of_the_target_point():
    env = Sph4StraightPathEnv(action_mode="task")
    env.reset(options={"q_initial": HELD_Q2_TASKS[0][0], "q_goal": HELD_Q2_TASKS[0][1]})
    env.step(FULL_SPEED)
    line = env.line
    rng = np.random.default_rng(0)
    for action in rng.uniform(-1, 1, (20, 2)):
        q = env.joints
        target, lam = env.task_map.target(q[:, None], action[:, None], line.start, line.direction, line.length)
        tip = forward(target[:, 0], spec=env.arm)
        assert line_deviation(env, target[:, 0]) <= 1e-9  # FK of the commanded joints is on the line
        assert 0.0 <= lam[0] <= 1.0
        np.testing.assert_allclose(target[1, 0], q[1] + lam[0] * action[1] * env.params.step_size[1], atol=1e-9)
        env.step(action)  # the analytic joints land on the target
        np.testing.assert_allclose(env.joints, target[:, 0], atol=1e-9)
        np.testing.assert_allclose(env.tip, tip, atol=1e-9)


def test_q2_rate_moves_q2_as_commanded_with_the_tip_held_where_reachable():
    env = Sph4StraightPathEnv(action_mode="task")
    env.reset(options={"q_initial": HELD_Q2_TASKS[0][0], "q_goal": HELD_Q2_TASKS[0][1]})
    tip = env.tip
    for rate in (0.5, -1.0, 0.25):
        q2 = env.joints[1]
        env.step(np.array([0.0, rate]))
        np.testing.assert_allclose(env.joints[1], q2 + rate * env.params.step_size[1], atol=1e-9)
        np.testing.assert_allclose(env.tip, tip, atol=1e-9)  # self-motion: the tip stays where it is


def test_negative_speed_goes_back_towards_the_start_and_stops_there():
    env = Sph4StraightPathEnv(action_mode="task")
    env.reset(options={"q_initial": HELD_Q2_TASKS[1][0], "q_goal": HELD_Q2_TASKS[1][1]})
    for _ in range(3):
        env.step(FULL_SPEED)
    ahead = env.line.progress0
    _, _, _, _, info = env.step(np.array([-0.5, 0.0]))
    assert 0.0 < info["progress"] < ahead and info["deviation_mm"] <= 1e-6
    for _ in range(20):
        _, _, _, _, info = env.step(np.array([-1.0, 0.0]))
    assert info["progress"] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(env.tip, env.task.start, atol=1e-6)


def test_an_unreachable_target_q2_scales_the_step_down_and_keeps_the_line():
    """Near the pivot the elevation cannot follow a full q2 rate: both components are scaled down together."""
    env = Sph4StraightPathEnv(action_mode="task", task_distribution={"trackable_only": True})
    worst, scaled = 0.0, 0
    for seed in range(4):
        env.reset(seed=seed)
        for _ in range(30):
            q = env.joints
            line = env.line
            action = np.array([1.0, 1.0])
            _, lam = env.task_map.target(q[:, None], action[:, None], line.start, line.direction, line.length)
            scaled += lam[0] < 1.0
            _, _, terminated, _, info = env.step(action)
            worst = max(worst, info["deviation_mm"])
            if terminated:
                break
    assert scaled > 0 and worst <= 1e-6


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
@pytest.mark.parametrize("observation_mode", ["vector", "goal"])
def test_the_checker_passes_in_task_mode(backend, observation_mode):
    env = Sph4StraightPathEnv(action_mode="task", backend=backend, observation_mode=observation_mode)
    assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)


def test_make_and_make_vec_take_the_mode_and_batch_its_space():
    env = gym.make(ENV_ID, action_mode="task")
    assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    assert env.observation_space == gym.make(ENV_ID).observation_space  # the observation is unchanged
    env.reset(seed=0)
    env.step(env.action_space.sample())
    venv = gym.make_vec(ENV_ID, num_envs=3, action_mode="task")
    assert isinstance(venv, Sph4StraightPathVectorEnv)
    assert venv.single_action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    assert venv.action_space == gym.spaces.Box(-1, 1, (3, 2), np.float32)
    venv.reset(seed=0)
    venv.step(venv.action_space.sample())
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 2\)"):
        venv.step(np.zeros((3, 4)))
    assert gym.make(ENV_ID).action_space.shape == (4,) and gym.make_vec(ENV_ID, num_envs=2).action_space.shape == (2, 4)


@pytest.mark.parametrize("build", [
    lambda: Sph4StraightPathEnv(action_mode="cartesian"),
    lambda: gym.make(ENV_ID, action_mode="cartesian"),
    lambda: gym.make_vec(ENV_ID, num_envs=2, action_mode="cartesian"),
])
def test_an_unknown_action_mode_names_it_and_the_allowed_ones(build):
    with pytest.raises(ValueError, match=r"action_mode = 'cartesian' is not one of \['joints', 'task'\]"):
        build()


@pytest.mark.parametrize(("action", "error", "match"), [
    (np.array([np.nan, 0.0]), ValueError, r"action\[0\] = nan is not finite"),
    (np.zeros(4), ValueError, r"has shape \(4,\): action_mode='task' takes \(line speed, q2 rate\), shape \(2,\)"),
    (np.array([1j, 0]), TypeError, "is complex"),
])
def test_a_bad_task_action_says_why_and_changes_nothing(action, error, match):
    env = Sph4StraightPathEnv(action_mode="task")
    env.reset(seed=3)
    before = env.joints
    with pytest.raises(error, match=match):
        env.step(action)
    np.testing.assert_array_equal(env.joints, before)


def test_explicit_joints_mode_is_the_default_bit_for_bit():
    """``action_mode="joints"`` given is the default (that the default is the env before task mode existed is what the
    parity tests and the shipped models' recorded episodes show)."""
    default, joints = Sph4StraightPathEnv(), Sph4StraightPathEnv(action_mode="joints")
    assert default.task_map is None and joints.action_space == default.action_space
    a_obs, _ = default.reset(seed=5)
    b_obs, _ = joints.reset(seed=5)
    np.testing.assert_array_equal(a_obs, b_obs)
    for action in np.random.default_rng(1).uniform(-1, 1, (20, 4)).astype(np.float32):
        a, b = default.step(action), joints.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4]


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_native_vector_env_matches_sync_vector_env_in_task_mode(mode, backend):
    native, sync = make_pair(3, mode, max_episode_steps=6, action_mode="task", backend=backend)
    obs, info = native.reset(seed=3)
    s_obs, s_info = sync.reset(seed=3)
    assert_obs_equal(obs, s_obs, "reset")
    assert_info_equal(info, s_info)
    rng = np.random.default_rng(0)
    for k in range(14):
        actions = rng.uniform(-1.2, 1.2, (3, 2)).astype(np.float32)  # clipped as any Box action
        if k % 3 == 0:
            actions[:] = FULL_SPEED
        assert_step_equal(native.step(actions), sync.step(actions), f"step {k}")


def test_goal_mode_vector_env_matches_sync_in_task_mode():
    native, sync = make_pair(2, max_episode_steps=5, action_mode="task", observation_mode="goal")
    assert_obs_equal(native.reset(seed=1)[0], sync.reset(seed=1)[0], "reset")
    for k in range(8):
        actions = np.tile(FULL_SPEED, (2, 1))
        assert_step_equal(native.step(actions), sync.step(actions), f"step {k}")


def test_mujoco_task_mode_follows_the_line_and_its_settled_joints_land_on_the_ik_solution():
    """The servo targets are the IK solution plus the design's sag (``paper_ik_servo``'s mapping): the tip lags
    along the path and stays within a millimetre of the line; the settled joints' FK is on the line but for the
    sag's change over a step."""
    env = Sph4StraightPathEnv(action_mode="task", backend="mujoco", task_distribution={"trackable_only": True})
    lo, hi = env.arm.lower_array, env.arm.upper_array
    arrived = 0
    for seed in range(2, 6):
        env.reset(seed=seed)
        for _ in range(100):
            sag = env.commanded_joints - env.settled_joints
            _, _, terminated, _, info = env.step(FULL_SPEED)
            assert info["deviation_mm"] <= 3.0
            targets = env.commanded_joints
            if np.all((targets[1:] > lo[1:] + 1e-6) & (targets[1:] < hi[1:] - 1e-6)):  # no target on a stop
                assert line_deviation(env, targets - sag) <= 1e-6  # the IK solution, exactly
                assert line_deviation(env, env.settled_joints) <= 0.2
            if terminated:
                arrived += 1
                break
    assert arrived == 4


def test_the_scalar_map_is_the_batched_one():
    """The single env's plain-float map and the vector env's rows agree to round-off, λ included."""
    env = Sph4StraightPathEnv(action_mode="task")
    rng = np.random.default_rng(2)
    worst = 0.0
    for seed in range(6):
        env.reset(seed=seed)
        line = env.line
        for _ in range(15):
            q, action = env.joints, rng.uniform(-1, 1, 2)
            rows, lam = env.task_map.target(q[:, None], action[:, None], line.start, line.direction, line.length)
            single, lam_single = env.task_map.target_single(q.tolist(), *action.tolist(), line.line0)
            assert lam_single == pytest.approx(lam[0], abs=1e-9)
            worst = max(worst, float(np.max(np.abs(env.arm.joint_difference(np.array(single), rows[:, 0])))))
            np.testing.assert_allclose(env.task_map.joint_action_single(q.tolist(), *action.tolist(), line.line0),
                                       env.task_map.joint_action(q[:, None], action[:, None], line.start,
                                                                 line.direction, line.length)[:, 0], atol=1e-9)
            if env.step(action)[2]:
                break
    assert worst <= 1e-9


def test_mujoco_task_mode_with_noisy_delayed_encoders_matches_sync():
    """The map steers by the settled joints at the encoders' reading: the native env reads the same noise."""
    options = {"encoder_noise_mm": 0.5, "encoder_noise_deg": 0.2, "observation_delay": 1}
    native, sync = make_pair(2, max_episode_steps=4, backend="mujoco", mujoco_options=options, action_mode="task")
    assert_obs_equal(native.reset(seed=1)[0], sync.reset(seed=1)[0], "reset")
    rng = np.random.default_rng(4)
    for k in range(10):
        actions = rng.uniform(-1, 1, (2, 2)).astype(np.float32)
        assert_step_equal(native.step(actions), sync.step(actions), f"step {k}")


def test_the_reward_and_the_observation_read_the_joint_action_applied():
    env = Sph4StraightPathEnv(action_mode="task")
    env.reset(options={"q_initial": HELD_Q2_TASKS[2][0], "q_goal": HELD_Q2_TASKS[2][1]})
    for action in ([1.0, 0.0], [0.3, -0.4], [-0.2, 0.6]):
        q = env.joints
        obs, _, _, _, info = env.step(np.array(action))
        applied = env.arm.joint_difference(env.joints, q) / env.params.step_size
        assert info["reward_terms"]["action"] == pytest.approx(-env.reward_weights.action * np.mean(applied ** 2),
                                                               rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(obs[20:24], applied, atol=1e-6)  # the previous action, float32


def test_a_task_mode_action_of_another_shape_is_refused_naming_it():
    env = Sph4StraightPathEnv(action_mode="task")
    env.reset(seed=0)
    for bad in ([0.1, 0.2, 0.3, 0.4], [[0.5, 0.0]], np.zeros((2, 1))):
        with pytest.raises(ValueError, match=r"action_mode='task' takes \(line speed, q2 rate\), shape \(2,\)"):
            env.step(bad)
