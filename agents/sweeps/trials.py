"""One trial of a sweep: a training run (:func:`agents.training.train`) in its own folder, idempotent.

A trial is a configuration (``{config key: value}``, :meth:`~agents.sweeps.spec.SweepSpec.configurations`) and a
seed; its folder is ``<sweep>/trials/<hash of the configuration>-seed<seed>/``, a training run folder plus
``trial.json`` (``configuration``, ``seed``, ``label``, ``created``, ``segments_seconds``: the wall time of each
call that worked on it). The folder is the trial's whole state, so running a trial again does only what is
missing:

* ``summary.json`` with a final evaluation: **done**; its metrics are read back, nothing is trained.
* a complete checkpoint (``checkpoints/latest``): **interrupted**; training resumes from it
  (``train(..., resume=True)``) and the final evaluation follows.
* anything else (nothing, or a run killed before its first checkpoint): **new**; trained from the start.

:func:`run_trial` is the Ray Tune trainable (``tune.with_parameters(run_trial, spec=..., out=..., threads=...)``);
it runs wherever Ray puts it, so the sweep folder must be on a filesystem every node of the cluster sees.
The sweep asks its trials to stop by creating ``<sweep>/STOP``: a trial then stops at its next rollout,
writes an interrupt checkpoint (the training library's Ctrl-C path) and returns without a result.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from agents.sweeps.report import TrialResult
from agents.sweeps.spec import METRICS, SweepSpec, configuration_label, nested_overrides
from sph4_env.files import atomic_write_text

__all__ = ["STOP_FILE", "TRIALS", "TrialState", "plain", "read_json", "read_trials", "run_trial", "trial_folder",
           "trial_of", "trial_state"]

#: The sweep folder's subfolder of trial folders, and its stop request.
TRIALS, STOP_FILE = "trials", "STOP"
#: Keys a trial sets whatever the sweep says: trials run unattended, their logs go to their folders.
_QUIET = {"train.progress_bar": False, "train.verbose": 0}


def plain(value: Any) -> Any:
    """``value`` with numpy scalars (what a search samples) as Python numbers, so it hashes and dumps as JSON."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value.item() if hasattr(value, "item") and not isinstance(value, (str, bytes)) else value


def trial_folder(out: str | Path, configuration: Mapping[str, Any], seed: int) -> Path:
    """``<out>/trials/<12 hex digits of the configuration's SHA-1>-seed<seed>``: the same for the same
    configuration in every call, whichever order its keys came in."""
    digest = hashlib.sha1(json.dumps(plain(configuration), sort_keys=True).encode()).hexdigest()[:12]
    return Path(out) / TRIALS / f"{digest}-seed{seed}"


@dataclass(frozen=True)
class TrialState:
    """What a trial folder holds: ``status`` is ``"done"``, ``"interrupted"`` or ``"new"``; ``info`` is
    ``trial.json`` (empty if absent); ``result`` the trial's metrics when done."""

    folder: Path
    status: str
    info: dict
    result: TrialResult | None = None


def trial_state(folder: str | Path) -> TrialState:
    """Read a trial folder (see the module docstring); never raises for a half-written one (it is ``"new"``)."""
    folder = Path(folder)
    info = read_json(folder / "trial.json") or {}
    summary = read_json(folder / "summary.json") or {}
    model = (summary.get("final_eval") or {}).get("model")
    if info and model:
        metrics = {name: float(model[name]) for name in METRICS if name in model}
        metrics["wall_seconds"] = float(sum(info.get("segments_seconds", [])))
        return TrialState(folder, "done", info, TrialResult(dict(info["configuration"]), int(info["seed"]), metrics))
    if info and (folder / "checkpoints" / "latest").is_file():
        return TrialState(folder, "interrupted", info)
    return TrialState(folder, "new", info)


def read_trials(out: str | Path) -> list[TrialState]:
    """Every trial folder of the sweep in ``out`` that has a ``trial.json``, oldest first."""
    root = Path(out) / TRIALS
    states = [trial_state(f) for f in sorted(root.iterdir()) if f.is_dir()] if root.is_dir() else []
    return sorted((s for s in states if s.info), key=lambda s: (s.info.get("created", ""), s.folder.name))


