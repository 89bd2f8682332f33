"""Checkpoints of a training run: save atomically, keep the last few, resume from the newest usable one.

A checkpoint is ``<run>/checkpoints/<steps>/`` with ``model.zip`` (SB3: policy, optimizer, counters),
``vecnormalize.pkl`` (the normalisation statistics), ``state.pkl`` (the vector env's state and the
torch / numpy / random RNG states) and a copy of the run's ``config.yaml`` (so the evaluation can load the
folder as a model), each written to a temporary name and ``os.replace``d; then the marker
``checkpoints/latest`` is replaced. A checkpoint is complete once ``latest`` names it; the previous ones stay
(``train.keep_checkpoints``), so a checkpoint that cannot be read (a disk error, a file cut short by a crash
outside this code) is skipped with a warning and the one before it is used (:func:`load_latest`).

:class:`Snapshot` is the same state in memory, taken at every rollout start: Ctrl-C restores it and saves it,
so at most one rollout of work is lost.

SECURITY: loading a checkpoint unpickles its files: only resume runs you trust.
"""

from __future__ import annotations

import copy
import pickle
import random
import shutil
import warnings
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from agents.support.errors import RunFolderError
from agents.training.algorithms import OFF_POLICY, algorithm_class
from agents.training.sb3 import find_native
from sph4_env.files import atomic_path, atomic_write_bytes, atomic_write_text

__all__ = ["Checkpoint", "Snapshot", "env_state", "latest_checkpoint", "load_latest", "rng_state",
           "save_checkpoint", "save_pair", "set_env_state", "set_rng_state"]

_MONITOR_STATE = ("episode_returns", "episode_lengths", "episode_count")
_MODEL_STATE = ("num_timesteps", "_n_updates", "_episode_num", "_current_progress_remaining", "_last_obs",
                "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer")
_FILES = ("model.zip", "vecnormalize.pkl", "state.pkl")
REPLAY_BUFFER = "replay_buffer.pkl"  # off-policy runs' checkpoints also have it


# ============================================================================= state outside the model
def _stateful_wrappers(vecnorm: VecNormalize) -> list:
    """The VecEnv wrappers between VecNormalize and the native env that keep state of their own (they have
    ``get_wrapper_state`` / ``set_wrapper_state``: the residual policy's expert, :class:`agents.policy.residual.ResidualVecEnv`)."""
    found, venv = [], vecnorm.venv
    while venv is not None:
        if hasattr(venv, "get_wrapper_state"):
            found.append(venv)
        venv = getattr(venv, "venv", None)
    return found


def env_state(vecnorm: VecNormalize) -> dict:
    """Everything outside the model that the next rollout depends on (copies): VecNormalize's running return,
    VecMonitor's episode counters, the native vector env's state (``None`` under a ``SubprocVecEnv``) and the
    state of the wrappers that keep one (:func:`_stateful_wrappers`)."""
    adapter = find_native(vecnorm)
    return {"returns": vecnorm.returns.copy(),
            "monitor": {k: copy.deepcopy(getattr(vecnorm.venv, k)) for k in _MONITOR_STATE},
            "vec_env": adapter.native.get_state() if adapter is not None else None,
            "wrappers": [w.get_wrapper_state() for w in _stateful_wrappers(vecnorm)]}


def set_env_state(vecnorm: VecNormalize, state: dict) -> bool:
    """Restore :func:`env_state`; returns False when the env state could not be restored (episodes restart)."""
    vecnorm.returns = state["returns"].copy()
    for k, v in state["monitor"].items():
        setattr(vecnorm.venv, k, copy.deepcopy(v))
    adapter = find_native(vecnorm)
    if adapter is None or state["vec_env"] is None:
        return False
    adapter.native.set_state(state["vec_env"])
    adapter.continue_stream()  # the adapter must not re-seed on a reset: the stream continues
    wrappers = _stateful_wrappers(vecnorm)
    saved = state.get("wrappers")  # (absent in checkpoints written before wrappers kept state)
    if saved is None or len(saved) != len(wrappers):
        return False
    for wrapper, wrapper_state in zip(wrappers, saved):
        wrapper.set_wrapper_state(wrapper_state)
    return True


