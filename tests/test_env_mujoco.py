"""Sph4StraightPath-v0 with backend="mujoco": same API and semantics as the analytic backend, under
rigid-body dynamics (the model itself is tested in test_mujoco_backend.py)."""

from __future__ import annotations

import itertools
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sph4_env  # noqa: F401 - registers the env
from agents.trackers.clik import ClikConfig, ClikController
from agents.trackers.plan import PlanFollower

PAPER_CASE = {"q_initial": [100, 120, 110, 30], "q_goal": [10, 40, -15, 120]}


def test_check_env_passes_without_warnings():
    env = gym.make("Sph4StraightPath-v0", backend="mujoco", render_mode="rgb_array").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=False)


def test_same_seed_identical_episodes_and_copies():
    def run():
        env = gym.make("Sph4StraightPath-v0", backend="mujoco")
        env.action_space.seed(0)
        obs, info = env.reset(seed=1)
        out = [obs.copy()]
        tips = [info["ee_position_mm"]]
        for _ in range(60):
            obs, r, _term, _trunc, info = env.step(env.action_space.sample())
            out += [obs, np.array([r])]
            tips.append(info["ee_position_mm"])
        assert all(a is not b and not np.shares_memory(a, b) for a, b in itertools.pairwise(tips))
        return np.concatenate([np.ravel(x).astype(np.float64) for x in out])

    assert run().tobytes() == run().tobytes()


def test_observation_bounded_at_soft_limits():
    env = gym.make("Sph4StraightPath-v0", backend="mujoco")
    env.reset(seed=2)
    for _ in range(150):  # push every joint into a stop: MuJoCo's limits are soft
        obs, *_ = env.step(np.array([1.0, -1.0, 1.0, -1.0], dtype=np.float32))
        assert env.observation_space.contains(obs)


def test_open_loop_expert_lags_and_clik_corrects():
    """The paper's plan fed open loop at its own rate vs a CLIK feedback tracker, on the printed case."""
    env = gym.make("Sph4StraightPath-v0", backend="mujoco")
    env.reset(seed=0, options=PAPER_CASE)
    u = env.unwrapped
    follower = PlanFollower(u.task.plan, u.joint_speeds, u.control_period)
    dev = []
    for _ in range(200):
        _, _, term, trunc, info = env.step(follower.act(u.commanded_joints))
        dev.append(info["deviation_mm"])
        if term or trunc:
            break
    assert term and 5.0 < np.mean(dev) < 10.0 and np.max(dev) > 15.0
    env.reset(seed=0, options=PAPER_CASE)
    clik = ClikController(ClikConfig(method="dls"))
    clik.reset(u.task.q_initial, u.task.q_goal)
    dev_clik = []
    for _ in range(200):
        _, _, term, trunc, info = env.step(clik.act_normalized(u.joints))
        dev_clik.append(info["deviation_mm"])
        if term or trunc:
            break
    assert term and np.max(dev_clik) < 2.0


def test_rendering_through_mujoco_is_not_blank():
    env = gym.make("Sph4StraightPath-v0", backend="mujoco", render_mode="rgb_array")
    env.reset(seed=0, options=PAPER_CASE)
    for _ in range(5):
        env.step(env.action_space.sample())
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 100
    env.close()


def test_make_vec_with_mujoco():
    from sph4_env.vector_env import Sph4StraightPathVectorEnv

    for mode in ("sync", "async", "vector_entry_point"):
        venv = gym.make_vec("Sph4StraightPath-v0", num_envs=2, vectorization_mode=mode, backend="mujoco")
        assert isinstance(venv, Sph4StraightPathVectorEnv) == (mode == "vector_entry_point")
        obs, _ = venv.reset(seed=0)
        obs, reward, _term, _trunc, _info = venv.step(np.zeros((2, 4), dtype=np.float32))
        assert obs.shape == (2, 24) and reward.shape == (2,)
        venv.close()


def test_mujoco_options_change_the_model_and_bad_ones_are_errors():
    fine = gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options={"timestep": 0.002, "servo_lag": 0.01})
    backend = fine.unwrapped.simulation
    assert (backend.timestep, backend.frame_skip, backend.params.servo_lag) == (0.002, 25, 0.01)
    default = gym.make("Sph4StraightPath-v0", backend="mujoco").unwrapped.simulation
    assert (default.timestep, default.frame_skip) == (0.01, 5)
    # the stiffer servo lags less: a full-speed q4 ramp (200 mm/s) leaves a (servo_lag - timestep) * v gap
    for b, gap_mm in ((backend, (0.01 - 0.002) * 200.0), (default, (0.025 - 0.01) * 200.0)):
        b.reset(np.array([0.0, 100.0, 0.0, 100.0]))
        for _ in range(6):
            b.step(np.array([1.0, 0.0, 0.0, 1.0]))
        assert (b.raw_targets() - b.raw_joints())[3] == pytest.approx(gap_mm, rel=0.05)
    with pytest.raises(ValueError, match=r"unknown mujoco_options \['stiffness'\]"):
        gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options={"stiffness": 1.0})
    with pytest.raises(ValueError, match="need backend='mujoco'"):
        gym.make("Sph4StraightPath-v0", mujoco_options={"timestep": 0.002})
