"""Train PPO (stable-baselines3) on ``Sph4StraightPath-v0``, warm-started by imitating an expert (or not).

    python scripts/train.py                                   # configs/ppo.yaml: DAgger of CLIK, then PPO
    python scripts/train.py --config configs/ppo_scratch.yaml # PPO from scratch (or --no-imitation)
    python scripts/train.py --config configs/ppo_mujoco.yaml  # the same on the MuJoCo backend
    python scripts/train.py --dagger --expert geometric --total-timesteps 4.67e6 --out runs/dagger-geo
    python scripts/train.py --set ppo.learning_rate=3e-4 --set train.n_envs=32
    python scripts/train.py --resume runs/ppo-0               # continue from the last checkpoint

Reads top to bottom like a CleanRL script: every hyperparameter is a field of the dataclasses below (their
defaults are the defaults; ``configs/ppo.yaml`` repeats all of them), then the envs, the checkpoints, the
callbacks, the imitation warm start and :func:`train`.

Config. A YAML mapping of sections (``env``, ``ppo``, ``policy``, ``normalize``, ``train``, ``eval``, ``bc``,
``dagger``); keys left out take the defaults; an unknown key is an error naming it. CLI flags override the
file (``--total-timesteps``, ``--seed``, ``--backend``, ``--n-envs``, ``--device``, ``--bc``, ``--dagger``,
``--expert``, and ``--set SECTION.KEY=VALUE`` for any key, VALUE parsed as YAML;
``--set env.reward_weights.deviation=0.5`` sets one field of a mapping key, whose other fields keep their
values — in a YAML file too, a partial ``reward_weights`` or ``task_distribution`` is merged into the
defaults). The fully resolved config is written to ``<run>/config.yaml``.

Envs. The native batched env through its SB3 adapter (``SB3VecEnv.create``) on both backends (MuJoCo: one
``mujoco.batch.Batch`` for all sub-envs); with ``train.subproc`` MuJoCo runs in SB3's ``SubprocVecEnv`` of
``gymnasium.make`` envs instead. Both under the policy's extra inputs (agents/sb3_adapter.py): the fine
goal features (``policy.fine_features_mm``: the deviation and goal vectors again at a 20 mm scale, which lets
the deterministic policy resolve the 2 mm success ball), with ``policy.joint_features`` the goal and
line errors mapped to actions through the arm's damped, limit-aware Jacobian, and with ``policy.null_features``
the self-motion that centres q2-q4; then ``VecMonitor`` and ``VecNormalize`` (observations; rewards with
``normalize.norm_reward``). The default reward weights differ from the env's (``EnvConfig.reward_weights``
says why), and three stabilisers are on by default: ``ppo.target_kl``, ``ppo.learning_rate_final`` (linear
decay) and ``policy.log_std_final`` (a falling ceiling on the exploration noise). The training envs end an
episode at ``train.success_tolerance`` (1.5 mm), inside the benchmark's ``env.success_tolerance`` (2 mm) that
validation and the report use: together with the noise ceiling, it makes the deterministic mean reach the
ball itself instead of relying on exploration noise to walk into it.

Warm start (``bc``, ``dagger``; :func:`pretrain`, agents/imitation.py), on by default: behaviour cloning of
the expert's demonstrations, DAgger rounds in which the learner drives and the expert labels, a critic
fitted to the demonstrations' returns, log_std set to the clone's error (floored); then PPO fine-tunes at
``ppo.learning_rate`` 1e-4. The default expert is CLIK with the projection reference (a function of the
state the observation shows) and a strong joint-centring null-space motion (``bc.clik_null_gain``,
``bc.clik_limit_weight``); ``--expert geometric`` imitates the paper's plan instead, whose labels
follow joint waypoints the observation does not show. The figures of each recipe are in the README.

Tasks. Training (PPO and imitation) draws from ``env.task_distribution``; the default config sets its
``trackable_only``, leaving out the ~3 % of tasks no path along the segment can finish
(:func:`sph4_env.task.trackable`). Validation and the final report draw without that filter, so every recipe
is scored on the same tasks.

Validation during training
(``EvalCallback``): ``eval.n_tasks`` tasks sampled once with ``eval.seed`` and pinned through
``reset(options=...)``, cycled in the same order at every evaluation, deterministic actions;
``best/`` keeps the model with the best mean validation reward (with its VecNormalize statistics).

Run folder (``--out``, default ``runs/<config stem>-<seed>``)::

    config.yaml            the resolved config
    model.zip              final (or interrupted) model   } a pair: load both (evaluate.py does)
    vecnormalize.pkl       its normalisation statistics   }
    checkpoints/<steps>/   model.zip, vecnormalize.pkl, state.pkl (env state, RNG states)
    checkpoints/latest     name of the last *complete* checkpoint (written last, atomically)
    best/                  model.zip + vecnormalize.pkl of the best validation reward
    progress.csv, events.out.tfevents.*   SB3 logs (CSV, TensorBoard)
    evaluations.npz        validation history
    summary.json           wall time, throughput (env-steps/s), final metrics
    eval/                  final report of scripts/evaluate.py (eval.md, eval.csv, plots)

Checkpoints are written every ``train.checkpoint_freq`` env steps at a rollout boundary: each file goes to a
temporary name and is ``os.replace``d, then ``latest`` is replaced; a checkpoint is complete once ``latest``
names it. Ctrl-C (KeyboardInterrupt) writes a checkpoint of the state at the start of the interrupted rollout
(the last consistent point; at most one rollout of work is lost) and the top-level pair, then exits with 130.

Resume (``--resume DIR``): the config comes from ``DIR/config.yaml`` (only ``--total-timesteps``,
``--device`` and the other keys of :data:`RESUME_MUTABLE`, none of which changes the trajectory, may be
overridden); the last complete checkpoint is loaded (model, optimizer, VecNormalize statistics, the
vector env's state and the torch / numpy / random RNG states) and training continues to the same
``total_timesteps`` (``reset_num_timesteps=False``). A resumed run equals an uninterrupted one bit for bit
(CPU) on both backends (on MuJoCo every simulation's state is in the checkpoint); with ``train.subproc``
the episodes restart at the resume point.

SECURITY: ``--resume`` unpickles the files of DIR (SB3 zip, VecNormalize pickle, state.pkl): only resume
runs you trust.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import importlib.util
import json
import math
import os
import pickle
import random
import shutil
import sys
import time
import types
import typing
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
import yaml

import sph4_env  # noqa: F401 - registers the env
from agents.clik import ClikConfig
from agents.imitation import EXPERTS
from agents.sb3_adapter import PolicyFeatures, PolicyFeaturesVecEnv, PolicyFeaturesWrapper
from sph4_env.task import RewardWeights, TaskDistribution, sample_tasks

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = ROOT / "configs" / "ppo.yaml"


# ============================================================================= hyperparameters
@dataclass
class EnvConfig:
    """Keyword arguments of ``Sph4StraightPath-v0`` (see its docstring), plus the episode length."""

    backend: str = "analytic"
    max_episode_steps: int = 200
    control_period: float = 0.05  # s
    joint_speeds: list[float] = field(default_factory=lambda: [math.radians(90.0), 200.0, math.radians(90.0), 200.0])
    success_tolerance: float = 2.0  # mm
    # Fields of sph4_env.task.RewardWeights, changed from the env's defaults for training: progress 20 -> 200
    # (with 20 the expert's own return was below standing still's), deviation 0.1 -> 1.0 (at 0.1 PPO traded
    # accuracy for speed: ~6 mm mean deviation), success 20 -> 100 (fewer episodes hovering short of the goal).
    reward_weights: dict = field(default_factory=lambda: {
        "deviation": 1.0, "singular": 1.0, "limit": 1.0, "action": 0.01, "progress": 200.0, "success": 100.0,
        "singular_margin": 0.05, "limit_margin": 0.02})
    task_distribution: dict = field(default_factory=lambda: {  # fields of sph4_env.task.TaskDistribution
        "lower": None, "upper": None, "min_length_mm": 50.0, "n_div": 20, "max_tries": 1000,
        "trackable_only": True})  # ~3 % of draws cannot be followed along the line at all: not trained on


@dataclass
class PPOConfig:
    """Arguments of ``stable_baselines3.PPO`` (n_steps per env; one rollout = n_steps * n_envs steps)."""

    learning_rate: float = 1e-4  # fine-tuning the DAgger clone; from scratch 3e-4 (configs/ppo_scratch.yaml)
    n_steps: int = 128
    batch_size: int = 1024
    n_epochs: int = 5
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    clip_range_vf: float | None = None
    normalize_advantage: bool = True
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = 0.03  # the updates' KL reached 0.05-0.15 once the std was small
    # Not a PPO argument: with a value, learning_rate decays linearly to it over the run (SB3 LinearSchedule).
    learning_rate_final: float | None = 3e-5


@dataclass
class PolicyConfig:
    """``MlpPolicy`` shape: separate actor and critic MLPs of ``net_arch`` each."""

    net_arch: list[int] = field(default_factory=lambda: [128, 128])
    activation: str = "tanh"  # tanh | relu
    log_std_init: float = -0.5
    # With a value, a ceiling on the policy's log_std that falls linearly from log_std_init to it over the
    # run (applied at every rollout start): the exploration noise PPO trains under goes down with it.
    # -3.5 (std 0.03): in the default run it binds over the last ~20 %, where PPO's own std was 0.05-0.06, so the
    # deterministic mean that is evaluated must reach the goal itself (that noise walked into the success ball
    # from the mean's stalls and 2-cycles 2-4 mm short of it).
    log_std_final: float | None = -3.5
    ortho_init: bool = True
    # Fine goal features (agents/sb3_adapter.py): the deviation and goal vectors again, clip(v / scale, -1, 1),
    # appended to the observation so the policy resolves the last millimetres. 0: off (plain 24 values).
    fine_features_mm: float = 20.0
    # Joint-space features (agents/sb3_adapter.py): goal and way back to the line mapped to actions through
    # the arm's Jacobian (damped, limit-aware), 8 values; the policy no longer has to learn the
    # configuration-dependent gain that caused its near-goal stalls.
    joint_features: bool = True  # with trackable_only: 0.962 / 0.981 success (seeds 0, 1) vs 0.923 / 0.942
    # Null-space feature (agents/sb3_adapter.py, needs joint_features): the self-motion that centres q2-q4, 4 values.
    null_features: bool = True


@dataclass
class NormalizeConfig:
    """``VecNormalize`` (its gamma is ppo.gamma)."""

    norm_obs: bool = True
    norm_reward: bool = True
    clip_obs: float = 10.0
    clip_reward: float = 10.0


@dataclass
class TrainSection:
    total_timesteps: int = 6_500_000  # PPO's, after 0.22 M of imitation; 8 M: same success, 15.7 min on a slow day
    n_envs: int = 64
    seed: int = 0
    device: str = "cpu"
    torch_threads: int = 1  # torch.set_num_threads; 0 leaves torch's default
    subproc: bool = False  # MuJoCo backend: SubprocVecEnv of single envs instead of the native batched env
    # The success ball (mm) of the envs PPO and imitation run; null = env.success_tolerance. Validation and the
    # final report always use env.success_tolerance (the benchmark's), so a smaller value here is a margin.
    success_tolerance: float | None = 1.5
    checkpoint_freq: int = 1_000_000  # env steps between checkpoints (at rollout boundaries)
    keep_checkpoints: int = 2
    log_interval: int = 1  # rollouts between log dumps
    progress_bar: bool = True  # needs tqdm and rich; skipped with a warning without them
    verbose: int = 1  # 0: no stdout log


@dataclass
class EvalSection:
    freq: int = 500_000  # env steps between validations (0: none)
    n_tasks: int = 10  # validation tasks, sampled once with `seed`
    seed: int = 7
    final: bool = True  # the evaluate.py report at the end of training
    final_n_tasks: int = 50  # the final report's sampled tasks (plus the paper's two cases)
    final_seed: int = 2024
    final_baselines: list[str] = field(default_factory=lambda: ["geometric", "clik"])
    final_plots: bool = True


@dataclass
class BCSection:
    """Behaviour cloning of the actor from expert demonstrations (agents/imitation.py)."""

    enabled: bool = True
    expert: str = "clik"  # clik (projection-reference DLS; DAgger labels too) | geometric (the paper's plan)
    n_episodes: int = 800  # expert episodes on sampled tasks
    seed: int = 100  # task seed of the demonstrations
    epochs: int = 30
    batch_size: int = 256
    learning_rate: float = 1e-3
    loss: str = "mse"  # mse (mean action) | nll (log-likelihood, fits log_std too)
    log_std_floor: float = -2.3  # log(0.1): log_std is raised to at least this after imitation
    # The CLIK expert's redundancy resolution (agents/clik.py ClikConfig): null-space gain k0 (s) and the weight
    # of its joint-centring term. 2 and 5 (ClikConfig's defaults: 0.5, 1) keep q2 and q4 off their stops, which
    # task 26 of the suite needs (the stronger expert alone: 0.981 success vs 0.962).
    clik_null_gain: float = 2.0
    clik_limit_weight: float = 5.0
    value_epochs: int = 20  # critic warm-up on Monte-Carlo returns (0: none)
    value_learning_rate: float = 1e-3


@dataclass
class DaggerSection:
    """DAgger after BC: the learner drives, the expert labels (needs bc.enabled)."""

    enabled: bool = True
    iterations: int = 10
    episodes_per_iteration: int = 200
    epochs: int = 20  # BC epochs on the aggregate after each iteration
    beta: float = 0.3  # probability of executing the expert's action, decaying linearly to 0


@dataclass
class Config:
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    normalize: NormalizeConfig = field(default_factory=NormalizeConfig)
    train: TrainSection = field(default_factory=TrainSection)
    eval: EvalSection = field(default_factory=EvalSection)
    bc: BCSection = field(default_factory=BCSection)
    dagger: DaggerSection = field(default_factory=DaggerSection)


# ============================================================================= config I/O
class ConfigError(ValueError):
    """A config key that does not exist or a value of the wrong type (the message names the key)."""


_NESTED = {"env.reward_weights": RewardWeights, "env.task_distribution": TaskDistribution}


def _coerce(value: Any, hint: Any, key: str) -> Any:
    """``value`` as type ``hint`` (YAML reads 1e6 as a string, ints where floats are meant, ...)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(value, inner[0], key)
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"config key {key!r} = {value!r} must be true or false")
    if hint in (int, float):
        if isinstance(value, bool):
            raise ConfigError(f"config key {key!r} = {value!r} must be a number")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"config key {key!r} = {value!r} must be a number") from None
        if hint is int:
            if not number.is_integer():
                raise ConfigError(f"config key {key!r} = {value!r} must be an integer")
            return int(number)
        return number
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key {key!r} = {value!r} must be a string")
        return value
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"config key {key!r} = {value!r} must be a list")
        return [_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(value)] if args else list(value)
    if hint is dict or origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"config key {key!r} = {value!r} must be a mapping")
        allowed = [f.name for f in dataclasses.fields(_NESTED[key])] if key in _NESTED else None
        if allowed is not None:
            unknown = sorted(set(value) - set(allowed))
            if unknown:
                raise ConfigError(f"unknown config key {key}.{unknown[0]!s} (valid keys of {key}: {allowed})")
        return dict(value)
    return value