def rng_state() -> dict:
    """The torch, numpy (global) and ``random`` RNG states (and CUDA's where available)."""
    state = {"torch": th.get_rng_state(), "numpy": np.random.get_state(), "random": random.getstate()}
    if th.cuda.is_available():
        state["cuda"] = th.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    th.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["random"])
    if "cuda" in state and th.cuda.is_available():
        th.cuda.set_rng_state_all(state["cuda"])


class Snapshot:
    """An in-memory copy of the whole training state at a rollout boundary (for Ctrl-C)."""

    def __init__(self, model: PPO, vecnorm: VecNormalize):
        self.policy = {k: v.detach().clone() for k, v in model.policy.state_dict().items()}
        self.optimizer = copy.deepcopy(model.policy.optimizer.state_dict())
        self.attrs = {k: copy.deepcopy(getattr(model, k, None)) for k in _MODEL_STATE}
        self.obs_rms = copy.deepcopy(vecnorm.obs_rms)
        self.ret_rms = copy.deepcopy(vecnorm.ret_rms)
        self.env = env_state(vecnorm)
        self.rng = rng_state()

    def restore(self, model: PPO, vecnorm: VecNormalize) -> None:
        model.policy.load_state_dict(self.policy)
        model.policy.optimizer.load_state_dict(self.optimizer)
        for k, v in self.attrs.items():
            setattr(model, k, v)
        vecnorm.obs_rms, vecnorm.ret_rms = self.obs_rms, self.ret_rms
        set_env_state(vecnorm, self.env)
        set_rng_state(self.rng)


# ============================================================================= files
def save_pair(folder: Path, model, vecnorm: VecNormalize, extra: dict | None = None) -> None:
    """``model.zip`` + ``vecnormalize.pkl`` (+ ``state.pkl`` of ``extra``) into ``folder``, each atomically,
    all written before the first one replaces its target."""
    folder = Path(folder)
    with ExitStack() as stack:  # every file is written before any of them replaces its target
        model.save(stack.enter_context(atomic_path(folder / "model.zip")))  # the temporary name ends in .zip
        vecnorm.save(stack.enter_context(atomic_path(folder / "vecnormalize.pkl")))
        if extra is not None:
            with open(stack.enter_context(atomic_path(folder / "state.pkl")), "wb") as f:
                pickle.dump(extra, f)


def save_checkpoint(run: Path, model: PPO, vecnorm: VecNormalize, keep: int) -> Path:
    """A complete checkpoint ``checkpoints/<steps>/`` and then the ``latest`` marker; prunes all but ``keep``.

    An off-policy model's replay buffer goes in as ``replay_buffer.pkl`` (written before the others: a
    checkpoint without it is not complete for such a run).
    """
    root = Path(run) / "checkpoints"
    name = f"{model.num_timesteps:012d}"
    if getattr(model, "replay_buffer", None) is not None:
        with atomic_path(root / name / REPLAY_BUFFER) as tmp:  # the temporary name ends in .pkl, as SB3 wants
            model.save_replay_buffer(tmp)
    save_pair(root / name, model, vecnorm, {"env": env_state(vecnorm), "rng": rng_state(),
                                            "num_timesteps": model.num_timesteps})
    if (Path(run) / "config.yaml").is_file():  # a checkpoint is also a model folder the evaluation can load
        atomic_write_bytes(root / name / "config.yaml", (Path(run) / "config.yaml").read_bytes())
    atomic_write_text(root / "latest", name + "\n")
    done = sorted(p for p in root.iterdir() if p.is_dir() and p.name.isdigit())
    for old in done[:-max(keep, 1)]:
        if old.name != name:
            shutil.rmtree(old, ignore_errors=True)
    return root / name


