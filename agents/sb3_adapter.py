"""Extra policy inputs computed from the env's observation, as a Gymnasium and an SB3 VecEnv wrapper.

Two groups, both pure functions of the 24-value observation (no env state), so the same
:class:`PolicyFeatures` is applied in training (:func:`PolicyFeaturesVecEnv`, under VecNormalize), in the
single envs of validation, imitation and evaluation (:class:`PolicyFeaturesWrapper`), and by
``scripts/evaluate.py`` on raw observations.

**Fine goal features** (``fine_mm > 0``, 6 values). The env's observation scales the deviation vector
(idx 8-10) and the goal vector (idx 11-13) by 1/(2R), R = d1 + d4 + q2_max + q4_max (860 mm for the paper's
arm), so that every entry stays in [-1, 1] over the whole workspace. Near the goal that leaves the policy
almost blind: the 2 mm success ball is 0.0012 in those entries (about 0.01 after VecNormalize), and a
trained policy's deterministic mean settles a few mm short of the goal where only exploration noise ever
hits the ball. Appending the same six values at a fine scale, ``clip(v_mm / fine_mm, -1, 1)`` (default
20 mm), gives the network a resolution of a few hundredths per mm inside ±fine_mm.

**Joint-space features** (``joint_step`` given, 8 values): the goal vector and the way back to the line
mapped into actions, ``u = J̃⁺ e`` with ``J̃ = J · diag(joint_step)`` (mm of tip motion per unit of action in
one control period) and ``e`` = goal − tip, resp. closest point − tip (mm). Each ``u`` is the action that
would remove its error in one step to first order, scaled down uniformly where it exceeds [-1, 1] (its
direction kept). Why: an MLP on Cartesian errors must learn the arm's configuration-dependent gain itself,
and the trained policy's near-goal failures were exactly gain errors: a q1 limit cycle at 390 mm reach
(the tip moves 6.8 mm per 0.1 of q1 action there, 1.6 mm at 90 mm reach) and a creeping approach stalled
just outside the success ball. Near singular sets ``J̃⁺`` is damped least squares (λ = ``JOINT_DAMPING_MM``,
the tip motion below which a direction counts as lost), and a limited joint standing on its stop with its
share pushing outwards is dropped and the error re-solved on the others (what the arm can actually do: on
the q3 = 180° stop only q2, q4 and q1 move the tip). This is the linearization a CLIK controller uses; the
policy is free to use it or not.

**Null-space feature** (``null_space``, 4 values): the self-motion that centres the limited joints, the
action ``â · clip(s / 2, -1, 1)`` with ``â = m̃ / max|m̃|``, ``m̃ = W⁻¹ m`` the null direction of J
(:func:`agents.clik.null_direction`, ``m = (0, −r, cos q3, r sin q3)``) in action units, and ``s`` the slope of the
centring objective ``c = −Σ n_j²`` (``n_j`` = q2, q3, q4 mapped to [-1, 1]) along the unit null direction in
n-coordinates (``|s| = 2`` for one joint on its stop with the null motion along it alone). The tip does not move
to first order; the features above carry no hint of it. Why: with one redundant joint the greedy solutions
drive q2 or q4 onto a stop where the goal can then only be reached by moving away from it first (task 26 of
the suite: q2 = 400 mm and q4 = 0 on their stops 7.9 mm from a goal that needs q2 ≤ 368 mm); the CLIK expert
that imitation copies (``bc.clik_limit_weight``) uses exactly this motion to stay clear, and with the feature
the policy can represent it as a linear term instead of learning the arm's null space.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.clik import null_direction
from sph4_env.arm import PAPER_ARM, ArmSpec
from sph4_env.kinematics import jacobian

__all__ = ["FINE_SOURCE", "JOINT_DAMPING_MM", "PolicyFeatures", "PolicyFeaturesVecEnv", "PolicyFeaturesWrapper"]

#: Observation entries the fine features repeat: deviation vector (8-10) and goal - tip (11-13), each / 2R.
FINE_SOURCE = slice(8, 14)
N_FINE = FINE_SOURCE.stop - FINE_SOURCE.start
N_JOINT = 8
N_NULL = 4
#: Damping of the joint-space features' least squares, mm of tip motion per step at full action.
JOINT_DAMPING_MM = 0.5
#: A normalized joint within this of ±1 stands on its stop (the analytic backend stops exactly there).
AT_LIMIT = 1e-6


def _two_r(spec: ArmSpec) -> float:
    return 2.0 * (spec.d1 + spec.d4 + spec.upper[1] + spec.upper[3])


@dataclass(frozen=True)
class PolicyFeatures:
    """What to append to the env's observation (..., 24): fine goal features, joint-space features.

    Attributes:
        fine_mm: scale of the fine goal features, mm; 0 = none.
        joint_step: joint motion per unit of action in one control period, ``joint_speeds · control_period``
            (4,) [rad, mm, rad, mm]; ``None`` = no joint-space features.
        null_space: append the null-space feature (needs ``joint_step``).
        spec: the arm (joint ranges and d1, d4 to undo the observation's scaling).
    """

    fine_mm: float = 0.0
    joint_step: tuple[float, float, float, float] | None = None
    null_space: bool = False
    spec: ArmSpec = field(default=PAPER_ARM, repr=False)

    def __post_init__(self) -> None:
        if not (self.fine_mm >= 0 and np.isfinite(self.fine_mm)):
            raise ValueError(f"fine_mm = {self.fine_mm!r} must be finite and >= 0 (0 = off)")
        if self.joint_step is not None:
            step = np.asarray(self.joint_step, dtype=np.float64)
            if step.shape != (4,) or not (np.isfinite(step).all() and (step > 0).all()):
                raise ValueError(f"joint_step = {self.joint_step!r} must be 4 finite values > 0 "
                                 "(joint_speeds · control_period: rad, mm, rad, mm)")
            object.__setattr__(self, "joint_step", tuple(float(v) for v in step))
        elif self.null_space:
            raise ValueError("null_space needs joint_step (joint_speeds · control_period): the feature is in action units")

    @classmethod
    def from_env(cls, fine_mm: float, joint: bool, joint_speeds: Sequence[float], control_period: float,
                 spec: ArmSpec = PAPER_ARM, null_space: bool = False) -> PolicyFeatures:
        """The features for an env with these joint speeds (rad/s, mm/s) and control period (s)."""
        step = tuple(float(v) * float(control_period) for v in joint_speeds) if (joint or null_space) else None
        if step is not None and not joint:
            raise ValueError("the null-space feature needs the joint-space features (policy.joint_features: true)")
        return cls(fine_mm=float(fine_mm), joint_step=step, null_space=bool(null_space), spec=spec)

    @property
    def enabled(self) -> bool:
        return self.fine_mm > 0 or self.joint_step is not None

    def size(self, n_obs: int) -> int:
        """Length of the policy's input for an observation of ``n_obs`` values."""
        return (n_obs + (N_FINE if self.fine_mm > 0 else 0) + (N_JOINT if self.joint_step is not None else 0)
                + (N_NULL if self.null_space else 0))

    def space(self, space: spaces.Box) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (self.size(space.shape[0]),), np.float32)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` (..., 24) with the enabled features appended: (..., :meth:`size`) float32."""
        obs = np.asarray(obs, dtype=np.float32)
        parts = [obs]
        two_r = _two_r(self.spec)
        if self.fine_mm > 0:
            parts.append(np.clip(obs[..., FINE_SOURCE] * (two_r / self.fine_mm), -1.0, 1.0).astype(np.float32))
        if self.joint_step is not None:
            obs64 = obs.astype(np.float64)
            joints = self._joints(obs64)  # decoded once for both groups
            parts.append(self._joint_features(obs64, *joints).astype(np.float32))
            if self.null_space:
                parts.append(self._null_features(*joints).astype(np.float32))
        return np.concatenate(parts, axis=-1) if len(parts) > 1 else obs

    def joint_features(self, obs: np.ndarray) -> np.ndarray:
        """(..., 8): the actions ``u_goal`` (4) and ``u_line`` (4) of the module docstring, each in [-1, 1]."""
        obs = np.asarray(obs, dtype=np.float64)
        return self._joint_features(obs, *self._joints(obs))

    def null_features(self, obs: np.ndarray) -> np.ndarray:
        """(..., 4): the joint-centring self-motion of the module docstring, in [-1, 1]."""
        return self._null_features(*self._joints(np.asarray(obs, dtype=np.float64)))

    def _joint_features(self, obs: np.ndarray, norm: np.ndarray, q: np.ndarray) -> np.ndarray:
        spec, two_r = self.spec, _two_r(self.spec)
        J = jacobian(q, spec=spec) * np.asarray(self.joint_step)  # mm of tip motion per unit action and step
        # Which stops the joints stand on (q1 is continuous): +1 upper, -1 lower, 0 free.
        side = np.zeros(obs.shape[:-1] + (4,))
        side[..., 1:] = np.where(norm >= 1.0 - AT_LIMIT, 1.0, np.where(norm <= -1.0 + AT_LIMIT, -1.0, 0.0))
        errors = np.stack([obs[..., 11:14], -obs[..., 8:11]], axis=-2) * two_r  # (..., 2, 3) mm: goal, line
        u = _locked_dls(J[..., None, :, :], errors, side[..., None, :])  # both at once: half the numpy calls
        return u.reshape(obs.shape[:-1] + (N_JOINT,))

    def _null_features(self, norm: np.ndarray, q: np.ndarray) -> np.ndarray:
        m = null_direction(q, spec=self.spec)  # joint units; q1 component 0
        m_norm = m[..., 1:] / (0.5 * self.spec.range_array[1:])  # the same motion in n-coordinates
        slope = np.einsum("...j,...j->...", m_norm, -2.0 * norm) / np.linalg.norm(m_norm, axis=-1)
        m_action = m / np.asarray(self.joint_step)
        direction = m_action / np.max(np.abs(m_action), axis=-1, keepdims=True)  # |m| >= d4 > 0: no division by 0
        return direction * np.clip(0.5 * slope, -1.0, 1.0)[..., None]

    def _joints(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observation (..., 24) float64 -> (q2, q3, q4 in [-1, 1] (..., 3), joints (..., 4) rad, mm)."""
        lo, rng = self.spec.lower_array, self.spec.range_array
        norm = obs[..., 2:5]  # q2, q3, q4 mapped to [-1, 1]
        q1 = np.arctan2(obs[..., 0], obs[..., 1])[..., None]  # from sin q1, cos q1
        return norm, np.concatenate([q1, lo[1:] + 0.5 * (norm + 1.0) * rng[1:]], axis=-1)


def _dls(J: np.ndarray, e: np.ndarray, free: np.ndarray) -> np.ndarray:
    """``Jfᵀ (Jf Jfᵀ + λ² I)⁻¹ e`` with ``Jf`` = J's free columns (others zeroed): (..., 4)."""
    Jf = J * free[..., None, :]
    A = Jf @ np.swapaxes(Jf, -1, -2) + JOINT_DAMPING_MM**2 * np.eye(3)
    return np.einsum("...ji,...j->...i", Jf, np.linalg.solve(A, e[..., None])[..., 0])


def _locked_dls(J: np.ndarray, e: np.ndarray, side: np.ndarray) -> np.ndarray:
    """Damped least squares of ``e`` (..., 3) mm; a joint on a stop whose share pushes into it is dropped
    and ``e`` re-solved once on the rest. Scaled uniformly into [-1, 1]: (..., 4)."""
    free = np.ones(side.shape)
    u = _dls(J, e, free)
    blocked = side * u > 0.0
    if blocked.any():
        free = np.where(blocked, 0.0, 1.0)
        u = np.where(blocked.any(axis=-1, keepdims=True), _dls(J, e, free), u)
    peak = np.max(np.abs(u), axis=-1, keepdims=True)
    return u / np.maximum(peak, 1.0)


class PolicyFeaturesWrapper(gym.ObservationWrapper):
    """Single-env wrapper: ``features(obs)`` on every observation."""

    def __init__(self, env: gym.Env, features: PolicyFeatures):
        super().__init__(env)
        self.features = features
        self.observation_space = features.space(env.observation_space)

    def observation(self, observation):
        return self.features(observation)


def PolicyFeaturesVecEnv(venv, features: PolicyFeatures):
    """SB3 ``VecEnvWrapper``: ``features(obs)`` on observations and on ``terminal_observation`` infos."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class _Features(VecEnvWrapper):
        def __init__(self):
            super().__init__(venv, observation_space=features.space(venv.observation_space))
            self.features = features

        def reset(self):
            return features(self.venv.reset())

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            for info in infos:
                if "terminal_observation" in info:
                    info["terminal_observation"] = features(info["terminal_observation"])
            return features(obs), rewards, dones, infos

    return _Features()
