"""One training run: the model, the warm start, PPO (or SAC / TD3 / TQC) with its callbacks, the final report,
into a run folder.

Run folder (``train(config, out=...)``; ``scripts/train.py`` picks ``runs/<config stem>-<seed>``)::

    config.yaml            the resolved config
    model.zip              final (or interrupted) model   } a pair: load both (the evaluation does)
    vecnormalize.pkl       its normalisation statistics   }
    checkpoints/<steps>/   model.zip, vecnormalize.pkl, state.pkl (env state, RNG states); replay_buffer.pkl
                           for the off-policy algorithms
    checkpoints/latest     name of the last *complete* checkpoint (written last, atomically)
    best/                  model.zip + vecnormalize.pkl of the best validation reward
    progress.csv, events.out.tfevents.*   SB3 logs (CSV, TensorBoard)
    evaluations.npz        validation history
    summary.json           wall time, throughput (env-steps/s), final metrics
    eval/                  the final evaluation report (eval.md, eval.csv, episodes.csv, plots)

Ctrl-C (KeyboardInterrupt) restores the snapshot of the interrupted rollout's start, writes it as a checkpoint
and as the top-level pair, and re-raises. ``resume=True`` loads the newest readable checkpoint (model,
optimizer, VecNormalize statistics, the vector env's state, the RNG states) and trains on to the same
``total_timesteps``: on the CPU, a resumed run equals an uninterrupted one bit for bit on both backends (with
``train.subproc`` the episodes restart at the resume point).

SECURITY: resuming unpickles the run's files (SB3 zip, VecNormalize pickle, state.pkl): only resume runs you trust.
"""

from __future__ import annotations

import json
import os
import sys
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import CSVOutputFormat, Logger, configure
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecNormalize

from agents.policy.residual import zero_actor_output
from agents.support.errors import ConfigError, RunFolderError
from agents.training.algorithms import OFF_POLICY, algorithm_class
from agents.training.callbacks import CheckpointCallback, LogStdCeiling, ProgressCallback, SaveBest, ValidationCallback
from agents.training.checkpoints import (
    latest_checkpoint,
    load_latest,
    save_checkpoint,
    save_pair,
    set_env_state,
    set_rng_state,
)
from agents.training.config import DEFAULT_CONFIG, RESUME_MUTABLE, Config, env_kwargs, load_config, save_config
from agents.training.envs import make_train_env, make_validation_env
from agents.training.warm_start import pretrain
from sph4_env.files import atomic_write_text, fresh_folder, held, output_folder, remove_held

__all__ = ["RUN_FILES", "TrainResult", "build_model", "default_run_folder", "resume_config", "train"]

#: What a training run writes into its folder (glob patterns): a folder holding any of them holds a run, which a
#: new run never shares — it is refused (``force`` removes these first).
RUN_FILES = ("config.yaml", "model.zip", "vecnormalize.pkl", "checkpoints", "best", "progress.csv",
             "events.out.tfevents.*", "evaluations.npz", "summary.json", "eval")


@dataclass
class TrainResult:
    """What :func:`train` returns.

    Attributes:
        run: The run folder (see the module docstring).
        summary: The content of ``summary.json``: ``num_timesteps``, ``train_seconds``,
            ``env_steps_per_second``, ``imitation`` (the warm start's statistics), ``final_eval`` (metrics per
            agent), ``resumed_from``, ``env_state_restored``, ``eval_seconds``.
    """

    run: Path
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def model_path(self) -> Path:
        return self.run / "model.zip"


def build_model(cfg: Config, vecnorm: VecNormalize):
    """The model of ``cfg`` (``train.algo``: PPO, SAC, TD3 or TQC) on the training env (not trained)."""
    activation = {"tanh": th.nn.Tanh, "relu": th.nn.ReLU}[cfg.policy.activation]
    if cfg.train.algo in OFF_POLICY:
        return _build_off_policy(cfg, vecnorm, activation)
    net_arch = list(cfg.policy.net_arch)
    if cfg.policy.vf_net_arch is not None:
        net_arch = {"pi": net_arch, "vf": list(cfg.policy.vf_net_arch)}
    policy_kwargs = {"net_arch": net_arch, "activation_fn": activation,
                     "log_std_init": cfg.policy.log_std_init, "ortho_init": cfg.policy.ortho_init}
    ppo_kwargs = asdict(cfg.ppo)
    final = ppo_kwargs.pop("learning_rate_final")
    if final is not None:  # progress_remaining 1 -> 0 over total_timesteps (resumed runs keep the schedule)
        ppo_kwargs["learning_rate"] = LinearSchedule(cfg.ppo.learning_rate, final, 1.0)
    model = PPO("MlpPolicy", vecnorm, seed=cfg.train.seed, device=cfg.train.device, verbose=0,
                policy_kwargs=policy_kwargs, **ppo_kwargs)
    if cfg.policy.residual is not None:  # the residual policy starts as its expert
        zero_actor_output(model.policy)
    return model


