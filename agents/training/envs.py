"""The envs of a training run, built from its config.

* Training (:func:`make_train_env`): the native batched env through :class:`agents.training.sb3.SB3VecEnv` on both
  backends (MuJoCo: one ``mujoco.batch.Batch`` for all sub-envs; with ``train.subproc`` SB3's
  ``SubprocVecEnv`` of ``gymnasium.make`` envs instead), then the policy's input
  (:meth:`agents.policy.input.PolicyInput.wrap`: the extra features, the residual policy's expert with
  ``policy.residual``), ``VecMonitor`` and ``VecNormalize``. Its episodes end at
  ``train.success_tolerance``, a margin inside the benchmark's ``env.success_tolerance``.
* Imitation (:func:`make_imitation_env`): the native vector env with ``bc.n_envs`` sub-envs and the training
  tolerance; the policy's extra inputs are applied to its observations by the rollout
  (:func:`agents.training.imitation.collect_demonstrations`). :func:`make_single_env` is one ``gymnasium.make`` env as
  the policy sees it.
* Validation (:func:`make_validation_env`): ``eval.n_tasks`` tasks sampled once with ``eval.seed``, one pinned
  env each in a ``DummyVecEnv`` (the episodes run side by side, the policy acting on them in one batch),
  wrapped level for level as the training env so ``EvalCallback`` can sync the statistics, at the benchmark's
  tolerance. Its tasks come from the task box without the ``trackable_only`` filter, so every
  recipe is validated on the same tasks, whatever it trains on.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize

import sph4_env  # noqa: F401 - registers the env
from agents.policy.features import PolicyFeatures, PolicyFeaturesWrapper
from agents.policy.input import PolicyInput
from agents.training.algorithms import OFF_POLICY
from agents.training.config import Config, env_kwargs
from agents.training.sb3 import SB3VecEnv
from sph4_env import ENV_ID
from sph4_env.streams import SharedStream
from sph4_env.tasks import TaskDistribution, sample_tasks
from sph4_env.vector_env import Sph4StraightPathVectorEnv

__all__ = ["TaskCycle", "make_imitation_env", "make_single_env", "make_train_env", "make_validation_env",
           "policy_features", "validation_tasks"]


class TaskCycle(gym.Wrapper):
    """Each reset pins the next task of a fixed list (paper units), cycling."""

    def __init__(self, env: gym.Env, tasks: Sequence[dict]):
        super().__init__(env)
        self.tasks = [dict(t) for t in tasks]
        self.index = 0

    def reset(self, *, seed=None, options=None):
        task = self.tasks[self.index % len(self.tasks)]
        self.index += 1
        return self.env.reset(seed=seed, options=task)


def discount(cfg: Config) -> float:
    """The run's discount factor: the algorithm's own (ppo.gamma or offpolicy.gamma); VecNormalize's returns use it."""
    return cfg.offpolicy.gamma if cfg.train.algo in OFF_POLICY else cfg.ppo.gamma


def policy_features(cfg: Config) -> PolicyFeatures:
    """The inputs appended to the observation for this config's policy (:mod:`agents.policy.features`)."""
    return PolicyInput.from_config(cfg).features


def _single_env(kwargs: dict, features: PolicyFeatures | None = None) -> gym.Env:
    """One ``gymnasium.make`` env from env keywords (with the policy's extra inputs when given)."""
    kwargs = dict(kwargs)
    steps = kwargs.pop("max_episode_steps")
    env = gym.make(ENV_ID, max_episode_steps=steps, **kwargs)
    return PolicyFeaturesWrapper(env, features) if features is not None and features.enabled else env


def make_single_env(cfg: Config) -> gym.Env:
    """A single training env as the policy sees it (imitation): extra inputs and training tolerance included."""
    return _single_env(env_kwargs(cfg, training=True), policy_features(cfg))


def make_imitation_env(cfg: Config) -> Sph4StraightPathVectorEnv:
    """The native vector env of the warm start: ``bc.n_envs`` sub-envs with the training tolerance, autoreset in
    the same step (the expert takes up a new task as soon as it is installed)."""
    return Sph4StraightPathVectorEnv(cfg.bc.n_envs, autoreset_mode=AutoresetMode.SAME_STEP,
                                     plant_variants=cfg.train.plant_variants, task_stream=SharedStream,  # models' stream
                                     **env_kwargs(cfg, training=True))


def make_train_env(cfg: Config) -> VecNormalize:
    """``VecNormalize(VecMonitor(policy input(vec env)))`` for training, seeded with train.seed."""
    kw = env_kwargs(cfg, training=True)
    n, seed = cfg.train.n_envs, cfg.train.seed
    if cfg.offpolicy.her:  # goal mode: HER relabels through each env's compute_reward
        venv = DummyVecEnv([lambda: _single_env({**kw, "observation_mode": "goal"}) for _ in range(n)])
        venv.seed(seed)
        return _normalize(cfg, VecMonitor(venv))
    if cfg.train.subproc and cfg.env.backend == "mujoco":
        venv = SubprocVecEnv([lambda: _single_env(kw) for _ in range(n)])
        venv.seed(seed)
    else:  # the native batched env (MuJoCo: one mujoco.batch.Batch per plant, all sub-envs in one call each)
        venv = SB3VecEnv(n, seed=seed, plant_variants=cfg.train.plant_variants, **kw)
    return _normalize(cfg, VecMonitor(PolicyInput.from_config(cfg).wrap(venv)))


def _normalize(cfg: Config, venv, training: bool = True) -> VecNormalize:
    """VecNormalize with the config's settings; in goal mode only the ``observation`` key is normalised (the
    goals stay in the units compute_reward reads)."""
    keys = ["observation"] if cfg.offpolicy.her else None
    return VecNormalize(venv, training=training, norm_obs=cfg.normalize.norm_obs,
                        norm_reward=cfg.normalize.norm_reward if training else False, clip_obs=cfg.normalize.clip_obs,
                        clip_reward=cfg.normalize.clip_reward, gamma=discount(cfg), norm_obs_keys=keys)


def validation_tasks(cfg: Config) -> list[dict]:
    """``eval.n_tasks`` tasks drawn with ``eval.seed`` from the task box, untrackable ones included (paper units)."""
    dist = TaskDistribution(**{**cfg.env.task_distribution, "trackable_only": False})
    return [t.to_paper() for t in sample_tasks(np.random.default_rng(cfg.eval.seed), cfg.eval.n_tasks,
                                               distribution=dist)]


def make_validation_env(cfg: Config) -> VecNormalize:
    """The validation tasks, one env each (a ``DummyVecEnv``: the policy acts on all of them in one batch), under
    ``VecNormalize(training=False)`` (synced by EvalCallback)."""
    tasks = validation_tasks(cfg)
    env_kw = env_kwargs(cfg)
    if cfg.offpolicy.her:
        env_kw = {**env_kw, "observation_mode": "goal"}
    venv = DummyVecEnv([lambda task=task: TaskCycle(_single_env(env_kw), [task]) for task in tasks])
    # Wrapped as the training env, level for level, so EvalCallback can sync them.
    venv = VecMonitor(PolicyInput.from_config(cfg).wrap(venv))
    return _normalize(cfg, venv, training=False)
