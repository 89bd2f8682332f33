"""A config's checks, all before anything runs: each an :class:`~agents.support.errors.ConfigError` naming the key,
the value and what is allowed.

:func:`check` (run by :func:`~agents.training.config.loading.config_from_dict` on every config it makes) checks each
field against its ``bounds`` and ``choices``; the values other libraries define, through them (the env section
through :class:`~sph4_env.params.EnvParams`, the CLIK expert's options through
:class:`~agents.trackers.clik.ClikConfig`, MuJoCo options and plant variants by building their models); the
combinations the libraries would only report late, or not at all; and that ``train.device`` is a torch device this
machine has (the one check that imports torch, and only for a named device).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping
from dataclasses import asdict

from agents.support.errors import ConfigError
from agents.trackers.clik import ClikConfig
from agents.training.algorithms import ALGORITHMS, OFF_POLICY
from agents.training.config.schema import Config
from sph4_env.arm import PAPER_ARM
from sph4_env.params import EnvParams
from sph4_env.reward import RewardWeights
from sph4_env.tasks import TaskDistribution

__all__ = ["check"]


def _check_fields(cfg: Config) -> None:
    """Each field against its ``bounds`` and ``choices`` metadata (list fields element by element)."""
    for section_field in dataclasses.fields(cfg):
        section = getattr(cfg, section_field.name)
        for f in dataclasses.fields(section):
            key, value = f"{section_field.name}.{f.name}", getattr(section, f.name)
            bounds, choices = f.metadata.get("bounds"), f.metadata.get("choices")
            items = value if isinstance(value, list) else [value]
            for item in items:
                if choices is not None and item not in choices:
                    if items is value:  # a list of choices
                        raise ConfigError(f"config key {key} has {item!r}; valid: {list(choices)}")
                    raise ConfigError(f"config key {key} = {value!r} must be one of {list(choices)}")
                if bounds is not None and isinstance(item, (int, float)) and not isinstance(item, bool) \
                        and not bounds.contains(item):
                    raise ConfigError(f"config key {key} = {value!r} is outside the allowed range {bounds}")


def _check_plant_variants(cfg: Config) -> None:
    """``train.plant_variants``: MuJoCo's native env, at most one plant per sub-env, each a buildable model."""
    variants = cfg.train.plant_variants
    if cfg.env.backend != "mujoco" or cfg.train.subproc:
        raise ConfigError("config key train.plant_variants needs env.backend = mujoco and train.subproc = false "
                          "(the native env simulates the plants side by side)")
    if not variants or len(variants) > cfg.train.n_envs:
        raise ConfigError(f"config key train.plant_variants has {len(variants)} plants; needs 1 to train.n_envs = "
                          f"{cfg.train.n_envs}")
    base = cfg.env.mujoco_options or {}
    for i, variant in enumerate(variants):
        _check_mujoco_options(cfg, {**base, **variant}, f"train.plant_variants[{i}] = {variant!r}")


def _check_mujoco_options(cfg: Config, options: Mapping, key: str) -> None:
    """Build the model of ``options`` now, so a bad option is a ConfigError naming ``key`` before any env exists."""
    from sph4_env.backends.mujoco import MujocoBackend

    try:
        MujocoBackend.from_options(PAPER_ARM, cfg.env.control_period, cfg.env.joint_speeds, options)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"config key {key}: {err}") from None


