"""The trained models shipped under models/ (ppo_analytic: the main job's; ppo_mujoco: the residual policy on
MuJoCo; ppo_task: PPO in the task-space action mode): scripts/evaluate.py --model works on each right after install,
and reproduces the run's own evaluation (models/<name>/eval/episodes.csv) on the paper's cases; evaluating it again
never replaces that committed report."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from agents.evaluation import PAPER_CASES

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_MODELS = ("ppo_analytic", "ppo_mujoco", "ppo_task")


@pytest.fixture(params=SHIPPED_MODELS)
def name(request) -> str:
    return request.param


def test_the_shipped_folder_is_complete(name):
    shipped = ROOT / "models" / name
    for file in (f"{name}.zip", "vecnormalize.pkl", "config.yaml", "README.md", "eval/eval.md",
                 "eval/episodes.csv", "summary.json"):
        assert (shipped / file).is_file(), file
    assert (shipped / f"{name}.zip").stat().st_size < 2_000_000  # a small zip


def test_evaluate_the_shipped_model_reproduces_its_recorded_episodes(tmp_path, name):
    shipped, model = ROOT / "models" / name, ROOT / "models" / name / f"{name}.zip"
    tasks = tmp_path / "paper.json"
    tasks.write_text(json.dumps([dict(c) for c in PAPER_CASES]))
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "evaluate.py"), "--model", str(model), "--tasks",
                           str(tasks), "--agents", "--out", str(tmp_path / "eval"), "--no-plots", "--json"],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    metrics = result["agents"][name]  # a model is named by its file's stem
    assert set(metrics) >= {"success_rate", "mean_deviation_mm", "max_deviation_mm", "final_error_mm",
                            "min_singular_distance", "limit_contacts", "max_joint_step", "episode_length"}
    with open(shipped / "eval" / "episodes.csv", newline="") as f:  # the paper's cases are tasks 0 and 1
        recorded = [r for r in csv.DictReader(f) if r["agent"] == "model" and int(r["task"]) < 2]
    with open(tmp_path / "eval" / "episodes.csv", newline="") as f:
        now = [r for r in csv.DictReader(f) if r["agent"] == name]
    assert len(recorded) == len(now) == 2
    for old, new in zip(recorded, now):
        assert old["success"] == new["success"] and old["length"] == new["length"]
        for key in ("mean_deviation_mm", "max_deviation_mm", "final_error_mm"):
            # deterministic: equal on this machine; the tolerance covers float differences of other CPUs' kernels
            assert float(new[key]) == pytest.approx(float(old[key]), rel=1e-3, abs=1e-6), key


def test_evaluating_the_shipped_model_keeps_its_committed_report(tmp_path):
    """The default report folder (eval/ beside the model) holds the committed report: a new evaluation without
    --out goes to a fresh folder beside it and leaves the committed files as they are."""
    import shutil

    from agents.evaluation import evaluate

    copy = tmp_path / "ppo_analytic"
    shutil.copytree(ROOT / "models" / "ppo_analytic", copy)
    before = {p.name: p.read_bytes() for p in (copy / "eval").iterdir()}
    with pytest.warns(UserWarning, match="already holds a report"):
        result = evaluate([copy / "ppo_analytic.zip"], [], tasks=[dict(PAPER_CASES[0])], plots=False)
    assert Path(result["report"]).parent == copy / "eval-2"
    assert {p.name: p.read_bytes() for p in (copy / "eval").iterdir()} == before


def test_the_task_mode_model_scores_beside_the_trackers_in_its_own_mode(tmp_path):
    """models/ppo_task acts in task mode (its config.yaml's env.action_mode), paper_ik beside it in joints, under the
    model's env settings (one set of reward weights): on a few held-out tasks it stays on the line (the analytic
    backend's task mode is exact) and finishes them, at a return near paper_ik's."""
    model_zip = ROOT / "models" / "ppo_task" / "ppo_task.zip"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "evaluate.py"), "--model", str(model_zip), "--agents",
                           "paper_ik", "--n-tasks", "4", "--seed", "99", "--trackable-only", "--out",
                           str(tmp_path / "eval"), "--no-plots", "--json"],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    model, exact = result["agents"]["ppo_task"], result["agents"]["paper_ik"]
    assert result["n_tasks"] >= 5  # the paper's two cases and the trackable ones of 4 held-out tasks
    assert model["mean_deviation_mm"] < 0.01
    assert model["success_rate"] == 1.0
    assert model["mean_return"] > exact["mean_return"] - 10.0
    assert result["scores"]["reference_agent"] == "paper_ik_optimal" and 90.0 < model["normalized_score"] <= 100.5
