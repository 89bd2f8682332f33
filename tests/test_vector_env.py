"""The native batched env: make_vec, equivalence with the single env, NEXT_STEP/SAME_STEP autoreset,
self-truncation, bad input, and the SB3 VecEnv adapter."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import sph4_env  # noqa: F401 - registers the env
from sph4_env.params import OBS
from sph4_env.streams import PerEnvStream, SharedStream
from sph4_env.vector_env import Sph4StraightPathVectorEnv

PAPER_CASE = {"q_initial": [100, 120, 110, 30], "q_goal": [10, 40, -15, 120]}


def test_make_vec_builds_the_native_env():
    venv = gym.make_vec("Sph4StraightPath-v0", num_envs=8, vectorization_mode="vector_entry_point")
    assert isinstance(venv, Sph4StraightPathVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.max_episode_steps == 200
    obs, info = venv.reset(seed=0)
    assert obs.shape == (8, 24) and obs.dtype == np.float32 and venv.observation_space.contains(obs)
    assert info["ee_position_mm"].shape == (8, 3)


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_sub_env_reproduces_the_single_env(backend):
    """Sub-env i, given the same task and actions as a single env, follows the same trajectory."""
    n, steps = 4, 120
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.2, 1.2, (steps, n, 4))
    venv = Sph4StraightPathVectorEnv(n, max_episode_steps=1000, backend=backend)
    v_obs, _ = venv.reset(seed=1, options=PAPER_CASE)
    singles = [gym.make("Sph4StraightPath-v0", max_episode_steps=1000, backend=backend) for _ in range(n)]
    s_obs = [env.reset(seed=1, options=PAPER_CASE)[0] for env in singles]
    np.testing.assert_allclose(v_obs, np.stack(s_obs), atol=1e-6)
    alive = np.ones(n, dtype=bool)
    for t in range(steps):
        v_obs, v_r, v_term, v_trunc, v_info = venv.step(actions[t])
        for i, env in enumerate(singles):
            if not alive[i]:
                continue
            obs, r, term, trunc, info = env.step(actions[t, i])
            np.testing.assert_allclose(v_obs[i], obs, atol=1e-6)
            assert v_r[i] == pytest.approx(r, abs=1e-9)
            assert v_term[i] == term and v_trunc[i] == trunc
            np.testing.assert_allclose(v_info["ee_position_mm"][i], info["ee_position_mm"], atol=1e-9)
            assert v_info["deviation_mm"][i] == pytest.approx(info["deviation_mm"], abs=1e-9)
            if term or trunc:
                alive[i] = False


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_next_step_autoreset_and_self_truncation(backend):
    venv = Sph4StraightPathVectorEnv(3, max_episode_steps=5, backend=backend)
    venv.reset(seed=2)
    zeros = np.zeros((3, 4))
    for _ in range(4):
        _, _, term, trunc, _ = venv.step(zeros)
        assert not trunc.any()
    _, _, term, trunc, _ = venv.step(zeros)
    assert trunc.all() and not term.any()
    obs, reward, term, trunc, _info = venv.step(zeros)  # the reset step
    assert np.all(reward == 0) and not term.any() and not trunc.any()
    np.testing.assert_allclose(obs[:, OBS.previous_action], 0.0)  # fresh episode: no previous action
    assert np.all(venv.progress <= 1)


def test_same_step_autoreset_reports_final_obs():
    venv = Sph4StraightPathVectorEnv(2, max_episode_steps=3, autoreset_mode="SameStep")
    venv.reset(seed=3)
    for _ in range(2):
        venv.step(np.zeros((2, 4)))
    obs, _, _, trunc, info = venv.step(np.full((2, 4), 0.5))
    assert trunc.all() and info["_final_obs"].all() and info["_final_info"].all()
    assert info["final_obs"].dtype == object  # SyncVectorEnv's: one observation per finished sub-env
    final = np.stack(info["final_obs"])
    assert not np.allclose(final, obs)  # obs already belongs to the next episode
    np.testing.assert_allclose(final[:, OBS.previous_action], 0.5)
    np.testing.assert_allclose(obs[:, OBS.previous_action], 0.0)
    assert (info["progress"] == 0).all()  # the reset's info on top, the last step's in final_info
    assert not np.allclose(info["line_start"], info["final_info"]["line_start"])


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_seeding_reproduces(backend):
    def run(seed):
        venv = Sph4StraightPathVectorEnv(5, max_episode_steps=20, backend=backend)
        out = [venv.reset(seed=seed)[0]]
        rng = np.random.default_rng(9)
        for _ in range(60):
            out.append(venv.step(rng.uniform(-1, 1, (5, 4)))[0])
        return np.stack(out)

    assert run(4).tobytes() == run(4).tobytes()


def test_mujoco_sub_envs_restart_at_rest_at_their_new_task():
    """After an autoreset a MuJoCo sub-env's simulation starts afresh: joints at the new q_initial, at rest."""
    venv = Sph4StraightPathVectorEnv(3, max_episode_steps=4, backend="mujoco")
    venv.reset(seed=5)
    for _ in range(4):
        venv.step(np.ones((3, 4)))
    venv.step(np.ones((3, 4)))  # NEXT_STEP: this step resets all three
    q_new = np.array([venv.task(k).q_initial for k in range(3)])
    np.testing.assert_allclose(venv.joints, q_new, atol=1e-9)
    for k in range(3):
        data = venv.simulation.data(k)
        assert data.time == 0.0 and not data.qvel.any()


