"""agents.evaluation.curves and scripts/plot_learning_curves.py on hand-written progress.csv files (the columns
a training run writes)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from agents.errors import RunDataError, RunFolderError
from agents.evaluation import curves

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
