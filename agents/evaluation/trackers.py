"""The trackers an evaluation compares, each as an agent with ``name``, ``reset(env)`` and ``act(obs, env)``.

``geometric``
    The paper's generator: :class:`agents.geometric.PlanFollower` on the episode's plan (analytic backend).
    PlanFollower moves on to the next plan point only once the joints stand on the current one exactly,
    which a dynamic backend (MuJoCo's servos) never does; there the expert is
    :class:`agents.imitation.ExpertLabeler` (the next plan point ahead of the tip's progress).
``clik``
    Closed-loop inverse kinematics, damped least squares (:class:`agents.clik.ClikController`), its
    normalized action.
``paper_ik``
    The paper's closed-form IK closed loop (:class:`agents.geometric.ClosedLoopTracker`, one arm): every step
    to the farthest point of the segment one step can reach, exactly on the line where a step can be exact.
``paper_ik_servo``
    The same closed loop steered by where the joints will *settle* rather than where they are
    (``env.unwrapped.settled_joints``: the servo targets less the model's static gravity sag). Under MuJoCo the
    servo targets then run the exact line as on the analytic backend, the lag stays along the path and the sag
    is fed forward: a model-based classical tracker (it knows its own commands, the servo gains and the link
    masses). On the analytic backend it is ``paper_ik``.
a model
    An SB3 PPO zip with the ``vecnormalize.pkl`` beside it (normalising its observations with VecNormalize's
    own ``normalize_obs``) and the ``config.yaml`` beside it (the policy's extra inputs,
    :meth:`agents.features.PolicyFeatures.from_run_config`, and a residual policy's expert,
    :mod:`agents.residual`); deterministic actions (the policy's mean; a residual policy's added to its expert).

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
import yaml

from agents.clik import ClikConfig, controller_for_task
from agents.errors import RunFolderError
from agents.features import PolicyFeatures
from agents.geometric import PlanFollower, closed_loop_tracker
from agents.imitation import ExpertLabeler
from sph4_env.params import OBS_SIZE

__all__ = ["BASELINES", "DEFAULT_BASELINES", "ClikAgent", "ClosedLoopAgent", "GeometricAgent", "ModelAgent", "build_agents", "read_run_config"]

#: The baselines an evaluation can run beside the models.
BASELINES = ("geometric", "clik", "paper_ik", "paper_ik_servo")
#: The baselines an evaluation runs when none are named (``paper_ik_servo``, model-based, is asked for by name).
DEFAULT_BASELINES = ("geometric", "clik", "paper_ik")

#: The joint state each closed-loop tracker steers by: the env attribute it reads.
TRACKER_STATE = {"paper_ik": "joints", "paper_ik_servo": "settled_joints"}


class GeometricAgent:
    """The paper's generator (see the module docstring)."""

    name = "geometric"

    def reset(self, env: gym.Env) -> None:
        u = env.unwrapped
        if u.backend == "analytic":
            self._follower = PlanFollower(u.task.plan, u.joint_speeds, u.control_period)
        else:
            self._follower = ExpertLabeler()
            self._follower.reset(env)

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return self._follower.act(env.unwrapped.joints)


class ClikAgent:
    """Closed-loop inverse kinematics, damped least squares, with the env's period and joint speeds.

    ``config``: further :class:`agents.clik.ClikConfig` fields (``reference``, ``cartesian_speed``, ...; checked
    here); the default is ClikConfig's (the clock reference at 100 mm/s).
    """

    def __init__(self, name: str = "clik", **config):
        ClikConfig(method="dls", **config)  # a bad field fails now, naming it
        self.name, self.config = name, dict(config)

    def reset(self, env: gym.Env) -> None:
        u = env.unwrapped
        self._controller = controller_for_task(u.params, u.task.q_initial, u.task.q_goal, method="dls",
                                               **self.config)

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return self._controller.act_normalized(env.unwrapped.joints)


class ClosedLoopAgent:
    """The paper's IK closed loop (:class:`agents.geometric.ClosedLoopTracker`), the env's period and speeds.

    ``name``: ``"paper_ik"`` (steers by the measured joints) or ``"paper_ik_servo"`` (by the settled joints; see
    the module docstring)."""

    def __init__(self, name: str = "paper_ik"):
        if name not in TRACKER_STATE:
            raise ValueError(f"closed-loop tracker {name!r} is not one of {list(TRACKER_STATE)}")
        self.name, self.state = name, TRACKER_STATE[name]

    def reset(self, env: gym.Env) -> None:
        u = env.unwrapped
        self._tracker = closed_loop_tracker(u.params, 1)
        self._tracker.reset([0], u.task.q_initial, u.task.q_goal)

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return self._tracker.act(getattr(env.unwrapped, self.state)[None, :])[0]


def read_run_config(model_path: str | os.PathLike) -> dict | None:
    """The ``config.yaml`` beside a model (a training run writes it), as a mapping; ``None`` if there is none."""
    path = Path(model_path).parent / "config.yaml"
    if not path.is_file():
        return None
    with open(path) as f:
        return yaml.safe_load(f) or {}