def check(cfg: Config) -> None:
    """Every value, and the combinations the libraries would only report late (or not at all)."""
    _check_fields(cfg)
    env = {k: v for k, v in asdict(cfg.env).items() if k != "max_episode_steps"}
    for key, cls in (("reward_weights", RewardWeights), ("task_distribution", TaskDistribution)):
        try:
            cls(**env[key])
        except (TypeError, ValueError) as err:
            raise ConfigError(f"config key env.{key}: {err}") from None
    try:
        EnvParams(**env)
    except ValueError as err:
        raise ConfigError(f"config key env.{err}") from None
    if cfg.train.algo not in ALGORITHMS:
        raise ConfigError(f"config key train.algo = {cfg.train.algo!r} is not one of {', '.join(ALGORITHMS)}")
    if cfg.train.algo in OFF_POLICY:
        ppo_only = {"bc.enabled": cfg.bc.enabled, "dagger.enabled": cfg.dagger.enabled,
                    "policy.residual": cfg.policy.residual, "policy.log_std_final": cfg.policy.log_std_final}
        bad = [f"{k} = {v!r}" for k, v in ppo_only.items() if v not in (False, None)]
        if bad:
            raise ConfigError(f"config key train.algo = {cfg.train.algo!r} needs {', '.join(bad)} off (false / "
                              "null): the imitation warm start, the residual policy and the log_std ceiling are PPO's")
    if cfg.offpolicy.her:
        if cfg.train.algo not in OFF_POLICY:
            raise ConfigError(f"config key offpolicy.her = true needs an off-policy train.algo (sac, td3, tqc), "
                              f"got {cfg.train.algo!r}")
        strategies = ("future", "final", "episode")
        if cfg.offpolicy.her_goal_selection_strategy not in strategies:
            raise ConfigError(f"config key offpolicy.her_goal_selection_strategy = "
                              f"{cfg.offpolicy.her_goal_selection_strategy!r} is not one of {', '.join(strategies)}")
        extras = {"policy.fine_features_mm": cfg.policy.fine_features_mm, "policy.joint_features":
                  cfg.policy.joint_features, "policy.null_features": cfg.policy.null_features,
                  "train.subproc": cfg.train.subproc, "train.plant_variants": cfg.train.plant_variants}
        bad = [f"{k} = {v!r}" for k, v in extras.items() if v not in (False, None, 0, 0.0)]
        if bad:
            raise ConfigError(f"config key offpolicy.her = true needs {', '.join(bad)} off (0 / false / null): goal "
                              "mode trains single goal envs on their own observations")
        if cfg.policy.history != 1:
            raise ConfigError(f"config key offpolicy.her = true needs policy.history = 1, got {cfg.policy.history} "
                              "(HER relabels single goal observations)")
    if cfg.dagger.enabled and not cfg.bc.enabled:  # DAgger starts from the BC clone
        raise ConfigError("config key dagger.enabled = true needs bc.enabled = true (DAgger starts from the BC "
                          "clone); to train from scratch set both false (--no-imitation)")
    if cfg.policy.residual is not None and cfg.bc.enabled:
        raise ConfigError(f"config key policy.residual = {cfg.policy.residual!r} needs bc.enabled = false (the "
                          "residual policy starts as its expert; there is nothing to clone)")
    if cfg.policy.history > 1 and cfg.bc.enabled:
        raise ConfigError(f"config key policy.history = {cfg.policy.history} needs bc.enabled = false (the imitation "
                          "warm start clones single-step inputs)")
    if cfg.policy.residual is not None and cfg.train.subproc:
        raise ConfigError("config key policy.residual needs train.subproc = false (the expert reads the native "
                          "batched env)")
    if cfg.env.mujoco_options and cfg.env.backend == "mujoco":  # a bad option now, not when the envs are built
        _check_mujoco_options(cfg, cfg.env.mujoco_options, f"env.mujoco_options = {cfg.env.mujoco_options!r}")
    if cfg.train.plant_variants is not None:
        _check_plant_variants(cfg)
        if cfg.env.plant_distribution is not None:
            raise ConfigError("config keys train.plant_variants (fixed models, design fields included: sub-env k "
                              "on variant k mod len) and env.plant_distribution (a plant of one design drawn per "
                              "episode) cannot be combined: the native env runs either a mixture of models or a pool "
                              "of one design's plants; give one")
    if cfg.env.plant_distribution is not None and cfg.train.subproc:
        raise ConfigError("config key env.plant_distribution needs train.subproc = false (the native env draws "
                          "the sub-envs' plants from one pool)")
    if cfg.env.action_mode == "task":
        if cfg.policy.residual is not None:
            raise ConfigError(f"config key policy.residual = {cfg.policy.residual!r} needs env.action_mode = joints "
                              "(the residual is added to its expert's joint action; task mode's action is (line "
                              "speed, q2 rate))")
        if cfg.bc.enabled:
            raise ConfigError("config key bc.enabled = true needs env.action_mode = joints (the imitation experts "
                              "label joint actions; task mode trains from scratch)")
    if cfg.policy.null_features and not cfg.policy.joint_features:
        raise ConfigError("config key policy.null_features = true needs policy.joint_features = true")
    try:  # the expert's own validation, reported under the config keys
        ClikConfig(null_gain=cfg.bc.clik_null_gain, limit_weight=cfg.bc.clik_limit_weight)
    except ValueError as err:
        raise ConfigError(f"config key bc.clik_{err}") from None
    ppo = cfg.train.algo == "ppo"  # the ppo section's checks matter only when PPO runs
    if ppo and cfg.ppo.normalize_advantage and cfg.ppo.batch_size < 2:  # SB3 asserts it: advantages need a spread
        raise ConfigError(f"config key ppo.batch_size = {cfg.ppo.batch_size} must be >= 2 with "
                          "ppo.normalize_advantage = true")
    if ppo and cfg.ppo.n_steps * cfg.train.n_envs < 2:
        raise ConfigError(f"config keys ppo.n_steps = {cfg.ppo.n_steps} and train.n_envs = {cfg.train.n_envs} "
                          "make a rollout of one step; PPO needs at least 2")
    device = cfg.train.device
    if device != "auto":
        _check_device(device)
    if ppo and (cfg.ppo.n_steps * cfg.train.n_envs) % cfg.ppo.batch_size:
        warnings.warn(f"ppo.batch_size {cfg.ppo.batch_size} does not divide the rollout "
                      f"(n_steps {cfg.ppo.n_steps} * n_envs {cfg.train.n_envs}): the last minibatch is truncated",
                      stacklevel=4)


def _check_device(device: str) -> None:
    """``train.device`` must be a torch device this machine has: torch would otherwise fail mid-run, or SB3 fall
    back to the CPU while the run's config still names the device."""
    import torch as th

    try:
        dev = th.device(device)
    except (RuntimeError, TypeError):
        raise ConfigError(f"config key train.device = {device!r} is not a torch device "
                          "(e.g. 'cpu', 'cuda', 'cuda:1', or 'auto')") from None
    if dev.type == "cuda":
        count = th.cuda.device_count()
        if count == 0 or (dev.index is not None and dev.index >= count):
            have = f"cuda:0 … cuda:{count - 1}" if count else "no CUDA device"
            raise ConfigError(f"config key train.device = {device!r} is not on this machine ({have}); use 'cpu' "
                              "or 'auto'")
    elif dev.type != "cpu" and not (dev.type == "mps" and th.backends.mps.is_available()):
        raise ConfigError(f"config key train.device = {device!r} is not on this machine; use 'cpu' or 'auto'")
