"""SAC, TD3 and TQC in the training library: a tiny run of each writes the run folder PPO's does (checkpoints with
the replay buffer, validation, the final report loading the model by its algorithm), a run resumed from a
checkpoint equals the uninterrupted one bit for bit, and the config refuses what only PPO has."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch as th
from tiny_config import tiny_config

from agents import training as train
from agents.evaluation import ModelAgent
from agents.support.errors import ConfigError
from agents.training.algorithms import algorithm_class
from agents.training.checkpoints import latest_checkpoint

OFF = {"learning_starts": 200, "buffer_size": 5000, "batch_size": 64}


def _cfg(algo: str, **sections):
    base = {"train": {"algo": algo, "total_timesteps": 1024, "n_envs": 4, "checkpoint_freq": 512},
            "offpolicy": dict(OFF), "policy": {"log_std_final": None}}
    for name, values in sections.items():
        base.setdefault(name, {}).update(values)
    return tiny_config(**base)


def _parameters(model) -> np.ndarray:
    return th.cat([p.detach().flatten() for p in model.policy.parameters()]).numpy()


@pytest.mark.parametrize("algo", ["sac", "td3", "tqc"])
def test_tiny_run_of_each_off_policy_algorithm(tmp_path, algo):
    entropy = {} if algo == "td3" else {"target_entropy": -6.5}  # SAC, TQC: "auto" tunes to it
    cfg = _cfg(algo, eval={"freq": 512, "n_tasks": 2, "final": True, "final_n_tasks": 2, "final_plots": False,
                           "final_baselines": []}, offpolicy=entropy)
    result = train.train(cfg, tmp_path / algo)
    assert result.summary["num_timesteps"] == 1024
    ckpt = latest_checkpoint(tmp_path / algo)
    assert int(ckpt.name) == 1024 and (ckpt / "replay_buffer.pkl").is_file()
    assert (tmp_path / algo / "evaluations.npz").is_file() and (tmp_path / algo / "best" / "model.zip").is_file()
    assert set(result.summary["final_eval"]) == {"model"}  # the report loaded the model as its algorithm
    agent = ModelAgent(tmp_path / algo / "model.zip")
    assert agent.algo == algo and isinstance(agent.model, algorithm_class(algo))
    if entropy:
        assert agent.model.target_entropy == -6.5 and agent.model.ent_coef == "auto"
    assert "model" in (tmp_path / algo / "eval" / "eval.md").read_text()


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_resume_from_a_checkpoint_equals_the_uninterrupted_run(tmp_path, algo):
    cfg = _cfg(algo)
    straight = tmp_path / "straight"
    train.train(cfg, straight)
    cut = tmp_path / "cut"
    shutil.copytree(straight, cut)
    shutil.rmtree(cut / "checkpoints" / f"{1024:012d}")
    (cut / "checkpoints" / "latest").write_text(f"{512:012d}\n")
    result = train.train(train.resume_config(cut), cut, resume=True)
    assert result.summary["resumed_from"] == 512 and result.summary["env_state_restored"] is True
    cls = algorithm_class(algo)
    a, b = cls.load(straight / "model.zip", device="cpu"), cls.load(cut / "model.zip", device="cpu")
    assert a.num_timesteps == b.num_timesteps == 1024
    np.testing.assert_array_equal(_parameters(a), _parameters(b))
    summary = json.loads((cut / "summary.json").read_text())
    assert summary["num_timesteps"] == 1024


@pytest.mark.parametrize("key, value", [("bc.enabled", True), ("policy.residual", "paper_ik"),
                                        ("policy.log_std_final", -3.0)])
def test_ppo_only_keys_are_refused_for_off_policy(key, value):
    section, name = key.split(".")
    sections = {"bc": {"enabled": False}, "dagger": {"enabled": False}}
    sections.setdefault(section, {})[name] = value
    with pytest.raises(ConfigError, match=r"train.algo = 'sac' needs .*" + key.replace(".", r"\.")):
        _cfg("sac", **sections)
    with pytest.raises(ConfigError, match=r"train.algo = 'a2c' is not one of ppo, sac, td3, tqc"):
        _cfg("a2c")


def test_train_script_algo_flag_picks_the_config(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "train.py"
    out = tmp_path / "sac"
    args = ["--algo", "sac", "--total-timesteps", "400", "--n-envs", "2", "--out", str(out),
            "--set", "offpolicy.learning_starts=100", "--set", "offpolicy.buffer_size=1000",
            "--set", "policy.net_arch=[16, 16]", "--set", "eval.final=false", "--set", "eval.freq=0",
            "--set", "train.progress_bar=false", "--set", "train.verbose=0", "--set", "train.torch_threads=1"]
    proc = subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, timeout=300,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    saved = train.load_config(out / "config.yaml")
    assert saved.train.algo == "sac" and saved.normalize.norm_reward is False  # configs/sac.yaml's values
    assert isinstance(ModelAgent(out / "model.zip").model, algorithm_class("sac"))
    refused = subprocess.run([sys.executable, str(script), "--resume", str(out), "--algo", "td3"],
                             capture_output=True, text=True, timeout=60, check=False)
    assert refused.returncode == 2 and "drop --config / --algo / --out" in refused.stderr


@pytest.mark.parametrize("algo", ["sac", "td3", "tqc"])
def test_goal_mode_with_her_trains_checkpoints_resumes_and_reports(tmp_path, algo):
    cfg = _cfg(algo, train={"total_timesteps": 400, "n_envs": 2, "checkpoint_freq": 200},
               env={"max_episode_steps": 40}, offpolicy={"learning_starts": 150, "her": True},
               normalize={"norm_reward": False},
               policy={"fine_features_mm": 0.0, "joint_features": False, "null_features": False},
               eval={"freq": 200, "n_tasks": 2, "final": True, "final_n_tasks": 2, "final_plots": False,
                     "final_baselines": []})
    run = tmp_path / algo
    result = train.train(cfg, run)
    assert result.summary["num_timesteps"] == 400 and set(result.summary["final_eval"]) == {"model"}
    agent = ModelAgent(run / "model.zip")  # a Dict-observation policy, acting in the vector-mode evaluation env
    assert agent.goal_mode and agent.algo == algo
    resumed = train.train(train.resume_config(run, {"train": {"total_timesteps": 600}}), run, resume=True)
    assert resumed.summary["resumed_from"] == 400 and resumed.summary["num_timesteps"] == 600
    # single goal envs under a DummyVecEnv: the episodes restart on resume (as with train.subproc)
    assert resumed.summary["env_state_restored"] is False


def test_her_needs_an_off_policy_algorithm_and_no_features():
    with pytest.raises(ConfigError, match="offpolicy.her = true needs an off-policy train.algo"):
        tiny_config(offpolicy={"her": True})
    with pytest.raises(ConfigError, match=r"offpolicy.her = true needs policy.fine_features_mm = 20.0"):
        _cfg("sac", offpolicy={"her": True})
