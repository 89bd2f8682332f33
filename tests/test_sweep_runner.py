"""The sweep runner end to end on a local Ray: a two-seed sweep of tiny trainings, its report against the
trials' own summaries and a hand computation, resume after an interrupt (simulated and by a real SIGINT), a
search, and the command line's one-line refusals."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from interrupted_child import default_sigint

from agents.sweeps import init_ray, read_trials, run_sweep, trial_folder, trial_state

#: With pytest-xdist: one worker runs the module's tests (its Ray and its finished sweep are module fixtures).
pytestmark = pytest.mark.xdist_group("ray")

ROOT = Path(__file__).resolve().parents[1]
BASE = str(ROOT / "configs" / "ppo_residual.yaml")
# A training of seconds: no imitation (the residual recipe), 2048 steps, a checkpoint every 1024, 2 final tasks.
TINY = {"train.total_timesteps": 2048, "train.n_envs": 4, "ppo.n_steps": 128, "ppo.batch_size": 128,
        "train.checkpoint_freq": 1024, "eval.freq": 0, "eval.final_n_tasks": 2, "eval.final_plots": False,
        "eval.final_baselines": [], "eval.final_scores": False,  # scores: the finished sweep's trials only
        "train.torch_threads": 1}  # one thread: a test worker per core
VARIANTS = {"scale-0.1": {}, "scale-0.05": {"policy.residual_scale": 0.05}}


def write_sweep(folder: Path, **content) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "sweep.yaml"
    path.write_text(yaml.safe_dump({"base": BASE, "set": TINY, **content}, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def local_ray():
    import ray

    init_ray()  # one Ray for the module's sweeps (run_sweep leaves a Ray it did not start running)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def finished(local_ray, tmp_path_factory) -> tuple[Path, dict]:
    root = tmp_path_factory.mktemp("sweep")
    report = run_sweep(write_sweep(root / "files", set={**TINY, "eval.final_scores": True}, variants=VARIANTS,
                                   seeds=[0, 1]), root / "out", progress=None)
    return root / "out", report


def model_metrics(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())["final_eval"]["model"]


def test_a_two_seed_sweep_reports_each_trials_own_final_evaluation(finished):
    out, report = finished
    assert report == json.loads((out / "report.json").read_text())
    assert report["trials_completed_now"] == 4 and [c["label"] for c in report["configs"]] == [
        "variant='scale-0.1'", "variant='scale-0.05'"]
    for entry, variant in zip(report["configs"], VARIANTS):
        assert entry["seeds"] == [0, 1] and entry["overrides"] == {"variant": variant}
        folders = [trial_folder(out, {"variant": variant}, s) for s in (0, 1)]
        configs = [yaml.safe_load((f / "config.yaml").read_text()) for f in folders]
        assert [c["train"]["seed"] for c in configs] == [0, 1]
        assert configs[0]["policy"]["residual_scale"] == (0.05 if variant == "scale-0.05" else 0.1)
        for name in ("success_rate", "mean_deviation_mm", "max_deviation_mm", "final_error_mm", "episode_length",
                     "mean_return", "median_min_singular_distance", "episodes_inside_margin", "singular_penalty",
                     "normalized_score"):
            m = entry["metrics"][name]
            assert m["values"] == [model_metrics(f)[name] for f in folders]
            assert m["iqm"] == pytest.approx(np.mean(m["values"]))  # two values: nothing to trim
            assert m["ci_low"] <= m["iqm"] <= m["ci_high"]
        walls = [sum(json.loads((f / "trial.json").read_text())["segments_seconds"]) for f in folders]
        assert entry["metrics"]["wall_seconds"]["values"] == walls and min(walls) > 0
    x, y = (c["metrics"]["success_rate"]["values"] for c in report["configs"])
    pairs = [(a > b) + 0.5 * (a == b) for a in x for b in y]
    poi = report["configs"][1]["probability_of_improvement"]
    assert poi["value"] == pytest.approx(np.mean(pairs)) and poi["over"] == "variant='scale-0.1'"
    markdown = (out / "report.md").read_text()
    assert "## variant='scale-0.05'" in markdown and "- call at " in markdown and "4 trial(s) finished" in markdown
    assert (out / "report.png").stat().st_size > 1000
    assert "scipy.stats.bootstrap" in report["statistics"]
    (call,) = report["sweep"]["calls"]
    assert call["trials_completed"] == 4 and call["wall_seconds"] > 0 and report["sweep"]["trials_done"] == 4


def test_resume_runs_only_what_is_missing_and_an_interrupted_trial_from_its_checkpoint(finished, tmp_path):
    original, _ = finished
    out = tmp_path / "out"
    shutil.copytree(original, out)
    interrupted = trial_folder(out, {"variant": "scale-0.05"}, 1)
    (interrupted / "summary.json").unlink()  # as if killed after its 1024-step checkpoint
    shutil.rmtree(interrupted / "checkpoints" / "000000002048")
    (interrupted / "checkpoints" / "latest").write_text("000000001024\n")
    lost = trial_folder(out, {"variant": "scale-0.1"}, 0)
    shutil.rmtree(lost)  # as if killed before its first checkpoint
    kept = [trial_folder(out, {"variant": v}, s) for v, s in (("scale-0.1", 1), ("scale-0.05", 0))]
    stamps = [(f / "summary.json").stat().st_mtime_ns for f in kept]
    assert trial_state(interrupted).status == "interrupted" and not lost.exists()

    report = run_sweep(None, out, resume=True, progress=None)
    assert report["trials_completed_now"] == 2
    assert [(f / "summary.json").stat().st_mtime_ns for f in kept] == stamps  # not run again
    assert json.loads((interrupted / "summary.json").read_text())["resumed_from"] == 1024
    assert len(json.loads((interrupted / "trial.json").read_text())["segments_seconds"]) == 2
    for folder in (interrupted, lost):  # resumed or rerun, each equals the uninterrupted run (CPU: bit for bit)
        assert model_metrics(folder) == model_metrics(original / "trials" / folder.name), folder.name
    again = run_sweep(None, out, resume=True, progress=None)  # nothing left: Ray is not even needed
    assert again["trials_completed_now"] == 0 and again["configs"] == report["configs"]
    assert [c["trials_completed"] for c in again["sweep"]["calls"]] == [4, 2, 0]  # the sweep's history


def test_ctrl_c_checkpoints_the_running_trial_and_resume_finishes_it(local_ray, tmp_path):
    sweep = write_sweep(tmp_path / "files", set={**TINY, "train.total_timesteps": 4096}, seeds=[0])
    out = tmp_path / "out"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "sweep.py"), str(sweep), "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env,
                            preexec_fn=default_sigint)  # noqa: PLW1509 (one signal call before exec)
    deadline = time.time() + 300  # a loaded machine takes long to start Ray and the trial
    while not list(out.glob("trials/*/checkpoints/latest")) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr[-2000:]
    assert f"finish with --resume {out}" in stderr
    (state,) = read_trials(out)
    assert state.status == "interrupted"
    stopped_at = int((state.folder / "checkpoints" / "latest").read_text())
    assert 0 < stopped_at < 4096

    report = run_sweep(None, out, resume=True, progress=None)
    assert report["trials_completed_now"] == 1
    summary = json.loads((state.folder / "summary.json").read_text())
    assert summary["resumed_from"] == stopped_at and summary["num_timesteps"] == 4096


def test_a_search_samples_its_configurations_with_optuna_and_names_the_best(local_ray, tmp_path):
    sweep = write_sweep(tmp_path / "files", set={**TINY, "train.total_timesteps": 1024}, seeds=[0], num_samples=2,
                        metric="mean_deviation_mm", mode="min",
                        search={"ppo.learning_rate": {"loguniform": [1e-5, 1e-3]},
                                "policy.residual_scale": {"choice": [0.05, 0.1]}})
    report = run_sweep(sweep, tmp_path / "out", progress=None)
    assert len(report["configs"]) == 2 and report["trials_completed_now"] == 2
    for entry in report["configs"]:
        assert 1e-5 <= entry["overrides"]["ppo.learning_rate"] <= 1e-3
        assert entry["overrides"]["policy.residual_scale"] in (0.05, 0.1)
    best = min(report["configs"], key=lambda c: c["metrics"]["mean_deviation_mm"]["iqm"])
    assert report["search"]["best"]["label"] == best["label"]


@pytest.mark.parametrize(("args", "message"), [
    (["bad.yaml"], "sph4-sweep: error: sweep file bad.yaml: unknown key 'sedes'"),
    (["--resume", "."], "not a sweep folder (it has no sweep.yaml)"),
    ([], "name a sweep file"),
    (["good.yaml", "--out", "taken"], "holds a sweep already: --resume"),
    (["good.yaml", "--max-concurrent", "0"], "max_concurrent = 0 must be >= 1"),
    (["good.yaml", "--address", "127.0.0.1:1"], "--address 127.0.0.1:1: no Ray cluster there"),
])
def test_the_command_line_refuses_mistakes_with_one_line_before_any_trial(tmp_path, args, message, monkeypatch,
                                                                          capsys):
    """The command's main in the test's process (the script in a fresh interpreter for the Ray address, which
    must not touch the module's Ray)."""
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump({"base": BASE, "sedes": [0]}))
    (tmp_path / "good.yaml").write_text(yaml.safe_dump({"base": BASE}))
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "sweep.yaml").write_text("base: x\n")
    if "--address" in args:
        done = subprocess.run([sys.executable, str(ROOT / "scripts" / "sweep.py"), *args], capture_output=True,
                              text=True, cwd=tmp_path, timeout=120, check=False)
        status, err = done.returncode, done.stderr
    else:
        from agents.commands import sweep

        status, err = refused_in_process(sweep.main, args, tmp_path, monkeypatch, capsys)
    assert status == 2 and message in err and err.count("\n") == 1, err
    assert not (tmp_path / "sweeps").exists()


