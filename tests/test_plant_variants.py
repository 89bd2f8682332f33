"""Domain randomisation over MuJoCo plants (sph4_env.backends.mujoco.MujocoMixture, the vector env's
``plant_variants``, the training config's ``train.plant_variants``): each sub-env simulates its own plant exactly
as a single env of that plant does; partial steps, state round trips and the config's checks."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest
from lockstep import step_alike

from agents import training as train
from agents.evaluation.tasks import PAPER_CASES
from sph4_env.vector_env import Sph4StraightPathVectorEnv

VARIANTS = [{}, {"servo_lag": 0.05}, {"plant_mass_scale": 1.5}]


def test_every_sub_env_runs_its_own_plant_as_a_single_env_does():
    n = 5  # plants 0, 1, 2, 0, 1
    venv = Sph4StraightPathVectorEnv(n, backend="mujoco", plant_variants=VARIANTS)
    case = PAPER_CASES[1]
    venv.reset(seed=0, options={"q_initial": case["q_initial"], "q_goal": case["q_goal"]})
    singles = [gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options=VARIANTS[k % 3]) for k in range(n)]
    for env in singles:
        env.reset(options=dict(case))
    step_alike(venv, singles, 12)
    for k, env in enumerate(singles):
        np.testing.assert_allclose(venv.joints[k], env.unwrapped.joints, atol=1e-9)
        np.testing.assert_allclose(venv.settled_joints[k], env.unwrapped.settled_joints, atol=1e-9)
    assert np.abs(venv.joints[0] - venv.joints[1]).max() > 0.1  # the plants differ


def test_a_partial_step_and_a_state_round_trip():
    venv = Sph4StraightPathVectorEnv(4, backend="mujoco", plant_variants=VARIANTS[:2])
    venv.reset(seed=1)
    mix = venv.simulation
    before = mix.joints()
    state = mix.get_state()
    mix.step(np.full((4, 4), 0.5), np.array([1, 2]))
    after = mix.joints()
    np.testing.assert_array_equal(after[:, [0, 3]], before[:, [0, 3]])  # not stepped
    assert (np.abs(after[:, [1, 2]] - before[:, [1, 2]]).max(axis=0) > 0.1).all()  # stepped, on both plants
    mix.set_state(state)
    np.testing.assert_array_equal(mix.joints(), before)


def test_bad_variants_are_refused():
    with pytest.raises(ValueError, match="plant_variants need backend='mujoco'"):
        Sph4StraightPathVectorEnv(2, plant_variants=[{}])
    with pytest.raises(ValueError, match="must be a non-empty list"):
        Sph4StraightPathVectorEnv(2, backend="mujoco", plant_variants={"servo_lag": 0.05})
    with pytest.raises(ValueError, match="at most one per sub-env"):
        Sph4StraightPathVectorEnv(1, backend="mujoco", plant_variants=VARIANTS)
    with pytest.raises(train.ConfigError, match="train.plant_variants needs env.backend = mujoco"):
        train.load_config(overrides={"train": {"plant_variants": [{}]}})
    with pytest.raises(train.ConfigError, match=r"train.plant_variants\[1\] = \{'servo_lagg': 0.05\}: unknown"):
        train.load_config(overrides={"env": {"backend": "mujoco"},
                                     "train": {"plant_variants": [{}, {"servo_lagg": 0.05}]}})
    with pytest.raises(train.ConfigError, match="env.mujoco_options = .*servo_lag"):
        train.load_config(overrides={"env": {"backend": "mujoco", "mujoco_options": {"servo_lag": -1.0}}})


def test_the_training_env_spreads_its_sub_envs_over_the_plants():
    from tiny_config import tiny_config

    from agents.training.envs import make_train_env
    from agents.training.sb3 import find_native

    cfg = tiny_config(env={"backend": "mujoco"}, train={"plant_variants": VARIANTS, "n_envs": 6},
                      ppo={"n_steps": 32, "batch_size": 64})
    venv = make_train_env(cfg)
    venv.reset()
    native = find_native(venv).native
    assert [len(m) for m in native.simulation.members] == [2, 2, 2]
    venv.step(np.zeros((6, 4), np.float32))
