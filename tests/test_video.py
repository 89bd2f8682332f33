"""Videos: Gymnasium's RecordVideo on both backends (the video extra's moviepy), and scripts/render_episode.py
--video for a baseline and a trained model, with its refusals."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

from agents.evaluation import PAPER_CASES, make_eval_env, record_video
from agents.trackers import EnvTracker

ROOT = Path(__file__).resolve().parents[1]


def _is_mp4(path: Path) -> bool:
    head = path.read_bytes()[:12]
    return len(head) == 12 and head[4:8] == b"ftyp"  # the ISO base media file format's first box


@pytest.mark.parametrize("backend", ["analytic", "mujoco"])
def test_record_video_wrapper_on_both_backends(tmp_path, backend):
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("Sph4StraightPath-v0", render_mode="rgb_array", backend=backend, max_episode_steps=15),
                      str(tmp_path / "videos"), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    assert _is_mp4(video) and video.stat().st_size > 2_000


def test_record_video_writes_one_mp4_and_returns_the_episode(tmp_path):
    env = make_eval_env({"render_mode": "rgb_array"})
    path, record = record_video(env, EnvTracker("geometric"), PAPER_CASES[0], tmp_path / "case0.mp4", seed=0)
    assert path == tmp_path / "case0.mp4" and _is_mp4(path)
    assert record.success and record.length > 10
    assert [p.name for p in tmp_path.iterdir()] == ["case0.mp4"]  # the temporary folder is gone
    with pytest.raises(ValueError, match=r"must end in \.mp4"):
        record_video(env, EnvTracker("geometric"), PAPER_CASES[0], tmp_path / "case0.gif")


@pytest.mark.parametrize("args", [
    ["--agent", "paper_ik", "--backend", "mujoco", "--case", "1"],
    ["--agent", str(ROOT / "models" / "ppo_analytic" / "ppo_analytic.zip")],
])
def test_render_episode_video(tmp_path, args):
    out = tmp_path / "episode.mp4"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "render_episode.py"), *args, "--video", str(out)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    assert _is_mp4(out) and "success=True" in proc.stdout


@pytest.mark.parametrize("args, message", [
    (["--agent", "nope"], "neither a baseline"),
    (["--agent", "missing.zip"], "no such model file"),
    (["--video", "x.gif"], "must end in .mp4"),
    (["--q-initial", "0", "0", "0", "0"], "go together"),
])
def test_render_episode_refuses_bad_input(tmp_path, args, message):
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "render_episode.py"), *args], capture_output=True,
                          text=True, timeout=60, check=False, cwd=tmp_path)
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []
