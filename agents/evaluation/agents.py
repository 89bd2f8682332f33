"""The agents an evaluation compares, each with ``name``, ``reset(env)`` and ``act(obs, env)``.

a baseline
    A tracker by name (:data:`BASELINES`, the trackers of :mod:`agents.trackers`: ``geometric``, ``clik``,
    ``paper_ik``, ``paper_ik_servo``, ...) driving the env through :class:`agents.trackers.EnvTracker`, or
    ``random`` (:class:`agents.evaluation.scores.RandomAgent`: the normalized score's 0).
a model
    An SB3 PPO zip with the ``vecnormalize.pkl`` beside it (normalising its observations with VecNormalize's
    own ``normalize_obs``) and the ``config.yaml`` beside it (the policy's extra inputs,
    :meth:`agents.policy.features.PolicyFeatures.from_run_config`, and a residual policy's expert,
    :mod:`agents.policy.residual`); deterministic actions (the policy's mean; a residual policy's added to its expert).

SECURITY: a model zip and its ``vecnormalize.pkl`` are unpickled: only load files you trust.
"""

from __future__ import annotations

import os
import pickle
import warnings
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

from agents.evaluation.defaults import BASELINES, DEFAULT_BASELINES
from agents.evaluation.scores import RANDOM_AGENT, RandomAgent
from agents.policy.features import PolicyFeatures
from agents.policy.input import PolicyInput
from agents.support.errors import RunDataError, RunFolderError
from agents.support.shipped import resolve_model
from agents.trackers import EnvTracker
from sph4_env.params import OBS_SIZE
from sph4_env.task_space import check_action_mode

__all__ = ["BASELINES", "DEFAULT_BASELINES", "ModelAgent", "build_agents", "read_run_config"]


def read_run_config(model_path: str | os.PathLike) -> dict | None:
    """The ``config.yaml`` beside a model (a training run writes it), as a mapping; ``None`` if there is none.

    Raises:
        RunFolderError: the file is not YAML, or not a mapping (naming it and what is wrong), so that a corrupt
            config is one line of the commands, not a parser's traceback.
    """
    path = Path(model_path).parent / "config.yaml"
    if not path.is_file():
        return None
    import yaml  # the train extra's: imported here, where a model's folder is read, not with the module

    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except yaml.YAMLError as err:
        raise RunFolderError(f"{path} is not YAML ({str(err).splitlines()[0]})") from None
    if data is None:  # an empty file: no settings
        return {}
    if not isinstance(data, dict):
        raise RunFolderError(f"{path} is not a YAML mapping of a run's settings (it holds a {type(data).__name__})")
    return data


