"""A training run's config: sections of dataclasses, loaded from YAML and checked key by key and value by value.

Every hyperparameter is a field of :mod:`~agents.training.config.schema`; its default is the default, and
``configs/ppo.yaml`` (the recipe ``ppo``) lists all of them: ``config_from_dict({})`` equals it. A YAML file is a
mapping of sections (``env``, ``ppo``, ``offpolicy``, ``policy``, ``normalize``, ``train``, ``eval``, ``bc``,
``dagger``; ``train.algo`` picks PPO or SAC / TD3 / TQC, which read ``offpolicy`` instead of ``ppo``); keys left out
take the defaults; a partial ``env.reward_weights`` or ``env.task_distribution`` is merged into the defaults.
Overrides (``--set SECTION.KEY=VALUE``, VALUE parsed as YAML; ``SECTION.KEY.FIELD=VALUE`` for one field of a mapping
key) have the same shape.

Checks, all before anything runs (:class:`~agents.support.errors.ConfigError`, naming the key, the value and what is
allowed): unknown sections and keys; types (YAML's ``1e6`` is read as a number, ``8.0`` as an int where an
int is meant); ranges (a field's ``bounds`` metadata, e.g. ``ppo.gamma`` in [0, 1]); choices; and the
values other libraries define — the env section through :class:`~sph4_env.params.EnvParams`, the CLIK
expert's options through :class:`~agents.trackers.clik.ClikConfig` — so a bad value fails here, not minutes later.
Units: s, mm, rad.

Modules: :mod:`~agents.training.config.schema` (the sections, their fields and allowed values),
:mod:`~agents.training.config.loading` (a config from a mapping, a YAML file or the command line's flags, and the
budget scaling of a recipe) and :mod:`~agents.training.config.checks` (the checks of values and combinations, and
the probe of ``train.device``). The names below are this package's; none of them imports torch or
stable-baselines3 (the tracker and expert names come from :mod:`agents.trackers.factory`), only the probe of a
named ``train.device`` imports torch.
"""

from __future__ import annotations

from agents.support.errors import ConfigError
from agents.training.config.loading import (
    BUDGET_SCALED,
    DEFAULT_CONFIG,
    MIN_FINAL_TASKS,
    MIN_IMITATION_EPISODES,
    config_from_dict,
    load_config,
    overrides_from_cli,
    parse_set,
    save_config,
    scale_to_budget,
)
from agents.training.config.schema import (
    RESUME_MUTABLE,
    BCSection,
    Bounds,
    Config,
    DaggerSection,
    EnvConfig,
    EvalSection,
    NormalizeConfig,
    OffPolicyConfig,
    PolicyConfig,
    PPOConfig,
    TrainSection,
    env_kwargs,
)

__all__ = ["BUDGET_SCALED", "DEFAULT_CONFIG", "MIN_FINAL_TASKS", "MIN_IMITATION_EPISODES",
           "RESUME_MUTABLE", "BCSection", "Bounds", "Config", "ConfigError", "DaggerSection", "EnvConfig", "EvalSection",
           "NormalizeConfig", "OffPolicyConfig", "PPOConfig", "PolicyConfig", "TrainSection", "config_from_dict", "env_kwargs",
           "load_config", "overrides_from_cli", "parse_set", "save_config", "scale_to_budget"]
