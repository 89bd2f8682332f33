"""Fine-resolution goal features for the PPO policy, as a Gymnasium and an SB3 VecEnv observation wrapper.

The env's observation scales the deviation vector (idx 8-10) and the goal vector (idx 11-13) by 1/(2R),
R = d1 + d4 + q2_max + q4_max (860 mm for the paper's arm), so that every entry stays in [-1, 1] over the
whole workspace. Near the goal that leaves the policy almost blind: the 2 mm success ball is 0.0012 in
those entries (about 0.01 after VecNormalize), and a trained policy's deterministic mean settles a few mm
short of the goal where only exploration noise ever hits the ball. Appending the same six values at a
fine scale, ``clip(v_mm / scale_mm, -1, 1)`` (default 20 mm), gives the network a resolution of a few
hundredths per mm inside ±scale_mm and costs nothing elsewhere.

The features are a pure function of the observation (no env state), so the same :func:`augment` is
applied in training (:class:`FineFeaturesVecEnv`, under VecNormalize), in the single envs of validation,
imitation and evaluation (:class:`FineFeatures`), and by ``scripts/evaluate.py`` on raw observations.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sph4_env.arm import PAPER_ARM, ArmSpec

__all__ = ["FINE_SOURCE", "FineFeatures", "FineFeaturesVecEnv", "augment", "augmented_space"]

#: Observation entries the fine features repeat: deviation vector (8-10) and goal - tip (11-13), each / 2R.
FINE_SOURCE = slice(8, 14)


def _two_r(spec: ArmSpec) -> float:
    return 2.0 * (spec.d1 + spec.d4 + spec.upper[1] + spec.upper[3])


def augment(obs: np.ndarray, scale_mm: float, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """``obs`` (..., 24) with six fine features appended: (..., 30) float32."""
    obs = np.asarray(obs, dtype=np.float32)
    fine = np.clip(obs[..., FINE_SOURCE] * (_two_r(spec) / scale_mm), -1.0, 1.0).astype(np.float32)
    return np.concatenate([obs, fine], axis=-1)


def augmented_space(space: spaces.Box) -> spaces.Box:
    n = space.shape[0] + (FINE_SOURCE.stop - FINE_SOURCE.start)
    return spaces.Box(-1.0, 1.0, (n,), np.float32)


class FineFeatures(gym.ObservationWrapper):
    """Single-env wrapper: :func:`augment` on every observation."""

    def __init__(self, env: gym.Env, scale_mm: float):
        super().__init__(env)
        if not scale_mm > 0:
            raise ValueError(f"scale_mm = {scale_mm!r} must be > 0")
        self.scale_mm = float(scale_mm)
        self.observation_space = augmented_space(env.observation_space)

    def observation(self, observation):
        return augment(observation, self.scale_mm, self.env.unwrapped.arm)


def FineFeaturesVecEnv(venv, scale_mm: float, spec: ArmSpec = PAPER_ARM):
    """SB3 ``VecEnvWrapper``: :func:`augment` on observations and on ``terminal_observation`` infos."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class _Fine(VecEnvWrapper):
        def __init__(self):
            super().__init__(venv, observation_space=augmented_space(venv.observation_space))
            self.scale_mm = float(scale_mm)

        def reset(self):
            return augment(self.venv.reset(), self.scale_mm, spec)

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            for info in infos:
                if "terminal_observation" in info:
                    info["terminal_observation"] = augment(info["terminal_observation"], self.scale_mm, spec)
            return augment(obs, self.scale_mm, spec), rewards, dones, infos

    if not scale_mm > 0:
        raise ValueError(f"scale_mm = {scale_mm!r} must be > 0")
    return _Fine()
