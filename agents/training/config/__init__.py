"""A training run's config, as a package: for now its one module :mod:`~agents.training.config.schema` (the old
``agents/training/config.py``, moved whole so that its history follows it), whose names are the package's."""

from __future__ import annotations

from agents.training.config.schema import (
    BUDGET_SCALED,
    DEFAULT_CONFIG,
    MIN_FINAL_TASKS,
    MIN_IMITATION_EPISODES,
    RESUME_MUTABLE,
    BCSection,
    Config,
    ConfigError,
    DaggerSection,
    EnvConfig,
    EvalSection,
    NormalizeConfig,
    PolicyConfig,
    PPOConfig,
    TrainSection,
    config_from_dict,
    env_kwargs,
    load_config,
    overrides_from_cli,
    parse_set,
    read_yaml,
    save_config,
    scale_to_budget,
)

__all__ = ["BUDGET_SCALED", "DEFAULT_CONFIG", "MIN_FINAL_TASKS", "MIN_IMITATION_EPISODES",
           "RESUME_MUTABLE", "BCSection", "Config", "ConfigError", "DaggerSection", "EnvConfig", "EvalSection",
           "NormalizeConfig", "PPOConfig", "PolicyConfig", "TrainSection", "config_from_dict", "env_kwargs",
           "load_config", "overrides_from_cli", "parse_set", "read_yaml", "save_config", "scale_to_budget"]
