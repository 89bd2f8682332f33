"""Extra policy inputs computed from the env's observation, and the Gymnasium wrapper that appends them.

All groups are pure functions of the 24-value observation (no env state), so the same
:class:`PolicyFeatures` is applied in training (:class:`agents.training.sb3.PolicyFeaturesVecEnv`, under
VecNormalize), in the single envs of validation, imitation and evaluation (:class:`PolicyFeaturesWrapper`),
and by the evaluation on raw observations. Which groups a run uses is in its config (``policy.*``);
:meth:`PolicyFeatures.from_run_config` reads them. The scales come from the env's
:class:`~sph4_env.params.EnvParams`.

**Fine goal features** (``fine_mm > 0``, 6 values). The observation scales the deviation and goal vectors
(``OBS.deviation``, ``OBS.goal``) by 1/(2R) so that every entry stays in [-1, 1] over the whole workspace;
the 2 mm success ball is then 0.0012 in those entries. Appending the same six values at a fine scale,
``clip(v_mm / fine_mm, -1, 1)``, gives the network a resolution of a few hundredths per mm inside ±fine_mm.

**Joint-space features** (``joint``, 8 values): the goal vector and the way back to the line mapped into
actions, ``u = J̃⁺ e`` with ``J̃ = J · diag(joint_step)`` (mm of tip motion per unit of action in one control
period) and ``e`` = goal − tip, resp. closest point − tip (mm). Each ``u`` is the action that would remove its
error in one step to first order, scaled down uniformly where it exceeds [-1, 1] (its direction kept), so the
network need not learn the arm's configuration-dependent gain. Near singular sets ``J̃⁺`` is damped least
squares (λ = :data:`JOINT_DAMPING_MM`, the tip motion below which a direction counts as lost), and a limited
joint standing on its stop with its share pushing outwards is dropped and the error re-solved on the others
(what the arm can actually do: on the q3 = 180° stop only q2, q4 and q1 move the tip). This is the
linearization a CLIK controller uses; the policy is free to use it or not.

**Null-space feature** (``null_space``, 4 values): the self-motion that centres the limited joints, the
action ``â · clip(s / 2, -1, 1)`` with ``â = m̃ / max|m̃|``, ``m̃ = W⁻¹ m`` the null direction of J
(:func:`sph4_env.kinematics.null_direction`, ``m = (0, −r, cos q3, r sin q3)``) in action units, and ``s`` the slope of the
centring objective ``c = −Σ n_j²`` (``n_j`` = q2, q3, q4 mapped to [-1, 1]) along the unit null direction in
n-coordinates (``|s| = 2`` for one joint on its stop with the null motion along it alone). The tip does not
move to first order. With one redundant joint, greedy solutions can drive q2 or q4 onto a stop from which
the goal is reachable only by first moving away; the CLIK expert that imitation copies uses this motion to
stay clear, and with the feature the policy can represent it as a linear term.
Why these inputs exist and what each changed is in ``docs/experiments.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sph4_env.kinematics import jacobian, null_direction
from sph4_env.params import OBS, EnvParams

__all__ = ["JOINT_DAMPING_MM", "PolicyFeatures", "PolicyFeaturesWrapper"]

#: Observation entries the fine features repeat: the deviation vector and goal − tip, each / 2R.
N_FINE = 6
N_JOINT = 8
N_NULL = 4
#: Damping of the joint-space features' least squares, mm of tip motion per step at full action.
JOINT_DAMPING_MM = 0.5
#: A normalized joint within this of ±1 stands on its stop (the analytic backend stops exactly there).
AT_LIMIT = 1e-6
#: Keys of a run config's ``env`` section that are :class:`EnvParams` fields (the rest, e.g.
#: ``max_episode_steps``, do not change what the features compute).
_PARAM_KEYS = frozenset(f.name for f in fields(EnvParams))


@dataclass(frozen=True)
class PolicyFeatures:
    """What to append to the env's observation (..., 24): fine goal, joint-space and null-space features.

    Attributes:
        fine_mm: scale of the fine goal features, mm; 0 = none.
        joint: append the joint-space features.
        null_space: append the null-space feature (needs ``joint``).
        params: the env's parameters (the arm, the joint motion per action and step, the observation scales).
    """

    fine_mm: float = 0.0
    joint: bool = False
    null_space: bool = False
    params: EnvParams = field(default_factory=EnvParams, repr=False)

    def __post_init__(self) -> None:
        if not (self.fine_mm >= 0 and np.isfinite(self.fine_mm)):
            raise ValueError(f"fine_mm = {self.fine_mm!r} must be finite and >= 0 (0 = off)")
        if self.null_space and not self.joint:
            raise ValueError("null_space needs the joint-space features (joint=True; in a run config "
                             "policy.joint_features: true): the feature is in action units")
        object.__setattr__(self, "fine_mm", float(self.fine_mm))

    @classmethod
    def from_run_config(cls, policy: Mapping, env: Mapping) -> PolicyFeatures:
        """The features of a training run from its config's ``policy`` and ``env`` sections (mappings, as
        in ``config.yaml``): ``policy.fine_features_mm``, ``policy.joint_features``, ``policy.null_features``;
        the env keys that are :class:`EnvParams` fields (missing or null ones take the env's defaults)."""
        env_params = EnvParams(**{k: v for k, v in env.items() if k in _PARAM_KEYS and v is not None})
        return cls(fine_mm=float(policy.get("fine_features_mm") or 0.0), joint=bool(policy.get("joint_features")),
                   null_space=bool(policy.get("null_features")), params=env_params)

    @property
    def joint_step(self) -> tuple[float, float, float, float]:
        """Joint motion per unit of action in one control period [rad, mm, rad, mm] (``params.step_size``)."""
        return self.params.step_size

    @property
    def enabled(self) -> bool:
        return self.fine_mm > 0 or self.joint

    def size(self, n_obs: int) -> int:
        """Length of the policy's input for an observation of ``n_obs`` values."""
        return (n_obs + (N_FINE if self.fine_mm > 0 else 0) + (N_JOINT if self.joint else 0)
                + (N_NULL if self.null_space else 0))

    def space(self, space: spaces.Box) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (self.size(space.shape[0]),), np.float32)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` (..., 24) with the enabled features appended: (..., :meth:`size`) float32."""
        obs = np.asarray(obs, dtype=np.float32)
        parts = [obs]
        if self.fine_mm > 0:
            errors = obs[..., OBS.deviation.start:OBS.goal.stop]  # deviation (3) and goal (3), adjacent
            parts.append(np.clip(errors * (self.params.two_reach / self.fine_mm), -1.0, 1.0).astype(np.float32))
        if self.joint:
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
        spec, two_r = self.params.arm, self.params.two_reach
        J = jacobian(q, spec=spec) * np.asarray(self.joint_step)  # mm of tip motion per unit action and step
        # Which stops the joints stand on (q1 is continuous): +1 upper, -1 lower, 0 free.
        side = np.zeros(obs.shape[:-1] + (4,))
        side[..., 1:] = np.where(norm >= 1.0 - AT_LIMIT, 1.0, np.where(norm <= -1.0 + AT_LIMIT, -1.0, 0.0))
        errors = np.stack([obs[..., OBS.goal], -obs[..., OBS.deviation]], axis=-2) * two_r  # (..., 2, 3) mm
        u = _locked_dls(J[..., None, :, :], errors, side[..., None, :])  # both at once: half the numpy calls
        return u.reshape(obs.shape[:-1] + (N_JOINT,))

    def _null_features(self, norm: np.ndarray, q: np.ndarray) -> np.ndarray:
        spec = self.params.arm
        m = null_direction(q, spec=spec)  # joint units; q1 component 0
        m_norm = m[..., 1:] / (0.5 * spec.range_array[1:])  # the same motion in n-coordinates
        slope = np.einsum("...j,...j->...", m_norm, -2.0 * norm) / np.linalg.norm(m_norm, axis=-1)
        m_action = m / np.asarray(self.joint_step)
        direction = m_action / np.max(np.abs(m_action), axis=-1, keepdims=True)  # |m| >= d4 > 0: no division by 0
        return direction * np.clip(0.5 * slope, -1.0, 1.0)[..., None]

    def _joints(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observation (..., 24) float64 -> (q2, q3, q4 in [-1, 1] (..., 3), joints (..., 4) rad, mm)."""
        spec = self.params.arm
        lo, rng = spec.lower_array, spec.range_array
        norm = obs[..., OBS.joints]
        q1 = np.arctan2(obs[..., OBS.sin_cos_q1.start], obs[..., OBS.sin_cos_q1.start + 1])[..., None]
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
