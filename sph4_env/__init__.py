"""sph4_env: the 4-DOF spherical manipulator of Ehsan's straight-path paper as an RL testbed.

Importing the package registers ``Sph4StraightPath-v0`` with Gymnasium (also reachable as
``gymnasium.make("sph4_env:Sph4StraightPath-v0")``).
"""

from gymnasium.envs.registration import register, registry

from .arm import PAPER_ARM, ArmSpec

__all__ = ["PAPER_ARM", "ArmSpec"]
__version__ = "0.3.0.dev0"  # the package version: pyproject.toml reads it from here

ENV_ID = "Sph4StraightPath-v0"
MAX_EPISODE_STEPS = 200

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="sph4_env.env:make_env",
        vector_entry_point="sph4_env.vector_env:make_vector_env",
        max_episode_steps=MAX_EPISODE_STEPS,
        # Gymnasium's PassiveEnvChecker (1.x) marks its reset check done before calling reset, so a first reset that
        # raises (a bad option: a ValueError by design) leaves the wrapper unable to step ever after (TypeError in its
        # data-reuse check). The env passes the full gymnasium.utils.env_checker.check_env in its tests (a superset of
        # the passive checks), so gymnasium.make leaves the passive checker out; disable_env_checker=False adds it back.
        disable_env_checker=True,
    )
