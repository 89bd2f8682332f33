"""The native vector env is a drop-in for ``gymnasium.make_vec(..., vectorization_mode="sync")``: the same
observations, rewards, terminations, truncations and infos (keys, masks and values) for the same seed and
actions, across autoresets in both autoreset modes; per-sub-env seeding (an int, a list, ``None`` entries, a
``reset_mask``); goal mode; and the training library's one-RNG stream (``sph4_env.streams.SharedStream``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import sph4_env  # noqa: F401 - registers the env
from sph4_env import ENV_ID
from sph4_env.streams import SHARED_BUFFER, SharedStream
from sph4_env.tasks import sample_task_batch
from sph4_env.vector_env import Sph4StraightPathVectorEnv

OBS_ATOL = 1e-6  # float32 observations from two kernels (observe_batch / observe_single)
RTOL, ATOL = 1e-9, 1e-7  # float64 rewards and infos


def make_pair(n: int, mode=AutoresetMode.NEXT_STEP, max_episode_steps: int = 5, **kwargs):
    """The native vector env and Gymnasium's SyncVectorEnv of single envs, with the same arguments."""
    native = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode,
                          max_episode_steps=max_episode_steps, **kwargs)
    sync = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode},
                        max_episode_steps=max_episode_steps, **kwargs)
    assert isinstance(native, Sph4StraightPathVectorEnv)
    return native, sync


def assert_obs_equal(got, want, where: str) -> None:
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) == set(want), where
        for key in want:
            assert_obs_equal(got[key], want[key], f"{where}[{key!r}]")
        return
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape and got.dtype == want.dtype, (where, got.shape, want.shape, got.dtype, want.dtype)
    np.testing.assert_allclose(got, want, rtol=0, atol=OBS_ATOL, err_msg=where)


def assert_info_equal(got: dict, want: dict, where: str = "info") -> None:
    """``got`` (native) has SyncVectorEnv's keys, masks, values and types: every array's dtype and shape."""
    assert set(got) == set(want), (where, sorted(set(got) ^ set(want)))
    for key, value in want.items():
        at = f"{where}[{key!r}]"
        if key.startswith("_"):
            assert got[key].dtype == np.bool_ and (got[key] == value).all(), at
        elif isinstance(value, dict):
            assert_info_equal(got[key], value, at)
        elif key == "final_obs":
            assert got[key].dtype == object and got[key].shape == value.shape, at
            for k, row in enumerate(value):
                if row is None:
                    assert got[key][k] is None, at
                else:
                    assert_obs_equal(got[key][k], row, f"{at}[{k}]")
        else:
            assert got[key].shape == value.shape and got[key].dtype == value.dtype, (at, got[key].dtype, value.dtype)
            np.testing.assert_allclose(got[key], value, rtol=RTOL, atol=ATOL, err_msg=at)


def assert_step_equal(got, want, where: str) -> None:
    obs, reward, terminated, truncated, info = got
    s_obs, s_reward, s_terminated, s_truncated, s_info = want
    assert_obs_equal(obs, s_obs, f"{where} obs")
    assert reward.dtype == s_reward.dtype == np.float64
    np.testing.assert_allclose(reward, s_reward, rtol=RTOL, atol=ATOL, err_msg=f"{where} reward")
    assert (terminated == s_terminated).all() and (truncated == s_truncated).all(), where
    assert_info_equal(info, s_info, f"{where} info")


def assert_reset_equal(got, want, where: str) -> None:
    assert_obs_equal(got[0], want[0], f"{where} obs")
    assert_info_equal(got[1], want[1], f"{where} info")


