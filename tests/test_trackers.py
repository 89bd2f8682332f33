"""The one tracker interface: every tracker by name, batched on a native vector env and through the single-env
adapter, giving the same actions for the same states; checkpointable state; refusals that name the value."""

import gymnasium as gym
import numpy as np
import pytest

import sph4_env  # noqa: F401 - registers the env
from agents.trackers import STEERS_BY, TRACKERS, EnvTracker, Tracker, make_tracker
from sph4_env.vector_env import Sph4StraightPathVectorEnv

N = 5
#: Options of the trackers whose plan dominates this file's time: the batched tracker against its one-arm adapters is
#: what is tested here, not the plan (tests/test_optimal.py tests that), so a coarse grid and one candidate do.
FAST = {"paper_ik_optimal": {"points": 16, "q2_grid": 21, "candidates": ("paper_ik",)}}


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
@pytest.mark.parametrize("name", TRACKERS)
def test_a_batched_tracker_acts_as_the_adapter_does_in_single_envs(name, backend):
    """N arms of one tracker on a vector env, and N one-arm trackers each driving a single env on the same task:
    the same actions step for step (the sub-envs step with the batched actions, the single envs with theirs)."""
    venv = Sph4StraightPathVectorEnv(N, backend=backend, max_episode_steps=200)
    venv.reset(seed=7)
    tracker = make_tracker(name, venv.params, N, **FAST.get(name, {}))
    assert isinstance(tracker, Tracker) and tracker.num_envs == N and tracker.steers_by in STEERS_BY
    tracker.reset_from(venv, range(N))
    singles, agents = [], []
    for k in range(N):
        env = gym.make("Sph4StraightPath-v0", backend=backend)
        env.reset(options=venv.task(k).to_paper())
        agent = EnvTracker(name, **FAST.get(name, {}))
        agent.reset(env)
        singles.append(env)
        agents.append(agent)
    for _ in range(8):
        actions = tracker.act_on(venv)
        assert actions.shape == (N, 4) and np.all(np.abs(actions) <= 1.0 + 1e-9)
        for k in range(N):
            np.testing.assert_allclose(actions[k], agents[k].act(None, singles[k]), rtol=0, atol=1e-9)
            singles[k].step(actions[k])
        venv.step(actions)


@pytest.mark.parametrize("name", ["geometric", "paper_ik"])
def test_the_state_round_trips_through_get_state(name):
    venv = Sph4StraightPathVectorEnv(N, max_episode_steps=200)
    venv.reset(seed=2)
    tracker = make_tracker(name, venv.params, N)
    tracker.reset_from(venv, range(N))
    venv.step(tracker.act_on(venv))
    state = tracker.get_state()
    expected = tracker.act_on(venv)
    other = make_tracker(name, venv.params, N)  # never reset: all of its state comes from set_state
    other.set_state(state)
    np.testing.assert_array_equal(other.act_on(venv), expected)


def test_refusals_name_the_value():
    params = Sph4StraightPathVectorEnv(1).params
    with pytest.raises(ValueError, match="unknown tracker 'ik'; trackers are"):
        make_tracker("ik", params)
    with pytest.raises(ValueError, match="cartesian_speed = -1.0"):
        EnvTracker("clik", cartesian_speed=-1.0)
    with pytest.raises(TypeError):
        make_tracker("geometric", params, follow=True)
    with pytest.raises(ValueError, match=r"q must have shape \(2, 4\), got \(3, 4\)"):
        make_tracker("paper_ik", params, 2).act(np.zeros((3, 4)))
