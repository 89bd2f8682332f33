"""agents.evaluation and scripts/evaluate.py: the --json schema on the baselines, task files, a saved model with
its VecNormalize, the report files and plots (never overwritten silently), determinism, and the metric
definitions on known episodes."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents import evaluation as evaluate
from agents.support.errors import ReportExistsError, TaskFileError
from agents.training import config_from_dict, save_config
from agents.training.checkpoints import save_pair
from agents.training.envs import make_train_env

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
EVALUATE_SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "evaluate.py"

THREE_TASKS = [
    {"q_initial": [100, 120, 110, 30], "q_goal": [10, 40, -15, 120]},
    {"q_initial": [300, 0, 80, 30], "q_goal": [47, 400, -75, 100]},
    {"q_initial": [45, 200, 20, 100], "q_goal": [90, 100, 30, 250]},
]


@pytest.fixture(scope="module")
def task_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("tasks") / "tasks.json"
    path.write_text(json.dumps(THREE_TASKS))
    return path


def run_script(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(EVALUATE_SCRIPT), *args], capture_output=True, text=True,
                          timeout=300, check=False)


def test_json_schema_on_the_baselines(task_file, tmp_path):
    proc = run_script("--agents", "geometric", "clik", "--tasks", str(task_file), "--out", str(tmp_path), "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert set(result["agents"]) == {"geometric", "clik"}
    assert result["n_tasks"] == 3
    for name, metrics in result["agents"].items():
        assert set(metrics) == {*evaluate.METRICS, "normalized_score"}, name
        assert all(isinstance(v, (int, float)) and math.isfinite(v) for v in metrics.values())
        assert 0.0 <= metrics["success_rate"] <= 1.0
        assert metrics["max_deviation_mm"] >= metrics["mean_deviation_mm"] >= 0.0
        assert 0.0 <= metrics["max_joint_step_ratio"] <= 1.0 + 1e-9
        assert 1 <= metrics["episode_length"] <= 200
    # the expert follows its plan to the goal; the paper's cases are plannable
    assert result["agents"]["geometric"]["success_rate"] == 1.0
    assert set(result["scores"]) == {"random_return", "reference_return", "reference_agent", "candidates", "backend",
                                     "n_tasks", "seed"}
    for name in ("eval.md", "eval.csv", "episodes.csv", "scores.json", "path_3d.png", "deviation.png",
                 "singular_distance.png"):
        assert (tmp_path / name).is_file(), name
    assert (tmp_path / "path_3d.png").read_bytes().startswith(PNG_SIGNATURE)
    table = (tmp_path / "eval.md").read_text()
    assert "| geometric |" in table and "| clik |" in table
    assert len((tmp_path / "episodes.csv").read_text().splitlines()) == 1 + 2 * 3


def test_deterministic_for_a_seed(tmp_path):
    kwargs = {"baselines": ["geometric", "clik"], "n_tasks": 2, "seed": 11, "plots": False}
    a = evaluate.evaluate(out=tmp_path / "a", **kwargs)
    b = evaluate.evaluate(out=tmp_path / "b", **kwargs)
    assert a["agents"] == b["agents"]
    assert a["n_tasks"] == 4  # the paper's two cases + 2 sampled


def test_a_saved_model_is_evaluated_with_its_normalisation(tmp_path, task_file):
    from agents.training import build_model

    cfg = config_from_dict({"train": {"n_envs": 2, "verbose": 0}, "ppo": {"n_steps": 8, "batch_size": 16},
                            "policy": {"net_arch": [8]}})
    vecnorm = make_train_env(cfg)
    vecnorm.reset()
    for _ in range(5):
        vecnorm.step(np.zeros((2, 4), dtype=np.float32))  # some statistics
    model = build_model(cfg, vecnorm)
    run = tmp_path / "run"
    save_pair(run, model, vecnorm)
    save_config(cfg, run / "config.yaml")
    agent = evaluate.ModelAgent(run / "model.zip")
    assert agent.obs_rms is not None and agent.features.fine_mm == cfg.policy.fine_features_mm
    np.testing.assert_allclose(agent.obs_rms.mean, vecnorm.obs_rms.mean)
    obs = np.random.default_rng(0).uniform(-1, 1, (3, 24)).astype(np.float32)
    np.testing.assert_array_equal(agent.normalize(obs), vecnorm.normalize_obs(agent.features(obs)))
    result = evaluate.evaluate([run / "model.zip"], ["geometric"], tasks=evaluate.load_tasks(task_file), plots=False)
    assert set(result["agents"]) == {"model", "geometric"}
    assert (run / "eval" / "eval.md").is_file()  # default out: beside the model
    # two models with the same stem get their folder as prefix; the same model twice is an error
    save_pair(tmp_path / "run2", model, vecnorm)
    with pytest.raises(ValueError, match="fine_features_mm"):  # 30 inputs, and no config.yaml to say why
        evaluate.ModelAgent(tmp_path / "run2" / "model.zip")
    save_config(cfg, tmp_path / "run2" / "config.yaml")
    agents = evaluate.build_agents([run / "model.zip", tmp_path / "run2" / "model.zip"], [])
    assert [a.name for a in agents] == ["run/model", "run2/model"]
    with pytest.raises(ValueError, match="collide"):
        evaluate.build_agents([run / "model.zip", run / "model.zip"], [])


def test_task_file_errors(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps([{"q_initial": [1, 2, 3], "q_goal": [1, 2, 3, 4]}]))
    with pytest.raises(TaskFileError, match="q_initial must be 4 numbers"):
        evaluate.load_tasks(bad)
    bad.write_text(json.dumps([{"q_initial": [1, 2, 3, 4]}]))
    with pytest.raises(TaskFileError, match="exactly 'q_initial' and 'q_goal'"):
        evaluate.load_tasks(bad)
    bad.write_text("{}")
    with pytest.raises(TaskFileError, match="non-empty JSON list"):
        evaluate.load_tasks(bad)
    bad.write_text("[{'q_initial': ")
    with pytest.raises(TaskFileError, match="is not JSON"):
        evaluate.load_tasks(bad)
    with pytest.raises(TaskFileError, match="does not exist"):
        evaluate.load_tasks(tmp_path / "missing.json")
    # a well-formed task the env cannot run is refused before any agent runs, naming it
    bad.write_text(json.dumps([THREE_TASKS[0], {"q_initial": [0, 500, 0, 0], "q_goal": [0, 0, 0, 100]}]))
    with pytest.raises(TaskFileError, match=r"task 1 .*q2 = 500 mm is outside the allowed range \[0 mm, 400 mm\]"):
        evaluate.evaluate([], ["clik"], tasks=evaluate.load_tasks(bad), out=tmp_path / "never", plots=False)
    assert not (tmp_path / "never").exists()


def test_a_report_is_never_overwritten_silently(tmp_path):
    """An --out that holds a report needs --force; the default folder moves on to eval-2 instead."""
    kwargs = {"baselines": ["clik"], "tasks": THREE_TASKS[:1], "plots": False}
    first = evaluate.evaluate(out=tmp_path / "eval", **kwargs)
    with pytest.raises(ReportExistsError, match="already holds a report .* pass --force"):
        evaluate.evaluate(out=tmp_path / "eval", **kwargs)
    assert evaluate.evaluate(out=tmp_path / "eval", force=True, **kwargs)["report"] == first["report"]
    assert evaluate.report_folder(None, tmp_path / "fresh") == tmp_path / "fresh"
    with pytest.warns(UserWarning, match="already holds a report: writing this one to .*eval-2"):
        assert evaluate.report_folder(None, tmp_path / "eval") == tmp_path / "eval-2"
    assert evaluate.report_folder(None, tmp_path / "eval", force=True) == tmp_path / "eval"


def test_metric_definitions_on_a_known_episode():
    """An agent that only turns q1 at full speed: every step moves q1 by 4.5 degrees and nothing else."""

    class TurnQ1:
        name = "turn"

        def reset(self, env):
            pass

        def act(self, obs, env):
            return np.array([1.0, 0.0, 0.0, 0.0])

    env = evaluate.make_eval_env({"max_episode_steps": 10})
    record = evaluate.run_episode(env, TurnQ1(), THREE_TASKS[2])
    assert record.length == 10 and not record.success
    assert record.max_joint_step == pytest.approx(4.5)  # degrees: 90 deg/s * 0.05 s
    assert record.max_joint_step_ratio == pytest.approx(1.0)
    assert record.limit_contacts == 0
    assert record.tip.shape == (11, 3) and record.deviation.shape == (10,)
    np.testing.assert_allclose(record.final_error_mm, np.linalg.norm(record.tip[-1] - record.line[1]))
    summary = evaluate.summarize([record])
    assert summary["mean_deviation_mm"] == pytest.approx(record.deviation.mean())
    assert summary["episode_length"] == 10
    # a slide held on its stop counts a limit contact per step
    record = evaluate.run_episode(env, type("Down", (TurnQ1,), {"act": lambda s, o, e: np.array([0, -1.0, 0, 0])})(),
                                  THREE_TASKS[1])  # starts at q2 = 0
    assert record.limit_contacts == record.length


def test_animations_of_the_paper_cases(tmp_path):
    """``animations``: one GIF per paper case and agent, one frame per step plus the first, listed in eval.md."""
    import imageio.v3 as iio

    result = evaluate.evaluate([], ["paper_ik"], tasks=[dict(c) for c in evaluate.PAPER_CASES], out=tmp_path,
                               plots=False, animations=True)
    with open(tmp_path / "episodes.csv") as f:
        lengths = [int(line.split(",")[3]) for line in f.read().splitlines()[1:]]
    for k in range(2):
        frames = iio.imread(tmp_path / f"case{k}_paper_ik.gif")
        assert frames.shape[0] == lengths[k] + 1 and frames.shape[-1] == 3
    assert "[paper_ik](case0_paper_ik.gif)" in Path(result["report"]).read_text()