def run_alike(native, sync, steps: int, seed, actions_seed: int = 0, low: float = -1.3, high: float = 1.3) -> int:
    """Reset both with ``seed`` and step both with the same random actions; returns the episodes that ended."""
    assert_reset_equal(native.reset(seed=seed), sync.reset(seed=seed), "reset")
    rng = np.random.default_rng(actions_seed)
    ended = 0
    for t in range(steps):
        actions = rng.uniform(low, high, (native.num_envs, 4))
        got, want = native.step(actions), sync.step(actions)
        assert_step_equal(got, want, f"step {t}")
        ended += int((want[2] | want[3]).sum())
    return ended


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_analytic_matches_sync_vector_env_across_autoresets(mode):
    native, sync = make_pair(4, mode, max_episode_steps=5)
    assert native.observation_space == sync.observation_space and native.action_space == sync.action_space
    ended = run_alike(native, sync, 17, seed=7)
    assert ended >= 8  # every sub-env crossed two autoresets at least


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_mujoco_matches_sync_vector_env_with_encoder_noise(mode):
    """MuJoCo, with noisy and delayed encoders: each sub-env's noise comes from its own RNG, as a single env's."""
    options = {"encoder_noise_mm": 0.5, "encoder_noise_deg": 0.2, "observation_delay": 1}
    native, sync = make_pair(2, mode, max_episode_steps=3, backend="mujoco", mujoco_options=options)
    assert run_alike(native, sync, 8, seed=1) >= 4


def test_each_sub_env_refills_its_task_buffer_as_a_single_env():
    """70 one-step episodes per sub-env: past the single env's buffer of 64 tasks, refilled from its own RNG."""
    native, sync = make_pair(2, AutoresetMode.SAME_STEP, max_episode_steps=1)
    assert run_alike(native, sync, 70, seed=3) == 140
    single = gym.make(ENV_ID)
    single.reset(seed=4)  # sub-env 1 of seed 3
    for _ in range(70):  # its 70 autoresets
        single.reset()
    np.testing.assert_allclose(native.task(1).start, single.unwrapped.task.start, rtol=0, atol=0)


def test_list_seeds_none_entries_and_reset_mask_match_sync():
    native, sync = make_pair(4, max_episode_steps=5)
    run_alike(native, sync, 6, seed=0)
    seeds = [11, None, 13, None]  # None: that sub-env continues its RNG and its task buffer
    assert_reset_equal(native.reset(seed=seeds), sync.reset(seed=seeds), "list reset")
    assert native.np_random_seed == sync.np_random_seed == (11, 1, 13, 3)
    rng = np.random.default_rng(5)
    for t in range(7):
        a = rng.uniform(-1, 1, (4, 4))
        assert_step_equal(native.step(a), sync.step(a), f"after list reset, step {t}")
    mask = np.array([False, True, True, False])
    got = native.reset(seed=[None, 21, None, 23], options={"reset_mask": mask})
    want = sync.reset(seed=[None, 21, None, 23], options={"reset_mask": mask.copy()})
    assert_reset_equal(got, want, "masked reset")
    for t in range(6):
        a = rng.uniform(-1, 1, (4, 4))
        assert_step_equal(native.step(a), sync.step(a), f"after masked reset, step {t}")


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_goal_mode_matches_sync_vector_env(mode):
    """The Dict observation batched as batch_space does, the goal env's reward, dict final_obs rows."""
    native, sync = make_pair(3, mode, max_episode_steps=4, observation_mode="goal")
    assert native.observation_space == sync.observation_space
    assert native.single_observation_space == sync.single_observation_space
    obs, _ = native.reset(seed=2)
    assert native.observation_space.contains(obs)
    assert run_alike(native, sync, 10, seed=2) >= 6


def test_pinned_tasks_match_sync():
    native, sync = make_pair(2, max_episode_steps=4)
    case = {"q_initial": [100, 120, 110, 30], "q_goal": [10, 40, -15, 120]}
    assert_reset_equal(native.reset(seed=5, options=case), sync.reset(seed=5, options=case), "pinned reset")
    for t in range(9):  # the autoresets after a pinned episode sample again
        a = np.full((2, 4), 0.3 * (-1) ** t)
        assert_step_equal(native.step(a), sync.step(a), f"step {t}")