def config_from_dict(data: dict | None, base: Config | None = None) -> Config:
    """Merge a (partial) mapping of sections into ``base`` (default: the defaults), validating every key."""
    cfg = copy.deepcopy(base) if base is not None else Config()
    data = data or {}
    if not isinstance(data, dict):
        raise ConfigError(f"a config must be a mapping of sections, got {type(data).__name__}")
    sections = {f.name: f for f in dataclasses.fields(Config)}
    for name, values in data.items():
        if name not in sections:
            raise ConfigError(f"unknown config section {name!r} (valid sections: {list(sections)})")
        if values is None:
            continue
        if not isinstance(values, dict):
            raise ConfigError(f"config section {name!r} must be a mapping, got {values!r}")
        section = getattr(cfg, name)
        hints = typing.get_type_hints(type(section))
        valid = [f.name for f in dataclasses.fields(section)]
        for key, value in values.items():
            if key not in valid:
                raise ConfigError(f"unknown config key {name}.{key} (valid keys of {name}: {valid})")
            value = _coerce(value, hints[key], f"{name}.{key}")
            if isinstance(value, dict):  # a mapping key is merged: the fields left out keep their values
                value = {**getattr(section, key), **value}
            setattr(section, key, value)
    _check(cfg)
    return cfg


def _check(cfg: Config) -> None:
    """Value checks that the libraries would only report late (or not at all)."""
    if cfg.env.backend not in ("analytic", "mujoco"):
        raise ConfigError(f"config key env.backend = {cfg.env.backend!r} must be 'analytic' or 'mujoco'")
    if cfg.policy.activation not in ("tanh", "relu"):
        raise ConfigError(f"config key policy.activation = {cfg.policy.activation!r} must be 'tanh' or 'relu'")
    if cfg.bc.expert not in EXPERTS:
        raise ConfigError(f"config key bc.expert = {cfg.bc.expert!r} must be one of {list(EXPERTS)}")
    if cfg.dagger.enabled and not cfg.bc.enabled:  # DAgger starts from the BC clone
        raise ConfigError("config key dagger.enabled = true needs bc.enabled = true (DAgger starts from the BC "
                          "clone); to train from scratch set both false (--no-imitation)")
    if cfg.bc.loss not in ("nll", "mse"):
        raise ConfigError(f"config key bc.loss = {cfg.bc.loss!r} must be 'nll' or 'mse'")
    if cfg.policy.null_features and not cfg.policy.joint_features:
        raise ConfigError("config key policy.null_features = true needs policy.joint_features = true")
    try:  # the expert's own validation, reported under the config keys
        ClikConfig(null_gain=cfg.bc.clik_null_gain, limit_weight=cfg.bc.clik_limit_weight)
    except ValueError as err:
        raise ConfigError(f"config key bc.clik_{err}") from None
    tol = cfg.train.success_tolerance
    if tol is not None and not (math.isfinite(tol) and tol > 0):
        raise ConfigError(f"config key train.success_tolerance = {tol!r} must be a finite number > 0 mm (or null)")
    for key in ("total_timesteps", "n_envs", "checkpoint_freq", "log_interval"):
        if getattr(cfg.train, key) < 1:
            raise ConfigError(f"config key train.{key} = {getattr(cfg.train, key)!r} must be >= 1")
    if (cfg.ppo.n_steps * cfg.train.n_envs) % cfg.ppo.batch_size:
        warnings.warn(f"ppo.batch_size {cfg.ppo.batch_size} does not divide the rollout "
                      f"(n_steps {cfg.ppo.n_steps} * n_envs {cfg.train.n_envs}): the last minibatch is truncated",
                      stacklevel=3)
    for b in cfg.eval.final_baselines:
        if b not in ("geometric", "clik"):
            raise ConfigError(f"config key eval.final_baselines has {b!r}; valid: ['geometric', 'clik']")


