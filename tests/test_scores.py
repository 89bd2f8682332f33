"""The normalized score (``agents.evaluation.scores``): D4RL's scale, 0 = uniformly random actions, 100 = the
reference tracker, each measured on the evaluation's own tasks; checked against its definition and against the two
returns measured here by plain ``env.step`` loops."""

from __future__ import annotations

import csv
import json
import math

import gymnasium as gym
import numpy as np
import pytest

from agents.evaluation import default_tasks, evaluate
from agents.evaluation.scores import (
    MUJOCO_REFERENCES,
    RandomAgent,
    normalized_score,
    reference_agents,
    score_references,
)
from agents.trackers import EnvTracker
from sph4_env import ENV_ID


def _returns(agent, tasks, seed, **env_kwargs) -> list[float]:
    """Each task's undiscounted return, by a plain loop (task i reset with seed + i, as an evaluation runs it)."""
    env = gym.make(ENV_ID, max_episode_steps=200, **env_kwargs)
    out = []
    for i, task in enumerate(tasks):
        obs, _ = env.reset(seed=seed + i, options={"q_initial": task["q_initial"], "q_goal": task["q_goal"]})
        agent.reset(env)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(agent.act(obs, env))
            total, done = total + float(reward), terminated or truncated
        out.append(total)
    env.close()
    return out


def test_the_score_is_the_definition_and_refuses_a_scale_without_a_unit():
    assert normalized_score(-50.0, -50.0, 150.0) == 0.0
    assert normalized_score(150.0, -50.0, 150.0) == 100.0
    assert normalized_score(50.0, -50.0, 150.0) == pytest.approx(50.0)
    assert normalized_score(250.0, -50.0, 150.0) == pytest.approx(150.0)  # above the reference: above 100
    with pytest.raises(ValueError, match=r"reference_return = 1.0 must exceed random_return = 1.0"):
        normalized_score(0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match=r"mean_return = nan must be finite"):
        normalized_score(math.nan, 0.0, 1.0)
    assert reference_agents("analytic") == ("paper_ik_optimal",) and reference_agents("mujoco") == MUJOCO_REFERENCES
    with pytest.raises(ValueError, match="backend = 'pybullet'"):
        reference_agents("pybullet")


def test_the_random_agent_is_the_action_box_seeded_per_episode():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    agent = RandomAgent()
    episodes = []
    for k in range(2):
        agent.reset(env)
        actions = np.stack([agent.act(None, env) for _ in range(5)])
        box = gym.spaces.Box(-1.0, 1.0, (4,), np.float32, seed=np.random.default_rng([0, k]))  # written out
        np.testing.assert_array_equal(actions, np.stack([box.sample() for _ in range(5)]))
        assert actions.dtype == np.float32 and np.all(np.abs(actions) <= 1.0)
        episodes.append(actions)
    assert not np.array_equal(*episodes)
    with pytest.raises(RuntimeError, match="before reset"):
        RandomAgent().act(None, env)
    with pytest.raises(ValueError, match="seed = -1"):
        RandomAgent(-1)


def test_every_report_scores_every_agent_on_the_scale_measured_on_its_own_tasks(tmp_path):
    tasks = default_tasks(seed=11, n_tasks=3)[2:]  # 3 sampled tasks, no paper case
    result = evaluate([], ["paper_ik", "random"], tasks=tasks, seed=5, out=tmp_path, plots=False)
    scale = result["scores"]
    random_returns = _returns(RandomAgent(), tasks, 5)
    optimal_returns = _returns(EnvTracker("paper_ik_optimal"), tasks, 5)  # run by the evaluation, not asked for
    assert scale["random_return"] == pytest.approx(np.mean(random_returns), rel=1e-12)
    assert scale["reference_return"] == pytest.approx(np.mean(optimal_returns), rel=1e-12)
    assert (scale["reference_agent"], scale["n_tasks"], scale["seed"]) == ("paper_ik_optimal", 3, 5)
    paper_ik = np.mean(_returns(EnvTracker("paper_ik"), tasks, 5))
    expected = 100 * (paper_ik - np.mean(random_returns)) / (np.mean(optimal_returns) - np.mean(random_returns))
    assert result["agents"]["paper_ik"]["normalized_score"] == pytest.approx(expected, rel=1e-9)
    assert result["agents"]["random"]["normalized_score"] == pytest.approx(0.0, abs=1e-9)
    assert json.loads((tmp_path / "scores.json").read_text()) == scale
    with open(tmp_path / "eval.csv") as f:
        rows = {row["agent"]: row for row in csv.DictReader(f)}
    assert float(rows["paper_ik"]["normalized_score"]) == result["agents"]["paper_ik"]["normalized_score"]
    report = (tmp_path / "eval.md").read_text()
    assert "## Normalized score" in report and f"{scale['reference_return']:.2f}" in report

    # the reference among the agents: its score is 100, and it ran once
    again = evaluate([], ["paper_ik_optimal"], tasks=tasks, seed=5, out=tmp_path / "again", plots=False)
    assert again["agents"]["paper_ik_optimal"]["normalized_score"] == pytest.approx(100.0, abs=1e-9)
    off = evaluate([], ["paper_ik"], tasks=tasks, seed=5, out=tmp_path / "off", plots=False, scores=False)
    assert "scores" not in off and "normalized_score" not in off["agents"]["paper_ik"]
    assert not (tmp_path / "off" / "scores.json").exists()


def test_on_mujoco_the_reference_is_the_best_classical_tracker_on_that_plant():
    tasks = default_tasks(seed=11, n_tasks=3)[2:3]
    scale = score_references(tasks, env_kwargs={"backend": "mujoco"}, seed=5)
    candidates = {name: float(np.mean(_returns(EnvTracker(name), tasks, 5, backend="mujoco")))
                  for name in MUJOCO_REFERENCES}
    assert scale["candidates"] == pytest.approx(candidates, rel=1e-12)
    assert scale["reference_agent"] == max(candidates, key=candidates.get)
    assert scale["reference_return"] == max(candidates.values())


def test_a_reference_run_is_read_back_from_the_cache_only_for_the_same_tasks_settings_and_seed(tmp_path, monkeypatch):
    from agents.evaluation import episodes

    monkeypatch.setenv("SPH4_SCORES_CACHE", str(tmp_path / "cache"))
    tasks = default_tasks(seed=11, n_tasks=3)[2:4]
    first = score_references(tasks, seed=5)
    assert len(list((tmp_path / "cache").glob("*.json"))) == 2  # random and paper_ik_optimal

    def no_run(*args, **kwargs):
        raise AssertionError("ran an agent the cache holds")

    monkeypatch.setattr(episodes, "run_agents", no_run)
    assert score_references(tasks, seed=5) == first
    for changed in ({"seed": 6}, {"env_kwargs": {"reward_weights": {"deviation": 1.0}}}):
        with pytest.raises(AssertionError, match="ran an agent"):
            score_references(tasks, **{"seed": 5, **changed})
    monkeypatch.setenv("SPH4_SCORES_CACHE", "off")
    with pytest.raises(AssertionError, match="ran an agent"):
        score_references(tasks, seed=5)
