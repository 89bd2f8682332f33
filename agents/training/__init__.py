"""Training as a library: PPO on ``Sph4StraightPath-v0``, warm-started by imitating an expert (or not), or SAC,
TD3, TQC (``train.algo``; :mod:`agents.algorithms`).

    from agents.training import Config, load_config, train

    cfg = load_config("configs/ppo.yaml", {"train": {"seed": 3}})   # defaults <- file <- overrides
    result = train(cfg, out="runs/ppo-3")                           # one run; result.run is its folder
    result.summary["final_eval"]["model"]["success_rate"]

Modules, in data-flow order: :mod:`~agents.training.config` (the config sections and their checks),
:mod:`~agents.training.envs` (training, imitation and validation envs), :mod:`~agents.training.warm_start`
(BC / DAgger before PPO), :mod:`~agents.training.callbacks` and :mod:`~agents.training.checkpoints`
(checkpoints, Ctrl-C, resume), :mod:`~agents.training.run` (:func:`train` and the run folder).
``scripts/train.py`` is the command line over it.
"""

from agents.errors import ConfigError
from agents.training.config import (
    DEFAULT_CONFIG,
    RESUME_MUTABLE,
    Config,
    config_from_dict,
    env_kwargs,
    load_config,
    overrides_from_cli,
    parse_set,
    save_config,
    scale_to_budget,
)
from agents.training.run import TrainResult, build_model, default_run_folder, resume_config, train

__all__ = ["DEFAULT_CONFIG", "RESUME_MUTABLE", "Config", "ConfigError", "TrainResult", "build_model",
           "config_from_dict", "default_run_folder", "env_kwargs", "load_config", "overrides_from_cli", "parse_set",
           "resume_config", "save_config", "scale_to_budget", "train"]
