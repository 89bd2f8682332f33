"""Goal mode with SB3's HER as shipped: SAC + HerReplayBuffer with default arguments trains on both backends, and
compute_reward on relabelled goals equals the reward step gives when the relabelled point is the task's goal."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from sph4_env.arm import ArmSpec

BACKENDS = ["analytic", "mujoco"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_sac_with_her_defaults_trains(backend):
    from stable_baselines3 import SAC, HerReplayBuffer

    # Short episodes so that one ends before SAC's default learning_starts (100): HER samples from then on.
    env = gym.make("Sph4StraightPath-v0", observation_mode="goal", backend=backend, max_episode_steps=50)
    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, batch_size=64, seed=0, device="cpu")
    model.learn(300)  # 200 gradient steps on relabelled goals: no KeyError, no NaN
    assert model.num_timesteps == 300 and model.replay_buffer.copy_info_dict is False
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert np.all(np.isfinite(action)) and env.action_space.contains(action)


@pytest.mark.parametrize("backend", BACKENDS)
def test_relabelled_reward_is_the_step_reward_of_that_goal(backend):
    """An episode's transitions relabelled with a later achieved goal (HER's "future" strategy) get, from
    compute_reward, exactly what step returns on the same actions when that later configuration is the goal."""
    env = gym.make("Sph4StraightPath-v0", observation_mode="goal", backend=backend)
    u = env.unwrapped
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=3)
    q_initial = ArmSpec.to_paper_units(u.task.q_initial).tolist()
    actions, achieved, joints = [], [], []
    for _ in range(25):
        a = rng.uniform(-1.0, 1.0, 4).astype(np.float32)
        obs, _r, terminated, truncated, _info = env.step(a)
        actions.append(a)
        achieved.append(obs["achieved_goal"])
        joints.append(u.joints)
        if terminated or truncated:
            break
    checked = 0
    for future in (len(actions) - 1, len(actions) // 2):
        relabelled = achieved[future].copy()  # [tip, start] / R of a later step: the new desired goal
        desired = np.broadcast_to(relabelled, (future + 1, 6))
        rewards = u.compute_reward(np.stack(achieved[: future + 1]), desired, [{}] * (future + 1))
        replay = gym.make("Sph4StraightPath-v0", observation_mode="goal", backend=backend)
        obs2, _ = replay.reset(options={"q_initial": q_initial,
                                        "q_goal": ArmSpec.to_paper_units(joints[future]).tolist()})
        np.testing.assert_allclose(obs2["desired_goal"], relabelled, atol=2e-6)  # same point, same start
        for t in range(future + 1):
            obs2, r2, terminated, _, _ = replay.step(actions[t])
            assert r2 == pytest.approx(float(rewards[t]), rel=1e-5, abs=1e-5), (future, t)
            checked += 1
            if terminated:
                break
    assert checked >= 10
