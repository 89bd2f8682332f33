"""Nothing a user made is lost: a run folder is never shared by two runs, output in the way is refused (``--force``
replaces it), a resume never rewrites the run's history, and every mistake is one line on stderr, exit status 2,
checked before anything is computed. The scripts run in-process (``main(argv)``), so each case costs milliseconds
beyond what it computes."""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from one_line import one_line
from tiny_config import tiny_config

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
SHIPPED = ROOT / "models" / "ppo_analytic"
CASE = ["--q-initial", "100", "120", "110", "30", "--q-goal", "10", "40", "-15", "120"]


def script(name: str):
    """The script ``scripts/<name>.py`` as a module (its ``main(argv)`` callable in-process)."""
    spec = importlib.util.spec_from_file_location(f"scripts_{name}", SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the script runs
    spec.loader.exec_module(module)
    return module


def refused(capsys, main, argv, message: str) -> str:
    """``main(argv)`` exits with 2 and one line on stderr that contains ``message``, no traceback."""
    return one_line(capsys, main, argv, message)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def workdir(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("a file, not a folder\n")
    (tmp_path / "text.zip").write_text("not a zip\n")
    return tmp_path


# ----------------------------------------------------------------------------------------------------- train.py
@pytest.fixture
def tiny_yaml(workdir) -> Path:
    from agents.training import save_config

    path = workdir / "tiny.yaml"
    save_config(tiny_config(), path)
    return path


def test_a_second_run_into_a_run_folder_is_refused_and_force_replaces_it_whole(workdir, tiny_yaml, capsys):
    train = script("train")
    train.main(["--config", str(tiny_yaml), "--out", "R", "--set", "train.checkpoint_freq=1024"])
    first = snapshot(workdir / "R")
    assert "checkpoints/000000002048/model.zip" in first
    line = refused(capsys, train.main, ["--config", str(tiny_yaml), "--out", "R", "--seed", "7"],
                   "--out R already holds a training run")
    assert "--force" in line
    assert snapshot(workdir / "R") == first  # untouched
    train.main(["--config", str(tiny_yaml), "--out", "R", "--seed", "7", "--force",
                "--set", "train.checkpoint_freq=512", "--set", "train.total_timesteps=1024"])
    checkpoints = sorted(p.name for p in (workdir / "R" / "checkpoints").iterdir())
    assert checkpoints == ["000000000512", "000000001024", "latest"]  # nothing of the first run is left
    assert json.loads((workdir / "R" / "summary.json").read_text())["num_timesteps"] == 1024


def test_the_default_run_folder_moves_on_to_a_fresh_name_and_says_which(workdir, tiny_yaml, capsys):
    from agents.commands.train import run  # what the command's main does, returning the TrainResult

    first = run(["--config", str(tiny_yaml), "--set", "train.total_timesteps=512"]).run
    second = run(["--config", str(tiny_yaml), "--set", "train.total_timesteps=512"]).run
    assert first == Path("runs/tiny-0") and second == Path("runs/tiny-0-2")
    assert "runs/tiny-0 holds a run already: this one goes to runs/tiny-0-2" in capsys.readouterr().err


def test_resume_skips_a_checkpoint_another_run_left_in_the_folder(workdir):
    """The issue's mixing: a checkpoint of another run (another seed) newer than the run's own is never loaded."""
    from agents.training import load_config, resume_config, train

    train(tiny_config(train={"checkpoint_freq": 1024, "total_timesteps": 1024}), workdir / "R")
    train(tiny_config(train={"seed": 5, "checkpoint_freq": 1024, "total_timesteps": 2048}), workdir / "other")
    shutil.copytree(workdir / "other" / "checkpoints" / "000000002048", workdir / "R" / "checkpoints" / "000000002048")
    (workdir / "R" / "checkpoints" / "latest").write_text("000000002048\n")
    cfg = resume_config(workdir / "R", {"train": {"total_timesteps": 2048}})
    with pytest.warns(UserWarning, match=r"000000002048 is another run's \(its config differs in train.seed\)"):
        result = train(cfg, workdir / "R", resume=True)
    assert result.summary["resumed_from"] == 1024  # its own checkpoint
    assert load_config(workdir / "R" / "config.yaml").train.seed == 0


def test_resume_never_rewrites_the_runs_history(workdir, capsys):
    from agents.training import train as run_training

    train = script("train")
    run_training(tiny_config(train={"total_timesteps": 1024, "checkpoint_freq": 512}), workdir / "R")
    config, summary = (workdir / "R" / "config.yaml").read_bytes(), (workdir / "R" / "summary.json").read_bytes()
    refused(capsys, train.main, ["--resume", "R", "--total-timesteps", "512"],
            "train.total_timesteps = 512 is below the 1024 steps R has done already")
    assert (workdir / "R" / "config.yaml").read_bytes() == config
    train.main(["--resume", "R"])  # finished: nothing to train, its summary kept
    assert "R has its 1024 steps already: nothing to train" in capsys.readouterr().err
    assert (workdir / "R" / "summary.json").read_bytes() == summary


@pytest.mark.parametrize(("args", "message"), [
    (["--out", "afile"], "--out afile is a file, not a folder"),
    (["--out", "afile/run"], "--out afile/run: afile is a file, so nothing can be written under it"),
    (["--device", "cuda:99"], "config key train.device = 'cuda:99' is not on this machine"),
    (["--resume", "R", "--force"], "--resume takes the run's own config, algorithm and folder"),
])
def test_train_refuses_with_one_line_before_training(workdir, tiny_yaml, capsys, args, message):
    argv = args if "--resume" in args else ["--config", str(tiny_yaml), *args]
    refused(capsys, script("train").main, argv, message)
    assert not (workdir / "runs").exists()


# -------------------------------------------------------------------------------------------------- evaluate.py
@pytest.fixture
def models(workdir) -> Path:
    """Copies of the shipped model: with garbage statistics, and without its config.yaml."""
    garbage, bare = workdir / "garbage", workdir / "bare"
    for folder in (garbage, bare):
        folder.mkdir()
        shutil.copy(SHIPPED / "ppo_analytic.zip", folder / "model.zip")
    shutil.copy(SHIPPED / "config.yaml", garbage / "config.yaml")
    (garbage / "vecnormalize.pkl").write_bytes(b"\x80\x04not a pickle")
    shutil.copy(SHIPPED / "vecnormalize.pkl", bare / "vecnormalize.pkl")
    return workdir


@pytest.mark.parametrize(("args", "message"), [
    (["--model", "text.zip"], "model text.zip cannot be loaded as a PPO model"),
    (["--model", "garbage/model.zip"], "garbage/vecnormalize.pkl cannot be read"),
    (["--model", "bare/model.zip"], "there is no bare/config.yaml to say which extra inputs"),
    (["--agents", "paper_ik", "--seed", "-1"], "seed = -1 must be an integer >= 0"),
    (["--agents", "paper_ik", "--out", "afile"], "--out afile is a file, not a folder"),
    (["--agents", "paper_ik", "--out", "afile/eval"], "afile is a file, so nothing can be written under it"),
])
def test_evaluate_refuses_with_one_line_before_evaluating(models, capsys, args, message):
    before = snapshot(models)
    refused(capsys, script("evaluate").main, [*args, "--n-tasks", "1", "--no-plots"], message)
    assert snapshot(models) == before


# -------------------------------------------------------------------------------------------- render_episode.py
@pytest.mark.parametrize(("args", "message"), [
    (["--q-initial", "nan", "120", "110", "30", "--q-goal", "10", "40", "-15", "120"], "joint q1 = nan is not finite"),
    (["--q-initial", "100", "120", "-95", "30", "--q-goal", "10", "40", "-15", "120"],
     "joint q3 = -95° is outside the allowed range [-75°, 180°]"),
    (["--q-initial", "100", "120", "110", "30", "--q-goal", "100", "120", "110", "30"], "there is no segment to follow"),
    (["--seed", "-1"], "--seed -1 must be >= 0"),
    (["--agent", "text.zip"], "model text.zip cannot be loaded"),
    (["--out", "afile"], "--out afile is a file, not a folder"),
    (["--video", "afile/episode.mp4"], "afile is a file, so nothing can be written under it"),
])
def test_render_episode_refuses_with_one_line(workdir, capsys, args, message):
    refused(capsys, script("render_episode").main, args, message)
    assert not (workdir / "frames").exists()


def test_render_episode_refuses_to_replace_a_video_or_frames_and_force_clears_the_old_frames(workdir, capsys):
    render = script("render_episode")
    (workdir / "old.mp4").write_bytes(b"someone's video")
    refused(capsys, render.main, ["--agent", "paper_ik", "--video", "old.mp4"], "--video old.mp4 already exists")
    assert (workdir / "old.mp4").read_bytes() == b"someone's video"
    frames = workdir / "frames"
    frames.mkdir()
    (frames / "frame_9999.png").write_bytes(b"a stale frame")
    (frames / "notes.txt").write_text("not a frame\n")
    refused(capsys, render.main, ["--agent", "paper_ik", "--out", "frames", *CASE], "--out frames already holds frames")
    render.main(["--agent", "paper_ik", "--out", "frames", "--every", "10", "--force", *CASE])
    names = sorted(p.name for p in frames.iterdir())
    assert "frame_9999.png" not in names and "last.png" in names and "notes.txt" in names


# ------------------------------------------------------------------------------ the plots, the bench, the planner
@pytest.mark.parametrize(("args", "message"), [
    (["--dpi", "0"], "dpi = 0 must be an integer >= 1"),
    (["--planes", "inf"], "planes = (inf,) must be one or more finite heights"),
    (["--out", "afile"], "--out afile is a file, not a folder"),
])
def test_plot_envelope_refuses_before_computing(workdir, capsys, args, message):
    refused(capsys, script("plot_envelope").main, args, message)
    assert not (workdir / "envelope").exists()


def test_plot_envelope_refuses_to_replace_a_report(workdir, capsys):
    (workdir / "envelope").mkdir()
    (workdir / "envelope" / "envelope.md").write_text("# someone's report\n")
    refused(capsys, script("plot_envelope").main, [], "--out envelope already holds an envelope report (envelope.md)")


@pytest.mark.parametrize("name", ["plot_workspace", "plot_learning_curves", "plot_time_to_quality"])
def test_the_plot_scripts_refuse_to_replace_a_png(workdir, capsys, name):
    (workdir / "old.png").write_bytes(b"someone's plot")
    argv = ["--out", "old.png"] + ([] if name == "plot_workspace" else ["some_run"])
    refused(capsys, script(name).main, argv, "--out old.png already exists; pass --force")
    assert (workdir / "old.png").read_bytes() == b"someone's plot"


@pytest.mark.parametrize(("args", "message"), [
    (["--round-time", "inf"], "--round-time inf must be in [0, 60] seconds"),
    (["--min-time", "nan"], "--min-time nan must be in [0, 60] seconds"),
    (["--repeat", "0"], "--repeat 0 must be >= 1"),
])
def test_bench_refuses_values_it_could_not_run_with_naming_them(capsys, args, message):
    refused(capsys, script("bench").parse_args, ["--only", "kinematics", *args], message)


def test_the_planner_bounds_its_resolution(capsys):
    from sph4_env.planner.__main__ import main

    refused(capsys, main, ["--q-initial", "100", "120", "110", "30", "--q-goal", "10", "40", "-15", "120",
                           "--n-div", "1000000000"], "n_div = 1000000000 is above the limit 100,000")


def test_sweep_refuses_an_output_under_a_file(workdir, capsys):
    (workdir / "s.yaml").write_text(f"base: {ROOT / 'configs' / 'ppo.yaml'}\nseeds: [0]\n")
    line = refused(capsys, script("sweep").main, ["s.yaml", "--out", "afile/sweep"],
                   "afile is a file, so nothing can be written under it")
    assert line.startswith("sph4-sweep: error: --out ")


@pytest.mark.parametrize("name", ["compare_algorithms", "plot_time_to_quality", "render_episode", "evaluate", "train"])
def test_every_command_that_unpickles_says_so_in_its_help(capsys, name):
    with pytest.raises(SystemExit):
        script(name).main(["--help"])
    assert "unpickle" in capsys.readouterr().out.lower()


# ---------------------------------------------------------------------------------------------------- the env
def test_the_vector_env_refuses_a_step_before_reset_and_a_pinned_task_of_the_wrong_shape():
    import gymnasium as gym

    from sph4_env.vector_env import Sph4StraightPathVectorEnv

    venv = Sph4StraightPathVectorEnv(3)
    with pytest.raises(gym.error.ResetNeeded, match="call reset"):
        venv.step(np.zeros((3, 4)))
    for bad in ([100, 120, 110], [[100, 120, 110, 30]] * 2, [[1, 2], [3]]):
        with pytest.raises(ValueError, match=r"reset option q_initial must have shape \(4,\) .* or \(3, 4\)"):
            venv.reset(options={"q_initial": bad, "q_goal": [10, 40, -15, 120]})