class ModelAgent:
    """A trained model (PPO, SAC, TD3 or TQC: its run config's ``train.algo``) with the VecNormalize statistics
    and config saved beside it (deterministic actions).

    Args:
        path: The model zip, or a shipped model's name (``"ppo_analytic"``:
            :func:`agents.support.shipped.shipped_models`).
        name: The agent's name in the report (default: the file's stem).
        device: Torch device.

    Raises:
        RunFolderError: if ``path`` is not a file or cannot be loaded, or its ``vecnormalize.pkl`` cannot be read.
        RunDataError: if the model's input size does not match the features its config names (or it has no config
            to name them).

    SECURITY: loads ``path`` and ``vecnormalize.pkl`` with pickle; only load files you trust.
    """

    def __init__(self, path: str | os.PathLike, name: str | None = None, device: str = "cpu"):
        from agents.training.algorithms import algorithm_class, algorithm_of_run

        try:
            path = resolve_model(path)
        except FileNotFoundError as err:
            raise RunFolderError(f"model {err}") from None
        self.path = path
        self.name = name or path.stem
        #: The algorithm that trained it (ppo where the config predates the key or there is none).
        run_cfg = read_run_config(path) or {}
        self.algo = algorithm_of_run(run_cfg)
        #: The env's action mode it was trained in (its config's ``env.action_mode``; ``"joints"`` where the config
        #: predates the key or there is none): the evaluation runs it in an env of that mode, the trackers in joints.
        try:
            self.action_mode = check_action_mode((run_cfg.get("env") or {}).get("action_mode") or "joints")
        except ValueError as err:
            raise RunDataError(f"{path.parent / 'config.yaml'}: env.{err}") from None
        custom = None
        if (run_cfg.get("offpolicy") or {}).get("her"):
            # A HER model builds its replay buffer on load, which needs the training env: for acting, a
            # one-transition plain buffer instead (the policy is all that is used).
            from stable_baselines3.common.buffers import DictReplayBuffer

            custom = {"replay_buffer_class": DictReplayBuffer, "replay_buffer_kwargs": {}, "buffer_size": 1}
        try:
            self.model = algorithm_class(self.algo).load(path, device=device, custom_objects=custom)
        except Exception as err:  # noqa: BLE001 - SB3 raises whatever its zip, pickle or torch reader raises
            raise RunFolderError(f"model {path} cannot be loaded as a {self.algo.upper()} model "
                                 f"({type(err).__name__}: {err})") from None
        stats = path.parent / "vecnormalize.pkl"
        self.vecnormalize = None  # a VecNormalize without its venv: normalize_obs works on arrays
        if stats.is_file():
            try:
                with open(stats, "rb") as f:
                    self.vecnormalize = pickle.load(f)
            except Exception as err:  # noqa: BLE001 - any unpickling error is the file's
                raise RunFolderError(f"{stats} cannot be read ({type(err).__name__}: {err})") from None
            if not hasattr(self.vecnormalize, "normalize_obs"):
                raise RunFolderError(f"{stats} holds a {type(self.vecnormalize).__name__}, not VecNormalize statistics")
        else:
            warnings.warn(f"{stats} not found: {path} is evaluated on raw observations", stacklevel=2)
        space = self.model.observation_space
        #: Trained in goal mode (HER): the policy takes the Dict observation, built here from the env's state.
        self.goal_mode = hasattr(space, "spaces")
        n_obs = (space["observation"] if self.goal_mode else space).shape[0]
        configured = PolicyInput.from_run_config(run_cfg)
        #: The policy's input beyond the observation (agents.policy.input): its features and residual expert, from
        #: its config; the features only where the policy's input size says it was trained with them.
        self.input = configured
        if n_obs == configured.history * (OBS_SIZE + configured.extra):
            self.input = PolicyInput(PolicyFeatures(), configured.residual, configured.residual_scale,
                                     configured.history)
        elif configured.size(OBS_SIZE) != n_obs:
            config = path.parent / "config.yaml"
            keys = ("policy.fine_features_mm / policy.joint_features / policy.null_features / policy.residual / "
                    "policy.history")
            raise RunDataError(
                f"{path} takes {n_obs} observations; the env gives {OBS_SIZE} and "
                + (f"{config}'s {keys} add {configured.size(OBS_SIZE) - OBS_SIZE}" if config.is_file() else
                   f"there is no {config} to say which extra inputs ({keys}) it was trained with (a training run "
                   "writes it beside the model)"))
        self.features, self.residual, self.residual_scale = (self.input.features, self.input.residual,
                                                             self.input.residual_scale)
        if self.residual is not None:
            from agents.policy.residual import expert_tracker  # torch, as the model's own loading: not at import

            self._expert = expert_tracker(self.residual)
        else:
            self._expert = None
        #: The last ``input.history`` steps' inputs (SB3's StackedObservations, as VecFrameStack in training);
        #: emptied by :meth:`reset`.
        self._history = self.input.history_stack(OBS_SIZE) if self.input.history > 1 else None
        self._fresh = True

    @property
    def obs_rms(self):
        """The observation statistics (``None`` without normalisation)."""
        vn = self.vecnormalize
        return vn.obs_rms if vn is not None and vn.norm_obs else None

    def reset(self, env: gym.Env) -> None:
        if self._expert is not None:
            self._expert.reset(env)
        self._fresh = True

    def _goal_observation(self, obs: np.ndarray, env: gym.Env) -> dict:
        """The goal-mode observation of a vector-mode env's state: ``obs`` and [tip | goal, start] / R (its
        VecNormalize normalises the ``observation`` key only)."""
        achieved, desired = env.unwrapped.goals()
        data = {"observation": np.asarray(obs, dtype=np.float32), "achieved_goal": achieved, "desired_goal": desired}
        return data if self.vecnormalize is None else self.vecnormalize.normalize_obs(data)

    def normalize(self, obs: np.ndarray, expert_inputs: np.ndarray | None = None) -> np.ndarray:
        """The policy's input for a raw observation (24,): :meth:`PolicyInput.observe
        <agents.policy.input.PolicyInput.observe>` (features, then a residual policy's expert inputs), the last
        steps' of them with a history (this one the newest: call once per step, after :meth:`reset`), then
        VecNormalize's."""
        obs = self.input.observe(obs, expert_inputs)
        if self._history is not None:  # one env's episode: the stack restarts at reset, as VecFrameStack's
            step = obs.reshape(1, -1)
            obs = (self._history.reset(step) if self._fresh else
                   self._history.update(step, np.zeros(1, dtype=bool), [{}])[0])[0].copy()
            self._fresh = False
        return obs if self.vecnormalize is None else self.vecnormalize.normalize_obs(obs)

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        if self.goal_mode:
            action, _ = self.model.predict(self._goal_observation(obs, env), deterministic=True)
            return action
        if self.residual is None:
            action, _ = self.model.predict(self.normalize(obs), deterministic=True)
            return action
        from agents.policy.residual import combine, single_env_inputs

        expert_action, inputs, gate = single_env_inputs(self._expert, env)
        residual, _ = self.model.predict(self.normalize(obs, inputs), deterministic=True)
        return combine(expert_action, residual, self.residual_scale, gate)

    def handed_over_now(self) -> bool | None:
        """Whether a residual policy's expert steers by its fallback now (and so the policy adds nothing:
        :func:`agents.policy.residual.residual_gate`); None for a policy without such an expert."""
        return None if self._expert is None else self._expert.handed_over_now()


def build_agents(models: Sequence[str | os.PathLike], baselines: Sequence[str], device: str = "cpu") -> list:
    """Model agents (named by file stem, the parent folder prefixed on collisions), then the baselines.

    Raises:
        ValueError: an unknown baseline, or two agents with the same name.
    """
    paths = [Path(m) for m in models]
    stems = [p.stem for p in paths]
    agents = []
    for p, stem in zip(paths, stems):
        name = stem if stems.count(stem) == 1 else f"{p.parent.name}/{stem}"
        agents.append(ModelAgent(p, name=name, device=device))
    for b in baselines:
        if b not in BASELINES:
            raise ValueError(f"unknown agent {b!r}; baselines are {list(BASELINES)}")
        agents.append(RandomAgent() if b == RANDOM_AGENT else EnvTracker(b))
    names = [a.name for a in agents]
    if len(set(names)) != len(names):
        raise ValueError(f"agent names collide: {names}")
    return agents
