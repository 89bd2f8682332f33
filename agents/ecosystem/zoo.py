"""What rl-zoo3's hyperparameter files (``configs/zoo/*.yaml``) name that is the project's own: the policy's
extra inputs as a wrapper that takes YAML keywords.

rl-zoo3 builds an ``env_wrapper`` from its dotted name and keyword arguments written in the hyperparameter file
(plain YAML values), so :class:`agents.policy.features.PolicyFeaturesWrapper`, which takes a
:class:`~agents.policy.features.PolicyFeatures` object, cannot be named there. :class:`ZooPolicyFeatures` takes the
run config's ``policy`` keys instead and reads the scales from the wrapped env's own parameters, the way
:meth:`~agents.policy.features.PolicyFeatures.from_run_config` reads them from a run config's ``env`` section::

    env_wrapper:
      - agents.ecosystem.zoo.ZooPolicyFeatures:
          fine_features_mm: 20.0
          joint_features: true
          null_features: true

The commands and what the zoo cannot express are in ``docs/ecosystem.md``.
"""

from __future__ import annotations

import gymnasium as gym

from agents.policy.features import PolicyFeatures, PolicyFeaturesWrapper

__all__ = ["ZooPolicyFeatures"]


class ZooPolicyFeatures(PolicyFeaturesWrapper):
    """:class:`~agents.policy.features.PolicyFeaturesWrapper` with the features given as a run config's ``policy`` keys.

    Args:
        env: A ``Sph4StraightPath-v0`` env in vector mode (any wrappers: its ``unwrapped.params`` are read).
        fine_features_mm: ``policy.fine_features_mm``: the fine goal features' scale, mm; 0 = off.
        joint_features: ``policy.joint_features``: the joint-space features.
        null_features: ``policy.null_features``: the null-space feature (needs ``joint_features``).
    """

    def __init__(self, env: gym.Env, fine_features_mm: float = 0.0, joint_features: bool = False,
                 null_features: bool = False):
        features = PolicyFeatures(fine_mm=float(fine_features_mm or 0.0), joint=bool(joint_features),
                                  null_space=bool(null_features), params=env.unwrapped.params)
        super().__init__(env, features)