def test_seed_arguments_are_checked():
    venv = Sph4StraightPathVectorEnv(3)
    with pytest.raises(ValueError, match=r"seed is a list of length 2 for num_envs = 3"):
        venv.reset(seed=[1, 2])
    with pytest.raises(TypeError, match=r"seed\[1\] = 'a' must be an int or None"):
        venv.reset(seed=[1, "a", 3])
    with pytest.raises(TypeError, match="must be an int"):
        venv.reset(seed="7")
    shared = Sph4StraightPathVectorEnv(3, task_stream=SharedStream)
    with pytest.raises(ValueError, match="one RNG for all sub-envs .* seed must be one int or None, got a list of 3"):
        shared.reset(seed=[1, 2, 3])
    with pytest.raises(TypeError, match="built 'shared', which is not a TaskStream"):
        Sph4StraightPathVectorEnv(3, task_stream=lambda n, **_: "shared")


def test_unseeded_reset_draws_fresh_streams():
    """``reset()`` with no seed ever: each sub-env unseeded, as Gymnasium does (different envs, different tasks)."""
    a, b = Sph4StraightPathVectorEnv(2), Sph4StraightPathVectorEnv(2)
    obs_a, obs_b = a.reset()[0], b.reset()[0]
    assert not np.allclose(obs_a, obs_b)
    assert all(isinstance(s, int) for s in a.np_random_seed) and len(a.np_random) == 2


def test_render_refusal_names_the_way_out():
    with pytest.raises(ValueError, match='vectorization_mode="sync"'):
        Sph4StraightPathVectorEnv(2, render_mode="rgb_array")


def test_a_plant_pool_is_drawn_per_sub_env_after_its_task():
    """With a plant pool each sub-env draws its plant from its own RNG after its task: sub-env k's tasks are still a
    single env's of seed s + k (the plant draw comes after its task buffer), and its plant is the pool entry that
    RNG picks next."""
    dist = {"ranges": {"plant_mass_scale": [0.5, 2.0]}, "pool": 3, "seed": 1}
    venv = Sph4StraightPathVectorEnv(4, backend="mujoco", plant_distribution=dist)
    venv.reset(seed=5)
    for k in range(4):
        single = gym.make(ENV_ID)
        single.reset(seed=5 + k)
        assert venv.task(k).q_initial.tobytes() == single.unwrapped.task.q_initial.tobytes()
        rng = np.random.default_rng(np.random.SeedSequence(5 + k))  # Gymnasium's seeding of s + k
        sample_task_batch(rng, 64)  # the sub-env's first buffer of tasks, then its plant
        assert venv.plants[k] == venv.simulation.pool_plants[rng.integers(3)]


def test_shared_seeding_keeps_the_historical_stream():
    """``SharedStream`` (what training uses): one RNG seeded with the int, its first buffer of SHARED_BUFFER tasks
    handed out in sub-env order; the default differs (sub-env 0 is a single env of the seed)."""
    n = 5
    shared = Sph4StraightPathVectorEnv(n, task_stream=SharedStream)
    shared.reset(seed=0)
    expected = sample_task_batch(np.random.default_rng(0), SHARED_BUFFER)
    np.testing.assert_array_equal(np.array([shared.task(k).q_initial for k in range(n)]), expected.q_initial[:n])
    per_env = Sph4StraightPathVectorEnv(n)
    obs, _ = per_env.reset(seed=0)
    single_obs, _ = gym.make(ENV_ID).reset(seed=0)
    np.testing.assert_allclose(obs[0], single_obs, rtol=0, atol=OBS_ATOL)
    assert not np.allclose(shared.task(1).q_initial, per_env.task(1).q_initial)


def test_the_training_adapters_keep_the_shared_stream():
    from agents.training.sb3 import SB3VecEnv

    assert isinstance(SB3VecEnv(2, seed=0).native.stream, SharedStream)


