"""The SB3 callbacks of a training run: checkpoints and Ctrl-C snapshots, validation, the falling noise ceiling."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.vec_env import VecNormalize

from agents.support.progress import Progress
from agents.training.checkpoints import Snapshot, save_checkpoint, save_pair

__all__ = ["CheckpointCallback", "LogStdCeiling", "ProgressCallback", "SaveBest", "ValidationCallback"]


class CheckpointCallback(BaseCallback):
    """At every rollout start (a consistent state): keep a :class:`Snapshot` in memory, and save a checkpoint
    when a multiple of ``freq`` env steps has been passed.

    Args:
        run: The run folder.
        vecnorm: The training env's VecNormalize (its statistics go into the checkpoint).
        freq: Env steps between checkpoints.
        keep: Checkpoints kept on disk.
    """

    def __init__(self, run: Path, vecnorm: VecNormalize, freq: int, keep: int, snapshots: bool = True):
        super().__init__()
        self.run, self.vecnorm, self.freq, self.keep = Path(run), vecnorm, freq, keep
        #: Keep an in-memory snapshot at every rollout start (PPO). Off-policy algorithms start a "rollout"
        #: every train_freq steps and carry a replay buffer: no snapshots, Ctrl-C saves the state as it is.
        self.snapshots = snapshots
        self.snapshot: Snapshot | None = None
        self.last_saved: int | None = None

    def _on_training_start(self) -> None:
        self.last_saved = self.model.num_timesteps

    def _on_rollout_start(self) -> None:
        if self.snapshots:
            self.snapshot = Snapshot(self.model, self.vecnorm)
        if self.model.num_timesteps // self.freq > self.last_saved // self.freq:  # at multiples of freq
            save_checkpoint(self.run, self.model, self.vecnorm, self.keep)
            self.last_saved = self.model.num_timesteps

    def _on_step(self) -> bool:
        return True


class SaveBest(BaseCallback):
    """``folder`` = model.zip + vecnormalize.pkl, saved whenever the validation reward is the best so far
    (``EvalCallback(callback_on_new_best=...)``)."""

    def __init__(self, folder: Path, vecnorm: VecNormalize):
        super().__init__()
        self.folder, self.vecnorm = Path(folder), vecnorm

    def _on_step(self) -> bool:
        save_pair(self.folder, self.model, self.vecnorm)
        return True


class ValidationCallback(EvalCallback):
    """SB3's ``EvalCallback`` on the validation tasks (one env each, so every evaluation runs the same tasks),
    also logging ``eval/mean_deviation_mm``, and counting its period in env steps from the run's start, so a
    resumed run validates at the same steps as an uninterrupted one. Its arguments are ``EvalCallback``'s.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._deviation: dict[int, list[float]] = {}  # per validation env: the current episode's deviations
        self._episode_devs: list[float] = []

    def _on_training_start(self) -> None:
        self.n_calls = self.model.num_timesteps // self.model.n_envs

    def _log_success_callback(self, locals_, globals_) -> None:
        super()._log_success_callback(locals_, globals_)
        info, env = locals_["info"], int(locals_["i"])
        if "deviation_mm" in info:
            self._deviation.setdefault(env, []).append(float(info["deviation_mm"]))
        if locals_["done"] and self._deviation.get(env):
            self._episode_devs.append(float(np.mean(self._deviation.pop(env))))
            self.logger.record("eval/mean_deviation_mm", float(np.mean(self._episode_devs)))

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self._episode_devs, self._deviation = [], {}
        return super()._on_step()


class LogStdCeiling(BaseCallback):
    """At every rollout start: ``log_std <= init + (final - init) * num_timesteps / total_timesteps``.

    A ceiling on the exploration noise that falls linearly over the run (``policy.log_std_final``): where it
    binds, the deterministic mean that is evaluated must reach the goal itself.
    """

    def __init__(self, init: float, final: float, total: int):
        super().__init__()
        self.init, self.final, self.total = init, final, total

    def _on_rollout_start(self) -> None:
        frac = min(self.model.num_timesteps / self.total, 1.0)
        with th.no_grad():
            self.model.policy.log_std.clamp_(max=self.init + (self.final - self.init) * frac)

    def _on_step(self) -> bool:
        return True


class ProgressCallback(BaseCallback):
    """The algorithm's env steps towards ``total`` with rate and ETA (:class:`~agents.support.progress.Progress`),
    updated at every rollout's end; a resumed run counts from where it resumed."""

    def __init__(self, total: int, desc: str = "PPO"):
        super().__init__()
        self.total, self.desc = total, desc
        self.progress: Progress | None = None
        self._counted = 0

    def _on_training_start(self) -> None:
        self._counted = self.model.num_timesteps
        self.progress = Progress(self.desc, max(self.total - self._counted, 0), "steps")

    def _on_rollout_end(self) -> None:
        self.progress.update(self.model.num_timesteps - self._counted)
        self._counted = self.model.num_timesteps

    def _on_training_end(self) -> None:
        self.progress.close()

    def _on_step(self) -> bool:
        return True