def load_config(path: str | os.PathLike | None = None, overrides: dict | None = None) -> Config:
    """Defaults <- the YAML file at ``path`` (default configs/ppo.yaml) <- ``overrides`` (same shape)."""
    path = Path(path) if path is not None else DEFAULT_CONFIG
    with open(path) as f:
        data = yaml.safe_load(f)
    try:
        cfg = config_from_dict(data)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    return config_from_dict(overrides, base=cfg) if overrides else cfg


def save_config(cfg: Config, path: str | os.PathLike) -> None:
    _atomic_write_bytes(Path(path), yaml.safe_dump(asdict(cfg), sort_keys=False).encode())


def env_kwargs(cfg: Config, *, training: bool = False) -> dict:
    """The env section as keyword arguments of the single / vector env (``max_episode_steps`` included);
    ``training``: with ``train.success_tolerance`` in place of the env's (the envs PPO and imitation run)."""
    kw = asdict(cfg.env)
    kw["joint_speeds"] = tuple(kw["joint_speeds"])
    if training and cfg.train.success_tolerance is not None:
        kw["success_tolerance"] = cfg.train.success_tolerance
    return kw


# ============================================================================= envs
class TaskCycle(gym.Wrapper):
    """Each reset pins the next task of a fixed list (paper units), cycling; :meth:`rewind` restarts the list."""

    def __init__(self, env: gym.Env, tasks: Sequence[dict]):
        super().__init__(env)
        self.tasks = [dict(t) for t in tasks]
        self.index = 0

    def rewind(self) -> None:
        self.index = 0

    def reset(self, *, seed=None, options=None):
        task = self.tasks[self.index % len(self.tasks)]
        self.index += 1
        return self.env.reset(seed=seed, options=task)


