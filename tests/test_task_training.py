"""Training and evaluation in the task-space action mode (``env.action_mode: task``): the key reaches every env a
run builds, the combinations it cannot take are refused naming them, and a task-mode model is evaluated in its own
mode beside trackers acting in joints, under one set of env settings."""

from __future__ import annotations

import numpy as np
import pytest
from tiny_config import tiny_config

from agents import training as train
from agents.evaluation import evaluate
from agents.evaluation.agents import ModelAgent
from agents.evaluation.episodes import agent_env_kwargs, run_agents
from agents.trackers import EnvTracker
from agents.training.envs import make_single_env, make_train_env, make_validation_env

TASK = {"q_initial": [100, 120, 110, 30], "q_goal": [10, 40, -15, 120]}


def test_the_action_mode_reaches_the_training_and_validation_envs():
    cfg = tiny_config(env={"action_mode": "task"})
    assert train.env_kwargs(cfg)["action_mode"] == train.env_kwargs(cfg, training=True)["action_mode"] == "task"
    assert make_train_env(cfg).action_space.shape == (2,)
    assert make_validation_env(cfg).action_space.shape == (2,)
    assert make_single_env(cfg).unwrapped.action_mode == "task"
    assert make_train_env(tiny_config()).action_space.shape == (4,)  # the default: joints


@pytest.mark.parametrize(("sections", "match"), [
    ({"env": {"action_mode": "cartesian"}}, r"env.action_mode = 'cartesian' must be one of \['joints', 'task'\]"),
    ({"env": {"action_mode": "task"}, "policy": {"residual": "paper_ik"}},
     r"policy.residual = 'paper_ik' needs env.action_mode = joints"),
    ({"env": {"action_mode": "task"}, "bc": {"enabled": True}}, r"bc.enabled = true needs env.action_mode = joints"),
])
def test_what_task_mode_cannot_take_is_refused_naming_it(sections, match):
    with pytest.raises(train.ConfigError, match=match):
        tiny_config(**sections)


def test_a_task_mode_model_is_evaluated_in_its_mode_beside_joint_trackers(tmp_path):
    """The final report runs the model in task mode and paper_ik in joints, on the same tasks and reward weights;
    the model, loaded again, reads its mode from its config.yaml."""
    cfg = tiny_config(env={"action_mode": "task"}, eval={"final": True, "final_n_tasks": 2, "final_plots": False,
                                                         "final_baselines": ["paper_ik"]})
    result = train.train(cfg, tmp_path)
    assert set(result.summary["final_eval"]) == {"model", "paper_ik"}
    agent = ModelAgent(tmp_path / "model.zip")
    assert agent.action_mode == "task" and agent.model.action_space.shape == (2,)
    tracker = EnvTracker("paper_ik")
    env_kwargs = train.env_kwargs(cfg)
    assert agent_env_kwargs(env_kwargs, tracker)["action_mode"] == "joints"
    assert agent_env_kwargs(env_kwargs, agent) == env_kwargs
    ran = run_agents([agent, tracker], [TASK], env_kwargs=env_kwargs)
    assert np.isfinite(ran["model"]["metrics"]["mean_return"])
    # in task mode the tip stays on the line on the analytic backend, whatever the policy
    assert ran["model"]["metrics"]["mean_deviation_mm"] < 1e-6
    report = evaluate([tmp_path / "model.zip"], ["paper_ik"], tasks=[TASK], out=tmp_path / "eval2", plots=False)
    assert report["agents"]["model"]["mean_deviation_mm"] < 1e-6