class ModelAgent:
    """A trained model (PPO, SAC, TD3 or TQC: its run config's ``train.algo``) with the VecNormalize statistics
    and config saved beside it (deterministic actions).

    Args:
        path: The model zip.
        name: The agent's name in the report (default: the file's stem).
        device: Torch device.

    Raises:
        RunFolderError: if ``path`` is not a file.
        ValueError: if the model's input size does not match the features its config names.

    SECURITY: loads ``path`` and ``vecnormalize.pkl`` with pickle; only load files you trust.
    """

    def __init__(self, path: str | os.PathLike, name: str | None = None, device: str = "cpu"):
        from agents.algorithms import algorithm_class, algorithm_of_run

        path = Path(path)
        if not path.is_file():
            raise RunFolderError(f"model {path} does not exist")
        self.path = path
        self.name = name or path.stem
        #: The algorithm that trained it (ppo where the config predates the key or there is none).
        run_cfg = read_run_config(path) or {}
        self.algo = algorithm_of_run(run_cfg)
        custom = None
        if (run_cfg.get("offpolicy") or {}).get("her"):
            # A HER model builds its replay buffer on load, which needs the training env: for acting, a
            # one-transition plain buffer instead (the policy is all that is used).
            from stable_baselines3.common.buffers import DictReplayBuffer

            custom = {"replay_buffer_class": DictReplayBuffer, "replay_buffer_kwargs": {}, "buffer_size": 1}
        self.model = algorithm_class(self.algo).load(path, device=device, custom_objects=custom)
        stats = path.parent / "vecnormalize.pkl"
        self.vecnormalize = None  # a VecNormalize without its venv: normalize_obs works on arrays
        if stats.is_file():
            with open(stats, "rb") as f:
                self.vecnormalize = pickle.load(f)
        else:
            warnings.warn(f"{stats} not found: {path} is evaluated on raw observations", stacklevel=2)
        self.features = PolicyFeatures()
        space = self.model.observation_space
        #: Trained in goal mode (HER): the policy takes the Dict observation, built here from the env's state.
        self.goal_mode = hasattr(space, "spaces")
        n_obs = (space["observation"] if self.goal_mode else space).shape[0]
        policy_cfg = run_cfg.get("policy") or {}
        #: The residual policy's expert and scale (agents.residual), from the config; None: a plain policy.
        self.residual, self.residual_scale = policy_cfg.get("residual"), float(policy_cfg.get("residual_scale") or 0.0)
        extra = 0
        if self.residual is not None:
            from agents.residual import extra_inputs

            extra = extra_inputs(self.residual)
        if n_obs != OBS_SIZE + extra:  # the extra inputs the policy was trained with: its config says which
            self.features = PolicyFeatures.from_run_config(policy_cfg, run_cfg.get("env") or {})
            if self.features.size(OBS_SIZE) + extra != n_obs:
                raise ValueError(f"{path} takes {n_obs} observations; the env gives {OBS_SIZE} and "
                                 f"{path.parent / 'config.yaml'}'s policy.fine_features_mm / policy.joint_features / "
                                 f"policy.null_features / policy.residual add "
                                 f"{self.features.size(OBS_SIZE) + extra - OBS_SIZE}")

    @property
    def obs_rms(self):
        """The observation statistics (``None`` without normalisation)."""
        vn = self.vecnormalize
        return vn.obs_rms if vn is not None and vn.norm_obs else None

    def reset(self, env: gym.Env) -> None:
        if self.residual is not None:
            from agents.imitation import ClosedLoopExpert

            self._expert = ClosedLoopExpert()
            self._expert.reset(env)

    def _goal_observation(self, obs: np.ndarray, env: gym.Env) -> dict:
        """The goal-mode observation of a vector-mode env's state: ``obs`` and [tip | goal, start] / R (its
        VecNormalize normalises the ``observation`` key only)."""
        achieved, desired = env.unwrapped.goals()
        data = {"observation": np.asarray(obs, dtype=np.float32), "achieved_goal": achieved, "desired_goal": desired}
        return data if self.vecnormalize is None else self.vecnormalize.normalize_obs(data)

    def normalize(self, obs: np.ndarray, expert_inputs: np.ndarray | None = None) -> np.ndarray:
        """The policy's input for a raw observation (..., 24): features appended, a residual policy's expert inputs
        after them (its action, any servo error: :func:`agents.residual.single_env_inputs`), then VecNormalize's."""
        if self.features.enabled:
            obs = self.features(obs)
        if expert_inputs is not None:
            obs = np.concatenate([obs, expert_inputs.astype(np.float32)], axis=-1)
        return obs if self.vecnormalize is None else self.vecnormalize.normalize_obs(obs)

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        if self.goal_mode:
            action, _ = self.model.predict(self._goal_observation(obs, env), deterministic=True)
            return action
        if self.residual is None:
            action, _ = self.model.predict(self.normalize(obs), deterministic=True)
            return action
        from agents.residual import combine, single_env_inputs

        expert_action, inputs = single_env_inputs(self._expert, env, self.residual == "paper_ik_servo")
        residual, _ = self.model.predict(self.normalize(obs, inputs), deterministic=True)
        return combine(expert_action, residual, self.residual_scale)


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
        agents.append(GeometricAgent() if b == "geometric" else ClikAgent() if b == "clik" else ClosedLoopAgent(b))
    names = [a.name for a in agents]
    if len(set(names)) != len(names):
        raise ValueError(f"agent names collide: {names}")
    return agents