def _other_run(checkpoint: Path, run: Path) -> list[str]:
    """The config keys (``section.key``) in which the checkpoint's ``config.yaml`` differs from the run's, those a
    resume may change aside: non-empty for a checkpoint another run left in the folder."""
    import yaml

    from agents.training.config import RESUME_MUTABLE

    mine, theirs = run / "config.yaml", checkpoint / "config.yaml"
    if not (mine.is_file() and theirs.is_file()):
        return []
    try:
        a, b = yaml.safe_load(mine.read_text()) or {}, yaml.safe_load(theirs.read_text()) or {}
    except yaml.YAMLError:
        return ["config.yaml (unreadable)"]
    keys = {f"{s}.{k}" for d in (a, b) for s, section in d.items() if isinstance(section, dict) for k in section}
    return sorted(k for k in keys - RESUME_MUTABLE
                  if (a.get(k.split(".")[0]) or {}).get(k.split(".", 1)[1]) !=
                  (b.get(k.split(".")[0]) or {}).get(k.split(".", 1)[1]))


def _candidates(run: Path, files: tuple[str, ...] = _FILES) -> list[Path]:
    """Checkpoint folders to try, best first: the one ``latest`` names, then the others newest first; a checkpoint
    whose config is another run's is left out with a warning (a run folder is never shared)."""
    root = Path(run) / "checkpoints"
    folders = sorted((p for p in root.iterdir() if p.is_dir() and p.name.isdigit()), reverse=True) \
        if root.is_dir() else []
    marker = root / "latest"
    named = None
    if marker.is_file():
        named = root / marker.read_text().strip()
        folders = [named] + [p for p in folders if p != named]
    complete = [p for p in folders if p.name.isdigit() and all((p / f).is_file() for f in files)]
    if named is not None and named not in complete:
        warnings.warn(f"checkpoint {named} named by {marker} lacks a file; trying older ones", stacklevel=3)
    own = []
    for p in complete:
        differs = _other_run(p, Path(run))
        if differs:
            warnings.warn(f"checkpoint {p} is another run's (its config differs in {', '.join(differs[:3])}): "
                          "skipped", stacklevel=3)
        else:
            own.append(p)
    return own


def latest_checkpoint(run: Path) -> Path:
    """The folder of the newest complete checkpoint (``latest``'s, or the newest before it); unread.

    Raises:
        RunFolderError: if the run has no complete checkpoint.
    """
    found = _candidates(run)
    if not found:
        raise RunFolderError(f"{run} has no complete checkpoint (checkpoints/<steps>/ with {', '.join(_FILES)})")
    return found[0]


@dataclass
class Checkpoint:
    """A checkpoint read back: its folder, the model (on ``env``), the VecNormalize and ``state.pkl``'s content."""

    folder: Path
    model: PPO
    vecnorm: VecNormalize
    state: dict[str, Any]


def load_latest(run: Path, venv, device: str = "cpu", algo: str = "ppo") -> Checkpoint:
    """Load the newest checkpoint that reads back, onto ``venv`` (the run's env under its VecNormalize).

    ``algo`` (``train.algo``) picks the class; an off-policy checkpoint needs its replay buffer too.

    A checkpoint whose files cannot be read is skipped with a warning naming it and the error, and the one
    before it is tried (``train.keep_checkpoints`` are kept).

    Raises:
        RunFolderError: if no checkpoint is complete, or none of them can be read.
    """
    files = _FILES + ((REPLAY_BUFFER,) if algo in OFF_POLICY else ())
    candidates = _candidates(run, files)
    if not candidates:
        raise RunFolderError(f"{run} has no complete checkpoint (checkpoints/<steps>/ with {', '.join(files)})")
    failures = []
    for folder in candidates:
        try:
            vecnorm = VecNormalize.load(str(folder / "vecnormalize.pkl"), venv)
            model = algorithm_class(algo).load(folder / "model.zip", env=vecnorm, device=device, force_reset=False)
            if algo in OFF_POLICY:
                model.load_replay_buffer(folder / REPLAY_BUFFER)
            with open(folder / "state.pkl", "rb") as f:
                state = pickle.load(f)
        except Exception as err:  # noqa: BLE001 - any unreadable file (zip, pickle, torch): try the older one
            failures.append(f"{folder.name}: {type(err).__name__}: {err}")
            warnings.warn(f"checkpoint {folder} cannot be read ({type(err).__name__}: {err}); "
                          "trying the one before it", stacklevel=2)
            continue
        return Checkpoint(folder, model, vecnorm, state)
    raise RunFolderError(f"no checkpoint of {run} can be read: " + "; ".join(failures))
