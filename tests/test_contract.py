"""The env's contract (sph4_env/params.py, the scoring kernels of sph4_env/reward.py): one parameter object, the
observation layout, and the scalar and batched kernels against each other and against the envs.

* The observation layout tiles the 24 entries exactly once.
* Kernel parity on random states: :func:`segment_state_single` vs ``_batch``, :func:`reward_terms_single` vs
  ``_batch`` term by term, :func:`observe_single` vs ``_batch`` entry by entry (MuJoCo's clamping included).
* Env parity on random states and actions, both backends: the single env and a sub-env of the vector env given
  the same task and actions agree on every observation entry, every reward term and every shared info key.
* ``compute_reward`` and the policy features read the same parameters.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import sph4_env  # noqa: F401 - registers the env
from sph4_env.arm import PAPER_ARM
from sph4_env.kinematics import forward, forward_single
from sph4_env.params import OBS, OBS_SIZE, EnvParams, observe_batch, observe_single
from sph4_env.reward import (
    REWARD_TERMS,
    reward_terms_batch,
    reward_terms_single,
    segment_state_batch,
    segment_state_single,
)
from sph4_env.vector_env import Sph4StraightPathVectorEnv

N = 400


def _random_state(rng: np.random.Generator, n: int = N) -> dict:
    """Joints (some on their stops, some just past them as MuJoCo's soft limits allow), segments, actions."""
    lo, hi = PAPER_ARM.lower_array, PAPER_ARM.upper_array
    q = rng.uniform(lo, hi, (n, 4))
    on_stop = rng.random((n, 4)) < 0.1
    q = np.where(on_stop, np.where(rng.random((n, 4)) < 0.5, lo, hi), q)
    q[: n // 10, 1] = hi[1] + rng.uniform(0.0, 1.5, n // 10)  # past the q2 stop (MuJoCo)
    start, end = forward(rng.uniform(lo, hi, (n, 4))), forward(rng.uniform(lo, hi, (n, 4)))
    axis = end - start
    length = np.linalg.norm(axis, axis=1)
    return {"q": q, "start": start, "end": end, "direction": axis / length[:, None], "length": length,
            "action": np.clip(rng.normal(0, 0.7, (n, 4)), -1, 1), "singular": rng.uniform(0, 0.7, n),
            "previous_progress": rng.uniform(0, 1, n), "previous_action": rng.uniform(-1, 1, (n, 4))}


def test_the_observation_layout_tiles_the_vector_once():
    covered = np.zeros(OBS_SIZE, dtype=int)
    for entry in OBS.entries().values():
        covered[entry] += 1
    assert OBS_SIZE == 24 and (covered == 1).all()
    assert OBS.deviation.stop == OBS.goal.start  # the fine features read them as one block of six


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_scalar_and_batched_kernels_agree(backend):
    rng = np.random.default_rng(0)
    p = EnvParams(backend=backend, reward_weights={"limit_margin": 0.2, "singular_margin": 0.3})
    s = _random_state(rng)
    tip_rows = forward(s["q"]).T
    dev_b, dv_b, prog_b, g_b, dist_b = segment_state_batch(tip_rows, s["start"].T, s["direction"].T, s["end"].T,
                                                           s["length"])
    success_b = dist_b <= 400.0  # both outcomes occur
    terms_b = reward_terms_batch(p.reward_weights, p.arm, s["q"].T, s["action"].T, dev_b, s["singular"],
                                 prog_b - s["previous_progress"], success_b)
    obs_b = observe_batch(p, s["q"].T, tuple(tip_rows), dv_b, g_b, s["direction"].T, prog_b, dist_b, s["singular"],
                          s["previous_action"].T)
    assert 0 < success_b.mean() < 1 and (terms_b["limit"] < 0).any() and (terms_b["singular"] < 0).any()
    for k in range(N):
        tip = forward_single(s["q"][k].tolist())
        np.testing.assert_allclose(tip, tip_rows[:, k], rtol=0, atol=1e-9)
        dev, dv, prog, g, dist = segment_state_single(tip, s["start"][k].tolist(), s["direction"][k].tolist(),
                                                      s["end"][k].tolist(), float(s["length"][k]))
        for a, b in ((dev, dev_b[k]), (prog, prog_b[k]), (dist, dist_b[k])):
            assert a == pytest.approx(b, rel=1e-12, abs=1e-9)
        np.testing.assert_allclose(dv, [v[k] for v in dv_b], rtol=0, atol=1e-9)
        np.testing.assert_allclose(g, [v[k] for v in g_b], rtol=0, atol=1e-9)
        terms = reward_terms_single(p.reward_weights, p.arm, s["q"][k].tolist(), s["action"][k].tolist(), dev,
                                    float(s["singular"][k]), prog - float(s["previous_progress"][k]),
                                    bool(success_b[k]))
        assert list(terms) == list(REWARD_TERMS)
        for name in REWARD_TERMS:
            assert terms[name] == pytest.approx(terms_b[name][k], rel=1e-12, abs=1e-9), (k, name)
        obs = observe_single(p, s["q"][k].tolist(), tip, dv, g, s["direction"][k].tolist(), prog, dist,
                             float(s["singular"][k]), s["previous_action"][k].tolist())
        np.testing.assert_allclose(obs, obs_b[k], rtol=0, atol=1e-6)
    clamped = obs_b[: N // 10, OBS.joints.start]  # q2 past its stop
    assert (clamped == 1.0).all() if backend == "mujoco" else (clamped > 1.0).all()


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_single_and_vector_env_agree_on_every_entry_term_and_info(backend):
    """Random tasks and actions (beyond [-1, 1] too), both envs stepped alike until the first episode ends."""
    n, steps = 3, 60
    rng = np.random.default_rng(1)
    weights = {"limit_margin": 0.2, "singular_margin": 0.3}  # wide margins: those terms are not all zero
    venv = Sph4StraightPathVectorEnv(n, max_episode_steps=steps, backend=backend, reward_weights=weights)
    v_obs, v_info = venv.reset(seed=3)
    tasks = [venv.task(k) for k in range(n)]
    singles = [gym.make("Sph4StraightPath-v0", max_episode_steps=steps, backend=backend, reward_weights=weights)
               for _ in range(n)]
    s_out = [env.reset(options=t.to_paper()) for env, t in zip(singles, tasks)]
    shared = ("deviation_mm", "singular_distance", "is_success", "ee_position_mm", "progress")
    for k, (obs, info) in enumerate(s_out):
        np.testing.assert_allclose(v_obs[k], obs, rtol=0, atol=1e-5)
        for key in shared:
            np.testing.assert_allclose(v_info[key][k], info[key], rtol=1e-9, atol=1e-6)
    alive = np.ones(n, dtype=bool)
    seen = set()
    for _ in range(steps):
        actions = rng.uniform(-1.3, 1.3, (n, 4))
        v_obs, v_r, v_term, v_trunc, v_info = venv.step(actions)
        for k, env in enumerate(singles):
            if not alive[k]:
                continue
            obs, r, term, trunc, info = env.step(actions[k])
            for name, entry in OBS.entries().items():
                np.testing.assert_allclose(v_obs[k, entry], obs[entry], rtol=0, atol=1e-5, err_msg=name)
            assert v_r[k] == pytest.approx(r, rel=1e-9, abs=1e-6)
            for name in REWARD_TERMS:
                assert v_info["reward_terms"][name][k] == pytest.approx(info["reward_terms"][name], rel=1e-9,
                                                                        abs=1e-6), name
                seen.add(name) if info["reward_terms"][name] != 0 else None
            assert math.fsum(info["reward_terms"].values()) == pytest.approx(r, abs=1e-9)
            for key in shared:
                np.testing.assert_allclose(v_info[key][k], info[key], rtol=1e-9, atol=1e-6, err_msg=key)
            assert (bool(v_term[k]), bool(v_trunc[k])) == (term, trunc)
            if term or trunc:
                alive[k] = False
    assert {"deviation", "action", "progress", "limit"} <= seen


def test_one_parameter_object_feeds_every_consumer():
    """The env, the vector env, the goal env's compute_reward and the policy features read the same EnvParams."""
    from agents.policy.features import PolicyFeatures

    arm = PAPER_ARM
    kwargs = {"control_period": 0.04, "joint_speeds": (1.0, 150.0, 1.2, 120.0), "success_tolerance": 3.0}
    env = gym.make("Sph4StraightPath-v0", observation_mode="goal", **kwargs).unwrapped
    venv = Sph4StraightPathVectorEnv(2, **kwargs)
    assert env.params == venv.params == EnvParams(**kwargs)
    assert env.params.step_size == pytest.approx((0.04, 6.0, 0.048, 4.8))
    assert env.params.reach == arm.d1 + arm.d4 + arm.upper[1] + arm.upper[3] == 860.0
    features = PolicyFeatures(joint=True, params=env.params)
    assert features.joint_step == env.params.step_size
    start = np.array([0.0, 0.0, 300.0]) / env.params.reach
    goal = np.r_[0.1, 0.2, 0.3, start]  # [point, segment start] / R
    x = np.r_[1.0, 0.0, 0.0, 0.0, 0.0, 0.0] / env.params.reach  # 1 mm along x, in goal units
    reward_in = env.compute_reward(goal + 2.9 * x, goal, {})
    reward_out = env.compute_reward(goal + 3.1 * x, goal, {})
    assert reward_in - reward_out > env.params.reward_weights.success - 1.0  # the 3 mm ball of these params
    with pytest.raises(TypeError, match=r"unknown env parameter\(s\) \['speed'\]"):
        EnvParams.from_kwargs(speed=1.0)
    with pytest.raises(ValueError, match="success_tolerance = -1.0 mm must be finite and > 0"):
        env.params.replace(success_tolerance=-1.0)


def test_the_scalar_goal_reward_is_the_batched_one_bit_for_bit():
    from sph4_env.reward import RewardWeights, goal_reward, goal_reward_single

    rng = np.random.default_rng(3)
    w = RewardWeights(deviation=0.7, success=20.0)
    start, goal = rng.uniform(-300, 300, (N, 3)), rng.uniform(-300, 300, (N, 3))
    # tips before the start, past the goal, beside the line, inside the success ball
    t = rng.uniform(-0.3, 1.3, N)[:, None]
    tip = start + t * (goal - start) + rng.normal(0.0, 5.0, (N, 3)) * (rng.random((N, 1)) < 0.8)
    tip[:40] = goal[:40] + rng.normal(0.0, 0.5, (40, 3))
    batched = goal_reward(w, 2.0, tip, goal, start)
    scalar = [goal_reward_single(w, 2.0, *(v.tolist() for v in (tip[i], goal[i], start[i]))) for i in range(N)]
    np.testing.assert_array_equal(np.array(scalar), batched)
    assert (batched > 10).sum() >= 30  # the success branch is exercised


def test_the_goal_envs_step_reward_is_compute_rewards_bit_for_bit():
    env = gym.make("Sph4StraightPath-v0", observation_mode="goal")
    obs, _ = env.reset(seed=4)
    env.action_space.seed(4)
    for k in range(400):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample() if k % 3 else
                                                            np.zeros(4, np.float32))
        assert reward == float(env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        if terminated or truncated:
            obs, _ = env.reset()
