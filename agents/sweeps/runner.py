"""Run a sweep on Ray Tune: every configuration × seed a trial (:func:`agents.sweeps.trials.run_trial`), then the
report (:mod:`agents.sweeps.report`).

    from agents.sweeps import run_sweep
    report = run_sweep("configs/sweeps/recipes_analytic.yaml", "sweeps/recipes_analytic")   # local Ray
    report = run_sweep(None, "sweeps/recipes_analytic", resume=True)                        # finish it

The sweep folder::

    sweep.yaml, base.yaml     the sweep as run: its file (``base: base.yaml``) and the resolved base config
    trials/<hash>-seed<s>/    one training run folder per trial, plus trial.json (agents.sweeps.trials)
    tune/                     Ray Tune's experiment state and trial logs, one experiment per call
    calls.json                each call: start, parallelism, wall time of its Tune experiments, trials finished
    report.json, report.md, report.png

Local by default (``ray.init()`` on this machine: as many trials at once as its CPUs hold, each reserving
``cpus_per_trial``); ``address="auto"`` or ``"HOST:PORT"`` joins a running Ray cluster instead, whose nodes all
have this package installed and see the sweep folder on a shared filesystem. Nothing here is specific to one
machine.

A grid (with or without variants) runs its configurations × seeds, skipping trials already done. A search runs
Tune's Optuna search (``OptunaSearch`` under a ``Repeater`` over the seeds, which hands Optuna each
configuration's mean over its seeds); on resume, the configurations it had sampled are finished first, then
Optuna samples the rest, told the results so far (``evaluated_rewards``).

Ctrl-C: Tune stops the experiment, and the sweep's stop file makes each running trial write an interrupt
checkpoint at its next rollout; ``resume=True`` finishes the sweep: done trials are read back, interrupted ones
resume from their checkpoints.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import socket
import time
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path

import yaml

from agents.support.errors import UserError
from agents.sweeps.report import summarize, write_report
from agents.sweeps.spec import SweepError, SweepSpec, configuration_label, load_sweep
from agents.sweeps.trials import (
    STOP_FILE,
    TRIALS,
    read_json,
    read_trials,
    run_trial,
    trial_folder,
    trial_of,
    trial_state,
)
from sph4_env.files import atomic_write_text, output_folder

__all__ = ["STATISTICS", "SweepInterrupted", "SweepTrialsFailed", "init_ray", "run_sweep"]

#: The sweep folder's record of the calls that worked on it.
CALLS = "calls.json"
#: Where the statistics come from (the report says it): see agents.sweeps.stats for why not rliable.
STATISTICS = "scipy.stats.bootstrap, percentile intervals over seeds; rliable 1.2 does not import beside pandas 3"


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep, after its report of what was done was written; ``resume`` finishes it."""


class SweepTrialsFailed(UserError, RuntimeError):
    """Trials raised errors; the report of the others is written, the message names the failed trials' logs."""