def _build_off_policy(cfg: Config, vecnorm: VecNormalize, activation):
    """SAC / TD3 / TQC with the offpolicy section's arguments (each algorithm takes the ones it knows)."""
    from stable_baselines3.common.noise import NormalActionNoise

    op, algo = cfg.offpolicy, cfg.train.algo
    kwargs = {"learning_rate": op.learning_rate, "buffer_size": op.buffer_size, "learning_starts": op.learning_starts,
              "batch_size": op.batch_size, "tau": op.tau, "gamma": op.gamma, "train_freq": op.train_freq,
              "gradient_steps": op.gradient_steps}
    policy_kwargs = {"net_arch": list(cfg.policy.net_arch), "activation_fn": activation}
    if algo in ("sac", "tqc"):
        kwargs["ent_coef"] = "auto" if op.ent_coef is None else op.ent_coef
        kwargs["target_entropy"] = "auto" if op.target_entropy is None else op.target_entropy
        policy_kwargs["log_std_init"] = cfg.policy.log_std_init
    if algo == "tqc":
        kwargs["top_quantiles_to_drop_per_net"] = op.top_quantiles_to_drop_per_net
        policy_kwargs["n_quantiles"] = op.n_quantiles
    if algo == "td3":
        n_actions = vecnorm.action_space.shape[0]
        kwargs.update(policy_delay=op.policy_delay, target_policy_noise=op.target_policy_noise,
                      target_noise_clip=op.target_noise_clip,
                      action_noise=NormalActionNoise(np.zeros(n_actions), op.action_noise_std * np.ones(n_actions))
                      if op.action_noise_std > 0 else None)
    policy = "MlpPolicy"
    if op.her:  # goal mode: a Dict observation, relabelled through the envs' compute_reward
        from stable_baselines3 import HerReplayBuffer

        policy = "MultiInputPolicy"
        kwargs.update(replay_buffer_class=HerReplayBuffer,
                      replay_buffer_kwargs={"n_sampled_goal": op.her_n_sampled_goal,
                                            "goal_selection_strategy": op.her_goal_selection_strategy})
    return algorithm_class(algo)(policy, vecnorm, seed=cfg.train.seed, device=cfg.train.device, verbose=0,
                                 policy_kwargs=policy_kwargs, **kwargs)


def default_run_folder(cfg: Config, config_path: str | os.PathLike | None = None, root: Path = Path("runs"), *,
                       fresh: bool = True) -> Path:
    """``runs/<config stem>-<seed>``; with ``fresh``, ``runs/<config stem>-<seed>-2`` (``-3``, ...) where that one
    holds a run."""
    folder = root / f"{Path(config_path or DEFAULT_CONFIG).stem}-{cfg.train.seed}"
    return fresh_folder(folder, lambda f: bool(held(f, RUN_FILES))) if fresh else folder