def refused_in_process(main, args: list[str], cwd: Path, monkeypatch, capsys) -> tuple[int, str]:
    """``main(args)`` run in ``cwd``: its exit status and its stderr."""
    monkeypatch.chdir(cwd)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        main(args)
    return exit_.value.code, capsys.readouterr().err


# --- agents.sweeps.compare: configurations compared across sweeps ---------------------------------------

def test_time_to_quality_is_the_first_point_within_the_slack_of_the_final_success():
    from agents.sweeps.compare import first_reaching, time_to_quality

    points = [{"steps": s, "wall_s": w, "success_rate": r} for s, w, r in
              ((100, 1.0, 0.10), (200, 2.0, 0.50), (300, 3.0, 0.49), (400, 4.0, 0.505))]
    assert time_to_quality(points, 0.02) == {"steps_to_quality": 200, "wall_s_to_quality": 2.0, "still_rising": False}
    assert time_to_quality(points, 0.0) == {"steps_to_quality": 400, "wall_s_to_quality": 4.0, "still_rising": True}
    rising = [*points[:2], {"steps": 300, "wall_s": 3.0, "success_rate": 0.9}]
    assert time_to_quality(rising, 0.02) == {"steps_to_quality": 300, "wall_s_to_quality": 3.0, "still_rising": True}
    assert time_to_quality(points[:1])["still_rising"] is False
    assert first_reaching(points, 0.5) == {"steps": 200, "wall_s": 2.0}
    assert first_reaching(points, 0.1) == {"steps": 100, "wall_s": 1.0}
    assert first_reaching(points, 0.9) == {"steps": None, "wall_s": None}
    with pytest.raises(ValueError, match="slack 1.5 must be in"):
        time_to_quality(points, 1.5)


