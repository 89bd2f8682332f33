"""agents.evaluation.curves and scripts/plot_learning_curves.py on hand-written progress.csv files (the columns
a training run writes)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from agents.evaluation import curves
from agents.support.errors import RunDataError, RunFolderError

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "plot_learning_curves.py"
FIELDS = ["time/total_timesteps", "train/std", "eval/success_rate", "eval/mean_deviation_mm", "eval/mean_ep_length"]


def write_run(folder, rows, imitation_steps=None):
    folder.mkdir()
    with open(folder / "progress.csv", "w", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        w.writeheader()
        for steps, success in rows:
            w.writerow({"time/total_timesteps": steps, "train/std": 0.5})  # a training row: no validation
            w.writerow({"time/total_timesteps": steps, "eval/success_rate": success, "eval/mean_deviation_mm": 2.0,
                        "eval/mean_ep_length": 80})
    if imitation_steps is not None:
        (folder / "summary.json").write_text(json.dumps({"imitation": {"imitation/env_steps": imitation_steps}}))
    return folder


def test_reach_table_and_png(tmp_path):
    scratch = write_run(tmp_path / "scratch", [(1000, 0.1), (2000, 0.5), (3000, 0.9)])
    warm = write_run(tmp_path / "warm", [(500, 0.6), (800, 0.9), (1200, 1.0)], imitation_steps=100)
    runs = [curves.read_curve(scratch), curves.read_curve(warm, "BC+PPO")]
    # default level: the first run's final success (0.9); the warm run gets there at 800 PPO + 100 imitation steps
    rows, table = curves.reach_table(runs, runs[0].success[-1])
    assert [r["first_reach"] for r in rows] == [3000, 900]
    assert rows[1]["run"] == "BC+PPO" and rows[1]["fraction_of_first"] == pytest.approx(0.3)
    assert "| BC+PPO | 100 | 1,300 | 1.00 |" in table
    assert curves.first_reach(runs[0], 0.95) is None
    # the command line: the same table on stdout, the PNG written atomically
    out = tmp_path / "plots" / "curves.png"
    proc = subprocess.run([sys.executable, str(SCRIPT), str(scratch), f"{warm}=BC+PPO", "--out", str(out)],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert table in proc.stdout
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and list(out.parent.iterdir()) == [out]


def test_bad_folders_are_clear_errors(tmp_path):
    with pytest.raises(RunFolderError, match="progress.csv does not exist"):
        curves.read_curve(tmp_path)
    empty = write_run(tmp_path / "empty", [])
    with pytest.raises(RunDataError, match="no validation rows"):
        curves.read_curve(empty)


def test_run_points_interpolate_the_logged_elapsed_time_at_each_kept_checkpoint(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "summary.json").write_text(json.dumps({"num_timesteps": 4000, "train_seconds": 50.0,
                                                  "imitation": {"bc/seconds": 7.0}}))
    with open(run / "progress.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ["time/total_timesteps", "time/time_elapsed", "eval/success_rate"])
        w.writeheader()
        w.writerow({"time/total_timesteps": 1000, "time/time_elapsed": 10})
        w.writerow({"time/total_timesteps": 1500, "eval/success_rate": 0.5})  # a validation row: no time
        w.writerow({"time/total_timesteps": 3000, "time/time_elapsed": 40})
    for steps in (500, 2000, 3000, 4000):  # 4000 = the end: the final model stands for it
        (run / "checkpoints" / f"{steps:012d}").mkdir(parents=True)
        for name in ("model.zip", "config.yaml"):
            (run / "checkpoints" / f"{steps:012d}" / name).write_text("x")
    (run / "checkpoints" / f"{6000:012d}").mkdir()  # incomplete: no model
    points = curves.run_points(run)
    assert [(s, m.relative_to(run).as_posix()) for s, _, m in points] == [
        (500, "checkpoints/000000000500/model.zip"), (2000, "checkpoints/000000002000/model.zip"),
        (3000, "checkpoints/000000003000/model.zip"), (4000, "model.zip")]
    # 7 s of imitation + 0..10 s over 0..1000 steps, 10..40 s over 1000..3000, 40..50 s over 3000..4000
    assert [w for _, w, _ in points] == pytest.approx([7 + 5, 7 + 25, 7 + 40, 7 + 50])
    with pytest.raises(RunFolderError, match="summary.json does not exist"):
        curves.run_points(tmp_path / "nothing")


def test_run_points_carry_the_time_of_a_resumed_runs_earlier_segments(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "summary.json").write_text(json.dumps({"num_timesteps": 4000, "train_seconds": 30.0, "resumed_from": 2000}))
    with open(run / "progress.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ["time/total_timesteps", "time/time_elapsed"])
        w.writeheader()
        for steps, t in ((1000, 10), (2000, 20), (3000, 15)):  # interrupted at 2000 s, resumed: the clock restarts
            w.writerow({"time/total_timesteps": steps, "time/time_elapsed": t})
    (run / "checkpoints" / f"{3000:012d}").mkdir(parents=True)
    for name in ("model.zip", "config.yaml"):
        (run / "checkpoints" / f"{3000:012d}" / name).write_text("x")
    assert [(s, w) for s, w, _ in curves.run_points(run)] == [(3000, pytest.approx(35.0)), (4000, pytest.approx(50.0))]
