"""Hardening of the plant and adaptation paths, as a careful user finds them: nothing a file names escapes its
folder, nothing numerically unstable or outside a module's training is accepted in silence, an interrupted or
killed job leaves nothing behind that the next run trips over, and every failure of the file system, of a file
read back, of an extra that is not installed or of Ctrl-C is one line on stderr naming the file or the way on.

The commands run in-process (``main(argv)``) where they can; a kill (SIGKILL, SIGINT) needs a real process. The
disk-full cases run on a small tmpfs where the test may mount one (root on Linux), else on an injected ``OSError``.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from interrupted_child import default_sigint
from one_line import one_line as _one_line

import sph4_env  # noqa: F401 - registers the env
from agents.evaluation import evaluate
from agents.evaluation.plants import Plant, PlantFileError, load_plants
from agents.evaluation.report import IN_PROGRESS, report_writer
from agents.trackers import EnvTracker
from agents.trackers.learned import (
    DEFAULT_DESIGNS_ESTIMATOR,
    DEFAULT_ESTIMATOR,
    SHIPPED_ESTIMATORS,
    EstimatorError,
    LearnedAdaptiveTracker,
    SagEstimator,
)
from sph4_env.files import WriteError, atomic_write_text
from sph4_env.params import EnvParams

CASE = {"q_initial": [100, 120, 110, 30], "q_goal": [10, 40, -15, 120]}
PYTHON = sys.executable


def one_line(capsys, main, argv, message: str, status: int = 2) -> str:
    """The shared check (tests/one_line.py), warnings and the progress display's lines skipped (not failures)."""
    return _one_line(capsys, main, argv, message, status, skip_notes=True)


