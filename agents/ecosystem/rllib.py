"""``Sph4StraightPath-v0`` for Ray RLlib: an env creator that works in every EnvRunner process.

RLlib builds its envs in its EnvRunner actors, separate processes that have not imported :mod:`sph4_env`, so the
plain ID fails there with Gymnasium's ``NameNotFound`` even where the driver imported the package. Two ways
work, with no change to RLlib's config otherwise:

* Gymnasium's ``"module:ID"`` form, which imports the module before looking the ID up (nothing of this module
  needed)::

      config = PPOConfig().environment("sph4_env:Sph4StraightPath-v0", env_config={"observation_mode": "goal"})

* :func:`register_rllib_env`, which registers an env creator with Ray Tune's registry under a name (by default the
  Gymnasium ID itself, so the plain ID works too); the creator imports :mod:`sph4_env` in the process that calls
  it and passes RLlib's ``env_config`` to ``gymnasium.make`` as keywords::

      from agents.ecosystem.rllib import register_rllib_env

      config = PPOConfig().environment(register_rllib_env(), env_config={"backend": "mujoco"})

Either runs on a local Ray or a cluster whose nodes have the package installed. RLlib itself needs the
``ray[rllib]`` extra's packages: this project's ``rllib`` extra has them without ``ray[rllib]``'s exact Gymnasium
pin (``docs/ecosystem.md``); this module imports only ``ray.tune``.
"""

from __future__ import annotations

from collections.abc import Mapping

import gymnasium as gym

__all__ = ["make_env", "register_rllib_env"]


def make_env(env_config: Mapping | None = None) -> gym.Env:
    """``gymnasium.make("Sph4StraightPath-v0", **env_config)`` after importing :mod:`sph4_env` (which registers the
    ID) in this process: the env creator :func:`register_rllib_env` registers.

    Args:
        env_config: The env's keywords (RLlib's ``EnvContext``, a dict with the worker's index as attributes, or
            any mapping; ``max_episode_steps`` is ``gymnasium.make``'s own). ``None``: the defaults.
    """
    import sph4_env  # registers the ID in this (EnvRunner) process

    return gym.make(sph4_env.ENV_ID, **dict(env_config or {}))


def register_rllib_env(name: str = "Sph4StraightPath-v0") -> str:
    """Register :func:`make_env` with Ray Tune's registry (``ray.tune.registry.register_env``) as ``name``.

    RLlib looks a config's env string up in that registry before Gymnasium's, so with the default name the
    plain ID ``"Sph4StraightPath-v0"`` works in every EnvRunner. Call it in the driver before building the
    algorithm (the registry travels with the Ray job).

    Args:
        name: The name RLlib's ``config.environment(name)`` is to use.

    Returns:
        ``name``, to pass to ``config.environment``.
    """
    from ray.tune.registry import register_env

    register_env(name, make_env)
    return name