def policy_features(cfg: Config) -> PolicyFeatures:
    """The inputs appended to the observation for this config's policy (agents/sb3_adapter.py)."""
    return PolicyFeatures.from_env(cfg.policy.fine_features_mm, cfg.policy.joint_features, cfg.env.joint_speeds,
                                   cfg.env.control_period, null_space=cfg.policy.null_features)


def _single_env(kwargs: dict, features: PolicyFeatures | None = None) -> gym.Env:
    """One ``gymnasium.make`` env from the env section (with the policy's extra inputs when given)."""
    kwargs = dict(kwargs)
    steps = kwargs.pop("max_episode_steps")
    env = gym.make("Sph4StraightPath-v0", max_episode_steps=steps, **kwargs)
    return PolicyFeaturesWrapper(env, features) if features is not None and features.enabled else env


def make_single_env(cfg: Config) -> gym.Env:
    """A single training env as the policy sees it (imitation): extra inputs and training tolerance included."""
    return _single_env(env_kwargs(cfg, training=True), policy_features(cfg))


def make_train_env(cfg: Config):
    """``VecNormalize(VecMonitor([PolicyFeaturesVecEnv](vec env)))`` for training, seeded with train.seed."""
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecMonitor, VecNormalize

    kw = env_kwargs(cfg, training=True)
    n, seed = cfg.train.n_envs, cfg.train.seed
    if cfg.train.subproc and cfg.env.backend == "mujoco":
        venv = SubprocVecEnv([lambda: _single_env(kw) for _ in range(n)])
        venv.seed(seed)
    else:  # the native batched env (MuJoCo: one mujoco.batch.Batch for all sub-envs)
        from sph4_env.vector_env import SB3VecEnv

        venv = SB3VecEnv.create(n, seed=seed, **kw)
    features = policy_features(cfg)
    if features.enabled:
        venv = PolicyFeaturesVecEnv(venv, features)
    return VecNormalize(VecMonitor(venv), norm_obs=cfg.normalize.norm_obs, norm_reward=cfg.normalize.norm_reward,
                        clip_obs=cfg.normalize.clip_obs, clip_reward=cfg.normalize.clip_reward, gamma=cfg.ppo.gamma)


def validation_tasks(cfg: Config) -> list[dict]:
    """``eval.n_tasks`` tasks drawn with ``eval.seed`` from the task box, untrackable ones included (as in
    the evaluation suite): every recipe is validated on the same tasks, whatever it trains on."""
    dist = TaskDistribution(**{**cfg.env.task_distribution, "trackable_only": False})
    return [t.to_paper() for t in sample_tasks(np.random.default_rng(cfg.eval.seed), cfg.eval.n_tasks,
                                               distribution=dist)]