def run_sweep(sweep: str | os.PathLike | SweepSpec | None, out: str | os.PathLike, *, resume: bool = False,
              address: str | None = None, max_concurrent: int | None = None, cpus_per_trial: float = 1.0,
              progress: Callable[[str], None] | None = print) -> dict:
    """Run (or, with ``resume``, finish) the sweep in the folder ``out``; returns the ``report.json`` object.

    Args:
        sweep: The sweep file (or a loaded :class:`SweepSpec`); ``None`` with ``resume`` (the folder's own).
        out: The sweep folder (created; without ``resume`` it must not hold a sweep already).
        resume: Finish the sweep in ``out``: its own ``sweep.yaml``, done trials not run again.
        address: ``None``: a local Ray; ``"auto"`` or ``"HOST:PORT"``: a running cluster.
        max_concurrent: Trials at once (default: as many as the CPUs hold).
        cpus_per_trial: CPUs Ray reserves per trial (fractions allowed); a trial's torch threads are its
            rounded value (at least 1) unless the sweep sets ``train.torch_threads``.
        progress: Called with one line per trial started, finished, failed (``None``: silent).

    Raises:
        SweepError: a bad sweep file, an ``out`` that already holds a sweep (without ``resume``) or none (with).
        SweepInterrupted: Ctrl-C (the report of the finished trials is written first).
        SweepTrialsFailed: trials that raised (the report of the others is written first).
    """
    if max_concurrent is not None and max_concurrent < 1:
        raise SweepError(f"max_concurrent = {max_concurrent} must be >= 1")
    if not (cpus_per_trial > 0 and math.isfinite(cpus_per_trial)):
        raise SweepError(f"cpus_per_trial = {cpus_per_trial} must be > 0")
    try:
        import ray
        from ray import tune
    except ImportError:
        raise UserError("a sweep runs on Ray Tune: pip install -e '.[sweep]'") from None
    joined = False
    if address is not None and not ray.is_initialized():  # a cluster that is not there fails before any file
        init_ray(address)
        joined = True
    out = Path(out).absolute()
    spec = _prepare(sweep, out, resume)
    say = progress or (lambda line: None)
    (out / STOP_FILE).unlink(missing_ok=True)

    done_before = {s.folder for s in read_trials(out) if s.status == "done"}
    started = datetime.now(UTC).isoformat(timespec="seconds")
    runner = _TuneRun(ray, tune, address, spec, out, cpus_per_trial, max_concurrent, say)
    runner.started_ray = joined
    try:
        if spec.search:
            runner.search()
        else:
            runner.grid([(c, s) for c in spec.configurations() for s in spec.seeds])
    finally:
        runner.close()
    states = read_trials(out)
    done = [s for s in states if s.status == "done"]
    report = summarize([s.result for s in _in_spec_order(spec, done)],
                       trials_completed_now=len({s.folder for s in done} - done_before), statistics=STATISTICS)
    calls = _record_call(out, {"started": started, "wall_seconds": runner.wall,
                               "trials_completed": report["trials_completed_now"], "max_concurrent": max_concurrent,
                               "cpus_per_trial": cpus_per_trial, "address": address or "local",
                               "interrupted": runner.interrupted, "failed": len(runner.failed)})
    report["sweep"] = {"file": str(out / "sweep.yaml"), "trials": runner.total, "trials_done": len(done),
                       "wall_seconds": sum(c["wall_seconds"] for c in calls), "calls": calls}
    if spec.search:
        report["search"] = {"metric": spec.metric, "mode": spec.mode, "num_samples": spec.num_samples,
                            "best": _best(report, spec)}
    write_report(report, out, title=f"Sweep {out.name}: {len(done)} of {runner.total} trials")
    if runner.interrupted:
        raise SweepInterrupted(f"interrupted: {len(done)} of {runner.total} trials done; finish with --resume {out}")
    if runner.failed:
        raise SweepTrialsFailed(f"{len(runner.failed)} trial(s) failed ({'; '.join(runner.failed)}); the report has "
                                f"the others; --resume {out} runs the failed ones again")
    return report


def _record_call(out: Path, call: dict) -> list[dict]:
    """Append this call to ``out/calls.json`` (the sweep's history: when, how parallel, how long the Tune
    experiments ran, what they finished) and return the whole history."""
    path = out / CALLS
    calls = read_json(path) or []
    calls.append(call)
    atomic_write_text(path, json.dumps(calls, indent=2) + "\n")
    return calls