def steps_done(run: str | os.PathLike) -> int | None:
    """The env steps of the run's newest complete checkpoint (``None`` without one); nothing is unpickled (the
    checkpoints it passes over are warned about when the run is loaded)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return int(latest_checkpoint(Path(run)).name)
    except RunFolderError:
        return None


def resume_config(run: str | os.PathLike, overrides: Mapping | None = None) -> Config:
    """The config of the run in ``run`` for ``train(..., resume=True)``, with the overrides allowed on resume.

    Only :data:`~agents.training.config.schema.RESUME_MUTABLE` keys may change (they do not change the trajectory);
    the changed config is written back to ``run/config.yaml``.

    Raises:
        RunFolderError: if ``run`` is not a run folder.
        ConfigError: for any other override.
    """
    run = Path(run)
    if not run.is_dir():
        raise RunFolderError(f"--resume {run}: no such run folder")
    if not (run / "config.yaml").is_file():
        raise RunFolderError(f"--resume {run}: not a run folder (it has no config.yaml)")
    overrides = dict(overrides or {})
    bad = sorted(f"{s}.{k}" for s, kv in overrides.items() for k in kv if f"{s}.{k}" not in RESUME_MUTABLE)
    if bad:
        raise ConfigError(f"--resume takes the run's own config; only {sorted(RESUME_MUTABLE)} may change "
                          f"(got {bad})")
    cfg = load_config(run / "config.yaml", overrides)
    done = steps_done(run)
    if done is not None and cfg.train.total_timesteps < done:
        raise ConfigError(f"train.total_timesteps = {cfg.train.total_timesteps} is below the {done} steps {run} has "
                          f"done already: a resumed run can only go on (give at least {done})")
    if overrides:
        save_config(cfg, run / "config.yaml")
    return cfg


def _logger(run: Path, cfg: Config, resume: bool) -> Logger:
    formats = ["csv"]
    if cfg.train.verbose:
        formats.insert(0, "stdout")
    try:
        import tensorboard  # noqa: F401

        formats.append("tensorboard")
    except ImportError:
        warnings.warn("tensorboard is not installed: no TensorBoard log (pip install tensorboard)", stacklevel=3)
    csv_path = run / "progress.csv"
    previous = csv_path.read_text() if resume and csv_path.is_file() else ""
    logger = configure(str(run), formats)
    if previous:  # SB3 truncates progress.csv: put the earlier rows back and keep their columns
        for fmt in logger.output_formats:
            if isinstance(fmt, CSVOutputFormat):
                fmt.keys = previous.splitlines()[0].split(",")
                fmt.file.write(previous if previous.endswith("\n") else previous + "\n")
                fmt.file.flush()
    return logger


def train(cfg: Config, out: str | os.PathLike, *, resume: bool = False, force: bool = False,
          callbacks: Sequence[BaseCallback] = ()) -> TrainResult:
    """Train (or resume) the run of ``cfg`` in the folder ``out``; the summary is also written to summary.json.

    A run folder is never shared by two runs: without ``resume`` a folder that holds a run (:data:`RUN_FILES`) is
    refused, or with ``force`` emptied of it first. A resumed run that has its steps already (and its
    ``summary.json``) is returned as it is.

    Args:
        cfg: The config (:func:`~agents.training.config.loading.load_config`; with ``resume``,
            :func:`resume_config`).
        out: The run folder (created if needed).
        resume: Continue from the run's newest readable checkpoint.
        force: Replace a run already in ``out`` (its files are removed before anything is written).
        callbacks: Extra SB3 callbacks.

    Raises:
        KeyboardInterrupt: after writing the interrupt checkpoint (Ctrl-C).
        RunFolderError: ``resume`` without a usable checkpoint.
        OutputError: ``out`` holds a run (and not ``resume`` or ``force``), is a file, or cannot be written.
    """
    from agents.evaluation import evaluate  # the report is the evaluation library's

    run = Path(out)
    if resume:
        output_folder(run, flag="--resume")
        finished = _finished(run, cfg)
        if finished is not None:
            print(f"{run} has its {cfg.train.total_timesteps} steps already: nothing to train (its summary.json "
                  "is kept; raise train.total_timesteps to go on)", file=sys.stderr)
            return finished
    else:
        output_folder(run, holds=RUN_FILES, force=force, what="a training run")
        remove_held(run, RUN_FILES)  # only with force is there anything left to remove
    run.mkdir(parents=True, exist_ok=True)
    if cfg.train.torch_threads > 0:
        th.set_num_threads(cfg.train.torch_threads)
    vecnorm = make_train_env(cfg)
    env_restored = True
    if resume:
        ckpt = load_latest(run, vecnorm.venv, device=cfg.train.device, algo=cfg.train.algo)
        model, vecnorm = ckpt.model, ckpt.vecnorm
        env_restored = set_env_state(vecnorm, ckpt.state["env"])
        if not env_restored:  # e.g. SubprocVecEnv: the episodes restart, seeded from the step count
            model._last_obs = None  # SB3 resets the env in learn() only when this is None (no public API for it)
            vecnorm.seed(cfg.train.seed + model.num_timesteps)
        set_rng_state(ckpt.state["rng"])
    else:
        save_config(cfg, run / "config.yaml")
        model = build_model(cfg, vecnorm)
    logger = _logger(run, cfg, resume)
    model.set_logger(logger)
    summary: dict[str, Any] = {"resumed_from": model.num_timesteps if resume else None}
    if not resume and cfg.bc.enabled:  # (dagger.enabled needs bc.enabled: the config checks it)
        summary["imitation"] = pretrain(model, vecnorm, cfg, logger)

    ckpt_cb = CheckpointCallback(run, vecnorm, cfg.train.checkpoint_freq, cfg.train.keep_checkpoints,
                                 snapshots=cfg.train.algo not in OFF_POLICY)
    cbs: list[BaseCallback] = [ckpt_cb]
    if cfg.policy.log_std_final is not None:
        cbs.insert(0, LogStdCeiling(cfg.policy.log_std_init, cfg.policy.log_std_final, cfg.train.total_timesteps))
    if cfg.eval.freq > 0 and cfg.eval.n_tasks > 0:
        cbs.append(ValidationCallback(make_validation_env(cfg), n_eval_episodes=cfg.eval.n_tasks,
                                      eval_freq=max(cfg.eval.freq // cfg.train.n_envs, 1), log_path=str(run),
                                      deterministic=True, verbose=0,
                                      callback_on_new_best=SaveBest(run / "best", vecnorm)))
    if cfg.train.progress_bar:
        cbs.append(ProgressCallback(cfg.train.total_timesteps, desc=cfg.train.algo.upper()))
    cbs.extend(callbacks)
    remaining = cfg.train.total_timesteps - model.num_timesteps
    start_steps, t0 = model.num_timesteps, time.time()
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=cbs, log_interval=cfg.train.log_interval,
                        reset_num_timesteps=False)
    except KeyboardInterrupt:
        if ckpt_cb.snapshot is not None or not ckpt_cb.snapshots:
            if ckpt_cb.snapshot is not None:  # PPO: back to the interrupted rollout's start
                ckpt_cb.snapshot.restore(model, vecnorm)
            # Off-policy: the state as it is (a replay buffer is too large to copy at every update); the
            # resumed run goes on from here, not bit for bit with an uninterrupted one.
            where = save_checkpoint(run, model, vecnorm, cfg.train.keep_checkpoints)
            save_pair(run, model, vecnorm)
            print(f"\ninterrupted: checkpoint at {model.num_timesteps} steps in {where}; "
                  f"continue with --resume {run}", file=sys.stderr)
        logger.close()
        raise
    wall = time.time() - t0
    save_checkpoint(run, model, vecnorm, cfg.train.keep_checkpoints)
    save_pair(run, model, vecnorm)
    steps = model.num_timesteps - start_steps
    summary.update({"num_timesteps": model.num_timesteps, "train_seconds": wall,
                    "env_steps_per_second": steps / wall if wall > 0 and steps else None,
                    "env_state_restored": env_restored if resume else None})
    if cfg.eval.final:
        t1 = time.time()
        report = evaluate([run / "model.zip"], cfg.eval.final_baselines, out=run / "eval", force=True,
                          seed=cfg.eval.final_seed, n_tasks=cfg.eval.final_n_tasks, env_kwargs=env_kwargs(cfg),
                          plots=cfg.eval.final_plots, scores=cfg.eval.final_scores, device=cfg.train.device,
                          progress=cfg.train.progress_bar,
                          title=f"Evaluation of {run.name} after {model.num_timesteps} steps")
        summary["final_eval"] = report["agents"]
        summary["final_scores"] = report.get("scores")  # the normalized score's scale (agents.evaluation.scores)
        summary["eval_seconds"] = time.time() - t1
        if cfg.train.verbose:
            print(Path(report["report"]).read_text())
    logger.close()
    atomic_write_text(run / "summary.json", json.dumps(summary, indent=2, default=float))
    return TrainResult(run, summary)


def _finished(run: Path, cfg: Config) -> TrainResult | None:
    """The run's result if it has trained ``train.total_timesteps`` and written its summary, else ``None``."""
    summary_path = run / "summary.json"
    done = steps_done(run)
    if done is None or done < cfg.train.total_timesteps or not summary_path.is_file():
        return None
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError):
        return None  # an unreadable summary is rewritten by finishing the run again
    return TrainResult(run, summary)