def test_compare_sweeps_evaluates_each_trial_along_the_run_and_on_held_out_tasks(finished, tmp_path, monkeypatch):
    from agents.evaluation import runner
    from agents.evaluation.tasks import default_tasks, trackable_tasks
    from agents.sweeps import iqm, probability_of_improvement
    from agents.sweeps.compare import compare_sweeps, first_reaching, time_to_quality, write_comparison

    original, _ = finished
    out = tmp_path / "sweep_a"
    shutil.copytree(original, out)
    kwargs = {"suite_tasks": 2, "suite_seed": 2024, "held_out_tasks": 6, "held_out_seed": 99, "progress": None}
    comparison = compare_sweeps([out], **kwargs)
    assert [c["label"] for c in comparison["configs"]] == ["scale-0.1", "scale-0.05"]
    assert len(comparison["trials"]) == 4
    env = yaml.safe_load((trial_folder(out, {"variant": "scale-0.1"}, 0) / "config.yaml").read_text())["env"]
    n_held = len(trackable_tasks(default_tasks(99, 6, env), env))
    for trial in comparison["trials"]:
        folder = Path(trial["folder"])
        summary = json.loads((folder / "summary.json").read_text())
        assert [p["steps"] for p in trial["points"]] == [1024, 2048]  # the kept checkpoint, then the end
        assert 0 < trial["points"][0]["wall_s"] <= trial["points"][1]["wall_s"] == summary["train_seconds"]
        for name, value in model_metrics(folder).items():  # the end on the suite = the trial's own final evaluation
            if name in trial["points"][-1]:
                assert trial["points"][-1][name] == pytest.approx(value), name
        direct = runner.evaluate([folder / "checkpoints" / "000000001024" / "model.zip"], [], n_tasks=2, seed=2024,
                                 plots=False, out=tmp_path / "direct", force=True)["agents"]["model"]
        assert trial["points"][0]["success_rate"] == direct["success_rate"]
        assert trial["points"][0]["mean_deviation_mm"] == pytest.approx(direct["mean_deviation_mm"])
        assert trial["held_out_n_tasks"] == n_held
        assert {k: trial[k] for k in ("steps_to_quality", "wall_s_to_quality", "still_rising")} == \
            time_to_quality(trial["points"], 0.02)
    for config in comparison["configs"]:
        runs = sorted((t for t in comparison["trials"] if t["label"] == config["label"]), key=lambda t: t["seed"])
        assert config["seeds"] == [t["seed"] for t in runs] == [0, 1]
        for name in ("mean_deviation_mm", "normalized_score"):
            m = config["metrics"][f"held_out/{name}"]
            assert m["values"] == [t["held_out"][name] for t in runs]
            assert m["iqm"] == pytest.approx(iqm(m["values"])) and m["ci_low"] <= m["iqm"] <= m["ci_high"]
        assert config["metrics"]["wall_s_to_quality"]["values"] == [t["wall_s_to_quality"] for t in runs]
    first, second = (c["metrics"]["suite/success_rate"]["values"] for c in comparison["configs"])
    poi = comparison["configs"][1]["metrics"]["suite/success_rate"]["improvement_over_first"]
    assert poi["value"] == pytest.approx(probability_of_improvement(second, first)[0])
    best = max(comparison["configs"], key=lambda c: c["metrics"]["held_out/success_rate"]["iqm"])["label"]
    assert comparison["best"]["held_out/success_rate"] == best
    assert "steps_to_quality" not in comparison["best"]  # a run that never learns is at its own quality at once
    for config in comparison["configs"]:
        runs = [t for t in comparison["trials"] if t["label"] == config["label"]]
        for level in ("0.5", "0.9"):
            assert all(t["reach"][level] == first_reaching(t["points"], float(level)) for t in runs)
            assert config["reach"][level]["seeds_reaching"] == sum(t["reach"][level]["steps"] is not None for t in runs)

    def no_evaluation(*args, **kw):
        raise AssertionError("a cached evaluation was run again")

    monkeypatch.setattr(runner, "evaluate", no_evaluation)
    assert compare_sweeps([out], **kwargs) == comparison  # every evaluation read back from the trial folders
    files = write_comparison(comparison, tmp_path / "report")
    assert json.loads(files["json"].read_text()) == json.loads(json.dumps(comparison))
    markdown = files["markdown"].read_text()
    assert "| scale-0.05 | 2 |" in markdown and "## Time to final quality" in markdown
    assert files["plot"].stat().st_size > 10_000

    twin = tmp_path / "sweep_b"  # the same labels in two sweeps: the folder's name goes in front
    shutil.copytree(out, twin)
    labels = [c["label"] for c in compare_sweeps([out, twin], **kwargs)["configs"]]
    assert labels == ["sweep_a/scale-0.1", "sweep_a/scale-0.05", "sweep_b/scale-0.1", "sweep_b/scale-0.05"]