@pytest.fixture
def workdir(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("a file, not a folder\n")
    return tmp_path


# ================================================================================ a plant's name is never a path
@pytest.mark.parametrize("name", ["../../victim", "/tmp/victim", "", ".hidden", "a/b", "a b", "..", "x\\y", None,
                                  True])
def test_a_plant_name_that_is_not_a_plain_name_is_refused_when_the_file_is_read(tmp_path, name):
    path = tmp_path / "plants.yaml"
    path.write_text(json.dumps([{"name": name, "mujoco_options": {}}]))
    with pytest.raises(PlantFileError, match=r"entry 0: the plant name .* is not a plain name \(letters, digits"):
        load_plants(path)
    if isinstance(name, str):
        with pytest.raises(PlantFileError, match="is not a plain name"):
            Plant(name, {})


def test_plain_plant_names_are_kept():
    for name in ("design", "heavy-1.5+lag-1.5", "lag_2.0", "A1"):
        assert Plant(name, {}).name == name


def test_a_plant_named_as_a_path_writes_nothing_outside_out(workdir, capsys):
    from agents.commands import evaluate as command

    (workdir / "victim").mkdir()
    (workdir / "victim" / "eval.md").write_text("a user's own report\n")
    (workdir / "plants.yaml").write_text("- {name: ../../../victim, mujoco_options: {}}\n")
    one_line(capsys, command.main, ["--agents", "paper_ik", "--n-tasks", "0", "--plants", "plants.yaml",
                                    "--out", "out/a", "--no-plots"], "the plant name '../../../victim' is not a plain")
    assert (workdir / "victim" / "eval.md").read_text() == "a user's own report\n"
    assert not (workdir / "out").exists()


def test_a_plant_report_in_the_way_is_refused_and_force_replaces_the_plants_reports(tmp_path):
    out = tmp_path / "out"
    (out / "plants" / "design").mkdir(parents=True)
    (out / "plants" / "design" / "eval.md").write_text("kept\n")
    (out / "plants" / "old-plant").mkdir()
    (out / "plants" / "old-plant" / "eval.md").write_text("an earlier run's plant\n")
    plants = [Plant("design", {})]
    with pytest.raises(Exception, match=r"plants already holds the reports of plant\(s\) design; pass --resume .*--force"):
        evaluate([], ["paper_ik"], tasks=[CASE], plants=plants, out=out, plots=False)
    assert (out / "plants" / "design" / "eval.md").read_text() == "kept\n"
    evaluate([], ["paper_ik"], tasks=[CASE], plants=plants, out=out, plots=False, force=True)
    assert (out / "plants" / "design" / "eval.md").read_text().startswith("# Evaluation: plant design")
    assert not (out / "plants" / "old-plant").exists()  # nothing of the old run stays mixed with the new


def test_an_interrupted_plants_run_resumes_keeping_the_plants_it_finished(tmp_path, monkeypatch):
    """Ctrl-C on the third plant: without --resume the same command is refused (nothing lost), with it only the
    third plant runs, and the report equals an uninterrupted run's; another command's plants are not mixed in."""
    from agents.evaluation import robustness
    from agents.support.errors import Interrupted, ReportExistsError, UserError

    plants = [Plant("design", {}), Plant("light", {"plant_mass_scale": 0.5}), Plant("heavy", {"plant_mass_scale": 2.0})]
    kwargs = {"tasks": [CASE], "plants": plants, "plots": False}
    whole = evaluate([], ["paper_ik"], out=tmp_path / "whole", **kwargs)
    real, ran = robustness.run_agents, []

    def run_agents(agents, tasks, *, env_kwargs, interrupt_at=None, **kw):
        options = dict(env_kwargs["mujoco_options"])
        if options == interrupt_at:
            raise KeyboardInterrupt
        ran.append(options)
        return real(agents, tasks, env_kwargs=env_kwargs, **kw)

    out = tmp_path / "out"
    monkeypatch.setattr(robustness, "run_agents",
                        lambda *a, **kw: run_agents(*a, interrupt_at={"plant_mass_scale": 2.0}, **kw))
    with pytest.raises(Interrupted, match="the same command with --resume finishes it"):
        evaluate([], ["paper_ik"], out=out, **kwargs)
    assert ran == [{}, {"plant_mass_scale": 0.5}]
    assert (out / "plants" / "light" / robustness.PLANT_RESULT).is_file()
    assert not (out / "plants" / "heavy").exists()
    with pytest.raises(ReportExistsError, match="design, light; pass --resume"):
        evaluate([], ["paper_ik"], out=out, **kwargs)

    ran.clear()
    monkeypatch.setattr(robustness, "run_agents", run_agents)
    result = evaluate([], ["paper_ik"], out=out, resume=True, **kwargs)
    assert ran == [{"plant_mass_scale": 2.0}]  # the finished plants were read back, not run again
    assert result["plants"] == whole["plants"]
    for name in ("eval.md", "plants.json"):
        assert (out / name).read_text() == (tmp_path / "whole" / name).read_text(), name
    again = evaluate([], ["paper_ik"], out=out, resume=True, **kwargs)  # a finished run: nothing to run
    assert ran == [{"plant_mass_scale": 2.0}] and again["plants"] == whole["plants"]

    with pytest.raises(UserError, match=r"plants/design was made with other agents, tasks, seed or options"):
        evaluate([], ["paper_ik"], out=out, resume=True, seed=1, **kwargs)
    with pytest.raises(UserError, match="give --plants"):
        evaluate([], ["paper_ik"], tasks=[CASE], out=tmp_path / "plain", resume=True, plots=False)
    with pytest.raises(UserError, match="give one of them"):
        evaluate([], ["paper_ik"], out=out, resume=True, force=True, **kwargs)
    plain = tmp_path / "plain-report"
    evaluate([], ["paper_ik"], tasks=[CASE], out=plain, plots=False)
    before = (plain / "eval.md").read_text()
    with pytest.raises(ReportExistsError, match="holds a finished report that is not a --plants run's"):
        evaluate([], ["paper_ik"], out=plain, resume=True, **kwargs)
    assert (plain / "eval.md").read_text() == before and not (plain / "plants").exists()


def test_the_resume_flag_without_plants_is_one_line(workdir, capsys):
    from agents.commands import evaluate as command

    one_line(capsys, command.main, ["--agents", "paper_ik", "--n-tasks", "0", "--resume", "--out", "out/a",
                                    "--no-plots"], "--resume finishes an interrupted --plants run: give --plants")


def test_each_plant_is_labelled_with_what_it_really_was(tmp_path):
    """A plant file's design ``{}`` over ``--mujoco-options {payload_mass: 0.3}`` is a 0.3 kg payload, and the
    report says so (not "(the design)")."""
    plants = [Plant("design", {}), Plant("light", {"plant_mass_scale": 0.5})]
    result = evaluate([], ["paper_ik"], tasks=[CASE], plants=plants, out=tmp_path / "e", plots=False,
                      mujoco_options={"payload_mass": 0.3})
    report = (tmp_path / "e" / "eval.md").read_text()
    assert "each over the env settings' {'payload_mass': 0.3}" in report
    assert "`design` {'payload_mass': 0.3}; `light` {'payload_mass': 0.3, 'plant_mass_scale': 0.5}" in report
    assert "(the design)" not in report
    alone = evaluate([], ["paper_ik"], tasks=[CASE], out=tmp_path / "alone", plots=False, backend="mujoco",
                     mujoco_options={"payload_mass": 0.3})
    assert result["plants"]["design"] == alone["agents"]
    plain = evaluate([], ["paper_ik"], tasks=[CASE], plants=plants[:1], out=tmp_path / "plain", plots=False)
    assert "`design` (the design)" in (tmp_path / "plain" / "eval.md").read_text()
    assert plain["plants"]["design"] != result["plants"]["design"]


def test_a_plant_whose_model_cannot_be_built_is_named_before_anything_runs(workdir, capsys):
    from agents.commands import evaluate as command

    (workdir / "plants.yaml").write_text("- {name: design, mujoco_options: {}}\n- {name: coarse, mujoco_options: "
                                         "{timestep: 0.5}}\n")
    one_line(capsys, command.main, ["--agents", "paper_ik", "--n-tasks", "0", "--plants", "plants.yaml", "--out",
                                    "out"], "plant 'coarse' (mujoco_options {'timestep': 0.5}): control_period = 0.05 s "
                                            "must be a whole multiple")
    assert not (workdir / "out").exists()


# ======================================================================= an unfinished report is redone, not guarded
def test_a_killed_evaluation_leaves_an_unfinished_report_that_the_next_one_redoes(workdir, capsys):
    """SIGKILL once the tables are written (the plots still to come): the folder is marked unfinished, and the same
    command then writes the whole report without --force; a finished report is still refused."""
    argv = ["--agents", "paper_ik", "geometric", "clik", "--n-tasks", "0", "--out", "out"]
    proc = subprocess.Popen([PYTHON, "-m", "agents.commands.evaluate", *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env={**os.environ, "MUJOCO_GL": "egl"})
    deadline = time.monotonic() + 120
    while not (workdir / "out" / "episodes.csv").exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.kill()
    proc.wait()
    assert (workdir / "out" / IN_PROGRESS).exists() and not (workdir / "out" / "path_3d.png").exists()
    assert report_writer(workdir / "out")["running"] is False
    from agents.commands import evaluate as command

    command.run([*argv, "--json"])
    assert "warning: out holds an unfinished report (its evaluation was stopped before the end): redoing it" in \
        capsys.readouterr().err
    assert (workdir / "out" / "path_3d.png").is_file() and not (workdir / "out" / IN_PROGRESS).exists()
    with pytest.raises(SystemExit) as exit_:  # finished now: guarded again
        command.main(argv)
    assert exit_.value.code == 2


def test_a_report_being_written_by_a_live_process_is_refused(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "eval.md").write_text("half\n")
    sleeper = subprocess.Popen(["sleep", "30"])
    try:
        import socket

        (out / IN_PROGRESS).write_text(json.dumps({"pid": sleeper.pid, "host": socket.gethostname(),
                                                   "started": "2026-12-24T00:00:00"}))
        with pytest.raises(Exception, match=rf"is being written by another evaluation \(process {sleeper.pid}"):
            evaluate([], ["paper_ik"], tasks=[CASE], out=out, plots=False, force=True)
    finally:
        sleeper.kill()
        sleeper.wait()
    with pytest.warns(UserWarning, match="unfinished report"):  # its writer has gone: redone
        evaluate([], ["paper_ik"], tasks=[CASE], out=out, plots=False)
    assert not (out / IN_PROGRESS).exists()


def test_a_default_report_folder_holding_an_unfinished_report_is_reused(workdir):
    (workdir / "eval").mkdir()
    (workdir / "eval" / "eval.md").write_text("half\n")
    (workdir / "eval" / IN_PROGRESS).write_text("{")  # cut short by the kill itself
    with pytest.warns(UserWarning, match="unfinished report"):
        result = evaluate([], ["paper_ik"], tasks=[CASE], plots=False)
    assert Path(result["report"]) == Path("eval") / "eval.md"


# ====================================================================================== the file system says no
def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    if sys.platform != "linux" or os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True,
                          check=False)
    return done.returncode == 0


@pytest.fixture
def full_disk(workdir, monkeypatch):
    """A folder ``full/`` with almost no space: a 48 kB tmpfs where one can be mounted, else every atomic write
    (and Minari's own files) fails with ENOSPC there."""
    folder = workdir / "full"
    if _mount_tmpfs(folder, "48k"):
        yield folder
        subprocess.run(["umount", "--lazy", str(folder)], check=False)
        return
    from sph4_env import files

    real = files.os.fsync

    def fsync(fd):
        if str(folder) in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(files.os, "fsync", fsync)
    yield folder


@pytest.mark.parametrize("command, argv", [
    ("evaluate", ["--agents", "paper_ik", "--n-tasks", "30", "--no-scores", "--out", "full/e"]),
    ("evaluate", ["--agents", "paper_ik", "--n-tasks", "30", "--no-scores", "--plants", "PLANTS", "--out", "full/p"]),
    ("train", ["--total-timesteps", "256", "--no-imitation", "--n-envs", "4", "--set", "ppo.n_steps=64",
               "--set", "ppo.batch_size=64", "--set", "eval.final=false", "--out", "full/t"]),
    ("train_adaptation", ["--config", "TINY", "--out", "full/a", "--quiet"]),
])
def test_a_full_disk_is_one_line_naming_the_file_and_keeps_what_was_written(full_disk, workdir, capsys, command,
                                                                             argv, tiny_adaptation):
    import importlib

    (workdir / "plants.yaml").write_text("- {name: design, mujoco_options: {}}\n")
    argv = [{"PLANTS": "plants.yaml", "TINY": str(tiny_adaptation)}.get(a, a) for a in argv]
    main = importlib.import_module(f"agents.commands.{command}").main
    line = one_line(capsys, main, argv, "cannot write full/")
    assert ("No space left on device" in line and "(errno 28)" in line), line
    for path in full_disk.rglob("*"):  # what was written is whole (atomic writes): no temporary file is left
        assert ".tmp" not in path.name, path


def test_a_read_only_file_system_is_one_line(workdir, capsys):
    from agents.commands import evaluate as command

    folder = workdir / "ro"
    if not _mount_tmpfs(folder, "1m"):
        pytest.skip("needs root to mount a read-only tmpfs (the full-disk tests inject the error instead)")
    try:
        subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
        one_line(capsys, command.main, ["--agents", "paper_ik", "--n-tasks", "0", "--out", "ro/e"],
                 "--out ro/e: the folder ro is not writable")
    finally:
        subprocess.run(["umount", "--lazy", str(folder)], check=False)


def test_a_write_refused_by_the_file_system_names_the_target_not_the_temporary_file(tmp_path, monkeypatch):
    from sph4_env import files

    (tmp_path / "old.md").write_text("the old report\n")

    def fsync(fd):
        raise OSError(errno.EDQUOT, "Disk quota exceeded")

    monkeypatch.setattr(files.os, "fsync", fsync)
    with pytest.raises(WriteError, match=r"cannot write .*old.md: Disk quota exceeded \(errno 122\); what was there"):
        atomic_write_text(tmp_path / "old.md", "the new report\n")
    assert (tmp_path / "old.md").read_text() == "the old report\n"
    assert [p.name for p in tmp_path.iterdir()] == ["old.md"]


# ============================================================================== the learned tracker's estimator
@pytest.fixture(scope="module")
def broken_estimators(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("estimators")
    data = DEFAULT_ESTIMATOR.read_bytes()
    (folder / "truncated.npz").write_bytes(data[:1000])
    (folder / "junk.npz").write_text("not a zip\n")
    estimator = SagEstimator.load(DEFAULT_ESTIMATOR)
    estimator.weights[0][0][0, 0] = np.nan
    estimator.save(folder / "nan.npz")
    return folder


@pytest.mark.parametrize("name, match", [
    ("truncated.npz", r"truncated.npz is not a sag estimator \((BadZipFile|EOFError)"),
    ("junk.npz", "junk.npz is not a sag estimator"),
    ("missing.npz", "missing.npz does not exist"),
    ("nan.npz", "nan.npz is not a usable sag estimator: its weights or statistics are not all finite"),
])
def test_a_broken_estimator_is_the_documented_error(broken_estimators, name, match):
    with pytest.raises(EstimatorError, match=match):
        SagEstimator.load(broken_estimators / name)
    assert issubclass(EstimatorError, ValueError)
    env = gym.make("Sph4StraightPath-v0", backend="mujoco")
    env.reset(seed=0)
    tracker = EnvTracker("paper_ik_learned", estimator=broken_estimators / name)
    with pytest.raises(EstimatorError, match=match):
        tracker.reset(env)


def test_a_broken_estimator_given_to_a_command_is_one_line(broken_estimators, workdir, capsys):
    pytest.importorskip("minari")
    from agents.commands import dataset

    one_line(capsys, dataset.main, ["sph4/l-v0", "--expert", "paper_ik_learned", "--expert-option",
                                    f"estimator={broken_estimators / 'truncated.npz'}", "--env", "backend=mujoco",
                                    "--episodes", "1", "--data-path", "ds"], "truncated.npz is not a sag estimator")


def test_outside_the_design_it_was_trained_for_the_learned_tracker_hands_over_to_the_adaptive_loop():
    """Servos re-tuned for four times the lag (a design field a controller knows): neither shipped estimator saw that
    design (the specialist, the default, knows the default one; the opt-in other a box of designs up to 2.5x the
    lag), so the tracker says so and steers exactly as paper_ik_adaptive (its actions, step by step); on the default
    design the specialist, on a design inside the box the box's module (when offered), and on plants off either (a
    plant is what they infer), in silence."""
    params = EnvParams(backend="mujoco", mujoco_options={"servo_lag": 0.1})
    with pytest.warns(UserWarning, match=r"trained for another design than this env's \(servo_lag 0.1 \(trained: "
                                         r"0.0125-0.0625\)\): it would extrapolate, so it steers as paper_ik_adaptive "
                                         r"does"):
        learned = LearnedAdaptiveTracker(params, estimator=SHIPPED_ESTIMATORS)
    assert learned.handed_over is not None
    with pytest.warns(UserWarning, match=r"\(servo_lag 0.05 \(trained: 0.025\)\)"):  # the default: the specialist
        assert LearnedAdaptiveTracker(EnvParams(backend="mujoco", mujoco_options={"servo_lag": 0.05})).handed_over
    with pytest.raises(EstimatorError, match="servo_lag 0.1 .*pass outside_design='adaptive'"):
        LearnedAdaptiveTracker(params, estimator=SHIPPED_ESTIMATORS, outside_design="refuse")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for options, file in (({}, DEFAULT_ESTIMATOR),
                              ({"plant_mass_scale": 1.8, "payload_mass": 0.2, "plant_lag_scale": 1.5}, DEFAULT_ESTIMATOR),
                              ({"servo_lag": 0.05, "rod_mass": 0.4}, DEFAULT_DESIGNS_ESTIMATOR),
                              ({"servo_lag": 0.015, "timestep": 0.005, "plant_mass_scale": 1.5}, DEFAULT_DESIGNS_ESTIMATOR)):
            tracker = LearnedAdaptiveTracker(EnvParams(backend="mujoco", mujoco_options=options),
                                             estimator=SHIPPED_ESTIMATORS)
            assert tracker.handed_over is None
            assert tracker.estimator.meta == SagEstimator.load(file).meta  # the one whose designs hold the env's
    env = gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options={"servo_lag": 0.1})
    reference = gym.make("Sph4StraightPath-v0", backend="mujoco", mujoco_options={"servo_lag": 0.1})
    learned, adaptive = EnvTracker("paper_ik_learned"), EnvTracker("paper_ik_adaptive")
    obs, _ = env.reset(options=CASE)
    obs_ref, _ = reference.reset(options=CASE)
    with pytest.warns(UserWarning, match="steers as paper_ik_adaptive"):
        learned.reset(env)
    adaptive.reset(reference)
    for _ in range(25):
        a, b = learned.act(obs, env), adaptive.act(obs_ref, reference)
        np.testing.assert_array_equal(a, b)
        obs, *_ = env.step(a)
        obs_ref, *_ = reference.step(b)


# ====================================================================================== the adaptation job's files
@pytest.fixture
def tiny_adaptation(tmp_path) -> Path:
    path = tmp_path / "tiny_adaptation.yaml"
    path.write_text("env: {backend: mujoco, max_episode_steps: 40, plant_distribution: {ranges: {plant_mass_scale: "
                    "[0.5, 2.0]}, pool: 4, seed: 0}}\nhistory: 2\nhidden: [8]\nn_envs: 4\nrounds: 2\n"
                    "steps_per_round: 15\nepochs: 1\nbatch_size: 32\ntorch_threads: 1\n")
    return path


def test_resume_redoes_a_round_saved_cut_short_and_ends_as_an_uninterrupted_run(workdir, tiny_adaptation, capsys):
    from agents.commands import train_adaptation as command

    command.main(["--config", str(tiny_adaptation), "--out", "whole", "--quiet"])
    for broken, damage in (("cut", lambda p: p.write_bytes(p.read_bytes()[:300])),
                           ("partial", lambda p: np.savez(p, **{k: v for k, v in np.load(p).items() if k != "y"}))):
        shutil.copytree("whole", broken)
        (workdir / broken / "estimator.npz").unlink()
        damage(workdir / broken / "rounds" / "data_1.npz")
        command.main(["--out", broken, "--resume", "--quiet"])  # the run's own config: no --config needed
        assert "round 1's saved files (data_1.npz, estimator_1.npz) cannot be read whole" in capsys.readouterr().err
        resumed, whole = np.load(workdir / broken / "estimator.npz"), np.load(workdir / "whole" / "estimator.npz")
        assert sorted(resumed.files) == sorted(whole.files)  # (the bytes differ: a zip entry holds its write time)
        for key in set(whole.files) - {"meta"}:
            np.testing.assert_array_equal(resumed[key], whole[key], err_msg=key)
        untimed = [{k: v for k, v in json.loads(str(m["meta"]))["round"].items() if not k.endswith("_seconds")}
                   for m in (resumed, whole)]  # the wall-clock times of a round are all that may differ
        assert untimed[0] == untimed[1]


def test_resume_with_a_broken_or_other_config_is_one_line_with_the_command_that_works(workdir, tiny_adaptation,
                                                                                      capsys):
    from agents.commands import train_adaptation as command

    command.main(["--config", str(tiny_adaptation), "--out", "run", "--quiet"])
    line = one_line(capsys, command.main, ["--config", "adaptation/mujoco", "--out", "run", "--resume", "--quiet"],
                    "the run's config.yaml differs from this config")
    assert "sph4-train-adaptation --out run --resume (no --config)" in line
    (workdir / "run" / "config.yaml").write_text("history: [unclosed\n")
    one_line(capsys, command.main, ["--out", "run", "--resume", "--quiet"],
             "--resume run: the run's config run/config.yaml is not YAML")
    one_line(capsys, command.main, ["--out", "nothing", "--resume", "--quiet"], "--resume nothing: there is no run")


# ============================================================================================== the datasets
def test_a_killed_collection_leaves_nothing_once_the_next_one_has_run(workdir):
    pytest.importorskip("minari")
    from agents.ecosystem.datasets import STAGING, write_expert_dataset

    proc = subprocess.Popen([PYTHON, "-m", "agents.commands.dataset", "sph4/k-v0", "--episodes", "5000",
                             "--data-path", "ds"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not any((workdir / "ds" / STAGING).glob("*/tmp*")) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    proc.kill()
    proc.wait()
    assert any((workdir / "ds" / STAGING).glob("*"))  # Minari's working files, left by the kill
    write_expert_dataset("sph4/k-v0", n_episodes=2, data_path="ds")
    assert sorted(p.name for p in (workdir / "ds").iterdir()) == ["sph4"]


@pytest.mark.parametrize("argv, message", [
    (["--seed", "-5"], "seed = -5 must be an integer >= 0"),
    (["--data-path", "afile/sub"], "--data-path afile/sub: afile is a file, so nothing can be written under it"),
])
def test_dataset_arguments_are_checked_with_one_line(workdir, capsys, argv, message):
    pytest.importorskip("minari")
    from agents.commands import dataset

    one_line(capsys, dataset.main, ["sph4/s-v0", "--episodes", "1", *argv], message)


def test_a_full_disk_under_a_dataset_is_one_line_naming_it_and_leaves_no_part_written_dataset(workdir, capsys,
                                                                                             monkeypatch):
    """Minari and h5py raise ENOSPC without a file name: the line names the dataset, and the one it would have
    replaced (``--force``) is said to be gone, since Minari cannot write a dataset beside the old one."""
    minari = pytest.importorskip("minari")
    from agents.commands import dataset

    def full(self, dataset_id, **kwargs):
        (Path(os.environ["MINARI_DATASETS_PATH"]) / dataset_id / "data").mkdir(parents=True)
        raise OSError(errno.ENOSPC, "No space left on device")

    dataset.main(["sph4/d-v0", "--episodes", "1", "--data-path", "ds"])
    capsys.readouterr()
    monkeypatch.setattr(minari.DataCollector, "create_dataset", full)
    line = one_line(capsys, dataset.main, ["sph4/n-v0", "--episodes", "1", "--data-path", "ds"],
                    f"cannot write the dataset sph4/n-v0 in {workdir / 'ds'}: No space left on device (errno 28)")
    assert "): free some space or choose another --data-path" in line
    line = one_line(capsys, dataset.main, ["sph4/d-v0", "--episodes", "1", "--data-path", "ds", "--force"],
                    "No space left on device (errno 28); the dataset it replaced was already deleted: free some")
    assert not (workdir / "ds" / "sph4" / "n-v0").exists() and not (workdir / "ds" / "sph4" / "d-v0").exists(), line


def test_a_dataset_on_a_real_full_disk_is_one_line(workdir, capsys):
    """The same on a 48 kB tmpfs, where h5py fails while the episodes are collected (a ``RuntimeError`` carrying
    the errno in its text). Needs root to mount one; the test above injects the error everywhere else."""
    pytest.importorskip("minari")
    from agents.commands import dataset

    if not _mount_tmpfs(workdir / "full", "48k"):
        pytest.skip("needs root to mount a tmpfs (the injected full disk above covers the message)")
    try:
        line = one_line(capsys, dataset.main, ["sph4/f-v0", "--episodes", "3", "--data-path", "full/ds"],
                        f"cannot write the dataset sph4/f-v0 in {workdir / 'full' / 'ds'}: No space left on device")
        assert not any((workdir / "full" / "ds").rglob("*.hdf5")), line
    finally:
        subprocess.run(["umount", "--lazy", str(workdir / "full")], check=False)


# ============================================================================================== Ctrl-C
@pytest.mark.parametrize("argv, ready, said", [
    (["agents.commands.evaluate", "--agents", "paper_ik", "clik", "--n-tasks", "400", "--out", "out"], "out/" + IN_PROGRESS,
     "interrupted: the report in out is unfinished (an evaluation is deterministic: the same command redoes it"),
    (["agents.commands.train_adaptation", "--config", "TINY", "--out", "run", "--quiet"], "run/config.yaml",
     "; finish the run with: sph4-train-adaptation --out run --resume"),
    (["agents.commands.dataset", "sph4/i-v0", "--episodes", "5000", "--data-path", "ds"], "ds/.sph4-collecting",
     "episodes collected and dropped (Minari writes a dataset at the end), nothing was written; run the same"),
])
def test_ctrl_c_says_what_was_kept_and_how_to_go_on(workdir, tiny_adaptation, argv, ready, said):
    """SIGINT once the job has started (its first file is there): exit status 130 and a last line saying what was
    kept and the command that goes on."""
    if argv[0] == "agents.commands.dataset":
        pytest.importorskip("minari")
    tiny_adaptation.write_text(tiny_adaptation.read_text().replace("steps_per_round: 15", "steps_per_round: 5000"))
    argv = [str(tiny_adaptation) if a == "TINY" else a for a in argv]
    proc = subprocess.Popen([PYTHON, "-m", *argv], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MUJOCO_GL": "egl"}, preexec_fn=default_sigint)  # noqa: PLW1509 (one signal call before exec)
    deadline = time.monotonic() + 120
    while not (workdir / ready).exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert said in lines[-1] and "Traceback" not in err, err
