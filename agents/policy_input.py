"""What a policy sees: the env's observation, then its extra features, then a residual policy's expert inputs,
normalised by the run's ``VecNormalize`` — built in this one place for training, validation and evaluation.

:class:`PolicyInput` is read from a run's config (:meth:`PolicyInput.from_config` for a training
:class:`~agents.training.config.Config`, :meth:`PolicyInput.from_run_config` for the ``config.yaml`` beside a
model): :attr:`~PolicyInput.features` (:mod:`agents.features`) and the residual expert
(:mod:`agents.residual`). :meth:`PolicyInput.wrap` stacks the SB3 wrappers on a training or validation VecEnv
(features first, then the residual: the expert's inputs come after the features); :meth:`PolicyInput.observe`
builds the same input from one raw observation for the evaluation. The ``VecNormalize`` statistics go on top
in both (:func:`agents.training.envs.make_train_env`, :class:`agents.evaluation.agents.ModelAgent`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from agents.features import PolicyFeatures
from agents.residual import RESIDUAL_EXPERTS, ResidualVecEnv, extra_inputs
from agents.sb3 import PolicyFeaturesVecEnv

__all__ = ["PolicyInput"]


@dataclass(frozen=True)
class PolicyInput:
    """The policy's input beyond the env's observation.

    Attributes:
        features: The extra features appended to the observation (none enabled: the observation as it is).
        residual: The residual policy's expert (one of :data:`~agents.residual.RESIDUAL_EXPERTS`), or ``None``.
        residual_scale: The residual's share of the action range (> 0 with ``residual``).
    """

    features: PolicyFeatures = field(default_factory=PolicyFeatures)
    residual: str | None = None
    residual_scale: float = 0.0

    def __post_init__(self) -> None:
        if self.residual is not None and self.residual not in RESIDUAL_EXPERTS:
            raise ValueError(f"residual expert = {self.residual!r} is not one of {list(RESIDUAL_EXPERTS)}")

    @classmethod
    def from_run_config(cls, run_cfg: Mapping) -> PolicyInput:
        """From a run's config as a mapping (its ``config.yaml``): ``policy.fine_features_mm``,
        ``policy.joint_features``, ``policy.null_features``, ``policy.residual``, ``policy.residual_scale`` and
        the ``env`` keys the features read."""
        policy = run_cfg.get("policy") or {}
        return cls(PolicyFeatures.from_run_config(policy, run_cfg.get("env") or {}), policy.get("residual"),
                   float(policy.get("residual_scale") or 0.0))

    @classmethod
    def from_config(cls, cfg) -> PolicyInput:
        """From a training :class:`~agents.training.config.Config`."""
        return cls.from_run_config({"policy": vars(cfg.policy), "env": vars(cfg.env)})

    @property
    def extra(self) -> int:
        """The residual expert's inputs after the features (0 without a residual)."""
        return 0 if self.residual is None else extra_inputs(self.residual)

    def size(self, n_obs: int) -> int:
        """Length of the policy's input for an env observation of ``n_obs`` values."""
        return self.features.size(n_obs) + self.extra

    def wrap(self, venv: VecEnv) -> VecEnv:
        """``venv`` (an SB3 VecEnv of the env's observations) as the policy sees it, before normalisation."""
        if self.features.enabled:
            venv = PolicyFeaturesVecEnv(venv, self.features)
        if self.residual is not None:
            venv = ResidualVecEnv(venv, self.residual_scale, self.residual)
        return venv

    def observe(self, obs: np.ndarray, expert_inputs: np.ndarray | None = None) -> np.ndarray:
        """The input (..., :meth:`size`) float32 for raw observations ``obs`` (..., 24): the features appended,
        then the residual expert's inputs (:func:`agents.residual.single_env_inputs`), unnormalised."""
        if self.features.enabled:
            obs = self.features(obs)
        if expert_inputs is not None:
            obs = np.concatenate([obs, expert_inputs.astype(np.float32)], axis=-1)
        return obs