def read_json(path: Path) -> Any:
    """The JSON document at ``path``, or ``None`` if it is missing or cut short (a file being written)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def run_trial(tune_config: Mapping[str, Any], *, spec: SweepSpec, out: str, threads: int) -> None:
    """The trainable: train (or finish) one trial and ``tune.report`` its final metrics (:data:`METRICS` and
    ``wall_seconds``).

    Args:
        tune_config: Tune's config of the trial: ``{"trial": {"configuration": {...}, "seed": s}}`` (a grid), or
            the searched keys and Tune's repeat index ``__trial_index__`` (a search; the seed is
            ``spec.seeds[index]``).
        spec: The sweep.
        out: The sweep folder (shared by every node).
        threads: ``train.torch_threads`` of the trial unless the sweep sets it (the CPUs Ray reserved for it).
    """
    from ray import tune  # the trainable runs inside Ray

    configuration, seed = trial_of(tune_config, spec)
    folder = trial_folder(out, configuration, seed)
    state = trial_state(folder)
    if state.status == "done":
        tune.report(state.result.metrics)
        return
    clock = _Clock(folder)
    result = _train(spec, configuration, seed, state, threads, clock, Path(out) / STOP_FILE)
    if result is not None:
        tune.report(result.metrics)


def trial_of(tune_config: Mapping[str, Any], spec: SweepSpec) -> tuple[dict, int]:
    """A trial's ``(configuration, seed)`` from Tune's config of it (see :func:`run_trial`)."""
    if "trial" in tune_config:
        trial = tune_config["trial"]
        return plain(dict(trial["configuration"])), int(trial["seed"])
    configuration = {k: v for k, v in tune_config.items() if k in spec.search}
    return plain(configuration), spec.seeds[int(tune_config.get("__trial_index__", 0))]


def _train(spec: SweepSpec, configuration: dict, seed: int, state: TrialState, threads: int, clock: _Clock,
           stop_file: Path) -> TrialResult | None:
    """Train the trial (resuming an interrupted one); ``None`` if the sweep asked it to stop."""
    from agents.training import load_config, resume_config, train

    if state.status == "interrupted":
        cfg, resume = resume_config(state.folder, nested_overrides(_QUIET)), True
        info = state.info
    else:
        if state.folder.exists():  # killed before its first checkpoint: nothing in it to keep
            shutil.rmtree(state.folder)
        flat = spec.flat_overrides(configuration, seed) | _QUIET
        flat.setdefault("train.torch_threads", threads)
        cfg, resume = load_config(spec.base, nested_overrides(flat)), False
        info = {"configuration": configuration, "seed": seed, "label": configuration_label(configuration),
                "created": datetime.now(UTC).isoformat(timespec="microseconds"), "segments_seconds": []}
        state.folder.mkdir(parents=True)
    clock.start(info)
    try:
        train(cfg, state.folder, resume=resume, callbacks=[_sweep_hooks(clock, stop_file)])
    except KeyboardInterrupt:  # the sweep's stop request (or a Ctrl-C reaching the worker): checkpoint written
        clock.tick()
        return None
    clock.tick()
    return trial_state(state.folder).result


class _Clock:
    """The wall time of this call on the trial, kept in ``trial.json``'s last ``segments_seconds`` entry (so a
    trial's time survives its worker being killed, up to the last :meth:`tick`)."""

    def __init__(self, folder: Path):
        self.folder, self.info, self.t0, self.last = folder, {}, 0.0, 0.0

    def start(self, info: dict) -> None:
        self.info = dict(info)
        self.info["segments_seconds"] = [*info.get("segments_seconds", []), 0.0]
        self.t0 = time.time()
        self.tick()

    def tick(self) -> None:
        self.last = time.time()
        self.info["segments_seconds"][-1] = self.last - self.t0
        atomic_write_text(self.folder / "trial.json", json.dumps(self.info, indent=2) + "\n")


def _sweep_hooks(clock: _Clock, stop_file: Path):
    """The SB3 callback of a trial: at each rollout start, stop if the sweep's stop file exists
    (``KeyboardInterrupt``: the training's Ctrl-C path, which saves an interrupt checkpoint), and keep the
    trial's clock (every 5 s at most). Built here so that the sweep's driver does not import SB3."""
    from stable_baselines3.common.callbacks import BaseCallback

    class SweepHooks(BaseCallback):
        def _on_rollout_start(self) -> None:
            if time.time() - clock.last > 5.0:
                clock.tick()
            if stop_file.exists():
                raise KeyboardInterrupt(f"the sweep asked its trials to stop ({stop_file})")

        def _on_step(self) -> bool:
            return True

    return SweepHooks()