def make_validation_env(cfg: Config):
    """One env cycling through the validation tasks, ``VecNormalize(training=False)`` (synced by EvalCallback)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

    cycle = TaskCycle(_single_env(env_kwargs(cfg)), validation_tasks(cfg))
    venv = DummyVecEnv([lambda: cycle])
    features = policy_features(cfg)
    if features.enabled:
        venv = PolicyFeaturesVecEnv(venv, features)
    venv = VecMonitor(venv)  # wrapped as the training env, level for level, so EvalCallback can sync them
    vecnorm = VecNormalize(venv, training=False, norm_obs=cfg.normalize.norm_obs, norm_reward=False,
                           clip_obs=cfg.normalize.clip_obs, gamma=cfg.ppo.gamma)
    return vecnorm, cycle


# ============================================================================= checkpoints
_MONITOR_STATE = ("episode_returns", "episode_lengths", "episode_count")
_MODEL_STATE = ("num_timesteps", "_n_updates", "_episode_num", "_current_progress_remaining", "_last_obs",
                "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer")


def _native_env(vecnorm):
    """``(adapter, native env)``: the analytic ``Sph4StraightPathVectorEnv`` under the SB3 wrappers and the
    ``SB3VecEnv`` adapter holding it (as ``.venv``), or ``(None, None)`` for other backends."""
    from sph4_env.vector_env import Sph4StraightPathVectorEnv

    outer, inner = None, vecnorm
    while inner is not None and not isinstance(inner, Sph4StraightPathVectorEnv):
        outer, inner = inner, getattr(inner, "venv", None)
    return (outer, inner) if inner is not None else (None, None)


def vec_env_state(venv) -> dict:
    """The native vector env's mutable state: its ``get_state()`` if it has one, else a copy of every array and
    list attribute (joints, segments, counters, per-sub-env task references) and of its RNG."""
    if hasattr(venv, "get_state"):
        return venv.get_state()
    state = {k: (v.copy() if isinstance(v, np.ndarray) else list(v))
             for k, v in vars(venv).items() if isinstance(v, (np.ndarray, list))}
    state["__rng__"] = copy.deepcopy(venv.np_random.bit_generator.state)
    return state


def set_vec_env_state(venv, state: dict) -> None:
    if hasattr(venv, "set_state"):
        venv.set_state(state)
        return
    for k, v in state.items():
        if k != "__rng__":
            setattr(venv, k, v.copy() if isinstance(v, np.ndarray) else list(v))
    venv.np_random.bit_generator.state = copy.deepcopy(state["__rng__"])


def env_state(vecnorm) -> dict:
    """Everything outside the model that the next rollout depends on (copies)."""
    _, venv = _native_env(vecnorm)
    return {"returns": vecnorm.returns.copy(),
            "monitor": {k: copy.deepcopy(getattr(vecnorm.venv, k)) for k in _MONITOR_STATE},
            "vec_env": vec_env_state(venv) if venv is not None else None}


def set_env_state(vecnorm, state: dict) -> bool:
    """Restore :func:`env_state`; returns False when the env state could not be restored (episodes restart)."""
    vecnorm.returns = state["returns"].copy()
    for k, v in state["monitor"].items():
        setattr(vecnorm.venv, k, copy.deepcopy(v))
    adapter, venv = _native_env(vecnorm)
    if venv is None or state["vec_env"] is None:
        return False
    set_vec_env_state(venv, state["vec_env"])
    adapter._seed = None  # the adapter must not re-seed on a reset: the stream continues
    return True


def rng_state() -> dict:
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

    def __init__(self, model, vecnorm):
        self.policy = {k: v.detach().clone() for k, v in model.policy.state_dict().items()}
        self.optimizer = copy.deepcopy(model.policy.optimizer.state_dict())
        self.attrs = {k: copy.deepcopy(getattr(model, k, None)) for k in _MODEL_STATE}
        self.obs_rms = copy.deepcopy(vecnorm.obs_rms)
        self.ret_rms = copy.deepcopy(vecnorm.ret_rms)
        self.env = env_state(vecnorm)
        self.rng = rng_state()

    def restore(self, model, vecnorm) -> None:
        model.policy.load_state_dict(self.policy)
        model.policy.optimizer.load_state_dict(self.optimizer)
        for k, v in self.attrs.items():
            setattr(model, k, v)
        vecnorm.obs_rms, vecnorm.ret_rms = self.obs_rms, self.ret_rms
        set_env_state(vecnorm, self.env)
        set_rng_state(self.rng)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_pair(folder: Path, model, vecnorm, extra: dict | None = None) -> None:
    """model.zip + vecnormalize.pkl (+ state.pkl) into ``folder``: temporary names, then ``os.replace`` each."""
    folder.mkdir(parents=True, exist_ok=True)
    tag = f".tmp{os.getpid()}"
    staged = [(folder / f".model.zip{tag}", folder / "model.zip"),
              (folder / f".vecnormalize.pkl{tag}", folder / "vecnormalize.pkl")]
    model.save(staged[0][0])  # SB3 appends .zip only when the name has no suffix
    vecnorm.save(staged[1][0])
    if extra is not None:
        staged.append((folder / f".state.pkl{tag}", folder / "state.pkl"))
        with open(staged[-1][0], "wb") as f:
            pickle.dump(extra, f)
    for tmp, final in staged:
        os.replace(tmp, final)


def save_checkpoint(run: Path, model, vecnorm, keep: int) -> Path:
    """A complete checkpoint ``checkpoints/<steps>/`` and then the ``latest`` marker; prunes old ones."""
    root = run / "checkpoints"
    name = f"{model.num_timesteps:012d}"
    save_pair(root / name, model, vecnorm, {"env": env_state(vecnorm), "rng": rng_state(),
                                            "num_timesteps": model.num_timesteps})
    _atomic_write_bytes(root / "latest", (name + "\n").encode())
    done = sorted(p for p in root.iterdir() if p.is_dir() and p.name.isdigit())
    for old in done[:-max(keep, 1)]:
        if old.name != name:
            shutil.rmtree(old, ignore_errors=True)
    return root / name


def latest_checkpoint(run: Path) -> Path:
    marker = run / "checkpoints" / "latest"
    if not marker.is_file():
        raise FileNotFoundError(f"{run} has no complete checkpoint ({marker} is missing)")
    folder = run / "checkpoints" / marker.read_text().strip()
    for f in ("model.zip", "vecnormalize.pkl", "state.pkl"):
        if not (folder / f).is_file():
            raise FileNotFoundError(f"checkpoint {folder} lacks {f}")
    return folder


# ============================================================================= callbacks
def _callbacks():
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    class CheckpointCallback(BaseCallback):
        """At every rollout start (a consistent state): keep a :class:`Snapshot`, and save one when due."""

        def __init__(self, run: Path, vecnorm, freq: int, keep: int):
            super().__init__()
            self.run, self.vecnorm, self.freq, self.keep = run, vecnorm, freq, keep
            self.snapshot: Snapshot | None = None
            self.last_saved = None

        def _on_training_start(self) -> None:
            self.last_saved = self.model.num_timesteps

        def _on_rollout_start(self) -> None:
            self.snapshot = Snapshot(self.model, self.vecnorm)
            if self.model.num_timesteps // self.freq > self.last_saved // self.freq:  # at multiples of freq
                save_checkpoint(self.run, self.model, self.vecnorm, self.keep)
                self.last_saved = self.model.num_timesteps

        def _on_step(self) -> bool:
            return True

    class SaveBest(BaseCallback):
        """``best/`` = model.zip + vecnormalize.pkl of the best validation reward."""

        def __init__(self, folder: Path, vecnorm):
            super().__init__()
            self.folder, self.vecnorm = folder, vecnorm

        def _on_step(self) -> bool:
            save_pair(self.folder, self.model, self.vecnorm)
            return True

    class ValidationCallback(EvalCallback):
        """EvalCallback on the fixed task cycle: rewinds it before each evaluation, logs the mean deviation,
        and counts its period in env steps from the run's start (so a resumed run validates at the same steps)."""

        def __init__(self, *args, cycle: TaskCycle, **kwargs):
            super().__init__(*args, **kwargs)
            self.cycle = cycle
            self._dev_sum = self._dev_n = 0.0
            self._episode_devs: list[float] = []

        def _on_training_start(self) -> None:
            self.n_calls = self.model.num_timesteps // self.model.n_envs

        def _log_success_callback(self, locals_, globals_) -> None:
            super()._log_success_callback(locals_, globals_)
            info = locals_["info"]
            if "deviation_mm" in info:
                self._dev_sum += float(info["deviation_mm"])
                self._dev_n += 1
            if locals_["done"] and self._dev_n:
                self._episode_devs.append(self._dev_sum / self._dev_n)
                self._dev_sum = self._dev_n = 0.0
                self.logger.record("eval/mean_deviation_mm", float(np.mean(self._episode_devs)))

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.cycle.rewind()
                self._episode_devs, self._dev_sum, self._dev_n = [], 0.0, 0.0
            return super()._on_step()

    class LogStdCeiling(BaseCallback):
        """At every rollout start: ``log_std <= init + (final - init) * num_timesteps / total_timesteps``."""

        def __init__(self, init: float, final: float, total: int):
            super().__init__()
            self.init, self.final, self.total = init, final, total

        def _on_rollout_start(self) -> None:
            frac = min(self.model.num_timesteps / self.total, 1.0)
            with th.no_grad():
                self.model.policy.log_std.clamp_(max=self.init + (self.final - self.init) * frac)

        def _on_step(self) -> bool:
            return True

    return CheckpointCallback, SaveBest, ValidationCallback, LogStdCeiling