def _draw_rule(rng, count, dist):
    """The draw rule of sampled tasks, written out for one RNG as the docs state it (the test's own oracle):
    rounds of ``need + need // 8 + 8`` (at least 16) uniform pairs, kept when long enough, plannable and (if asked)
    trackable, in draw order."""
    from sph4_env.arm import PAPER_ARM
    from sph4_env.kinematics import forward
    from sph4_env.planner import plan_batch
    from sph4_env.reachability import trackable

    lo, hi = dist.box(PAPER_ARM)
    rows = []
    while sum(len(r) for r, _ in rows) < count:
        need = count - sum(len(r) for r, _ in rows)
        draws = max(need + need // 8 + 8, 16)
        q_i, q_g = rng.uniform(lo, hi, (draws, 4)), rng.uniform(lo, hi, (draws, 4))
        long_enough = np.linalg.norm(forward(q_g) - forward(q_i), axis=-1) >= max(dist.min_length_mm, 1e-6)
        if not long_enough.any():
            continue
        b = plan_batch(q_i[long_enough], q_g[long_enough], dist.n_div)
        ok = b.feasible.copy()
        if dist.trackable_only:
            ok[ok] = trackable(b.q_initial[ok], b.points[ok, 0], b.points[ok, -1])
        keep = np.flatnonzero(ok)[:need]
        rows.append((b.q_initial[keep], b.points[keep]))
    return np.concatenate([q for q, _ in rows]), np.concatenate([p for _, p in rows])


@pytest.mark.parametrize("distribution, max_rows", [({}, 16384), ({"trackable_only": True}, 300),
                                                    ({"min_length_mm": 600.0}, 16384)])
def test_batched_buffers_are_the_single_envs_bit_for_bit(distribution, max_rows):
    """The sub-envs' buffers are planned together (in groups of at most max_rows draws), yet each is exactly what
    its RNG gives alone (sample_task_batch, a single env's buffer) and what the draw rule written out gives, and the
    RNG is left in the same state (several rounds of draws for long segments)."""
    from dataclasses import fields

    from sph4_env.arm import PAPER_ARM
    from sph4_env.tasks import TaskDistribution, sample_task_batches

    dist = TaskDistribution(**distribution)
    ours, theirs = [np.random.default_rng(s) for s in range(24)], [np.random.default_rng(s) for s in range(24)]
    got = sample_task_batches(ours, 64, spec=PAPER_ARM, distribution=dist, max_rows=max_rows)
    for k, (a, rng_a, rng_b) in enumerate(zip(got, ours, theirs)):
        want = sample_task_batch(rng_b, 64, distribution=dist)
        for f in fields(want.plans):
            assert getattr(a.plans, f.name).tobytes() == getattr(want.plans, f.name).tobytes(), f.name
        assert rng_a.bit_generator.state == rng_b.bit_generator.state
        if k < 3:  # the written-out rule on three of the RNGs
            q_initial, points = _draw_rule(np.random.default_rng(k), 64, dist)
            assert q_initial.tobytes() == a.q_initial.tobytes() and points.tobytes() == a.plans.points.tobytes()


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_an_episode_that_succeeds_on_its_last_allowed_step_is_also_truncated_as_in_sync(mode):
    """Gymnasium's TimeLimit truncates at the last allowed step even when the episode terminates there too: the
    native env's ``truncated`` is Sync's (both True) in that step, and the autoreset that follows is the same."""
    from agents.trackers import EnvTracker

    env = gym.make(ENV_ID)
    tracker = EnvTracker("paper_ik")
    obs, _ = env.reset(seed=3)
    tracker.reset(env)
    actions, terminated = [], False
    while not terminated:
        actions.append(tracker.act(obs, env))
        obs, _, terminated, truncated, _ = env.step(actions[-1])
        assert not truncated
    length = len(actions)  # paper_ik's episode: it succeeds on step `length`
    native, sync = make_pair(1, mode, max_episode_steps=length)
    assert_reset_equal(native.reset(seed=3), sync.reset(seed=3), "reset")
    for t, action in enumerate([*actions, np.zeros(4), np.zeros(4)]):
        got, want = native.step(np.asarray(action, dtype=np.float64)[None]), sync.step(np.asarray(action)[None])
        assert_step_equal(got, want, f"step {t}")
        if t == length - 1:
            assert want[2][0] and want[3][0] and got[2][0] and got[3][0], "terminated and truncated on the last step"
