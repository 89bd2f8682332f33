"""stable-baselines3 glue: the ``VecEnv`` adapter of the native vector env, and the policy-features wrapper.

SB3 (2.x) refuses a Gymnasium ``VectorEnv``, so :class:`SB3VecEnv` presents
:class:`~sph4_env.vector_env.Sph4StraightPathVectorEnv` (with ``AutoresetMode.SAME_STEP``) through SB3's
``VecEnv`` API: per-env info dicts with ``terminal_observation``, ``TimeLimit.truncated`` and ``is_success``,
as SB3's own ``DummyVecEnv`` gives them. :class:`PolicyFeaturesVecEnv` appends
:class:`~agents.policy.features.PolicyFeatures` to every observation, the terminal ones included.
:class:`HistoryVecEnv` is SB3's ``VecFrameStack`` with its stack saved in a checkpoint.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecFrameStack
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from agents.policy.features import PolicyFeatures
from sph4_env.streams import SharedStream
from sph4_env.vector_env import Sph4StraightPathVectorEnv

__all__ = ["HistoryVecEnv", "PolicyFeaturesVecEnv", "SB3VecEnv", "find_native"]


class SB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over one native :class:`~sph4_env.vector_env.Sph4StraightPathVectorEnv`.

    Args:
        num_envs: N sub-envs.
        seed: Seed of the first :meth:`reset` (later resets continue the env's RNG stream); ``None``: unseeded.
        **env_kwargs: Keywords of the native vector env (``max_episode_steps``, ``backend``, ...);
            ``task_stream`` defaults to :class:`~sph4_env.streams.SharedStream`, the one-RNG stream the
            shipped models were trained on.

    Attributes:
        native: The native vector env (its attributes are shared by all sub-envs).

    The sub-envs share one env object: :meth:`get_attr` returns its attribute once per requested index, and
    :meth:`set_attr` / :meth:`env_method` act on that one object, so they refuse a strict subset of indices
    (there is no per-sub-env attribute to set).
    """

    def __init__(self, num_envs: int, seed: int | None = None, **env_kwargs):
        # The historical task stream: training runs (and the shipped models) are reproduced bit for bit from it.
        env_kwargs.setdefault("task_stream", SharedStream)
        self.native = Sph4StraightPathVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
        super().__init__(num_envs, self.native.single_observation_space, self.native.single_action_space)
        self._seed = seed
        self._actions: np.ndarray | None = None

    # ------------------------------------------------------------------ stepping
    def reset(self) -> VecEnvObs:
        obs, _ = self.native.reset(seed=self._seed)
        self._seed = None  # seed once; later resets continue the RNG stream
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.native.step(self._actions)
        done = terminated | truncated
        success, deviation = info["is_success"], info["deviation_mm"]
        if done.any():  # a finished sub-env's row of info is its next episode's reset; its last step is final_info
            ended, final_info = info["_final_info"], info["final_info"]
            success = np.where(ended, final_info["is_success"], success)
            deviation = np.where(ended, final_info["deviation_mm"], deviation)
        infos: list[dict[str, Any]] = [
            {"is_success": bool(success[k]), "TimeLimit.truncated": bool(truncated[k] and not terminated[k]),
             "deviation_mm": float(deviation[k])} for k in range(self.num_envs)]
        if done.any():
            final = info["final_obs"]  # an object array: each finished sub-env's last observation (24,)
            for k in np.flatnonzero(done):
                infos[k]["terminal_observation"] = final[k]
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.native.close()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next :meth:`reset` (its :class:`~sph4_env.streams.SharedStream`: one RNG for all sub-envs, so
        one seed)."""
        self._seed = seed
        return [seed] * self.num_envs

    def continue_stream(self) -> None:
        """Forget a pending seed: the next :meth:`reset` continues the native env's RNG stream (after its
        state was restored from a checkpoint)."""
        self._seed = None

    # ------------------------------------------------------------------ attributes
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.native, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._require_all(indices, f"set_attr({attr_name!r})")
        setattr(self.native, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        self._require_all(indices, f"env_method({method_name!r})")
        result = getattr(self.native, method_name)(*method_args, **method_kwargs)
        return [result for _ in range(self.num_envs)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]  # the native env has no gym.Wrapper inside

    def _require_all(self, indices: VecEnvIndices, what: str) -> None:
        if sorted(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError(f"{what} with indices={indices!r}: the {self.num_envs} sub-envs share one native "
                             "vector env, so it can only act on all of them (indices=None)")


class PolicyFeaturesVecEnv(VecEnvWrapper):
    """``features(obs)`` on every observation of ``venv``, and on the ``terminal_observation`` infos."""

    def __init__(self, venv: VecEnv, features: PolicyFeatures):
        super().__init__(venv, observation_space=features.space(venv.observation_space))
        self.features = features

    def reset(self) -> VecEnvObs:
        return self.features(self.venv.reset())

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        ended = [k for k in np.flatnonzero(dones) if "terminal_observation" in infos[k]]
        if not ended:
            return self.features(obs), rewards, dones, infos
        # One call for the observations and the terminal ones: a call costs ~0.3 ms, whatever the batch.
        both = self.features(np.concatenate([obs, np.stack([infos[k]["terminal_observation"] for k in ended])]))
        for k, row in zip(ended, both[len(obs):]):
            infos[k]["terminal_observation"] = row
        return both[:len(obs)], rewards, dones, infos


class HistoryVecEnv(VecFrameStack):
    """The policy's input of the last ``n_stack`` steps side by side, newest last, zeros before an episode's
    first step (SB3's ``VecFrameStack`` on a flat Box: observations ``(N, n_stack · n)``; the terminal
    observations stacked the same way).

    It adds what a resumed run needs: :meth:`get_wrapper_state` / :meth:`set_wrapper_state` save the stack in a
    checkpoint (:mod:`agents.training.checkpoints`), so the first step after a resume sees the same history.
    """

    def get_wrapper_state(self) -> dict:
        """The stack (a copy), for a checkpoint."""
        return {"stacked_obs": self.stacked_obs.stacked_obs.copy()}

    def set_wrapper_state(self, state: dict) -> None:
        """Restore :meth:`get_wrapper_state`."""
        saved = np.asarray(state["stacked_obs"])
        if saved.shape != self.stacked_obs.stacked_obs.shape:
            raise ValueError(f"a history of shape {saved.shape} does not fit this env's {self.stacked_obs.stacked_obs.shape}")
        self.stacked_obs.stacked_obs = saved.copy()


def find_native(venv: VecEnv) -> SB3VecEnv | None:
    """The :class:`SB3VecEnv` under a stack of SB3 ``VecEnvWrapper`` s (``None`` if there is none, e.g. a
    ``SubprocVecEnv`` of single envs)."""
    while venv is not None and not isinstance(venv, SB3VecEnv):
        venv = getattr(venv, "venv", None)
    return venv