# ============================================================================= imitation warm start
def pretrain(model, vecnorm, cfg: Config, logger) -> dict:
    """BC (and DAgger) of the actor, critic warm-up, log_std floor: agents/imitation.py on the PPO policy."""
    from agents import imitation as im

    policy, rng = model.policy, np.random.default_rng(cfg.bc.seed)
    env = make_single_env(cfg)
    t0 = time.time()
    clik_options = {"null_gain": cfg.bc.clik_null_gain, "limit_weight": cfg.bc.clik_limit_weight}
    demos = im.collect_demonstrations(env, cfg.bc.n_episodes, seed=cfg.bc.seed, expert=cfg.bc.expert,
                                      clik_options=clik_options)
    im.update_normalizer(vecnorm, demos)

    def norm(obs):
        return vecnorm.normalize_obs(obs)

    stats = {"bc/demo_transitions": len(demos), "bc/demo_success_rate": demos.successes / max(demos.episodes, 1)}
    stats["bc/loss_before"] = im.imitation_loss(policy, norm(demos.obs), demos.actions, cfg.bc.loss)
    history = im.behaviour_clone(policy, norm(demos.obs), demos.actions, epochs=cfg.bc.epochs,
                                 batch_size=cfg.bc.batch_size, learning_rate=cfg.bc.learning_rate, loss=cfg.bc.loss,
                                 rng=rng)
    stats["bc/loss_after"] = history[-1] if history else stats["bc/loss_before"]
    data = demos
    if cfg.dagger.enabled:
        for i in range(cfg.dagger.iterations):
            beta = cfg.dagger.beta * (1.0 - i / max(cfg.dagger.iterations, 1))
            new = im.collect_dagger(env, policy, norm, cfg.dagger.episodes_per_iteration,
                                    seed=cfg.bc.seed + 1000 * (i + 1), beta=beta, rng=rng, expert=cfg.bc.expert,
                                    clik_options=clik_options)
            stats[f"dagger/iter{i}_learner_success_rate"] = new.successes / max(new.episodes, 1)
            im.update_normalizer(vecnorm, new)
            data = im.Demonstrations.concat([data, new])
            history = im.behaviour_clone(policy, norm(data.obs), data.actions, epochs=cfg.dagger.epochs,
                                         batch_size=cfg.bc.batch_size, learning_rate=cfg.bc.learning_rate,
                                         loss=cfg.bc.loss, rng=rng)
            stats[f"dagger/iter{i}_loss"] = history[-1]
        stats["dagger/transitions"] = len(data)
    if cfg.bc.value_epochs > 0:
        rewards = vecnorm.normalize_reward(demos.rewards).astype(np.float64)
        returns = im.monte_carlo_returns(rewards, demos.dones, cfg.ppo.gamma)
        vh = im.warmup_value(policy, norm(demos.obs), returns, epochs=cfg.bc.value_epochs,
                             batch_size=cfg.bc.batch_size, learning_rate=cfg.bc.value_learning_rate, rng=rng)
        stats["bc/value_loss"] = vh[-1]
    if cfg.bc.loss == "mse":  # the mean was fitted, log_std was not: give it the clone's own error
        fitted = im.fit_log_std(policy, norm(data.obs), data.actions)
        stats["bc/log_std_fitted_mean"] = float(np.mean(fitted))
    stats["bc/log_std_min"] = im.clamp_log_std(policy, cfg.bc.log_std_floor)
    stats["imitation/env_steps"] = len(data)  # demonstrations + DAgger rollouts: env steps spent before PPO
    stats["bc/seconds"] = time.time() - t0
    env.close()
    for k, v in stats.items():
        logger.record(k, v)
    logger.dump(0)
    return stats