@pytest.mark.parametrize(("args", "message"), [
    (["."], "sph4-compare-algorithms: error: . is not a sweep folder (it has no sweep.yaml)"),
    (["empty"], "empty has no finished trial: finish it first"),
    ([".", "--slack", "1.5"], "--slack 1.5 must be in [0, 1)"),
    ([".", "--held-out-tasks", "0"], "--held-out-tasks 0 must be >= 1"),
    ([".", "--reach", "0.5", "1.5"], "--reach 1.5 must be in (0, 1]"),
])
def test_the_comparison_command_line_refuses_mistakes_with_one_line(tmp_path, args, message, monkeypatch, capsys):
    """The command's main in the test's process; the first case also as the script, in a fresh interpreter."""
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "sweep.yaml").write_text("base: x\n")
    if args == ["."]:
        done = subprocess.run([sys.executable, str(ROOT / "scripts" / "compare_algorithms.py"), *args],
                              capture_output=True, text=True, cwd=tmp_path, timeout=120, check=False)
        status, err = done.returncode, done.stderr
    else:
        from agents.commands import compare_algorithms

        status, err = refused_in_process(compare_algorithms.main, args, tmp_path, monkeypatch, capsys)
    assert status == 2 and message in err and err.count("\n") == 1, err
    assert not (tmp_path / "comparison").exists()


