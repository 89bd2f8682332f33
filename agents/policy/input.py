"""What a policy sees: the env's observation, then its extra features, then a residual policy's expert inputs,
normalised by the run's ``VecNormalize`` — built in this one place for training, validation and evaluation.

:class:`PolicyInput` is read from a run's config (:meth:`PolicyInput.from_config` for a training
:class:`~agents.training.config.schema.Config`, :meth:`PolicyInput.from_run_config` for the ``config.yaml`` beside a
model): :attr:`~PolicyInput.features` (:mod:`agents.policy.features`), the residual expert
(:mod:`agents.policy.residual`) and the :attr:`~PolicyInput.history` (memory: the last steps' inputs side by side).
:meth:`PolicyInput.wrap` stacks the SB3 wrappers on a training or validation VecEnv (features first, then the
residual: the expert's inputs come after the features; then the history, SB3's ``VecFrameStack``);
:meth:`PolicyInput.observe` builds one step's input from one raw observation for the evaluation, and
:meth:`PolicyInput.history_stack` the stack of them (SB3's ``StackedObservations``, the same class
``VecFrameStack`` uses, so training and evaluation see the same history). The ``VecNormalize`` statistics go on top
in both (:func:`agents.training.envs.make_train_env`, :class:`agents.evaluation.agents.ModelAgent`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

from agents.policy.features import PolicyFeatures
from agents.policy.residual import RESIDUAL_EXPERTS, ResidualVecEnv, extra_inputs
from agents.training.sb3 import HistoryVecEnv, PolicyFeaturesVecEnv

__all__ = ["PolicyInput"]


@dataclass(frozen=True)
class PolicyInput:
    """The policy's input beyond the env's observation.

    Attributes:
        features: The extra features appended to the observation (none enabled: the observation as it is).
        residual: The residual policy's expert (one of :data:`~agents.policy.residual.RESIDUAL_EXPERTS`), or ``None``.
        residual_scale: The residual's share of the action range (> 0 with ``residual``).
        history: Steps of input the policy sees at once (>= 1; 1: the present step only).
    """

    features: PolicyFeatures = field(default_factory=PolicyFeatures)
    residual: str | None = None
    residual_scale: float = 0.0
    history: int = 1

    def __post_init__(self) -> None:
        if self.residual is not None and self.residual not in RESIDUAL_EXPERTS:
            raise ValueError(f"residual expert = {self.residual!r} is not one of {list(RESIDUAL_EXPERTS)}")
        if not (isinstance(self.history, int) and self.history >= 1):
            raise ValueError(f"history = {self.history!r} must be an integer >= 1")

    @classmethod
    def from_run_config(cls, run_cfg: Mapping) -> PolicyInput:
        """From a run's config as a mapping (its ``config.yaml``): ``policy.fine_features_mm``,
        ``policy.joint_features``, ``policy.null_features``, ``policy.residual``, ``policy.residual_scale``,
        ``policy.history`` (1 where a config predates it) and the ``env`` keys the features read."""
        policy = run_cfg.get("policy") or {}
        return cls(PolicyFeatures.from_run_config(policy, run_cfg.get("env") or {}), policy.get("residual"),
                   float(policy.get("residual_scale") or 0.0), int(policy.get("history") or 1))

    @classmethod
    def from_config(cls, cfg) -> PolicyInput:
        """From a training :class:`~agents.training.config.schema.Config`."""
        return cls.from_run_config({"policy": vars(cfg.policy), "env": vars(cfg.env)})

    @property
    def extra(self) -> int:
        """The residual expert's inputs after the features (0 without a residual)."""
        return 0 if self.residual is None else extra_inputs(self.residual)

    def step_size(self, n_obs: int) -> int:
        """Length of one step's input for an env observation of ``n_obs`` values."""
        return self.features.size(n_obs) + self.extra

    def size(self, n_obs: int) -> int:
        """Length of the policy's input (:attr:`history` steps of :meth:`step_size`)."""
        return self.history * self.step_size(n_obs)

    def history_stack(self, n_obs: int, num_envs: int = 1) -> StackedObservations:
        """An empty stack of :attr:`history` steps' inputs for ``num_envs`` envs (``reset(input)`` at an
        episode's start, then ``update(input, dones, infos)`` every step: SB3's ``VecFrameStack`` semantics)."""
        n = self.step_size(n_obs)
        space = spaces.Box(-np.inf, np.inf, (n,), np.float32)
        return StackedObservations(num_envs, self.history, space)

    def wrap(self, venv: VecEnv) -> VecEnv:
        """``venv`` (an SB3 VecEnv of the env's observations) as the policy sees it, before normalisation."""
        if self.features.enabled:
            venv = PolicyFeaturesVecEnv(venv, self.features)
        if self.residual is not None:
            venv = ResidualVecEnv(venv, self.residual_scale, self.residual)
        if self.history > 1:
            venv = HistoryVecEnv(venv, self.history)
        return venv

    def observe(self, obs: np.ndarray, expert_inputs: np.ndarray | None = None) -> np.ndarray:
        """One step's input (..., :meth:`step_size`) float32 for raw observations ``obs`` (..., 24): the features
        appended, then the residual expert's inputs (:func:`agents.policy.residual.single_env_inputs`), unnormalised."""
        if self.features.enabled:
            obs = self.features(obs)
        if expert_inputs is not None:
            obs = np.concatenate([obs, expert_inputs.astype(np.float32)], axis=-1)
        return obs
