"""The speed–accuracy frontier (agents.evaluation.frontier, ``scripts/evaluate.py --frontier``): dominance by hand,
the JSON and report of a frontier run with a saved model, and the CLIK settings it sweeps."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents import evaluation as evaluate
from agents.evaluation.frontier import CLIK_REFERENCES, FRONTIER_METRICS, dominators, frontier_agents
from agents.trackers import EnvTracker
from agents.training import build_model, config_from_dict, save_config
from agents.training.checkpoints import save_pair
from agents.training.envs import make_train_env

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "evaluate.py"
TASKS = [{"q_initial": [100, 120, 110, 30], "q_goal": [10, 40, -15, 120]},
         {"q_initial": [45, 200, 20, 100], "q_goal": [90, 100, 30, 250]}]


def point(agent, success, mean, largest, steps, speed=None):
    return {"agent": agent, "cartesian_speed": speed, "success_rate": success, "mean_deviation_mm": mean,
            "max_deviation_mm": largest, "episode_length": steps}


def test_dominance_needs_no_worse_on_all_three_and_better_on_one():
    model = point("model", 0.9, 1.0, 2.0, 40.0)
    faster_and_tighter = point("clik-projection", 0.9, 0.5, 3.0, 30.0, 200.0)  # mean yes, largest no
    slower = point("clik-clock", 1.0, 0.1, 0.2, 41.0, 50.0)
    less_successful = point("clik-clock", 0.8, 0.1, 0.2, 20.0, 400.0)
    equal = point("paper_ik", 0.9, 1.0, 2.0, 40.0)
    classical = [faster_and_tighter, slower, less_successful, equal]
    assert dominators(model, classical, "mean_deviation_mm") == [faster_and_tighter]
    assert dominators(model, classical, "max_deviation_mm") == []


def test_the_frontier_sweeps_clik_over_speeds_and_both_references():
    agents = frontier_agents((100.0, 300.0))
    assert [a.name for a in agents] == ["clik-clock-100", "clik-clock-300", "clik-projection-100",
                                        "clik-projection-300", "paper_ik", "paper_ik_safe"]
    assert {a.options["reference"] for a in agents[:-2]} == set(CLIK_REFERENCES)
    assert [a.name for a in frontier_agents((100.0,), backend="mujoco")][-3:] == ["paper_ik", "paper_ik_safe",
                                                                                  "paper_ik_servo"]
    with pytest.raises(ValueError, match="cartesian_speed"):
        EnvTracker("clik", cartesian_speed=-1.0)


@pytest.fixture(scope="module")
def saved_model(tmp_path_factory):
    cfg = config_from_dict({"train": {"n_envs": 2, "verbose": 0}, "ppo": {"n_steps": 8, "batch_size": 16},
                            "policy": {"net_arch": [8]}})
    vecnorm = make_train_env(cfg)
    vecnorm.reset()
    for _ in range(5):
        vecnorm.step(np.zeros((2, 4), dtype=np.float32))
    run = tmp_path_factory.mktemp("run")
    save_pair(run, build_model(cfg, vecnorm), vecnorm)
    save_config(cfg, run / "config.yaml")
    return run / "model.zip"


def test_a_frontier_run_places_the_model_among_the_classical_points(saved_model, tmp_path):
    result = evaluate.evaluate([saved_model], ["clik"], tasks=TASKS, out=tmp_path, frontier=True,
                               frontier_speeds=(100.0, 300.0))
    points = result["frontier"]
    assert [p["agent"] for p in points] == ["model", "clik-clock", "clik-clock", "clik-projection",
                                            "clik-projection", "paper_ik", "paper_ik_safe"]
    assert [p["cartesian_speed"] for p in points] == [None, 100.0, 300.0, 100.0, 300.0, None, None]
    for p in points:
        assert set(p) == {"agent", "cartesian_speed", *FRONTIER_METRICS}
    # the default CLIK baseline is the clock reference at 100 mm/s: the same episodes as its frontier point
    assert points[1]["mean_deviation_mm"] == result["agents"]["clik"]["mean_deviation_mm"]
    # dominance as a hand check on the returned points
    classical = points[1:]
    m = points[0]
    for metric in ("mean_deviation_mm", "max_deviation_mm"):
        expected = [c for c in classical
                    if c["success_rate"] >= m["success_rate"] and c["episode_length"] <= m["episode_length"]
                    and c[metric] <= m[metric]
                    and (c["success_rate"] > m["success_rate"] or c["episode_length"] < m["episode_length"]
                         or c[metric] < m[metric])]
        assert len(result["dominated_by"]["model"][metric]) == len(expected)
    report = (tmp_path / "eval.md").read_text()
    assert "## Speed–accuracy frontier" in report and "- model, on time and mean deviation: dominated by" in report
    for name in ("frontier_mean.png", "frontier_largest.png"):
        assert (tmp_path / name).read_bytes().startswith(b"\x89PNG\r\n\x1a\n")


def test_the_command_line_prints_the_frontier_in_json(tmp_path):
    task_file = tmp_path / "tasks.json"
    task_file.write_text(json.dumps(TASKS[:1]))
    proc = subprocess.run([sys.executable, str(SCRIPT), "--agents", "--tasks", str(task_file), "--frontier",
                           "--no-plots", "--json", "--out", str(tmp_path / "eval")],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert len(result["frontier"]) == 2 * 8 + 2 and result["dominated_by"] == {}
    assert result["agents"] == {}
