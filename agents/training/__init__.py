"""Training as a library: PPO on ``Sph4StraightPath-v0``, warm-started by imitating an expert (or not), or SAC,
TD3, TQC (``train.algo``; :mod:`agents.training.algorithms`); and the adaptation module of ``paper_ik_learned``.

    from agents.training import Config, load_config, train

    cfg = load_config("configs/ppo.yaml", {"train": {"seed": 3}})   # defaults <- file <- overrides
    result = train(cfg, out="runs/ppo-3")                           # one run; result.run is its folder
    result.summary["final_eval"]["model"]["success_rate"]

Modules, in data-flow order: :mod:`~agents.training.config` (the config sections and their checks),
:mod:`~agents.training.algorithms` (the algorithms by name), :mod:`~agents.training.sb3` (the stable-baselines3
``VecEnv`` adapter of the native vector env, and the ``VecEnv`` forms of the policy's features and history),
:mod:`~agents.training.envs` (training, imitation and validation envs), :mod:`~agents.training.imitation` (BC,
DAgger and the value warm-up, as loops on the SB3 policy) and :mod:`~agents.training.warm_start` (those before
PPO), :mod:`~agents.training.callbacks` and :mod:`~agents.training.checkpoints` (checkpoints, Ctrl-C, resume),
:mod:`~agents.training.run` (:func:`train` and the run folder). ``scripts/train.py`` is the command line over it.

:mod:`~agents.training.adaptation` trains the other learned part, ``paper_ik_learned``'s sag estimator (DAgger on
privileged labels; ``scripts/train_adaptation.py``): no SB3, but the same kind of job, run folder and resume.

The names below are loaded on first use (``from agents.training import train`` imports the run module then), so
that the config and its checks (:mod:`~agents.training.config`: no torch, no stable-baselines3) load without the
training stack.
"""

from __future__ import annotations

from agents.support.identity import require_own_package

require_own_package()  # refuse to load under another distribution's 'agents' (agents.support.identity)

from agents.support.lazy import lazy_names

#: Where each name of :data:`__all__` is defined: loaded on first use (PEP 562), so that importing a light
#: submodule (the config, a command's parser) does not load torch or stable-baselines3.
_SOURCES = {
    "ConfigError": "agents.support.errors",
    **dict.fromkeys(("DEFAULT_CONFIG", "RESUME_MUTABLE", "Config", "config_from_dict", "env_kwargs", "load_config",
                     "overrides_from_cli", "parse_set", "save_config", "scale_to_budget"), "agents.training.config"),
    **dict.fromkeys(("TrainResult", "build_model", "default_run_folder", "resume_config", "train"),
                    "agents.training.run"),
}
__all__ = ["DEFAULT_CONFIG", "RESUME_MUTABLE", "Config", "ConfigError", "TrainResult", "build_model",
           "config_from_dict", "default_run_folder", "env_kwargs", "load_config", "overrides_from_cli", "parse_set",
           "resume_config", "save_config", "scale_to_budget", "train"]


__getattr__, __dir__ = lazy_names(globals(), _SOURCES, __all__)