def test_bad_actions():
    venv = Sph4StraightPathVectorEnv(2)
    venv.reset(seed=0)
    q = venv.joints
    with pytest.raises(ValueError, match=r"actions\[1, 3\] = inf is not finite"):
        venv.step(np.array([[0, 0, 0, 0], [0, 0, 0, np.inf]], dtype=float))
    np.testing.assert_array_equal(venv.joints, q)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 4)))
    with pytest.raises(TypeError, match="unexpected keyword argument"):
        gym.make_vec("Sph4StraightPath-v0", num_envs=2, vectorization_mode="vector_entry_point", speed=1)


def test_sb3_adapter_infos():
    from agents.training.sb3 import SB3VecEnv

    vec = SB3VecEnv(3, seed=0, max_episode_steps=4)
    obs = vec.reset()
    assert obs.shape == (3, 24)
    for t in range(4):
        obs, _reward, done, infos = vec.step(np.zeros((3, 4)))
    assert done.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True and "is_success" in info
        assert info["terminal_observation"].shape == (24,)
    assert not np.allclose(infos[0]["terminal_observation"], obs[0])
    # one native env behind every index: reading works per index, writing only for all of them
    assert vec.get_attr("success_tolerance", indices=[0, 2]) == [2.0, 2.0]
    assert vec.get_attr("max_episode_steps", indices=1) == [4]
    vec.set_attr("max_episode_steps", 6)
    assert vec.native.max_episode_steps == 6
    with pytest.raises(ValueError, match=r"set_attr\('max_episode_steps'\) with indices=\[1\]: the 3 sub-envs share"):
        vec.set_attr("max_episode_steps", 5, indices=[1])
    with pytest.raises(ValueError, match="env_method"):
        vec.env_method("task", 0, indices=0)
    assert vec.env_method("singular_distance")[0].shape == (3,)


@pytest.mark.parametrize("stream", [PerEnvStream, SharedStream])
@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_get_state_set_state_continues_bit_for_bit(backend, stream):
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, (40, 4, 4))
    venv = Sph4StraightPathVectorEnv(4, max_episode_steps=15, backend=backend,
                                     task_stream=stream)  # autoresets inside the run
    venv.reset(seed=8)
    for a in actions[:20]:
        venv.step(a)
    state = venv.get_state()
    ref = [venv.step(a) for a in actions[20:]]
    other = Sph4StraightPathVectorEnv(4, max_episode_steps=15, backend=backend, task_stream=stream)
    other.reset(seed=99)  # a different stream: set_state must replace all of it
    other.set_state(state)
    got = [other.step(a) for a in actions[20:]]
    for (o1, r1, t1, u1, _), (o2, r2, t2, u2, _) in zip(ref, got):
        assert o1.tobytes() == o2.tobytes() and r1.tobytes() == r2.tobytes()
        assert (t1 == t2).all() and (u1 == u2).all()
    wrong = Sph4StraightPathVectorEnv(4, backend="analytic" if backend == "mujoco" else "mujoco")
    with pytest.raises(ValueError, match="cannot be set"):
        wrong.set_state(state)
    other_stream = SharedStream if stream is PerEnvStream else PerEnvStream
    with pytest.raises(ValueError, match=f"a '{stream.kind}' task stream cannot be set on this one"):
        Sph4StraightPathVectorEnv(4, backend=backend, task_stream=other_stream).set_state(state)
    old = {k: v for k, v in state.items() if k != "stream"} | {"task_seeding": "shared"}  # saved before 0.3
    with pytest.raises(ValueError, match="before 0.3"):
        Sph4StraightPathVectorEnv(4, backend=backend, task_stream=stream).set_state(old)