def test_the_levels_are_summarised_over_the_seeds_that_reached_them():
    from agents.sweeps import iqm
    from agents.sweeps.compare import _summarize

    def trial(label, seed, steps_to_half):
        metrics = dict.fromkeys(("success_rate", "mean_deviation_mm", "max_deviation_mm", "final_error_mm",
                                 "episode_length"), 1.0)
        return {"label": label, "seed": seed, "points": [metrics], "held_out": metrics, "steps_to_quality": 1,
                "wall_s_to_quality": 1.0, "env_steps": 10, "train_wall_s": 2.0, "still_rising": seed == 1,
                "reach": {"0.5": {"steps": steps_to_half, "wall_s": None if steps_to_half is None else steps_to_half / 10}}}

    configs = _summarize([trial("a", 0, 100), trial("a", 1, 300), trial("a", 2, None), trial("b", 0, None)],
                         reps=200, seed=0)
    a, b = configs
    assert a["reach"]["0.5"]["seeds_reaching"] == 2 and a["reach"]["0.5"]["steps"]["values"] == [100.0, 300.0]
    assert a["reach"]["0.5"]["wall_s"]["iqm"] == pytest.approx(iqm([10.0, 30.0]))
    assert b["reach"]["0.5"] == {"seeds_reaching": 0} and a["still_rising"] == [1]


def test_the_comparison_refuses_a_sweep_twice_and_says_what_an_unfinished_sweep_lacks(finished, tmp_path):
    from agents.support.errors import UserError
    from agents.sweeps.compare import compare_sweeps

    original, _ = finished
    out = tmp_path / "sweep_a"
    shutil.copytree(original, out)
    kwargs = {"suite_tasks": 2, "suite_seed": 2024, "held_out_tasks": 6, "held_out_seed": 99, "progress": None}
    with pytest.raises(UserError, match="is named twice"):
        compare_sweeps([out, tmp_path / "." / "sweep_a"], **kwargs)
    shutil.rmtree(trial_folder(out, {"variant": "scale-0.05"}, 1))  # a seed the sweep has not finished
    with pytest.warns(UserWarning, match=r"scale-0.05: seeds \[1\] not finished, compared on 1 of 2"):
        comparison = compare_sweeps([out], **kwargs)
    assert [c["seeds"] for c in comparison["configs"]] == [[0, 1], [0]]
    for seed in (0,):
        shutil.rmtree(trial_folder(out, {"variant": "scale-0.05"}, seed))
    with pytest.warns(UserWarning, match="scale-0.05: no finished trial, left out of the comparison"):
        assert [c["label"] for c in compare_sweeps([out], **kwargs)["configs"]] == ["scale-0.1"]


def test_the_comparison_command_line_refuses_an_unreadable_checkpoint_and_a_report_in_the_way(finished, tmp_path):
    original, _ = finished
    out = tmp_path / "sweep_a"
    shutil.copytree(original, out)
    for cache in out.glob("trials/*/comparison"):  # evaluations cached by other tests would skip the model
        shutil.rmtree(cache)
    broken = trial_folder(out, {"variant": "scale-0.1"}, 0) / "checkpoints" / "000000001024" / "model.zip"
    broken.write_text("not a zip any more\n")
    command = [sys.executable, str(ROOT / "scripts" / "compare_algorithms.py"), "sweep_a", "--suite-tasks", "2",
               "--held-out-tasks", "6", "--no-plot"]
    done = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=300, check=False)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert f"model {broken.relative_to(tmp_path)} cannot be loaded as a PPO model" in done.stderr
    (tmp_path / "comparison").mkdir()
    (tmp_path / "comparison" / "comparison.md").write_text("# someone's comparison\n")
    done = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=300, check=False)
    assert done.returncode == 2 and "--out comparison already holds a comparison (comparison.md)" in done.stderr
    assert (tmp_path / "comparison" / "comparison.md").read_text() == "# someone's comparison\n"
