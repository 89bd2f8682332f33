"""Sph4StraightPath-v0 (single env, analytic backend): registration, Gymnasium's checker, determinism,
the expert tracking its own plan, reward bookkeeping, bounds, rendering and bad input."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sph4_env  # noqa: F401 - registers the env
from agents.trackers.plan import PlanFollower
from sph4_env.kinematics import forward

PAPER_CASE = {"q_initial": [100, 120, 110, 30], "q_goal": [10, 40, -15, 120]}


def test_registered_under_both_ids():
    for env_id in ("Sph4StraightPath-v0", "sph4_env:Sph4StraightPath-v0"):
        env = gym.make(env_id)
        assert env.spec.max_episode_steps == 200
        env.reset(seed=0)
        env.close()


def test_unknown_keyword_lists_the_valid_ones():
    with pytest.raises(TypeError, match=r"got an unexpected keyword argument 'speed'; valid keywords: \[.*'joint_speeds'"):
        gym.make("Sph4StraightPath-v0", speed=3)


def test_gymnasium_check_env_passes_without_warnings():
    for mode in ("vector", "goal"):
        env = gym.make("Sph4StraightPath-v0", observation_mode=mode, render_mode="rgb_array").unwrapped
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env, skip_render_check=False)


def test_sb3_check_env_passes_without_warnings():
    sb3_env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make("Sph4StraightPath-v0").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_env_checker.check_env(env, warn=True)


def _rollout(seed: int, steps: int = 300):
    env = gym.make("Sph4StraightPath-v0")
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, r, term, trunc, _info = env.step(env.action_space.sample())
        out += [obs, np.array([r]), np.array([term, trunc])]
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return np.concatenate([np.ravel(x).astype(np.float64) for x in out])


def test_same_seed_same_episodes_bit_for_bit():
    a, b = _rollout(3), _rollout(3)
    assert a.tobytes() == b.tobytes()
    assert _rollout(4).tobytes() != a.tobytes()


def test_expert_tracks_its_own_plan_to_1e_6_mm():
    env = gym.make("Sph4StraightPath-v0")
    env.reset(seed=0, options=PAPER_CASE)
    u = env.unwrapped
    follower = PlanFollower(u.task.plan, u.joint_speeds, u.control_period)
    at_points = []
    for _ in range(200):
        action = follower.act(u.joints)
        target = follower.index  # the plan point this action moves towards
        _, _, term, trunc, info = env.step(action)
        if target <= u.task.plan.n_div and np.allclose(u.joints, u.task.plan.q[target], rtol=0, atol=1e-12):
            at_points.append(np.linalg.norm(info["ee_position_mm"] - u.task.plan.points[target]))
        if term or trunc:
            break
    assert term and info["is_success"]
    assert len(at_points) == u.task.plan.n_div  # every plan point was reached
    assert max(at_points) < 1e-6


def test_pinned_task_is_the_papers_case():
    env = gym.make("Sph4StraightPath-v0")
    _, info = env.reset(seed=0, options=PAPER_CASE)
    np.testing.assert_allclose(info["ee_position_mm"], [3.5635, -20.2094, 206.3816], atol=5e-5)
    np.testing.assert_allclose(env.unwrapped.task.end, [142.6877, 25.1597, 31.1771], atol=5e-5)


def test_reward_terms_sum_and_info_keys():
    env = gym.make("Sph4StraightPath-v0")
    env.reset(seed=5)
    for _ in range(50):
        _obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert r == pytest.approx(sum(info["reward_terms"].values()), abs=1e-12)
        assert set(info["reward_terms"]) == {"deviation", "singular", "limit", "action", "progress", "success"}
        for key in ("deviation_mm", "singular_distance", "is_success", "ee_position_mm"):
            assert key in info
        np.testing.assert_allclose(info["ee_position_mm"], forward(env.unwrapped.joints), atol=1e-9)
        if term or trunc:
            break


def test_observations_stay_bounded_and_joints_in_box():
    env = gym.make("Sph4StraightPath-v0")
    env.reset(seed=6)
    u = env.unwrapped
    rng = np.random.default_rng(0)
    for _ in range(2000):
        obs, _, term, trunc, _ = env.step(rng.choice([-3.0, -1.0, 1.0, 3.0], size=4))  # beyond [-1, 1]: clipped
        assert obs.dtype == np.float32 and np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        q = u.joints
        assert np.all(q >= u.arm.lower_array - 1e-12) and np.all(q <= u.arm.upper_array + 1e-12)
        if term or trunc:
            env.reset()


def test_nan_action_rejected_state_untouched():
    env = gym.make("Sph4StraightPath-v0")
    env.reset(seed=7)
    before = env.unwrapped.joints
    with pytest.raises(ValueError, match=r"action\[2\] = nan is not finite"):
        env.step(np.array([0.0, 0.0, np.nan, 0.0], dtype=np.float32))
    np.testing.assert_array_equal(env.unwrapped.joints, before)


@pytest.mark.parametrize("options, match", [
    ({"q_initial": [0, 0, 0], "q_goal": [0, 0, 0, 10]}, "4 values"),
    ({"q_initial": [0, 0, 0, 10], "q_goal": [0, 0, 200, 10]}, r"q3 = 200° is outside the allowed range \[-75°, 180°\]"),
    ({"q_initial": [0, 0, 0, 10]}, "both"),
    ({"q_initial": [0, 0, 0, 10], "q_goal": [0, 0, 0, 10]}, "same point"),
    ({"seedling": 1}, "unknown reset options"),
])
def test_bad_reset_options(options, match):
    env = gym.make("Sph4StraightPath-v0")
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize("disable_env_checker", [None, True])
def test_a_rejected_first_reset_leaves_the_env_usable(disable_env_checker):
    """A first reset refused for a bad option (a ValueError) changes nothing: the RNG is not reseeded, and a valid
    reset afterwards gives the episode a fresh env gives (``gymnasium.make``'s default wrappers, and without the
    passive checker asked for explicitly)."""
    kwargs = {} if disable_env_checker is None else {"disable_env_checker": disable_env_checker}
    env = gym.make("Sph4StraightPath-v0", **kwargs)
    fresh = gym.make("Sph4StraightPath-v0")
    for options in ({"q_initial": [0, 0, 0, 0], "q_goal": [1, 2]}, {"seedling": 1}):
        with pytest.raises(ValueError):
            env.reset(seed=5, options=options)
    np.testing.assert_array_equal(env.reset(seed=0)[0], fresh.reset(seed=0)[0])
    action = np.full(4, 0.3, dtype=np.float32)
    for _ in range(3):
        got, want = env.step(action), fresh.step(action)
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1] == want[1]
    # an unseeded reset after a refused seeded one continues the stream the refused one did not touch
    env.reset(seed=11)
    with pytest.raises(ValueError):
        env.reset(seed=12, options={"q_initial": [0, 0, 0, 10]})
    fresh.reset(seed=11)
    np.testing.assert_array_equal(env.reset()[0], fresh.reset()[0])


def test_the_plain_class_called_with_goal_mode_builds_the_goal_env():
    from sph4_env.env import Sph4StraightPathEnv, Sph4StraightPathGoalEnv

    env = Sph4StraightPathEnv(observation_mode="goal")
    assert type(env) is Sph4StraightPathGoalEnv
    obs, _ = env.reset(seed=0)
    obs, reward, *_ = env.step(np.zeros(4, dtype=np.float32))
    assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], None)
    assert type(Sph4StraightPathEnv()) is Sph4StraightPathEnv
    assert type(Sph4StraightPathEnv(observation_mode="vector")) is Sph4StraightPathEnv


@pytest.mark.parametrize("action, error, match", [
    (np.array([1j, 0, 0, 0]), TypeError, r"action = \[1j, 0j, 0j, 0j\] is complex: an action is 4 real"),
    ([0.1, "fast", 0, 0], TypeError, "has dtype <U32: an action is 4 real numbers"),
    ([0.1, None, 0, 0], TypeError, "has dtype object"),
    ([[0.1, 0.2], [0.3]], ValueError, "is not an array of 4 numbers"),
    (np.zeros(3), ValueError, r"action must have shape \(4,\), got \(3,\)"),
])
def test_a_non_real_action_says_which_and_why_and_changes_nothing(action, error, match):
    env = gym.make("Sph4StraightPath-v0")
    env.reset(seed=7)
    before = env.unwrapped.joints
    with pytest.raises(error, match=match):
        env.step(action)
    np.testing.assert_array_equal(env.unwrapped.joints, before)
    env.step(np.array([0, 1, 0, True]))  # integers and booleans are real numbers


def test_a_complex_action_is_refused_by_the_native_vector_env_too():
    venv = gym.make_vec("Sph4StraightPath-v0", num_envs=2)
    venv.reset(seed=0)
    before = venv.unwrapped.joints
    with pytest.raises(TypeError, match="actions have dtype complex128: an action is 4 real"):
        venv.step(np.array([[1j, 0, 0, 0]] * 2))
    np.testing.assert_array_equal(venv.unwrapped.joints, before)


def test_infeasible_pinned_segment_says_why():
    from sph4_env.arm import PAPER_ARM, ArmSpec
    from sph4_env.planner import plan_batch

    rng = np.random.default_rng(2)
    q_i = rng.uniform(PAPER_ARM.lower_array, PAPER_ARM.upper_array, (3000, 4))
    q_g = rng.uniform(PAPER_ARM.lower_array, PAPER_ARM.upper_array, (3000, 4))
    k = int(np.flatnonzero(~plan_batch(q_i, q_g, 20).feasible)[0])
    env = gym.make("Sph4StraightPath-v0")
    with pytest.raises(ValueError, match="cannot be planned: .* is outside the allowed range"):
        env.reset(options={"q_initial": ArmSpec.to_paper_units(q_i[k]).tolist(),
                           "q_goal": ArmSpec.to_paper_units(q_g[k]).tolist()})


def test_goal_mode_compute_reward_matches_step_reward():
    env = gym.make("Sph4StraightPath-v0", observation_mode="goal")
    obs, info = env.reset(seed=8)
    u = env.unwrapped
    reach = u.params.reach
    np.testing.assert_allclose(obs["achieved_goal"][3:] * reach, info["line_start"], atol=1e-3)  # mm, float32
    np.testing.assert_allclose(obs["desired_goal"][3:], obs["achieved_goal"][3:])
    for _ in range(20):
        obs, r, _term, _trunc, info = env.step(env.action_space.sample())
        # from the goals alone: no info (SB3's HerReplayBuffer keeps none by default)
        assert r == pytest.approx(float(u.compute_reward(obs["achieved_goal"], obs["desired_goal"], None)))
    batch = u.compute_reward(np.stack([obs["achieved_goal"]] * 5), np.stack([obs["desired_goal"]] * 5), [{}] * 5)
    assert batch.shape == (5,) and np.allclose(batch, r)
    with pytest.raises(ValueError, match=r"must end in 6 values"):
        u.compute_reward(obs["achieved_goal"][:3], obs["desired_goal"][:3], None)


def test_rgb_array_renders_the_arm_headless():
    env = gym.make("Sph4StraightPath-v0", render_mode="rgb_array")
    env.reset(seed=0, options=PAPER_CASE)
    for _ in range(10):
        env.step(env.action_space.sample())
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 4  # background, column, arm, line, trace, goal
