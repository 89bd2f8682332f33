"""Smoke tests of the workspace plot and scripts/bench.py: they run, with small sizes, and write what they
promise (a real PNG; one JSON object with the documented keys). Timings are not checked."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sph4_env.plots.workspace import WorkspacePlotOptions, plot_workspace
from sph4_env.singular import catalogue

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MIN_PNG_BYTES = 5_000  # an empty figure of this size is already larger; a blank/truncated file is not




def test_plot_workspace_writes_a_png(tmp_path):
    out = tmp_path / "sub" / "workspace.png"
    written = plot_workspace(out, WorkspacePlotOptions(samples=5000, cloud=300, grid=9, dpi=50))
    assert written == out and out.is_file()
    data = out.read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    assert len(data) > MIN_PNG_BYTES
    assert [p.name for p in out.parent.iterdir()] == [out.name]  # the temporary file was renamed, not left
    # the command line maps its flags onto the same options
    again = tmp_path / "cli.png"
    subprocess.run([sys.executable, str(SCRIPTS / "plot_workspace.py"), "--out", str(again), "--samples", "5000",
                    "--cloud", "300", "--grid", "9", "--dpi", "50"], check=True, capture_output=True, timeout=120)
    assert again.read_bytes().startswith(PNG_SIGNATURE)


def test_bench_singular_json():
    cmd = [sys.executable, str(SCRIPTS / "bench.py"), "--only", "singular", "--json", "--repeat", "1",
           "--batch", "500", "--min-time", "0.001"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=True)
    result = json.loads(proc.stdout)  # stdout holds the JSON object only; the table went to stderr
    keys = ("numpy_call_us", "singular_distance_single_us", "singular_distance_fast_single_us",
            "singular_distance_batch_us_per_config")
    for key in keys:
        assert result[key] > 0, key
    assert result["n_minimal_sets"] == len(catalogue().minimal_sets())
    assert "fk_single_us" not in result  # --only singular ran nothing else
    assert "singular_distance_single_us" in proc.stderr


def test_bench_env_and_vector_json():
    """The env and vector parts on small sizes: every documented key, the per-N objects keyed by N."""
    cmd = [sys.executable, str(SCRIPTS / "bench.py"), "--only", "env", "--only", "vector", "--json", "--repeat", "1",
           "--batch", "128", "--min-time", "0.001", "--round-time", "0.005"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=True)
    result = json.loads(proc.stdout)
    for key in ("env_step_us", "pendulum_step_us", "env_reset_us", "env_over_pendulum", "env_task_step_us",
                "env_task_over_pendulum", "env_goal_step_us", "env_goal_over_env", "vector_peak_memory_mb_128"):
        assert result[key] > 0, key
    for key in ("reacher_step_us", "env_over_reacher"):  # null where Reacher-v5 cannot be made (no mujoco/imageio)
        assert result[key] is None or result[key] > 0, key
    assert result["vector_rss_delta_mb_128"] is None or result["vector_rss_delta_mb_128"] >= 0
    sizes = ["1", "64", "128"]  # (1, 64, 4096) capped by --batch
    for key in ("vector_steps_per_s", "sync_vector_steps_per_s", "vector_over_sync"):
        assert sorted(result[key], key=int) == sizes, key
        assert all(v > 0 for v in result[key].values()), key
    assert result["policy_features_us"]["64"] > 0 and result["policy_features_over_vector_step"]["64"] > 0
    assert "fk_single_us" not in result
    assert "vector_steps_per_s[4096]" not in proc.stderr and "vector_steps_per_s[128]" in proc.stderr


def test_bench_mujoco_json():
    """The MuJoCo part: its step and Reacher-v5's (the issue's keys), the ratio, the mujoco.batch figures."""
    cmd = [sys.executable, str(SCRIPTS / "bench.py"), "--only", "mujoco", "--json", "--repeat", "1",
           "--round-time", "0.005", "--batch", "8"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=True)
    result = json.loads(proc.stdout)
    for key in ("mujoco_step_us", "reacher_step_us", "mujoco_over_reacher", "mujoco_loop_physics_us",
                "mujoco_vector_steps_per_s", "mujoco_sync_vector_steps_per_s", "mujoco_vector_over_sync"):
        assert result[key] > 0, key
    assert result["mujoco_over_reacher"] == pytest.approx(result["mujoco_step_us"] / result["reacher_step_us"],
                                                          rel=1e-9)  # one round: the median is that round's
    assert set(result["mujoco_batch_speedup"]) >= {"1"} and all(v > 0 for v in result["mujoco_batch_speedup"].values())
    assert "(bit-identical: True)" in proc.stderr


def test_bench_trackers_json():
    """The trackers part: the batched experts per arm, and their ratios against each other and a vector step."""
    cmd = [sys.executable, str(SCRIPTS / "bench.py"), "--only", "trackers", "--json", "--repeat", "1", "--min-time", "0.01"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=True)
    result = json.loads(proc.stdout)
    for key in ("paper_ik_us_per_arm", "clik_batch_us_per_arm", "paper_ik_over_clik_batch", "paper_ik_over_vector_step"):
        assert result[key] > 0, key
    assert result["paper_ik_over_clik_batch"] == pytest.approx(
        result["paper_ik_us_per_arm"] / result["clik_batch_us_per_arm"], rel=1e-9)


def test_bench_train_json():
    """The train part: the default config's PPO and imitation throughput and SB3's Pendulum-v1 reference."""
    cmd = [sys.executable, str(SCRIPTS / "bench.py"), "--only", "train", "--json", "--train-steps", "8192",
           "--imitation-episodes", "32", "--torch-threads", "1"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=True)
    result = json.loads(proc.stdout)
    for key in ("ppo_env_steps_per_s", "imitation_env_steps_per_s", "imitation_rollout_env_steps_per_s",
                "sb3_ppo_reference_steps_per_s", "ppo_over_reference"):
        assert result[key] > 0, key
    assert result["imitation_rollout_env_steps_per_s"] > result["imitation_env_steps_per_s"]  # a part of its time
    assert result["ppo_over_reference"] == pytest.approx(
        result["ppo_env_steps_per_s"] / result["sb3_ppo_reference_steps_per_s"], rel=1e-9)
    assert "ppo_env_steps_per_s" in proc.stderr