# ============================================================================= training
def _load_evaluate():
    """scripts/evaluate.py as a module (the scripts folder is not a package)."""
    name = "sph4_scripts_evaluate"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name("evaluate.py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up while the file runs
        spec.loader.exec_module(module)
    return sys.modules[name]


def _logger(run: Path, cfg: Config, resume: bool):
    from stable_baselines3.common.logger import CSVOutputFormat, configure

    formats = ["csv"]
    if cfg.train.verbose:
        formats.insert(0, "stdout")
    try:
        import tensorboard  # noqa: F401

        formats.append("tensorboard")
    except ImportError:
        warnings.warn("tensorboard is not installed: no TensorBoard log (pip install tensorboard)", stacklevel=2)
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


def _progress_bar(wanted: bool) -> bool:
    if not wanted:
        return False
    try:
        import rich  # noqa: F401
        import tqdm  # noqa: F401
    except ImportError:
        warnings.warn("progress bar needs tqdm and rich (pip install tqdm rich): training without it", stacklevel=2)
        return False
    return True


def build_model(cfg: Config, vecnorm):
    from stable_baselines3 import PPO

    activation = {"tanh": th.nn.Tanh, "relu": th.nn.ReLU}[cfg.policy.activation]
    policy_kwargs = {"net_arch": list(cfg.policy.net_arch), "activation_fn": activation,
                     "log_std_init": cfg.policy.log_std_init, "ortho_init": cfg.policy.ortho_init}
    from stable_baselines3.common.utils import LinearSchedule

    ppo_kwargs = asdict(cfg.ppo)
    final = ppo_kwargs.pop("learning_rate_final")
    if final is not None:  # progress_remaining 1 -> 0 over total_timesteps (resumed runs keep the schedule)
        ppo_kwargs["learning_rate"] = LinearSchedule(cfg.ppo.learning_rate, final, 1.0)
    return PPO("MlpPolicy", vecnorm, seed=cfg.train.seed, device=cfg.train.device, verbose=0,
               policy_kwargs=policy_kwargs, **ppo_kwargs)


def train(cfg: Config, out: str | os.PathLike, *, resume: bool = False, callbacks: Sequence = ()) -> dict:
    """Train (or resume) into the run folder ``out``; returns the summary (also written to summary.json).

    ``callbacks``: extra SB3 callbacks (e.g. a test that raises KeyboardInterrupt).
    Raises KeyboardInterrupt after writing the interrupt checkpoint.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    run = Path(out)
    run.mkdir(parents=True, exist_ok=True)
    if cfg.train.torch_threads > 0:
        th.set_num_threads(cfg.train.torch_threads)
    vecnorm = make_train_env(cfg)
    env_restored = True
    if resume:
        ckpt = latest_checkpoint(run)
        vecnorm = VecNormalize.load(str(ckpt / "vecnormalize.pkl"), vecnorm.venv)
        model = PPO.load(ckpt / "model.zip", env=vecnorm, device=cfg.train.device, force_reset=False)
        with open(ckpt / "state.pkl", "rb") as f:
            extra = pickle.load(f)
        env_restored = set_env_state(vecnorm, extra["env"])
        if not env_restored:  # e.g. MuJoCo: the episodes restart, seeded from the step count (deterministic)
            model._last_obs = None
            vecnorm.seed(cfg.train.seed + model.num_timesteps)
        set_rng_state(extra["rng"])
    else:
        save_config(cfg, run / "config.yaml")
        model = build_model(cfg, vecnorm)
    logger = _logger(run, cfg, resume)
    model.set_logger(logger)
    summary: dict[str, Any] = {"resumed_from": model.num_timesteps if resume else None}
    if not resume and cfg.bc.enabled:  # (dagger.enabled needs bc.enabled: _check)
        summary["imitation"] = pretrain(model, vecnorm, cfg, logger)

    CheckpointCallback, SaveBest, ValidationCallback, LogStdCeiling = _callbacks()
    ckpt_cb = CheckpointCallback(run, vecnorm, cfg.train.checkpoint_freq, cfg.train.keep_checkpoints)
    cbs = [ckpt_cb]
    if cfg.policy.log_std_final is not None:
        cbs.insert(0, LogStdCeiling(cfg.policy.log_std_init, cfg.policy.log_std_final, cfg.train.total_timesteps))
    if cfg.eval.freq > 0 and cfg.eval.n_tasks > 0:
        eval_env, cycle = make_validation_env(cfg)
        cbs.append(ValidationCallback(eval_env, cycle=cycle, n_eval_episodes=cfg.eval.n_tasks,
                                      eval_freq=max(cfg.eval.freq // cfg.train.n_envs, 1), log_path=str(run),
                                      deterministic=True, verbose=0,
                                      callback_on_new_best=SaveBest(run / "best", vecnorm)))
    cbs.extend(callbacks)
    remaining = cfg.train.total_timesteps - model.num_timesteps
    start_steps, t0 = model.num_timesteps, time.time()
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=cbs, log_interval=cfg.train.log_interval,
                        reset_num_timesteps=False, progress_bar=_progress_bar(cfg.train.progress_bar))
    except KeyboardInterrupt:
        if ckpt_cb.snapshot is not None:
            ckpt_cb.snapshot.restore(model, vecnorm)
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
        evaluate = _load_evaluate()
        report = evaluate.run([run / "model.zip"], cfg.eval.final_baselines, out=run / "eval",
                              seed=cfg.eval.final_seed, n_tasks=cfg.eval.final_n_tasks, env_kwargs=asdict(cfg.env),
                              plots=cfg.eval.final_plots, device=cfg.train.device,
                              title=f"Evaluation of {run.name} after {model.num_timesteps} steps")
        summary["final_eval"] = report["agents"]
        summary["eval_seconds"] = time.time() - t1
        if cfg.train.verbose:
            print(Path(report["report"]).read_text())
    logger.close()
    _atomic_write_bytes(run / "summary.json", json.dumps(summary, indent=2, default=float).encode())
    return summary


# ============================================================================= CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description="Train PPO on Sph4StraightPath-v0 (see the module docstring). "
                                "SECURITY: --resume unpickles the run's files: only resume runs you trust.")
    p.add_argument("--config", type=Path, default=None, help=f"YAML config (default {DEFAULT_CONFIG.relative_to(ROOT)})")
    p.add_argument("--total-timesteps", type=float, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--backend", choices=("analytic", "mujoco"), default=None)
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--device", default=None, help="torch device (default: the config's, cpu)")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<config stem>-<seed>)")
    p.add_argument("--resume", type=Path, default=None, metavar="DIR", help="continue the run in DIR")
    p.add_argument("--bc", action="store_true", help="behaviour cloning only before PPO (bc.enabled, no DAgger)")
    p.add_argument("--dagger", action="store_true", help="BC, then DAgger (bc.enabled, dagger.enabled)")
    p.add_argument("--expert", choices=EXPERTS, default=None,
                   help="the expert BC and DAgger imitate (bc.expert)")
    p.add_argument("--no-imitation", action="store_true",
                   help="PPO from scratch: no BC, no DAgger (bc.enabled = dagger.enabled = false)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override any config key (VALUE parsed as YAML; SECTION.KEY.FIELD=VALUE for one field of "
                        "env.reward_weights or env.task_distribution); repeatable")
    return p


def _overrides(args) -> dict:
    o: dict[str, dict] = {}

    def put(section, key, value):
        o.setdefault(section, {})[key] = value

    for item in args.set:
        name, sep, value = item.partition("=")
        section, dot, key = name.partition(".")
        if not sep or not dot or not key:
            raise ConfigError(f"--set {item!r} must look like SECTION.KEY=VALUE (or SECTION.KEY.FIELD=VALUE)")
        key, _, sub = key.partition(".")
        if sub:  # one field of a mapping key (env.reward_weights.deviation=0.5): merged by config_from_dict
            o.setdefault(section, {}).setdefault(key, {})[sub] = yaml.safe_load(value)
        else:
            put(section, key, yaml.safe_load(value))
    if args.total_timesteps is not None:
        put("train", "total_timesteps", args.total_timesteps)
    if args.seed is not None:
        put("train", "seed", args.seed)
    if args.n_envs is not None:
        put("train", "n_envs", args.n_envs)
    if args.device is not None:
        put("train", "device", args.device)
    if args.backend is not None:
        put("env", "backend", args.backend)
    if args.bc or args.dagger:
        put("bc", "enabled", True)
        put("dagger", "enabled", bool(args.dagger))  # --bc alone: behaviour cloning only
    if args.expert is not None:
        put("bc", "expert", args.expert)
    if args.no_imitation:
        if args.bc or args.dagger:
            raise ConfigError("--no-imitation contradicts --bc / --dagger")
        put("bc", "enabled", False)
        put("dagger", "enabled", False)
    return o


#: Keys that --resume may override: they do not change the training trajectory.
RESUME_MUTABLE = frozenset({"train.total_timesteps", "train.device", "train.progress_bar", "train.verbose",
                            "train.log_interval", "train.checkpoint_freq", "train.keep_checkpoints", "eval.final",
                            "eval.final_n_tasks", "eval.final_seed", "eval.final_baselines", "eval.final_plots"})


def main(argv: Sequence[str] | None = None) -> dict:
    args = build_parser().parse_args(argv)
    overrides = _overrides(args)
    if args.resume is not None:
        bad = [f"{s}.{k}" for s, kv in overrides.items() for k in kv if f"{s}.{k}" not in RESUME_MUTABLE]
        if bad or args.config is not None or args.out is not None:
            raise SystemExit(f"--resume takes the run's own config; only {sorted(RESUME_MUTABLE)} may change "
                             f"(got {bad or ['--config/--out']})")
        cfg = load_config(args.resume / "config.yaml", overrides)
        if overrides:
            save_config(cfg, args.resume / "config.yaml")
        out = args.resume
    else:
        cfg = load_config(args.config, overrides)
        stem = (args.config or DEFAULT_CONFIG).stem
        out = args.out or Path("runs") / f"{stem}-{cfg.train.seed}"
    try:
        return train(cfg, out, resume=args.resume is not None)
    except KeyboardInterrupt:
        raise SystemExit(130) from None


if __name__ == "__main__":
    main()