def _prepare(sweep: str | os.PathLike | SweepSpec | None, out: Path, resume: bool) -> SweepSpec:
    """The sweep to run: a new one is written into ``out`` (``sweep.yaml`` with ``base: base.yaml``, the base config
    resolved), so that ``resume`` runs exactly it whatever happens to the original files."""
    from agents.training import load_config, save_config

    own = out / "sweep.yaml"
    output_folder(out, flag="--resume" if resume else "--out")  # a file in the way: one line, before Ray starts
    if resume:
        if not own.is_file():
            raise SweepError(f"--resume {out}: not a sweep folder (it has no sweep.yaml)")
        if sweep is not None:
            raise SweepError("--resume takes the sweep folder's own sweep.yaml: drop the sweep file")
        return load_sweep(own)
    if sweep is None:
        raise SweepError("a sweep file is needed (or --resume DIR)")
    spec = sweep if isinstance(sweep, SweepSpec) else load_sweep(sweep)
    if own.exists() or (out / TRIALS).exists():
        raise SweepError(f"{out} holds a sweep already: --resume {out} finishes it, or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    save_config(load_config(spec.base), out / "base.yaml")
    content = {"base": "base.yaml", "set": spec.set, "variants": spec.variants, "grid": spec.grid,
               "seeds": spec.seeds, "search": spec.search}
    if spec.search:
        content |= {"num_samples": spec.num_samples, "metric": spec.metric, "mode": spec.mode}
    text = f"# {spec.path} as run, {datetime.now(UTC):%Y-%m-%d %H:%M} UTC (base: {spec.base})\n"
    atomic_write_text(own, text + yaml.safe_dump({k: v for k, v in content.items() if v}, sort_keys=False))
    return load_sweep(own)


def init_ray(address: str | None = None) -> None:
    """Start a local Ray (``address=None``) or join the cluster at ``address``, set up as a sweep needs it (trials in
    the caller's working directory, no usage report, a small object store). :func:`run_sweep` calls it when no Ray
    is running; call it first to keep one Ray across several sweeps (then shut it down yourself)."""
    import ray

    host, colon, port = (address or "").rpartition(":")
    if colon and host and port.isdigit() and "://" not in address:  # Ray would wait minutes on a closed port
        try:
            socket.create_connection((host, int(port)), timeout=5).close()
        except OSError as err:
            raise UserError(f"--address {address}: no Ray cluster there ({err}); start one with "
                            "`ray start --head --port PORT`") from None
    # Trials must run in the caller's working directory (relative paths of a config), not Tune's trial folder.
    env = {"RAY_CHDIR_TO_TRIAL_DIR": "0"}
    os.environ.update(env)
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report: CI and clusters may have no network
    try:
        if address is None:  # trials pass nothing big through the object store: a small one fits any /dev/shm
            ray.init(include_dashboard=False, runtime_env={"env_vars": env}, logging_level="WARNING",
                     object_store_memory=200 * 1024**2)
        else:
            ray.init(address=address, runtime_env={"env_vars": env}, logging_level="WARNING")
    except ConnectionError as err:
        raise UserError(f"--address {address}: no Ray cluster there ({str(err).splitlines()[0]}); start one with "
                        "`ray start --head`") from None


def _no_restore_hint(record: logging.LogRecord) -> bool:
    """Drop Tune's "resume with Tuner.restore" hint: a sweep resumes with ``--resume DIR`` (its own folder)."""
    return "Tuner.restore" not in record.getMessage()


def _in_spec_order(spec: SweepSpec, states: list) -> list:
    """Grid trials in the file's configuration order (then seed); searched ones in the order they were sampled."""
    if spec.search:
        return states
    rank = {trial_folder("", c, s).name: (i, s) for i, c in enumerate(spec.configurations()) for s in spec.seeds}
    return sorted((s for s in states if s.folder.name in rank), key=lambda s: rank[s.folder.name])


def _best(report: Mapping, spec: SweepSpec) -> dict | None:
    """The searched configuration with the best IQM of the search's metric."""
    scored = [(c["metrics"][spec.metric]["iqm"], c) for c in report["configs"] if spec.metric in c["metrics"]]
    if not scored:
        return None
    value, entry = (min if spec.mode == "min" else max)(scored, key=lambda vc: vc[0])
    return {"label": entry["label"], "overrides": entry["overrides"], "iqm": value}


#: A trial runs in the Ray actor of a finished one (same resources) instead of a fresh Python that imports torch,
#: SB3 and this package again: ~4 s less per trial (the test suite's two-seed sweep: 35 -> 21 s). Each trial
#: seeds everything it uses from its own seed, so its result does not depend on the actor (test_sweep_runner's resume
#: test compares trials of both kinds).
REUSE = {"reuse_actors": True}


class _TuneRun:
    """The Tune experiments of one call: a grid of (configuration, seed) trials, or a search."""

    def __init__(self, ray, tune, address: str | None, spec: SweepSpec, out: Path, cpus: float,
                 max_concurrent: int | None, say):
        self.ray, self.tune, self.address, self.started_ray = ray, tune, address, False
        self.spec, self.out, self.max_concurrent, self.say = spec, out, max_concurrent, say
        self.trainable = tune.with_resources(
            tune.with_parameters(run_trial, spec=spec, out=str(out), threads=max(1, round(cpus))), {"cpu": cpus})
        self.total = len(spec.configurations()) * len(spec.seeds) if not spec.search else spec.num_samples * len(spec.seeds)
        self.interrupted, self.failed, self.wall = False, [], 0.0

    def grid(self, trials: list[tuple[dict, int]]) -> None:
        """Run the (configuration, seed) trials that are not done."""
        todo = [(c, s) for c, s in trials if trial_state(trial_folder(self.out, c, s)).status != "done"]
        self.say(f"sweep {self.out.name}: {len(trials)} trials, {len(trials) - len(todo)} done already, "
                 f"{len(todo)} to run")
        if todo:
            space = {"trial": self.tune.grid_search([{"configuration": c, "seed": s} for c, s in todo])}
            self._fit(space, self.tune.TuneConfig(max_concurrent_trials=self.max_concurrent, **REUSE))

    def search(self) -> None:
        """Finish the configurations sampled before, then let Optuna sample the rest."""
        from ray.tune.search import Repeater
        from ray.tune.search.optuna import OptunaSearch

        sampled: dict[str, dict] = {}
        for state in read_trials(self.out):
            sampled.setdefault(trial_folder("", state.info["configuration"], 0).name, state.info["configuration"])
        if sampled:
            self.grid([(c, s) for c in sampled.values() for s in self.spec.seeds])
        left = self.spec.num_samples - len(sampled)
        if left <= 0 or self.interrupted:
            return
        points, rewards = [], []
        for configuration in sampled.values():
            values = [trial_state(trial_folder(self.out, configuration, s)).result for s in self.spec.seeds]
            if all(v is not None and self.spec.metric in v.metrics for v in values):
                points.append(configuration)
                rewards.append(sum(v.metrics[self.spec.metric] for v in values) / len(values))
        self.say(f"sweep {self.out.name}: Optuna samples {left} configuration(s) × {len(self.spec.seeds)} "
                 f"seeds ({len(points)} told from before)")
        # Seeded by the count sampled before: a new sweep samples reproducibly, and a resumed one does not draw
        # the configurations its first call drew again (Optuna's first samples are its seeded random sampler's).
        searcher = OptunaSearch(points_to_evaluate=points or None, evaluated_rewards=rewards or None, seed=len(sampled))
        space = {key: getattr(self.tune, name)(*args) if name != "choice" else self.tune.choice(args)
                 for key, dist in self.spec.search.items() for name, args in dist.items()}
        config = self.tune.TuneConfig(metric=self.spec.metric, mode=self.spec.mode,
                                      search_alg=Repeater(searcher, repeat=len(self.spec.seeds), set_index=True),
                                      num_samples=left * len(self.spec.seeds), max_concurrent_trials=self.max_concurrent,
                                      **REUSE)
        self._fit(space, config)

    def close(self) -> None:
        """Shut down the Ray this call started (not one the caller had running)."""
        if self.started_ray:
            self.ray.shutdown()
            self.started_ray = False

    def _fit(self, space: dict, tune_config) -> None:
        if not self.ray.is_initialized():  # Ray starts only when there is something to run
            init_ray(self.address)
            self.started_ray = True
        logging.getLogger("ray.tune.tune").addFilter(_no_restore_hint)  # (adding it again changes nothing)
        # Tune's newer console output prints its config box and a TensorBoard hint even at verbose=0; the classic
        # one is silent there, and the progress callback below prints one line per trial instead.
        os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
        stop_file = self.out / STOP_FILE
        callback = _progress_callback(self.tune, self.say, stop_file, self)
        run_config = self.tune.RunConfig(name=f"{datetime.now(UTC):%Y%m%d-%H%M%S}", storage_path=str(self.out / "tune"),
                                         verbose=0, callbacks=[callback])
        tuner = self.tune.Tuner(self.trainable, param_space=space, tune_config=tune_config, run_config=run_config)
        t0 = time.time()
        try:
            tuner.fit()
        finally:
            self.wall += time.time() - t0
        if stop_file.exists():
            self.interrupted = True
            stop_file.unlink(missing_ok=True)


def _progress_callback(tune, say, stop_file: Path, run: _TuneRun):
    """Tune callback: one line per trial event, and the Ctrl-C hook: Tune's own SIGINT handler (installed when the
    experiment starts, before ``setup``) stops the experiment; this one first creates the stop file the trials
    watch, so that each writes a checkpoint. Built here: ray is an extra."""
    t0 = time.time()

    def name(trial) -> str:
        configuration, seed = trial_of(trial.config, run.spec)
        return f"{configuration_label(configuration)}, seed {seed}"

    def clock() -> str:
        s = int(time.time() - t0)
        return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"

    class Progress(tune.Callback):
        def setup(self, **info) -> None:
            previous = signal.getsignal(signal.SIGINT)
            if not callable(previous):
                return

            def on_sigint(signum, frame):
                stop_file.touch()
                say("Ctrl-C: the running trials write a checkpoint and stop; --resume finishes the sweep")
                previous(signum, frame)

            signal.signal(signal.SIGINT, on_sigint)

        def on_trial_start(self, iteration, trials, trial, **info) -> None:
            say(f"[{clock()}] started  {name(trial)}")

        def on_trial_complete(self, iteration, trials, trial, **info) -> None:
            m = trial.last_result or {}
            if "success_rate" not in m:
                say(f"[{clock()}] stopped  {name(trial)} (checkpointed; --resume continues it)")
                return
            say(f"[{clock()}] finished {name(trial)}: success {m['success_rate']:.4f}, mean "
                f"{m.get('mean_deviation_mm', math.nan):.3f} mm, largest {m.get('max_deviation_mm', math.nan):.3f} mm, "
                f"{m.get('wall_seconds', 0.0) / 60:.1f} min")

        def on_trial_error(self, iteration, trials, trial, **info) -> None:
            where = getattr(trial, "path", None) or getattr(trial, "local_path", "")
            run.failed.append(f"{name(trial)}: see {where}")
            say(f"[{clock()}] FAILED   {name(trial)}: its error is in {where}")

    return Progress()
