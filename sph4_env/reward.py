"""How the tip is scored on its segment: the segment state, the reward terms and their total, the goal-mode reward.

Defined once for the single env, the vector env and the goal env's ``compute_reward`` (the task that applies them to
N rows is :class:`sph4_env.line_task.LineTask`): the tip's state relative to
the segment (:func:`segment_state_single` / :func:`segment_state_batch`), the reward terms (:data:`REWARD_TERMS`,
:func:`reward_terms_single` / :func:`reward_terms_batch`), their sum (:func:`total_reward`) and the reward of goal
mode (:func:`goal_reward`). Each per-step function comes as a scalar kernel on plain floats (``env.step``, where a
numpy call on a 3-vector costs more than the arithmetic) and a batched one on rows of N sub-envs; they compute the
same formulas, and ``tests/test_contract.py`` checks them against each other. The terms read the weights
(:class:`RewardWeights`) and the arm's joint limits only.
Units: joints internal [rad, mm, rad, mm]; lengths mm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .arm import ArmSpec

__all__ = ["REWARD_TERMS", "RewardWeights", "goal_reward", "goal_reward_single", "reward_terms_batch", "reward_terms_single",
           "segment_state_batch", "segment_state_single", "total_reward"]

#: The reward's terms, in the order of ``info["reward_terms"]`` (see :class:`RewardWeights`).
REWARD_TERMS: tuple[str, ...] = ("deviation", "singular", "limit", "action", "progress", "success")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (reward = Σ weight · term; see the env's docstring).

    Attributes:
        deviation: per mm of distance from the tip to the segment.
        singular: on the singular-proximity penalty ``max(0, 1 − d/singular_margin)²`` (d: the catalogue's
            normalized distance).
        limit: on the joint-limit penalty ``Σ_j max(0, 1 − m_j/limit_margin)²`` (m_j: the joint's distance
            to its nearer limit over its range; continuous joints excluded).
        action: on the mean squared action.
        progress: on the increase of progress along the segment (0 → 1 over the whole segment).
        success: bonus when the tip arrives within the success tolerance of the goal.
        singular_margin: normalized singular distance below which the penalty starts.
        limit_margin: fraction of a joint's range from a limit below which the penalty starts.
    """

    deviation: float = 0.1
    singular: float = 1.0
    limit: float = 1.0
    action: float = 0.01
    progress: float = 200.0
    success: float = 20.0
    singular_margin: float = 0.05
    limit_margin: float = 0.02

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"reward weight {name} = {value!r} must be finite and >= 0")
        for name in ("singular_margin", "limit_margin"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} = {getattr(self, name)!r} must be > 0")


# ============================================================================================ scoring
def segment_state_single(tip: Sequence[float], start: Sequence[float], direction: Sequence[float],
                         end: Sequence[float], length: float):
    """The tip relative to the segment, plain floats.

    Args:
        tip, start, end: (3,) mm; direction: the segment's unit vector (3,); length: its length, mm.

    Returns:
        ``(deviation, deviation_vector, progress, goal_vector, goal_distance)``: the distance (mm) and the
        vector tip − nearest point of the segment (3,), the progress t ∈ [0, 1] of that point, the vector
        goal − tip (3,) and its length (mm).
    """
    a, u, b = start, direction, end
    rel = (tip[0] - a[0], tip[1] - a[1], tip[2] - a[2])
    s = rel[0] * u[0] + rel[1] * u[1] + rel[2] * u[2]
    s = 0.0 if s < 0.0 else (min(s, length))
    closest = (a[0] + s * u[0], a[1] + s * u[1], a[2] + s * u[2])
    dv = (tip[0] - closest[0], tip[1] - closest[1], tip[2] - closest[2])
    deviation = math.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
    g = (b[0] - tip[0], b[1] - tip[1], b[2] - tip[2])
    goal_distance = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    return deviation, dv, s / length, g, goal_distance


def segment_state_batch(tip: Sequence[np.ndarray], start: np.ndarray, direction: np.ndarray, end: np.ndarray,
                        length: np.ndarray):
    """:func:`segment_state_single` for N segments: ``tip`` 3 rows (N,), ``start``, ``direction``, ``end``
    (3, N), ``length`` (N,). Returns the same five quantities, vectors as 3-tuples of rows (N,)."""
    st, u = start, direction
    rel = (tip[0] - st[0], tip[1] - st[1], tip[2] - st[2])
    s = np.clip(rel[0] * u[0] + rel[1] * u[1] + rel[2] * u[2], 0.0, length)
    dv = (rel[0] - s * u[0], rel[1] - s * u[1], rel[2] - s * u[2])
    g = (end[0] - tip[0], end[1] - tip[1], end[2] - tip[2])
    deviation = np.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
    goal_distance = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    return deviation, dv, s / length, g, goal_distance


def reward_terms_single(w: RewardWeights, arm: ArmSpec, q: Sequence[float], action: Sequence[float],
                        deviation: float, singular_distance: float, progress_gain: float,
                        success: bool) -> dict[str, float]:
    """The signed reward terms of one step (:func:`total_reward` sums them into the reward), plain floats.

    Args:
        w: the weights; arm: the arm (its joint limits).
        q: joints after the step (4,); action: the clipped action (4,); deviation: mm from the segment;
        singular_distance: normalized; progress_gain: increase of the progress t in this step; success: the
        tip is in the success ball.
    """
    lo, hi, rng = arm.lower, arm.upper, arm.joint_ranges
    margin = w.limit_margin
    s = 1.0 - singular_distance / w.singular_margin
    singular_penalty = s**2 if s > 0.0 else 0.0  # max(0, s)² without the builtin call
    limit_penalty = 0.0
    for j in arm.limited_joints:
        m = min(q[j] - lo[j], hi[j] - q[j]) / rng[j]
        if m < margin:
            limit_penalty += (1.0 - m / margin) ** 2
    a0, a1, a2, a3 = action
    return {
        "deviation": -w.deviation * deviation,
        "singular": -w.singular * singular_penalty,
        "limit": -w.limit * limit_penalty,
        "action": -w.action * (a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3) / 4,
        "progress": w.progress * progress_gain,
        "success": w.success if success else 0.0,
    }


def reward_terms_batch(w: RewardWeights, arm: ArmSpec, q: np.ndarray, action: np.ndarray, deviation: np.ndarray,
                       singular_distance: np.ndarray, progress_gain: np.ndarray,
                       success: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`reward_terms_single` for N sub-envs: ``q`` and ``action`` (4, N), the rest (N,)."""
    lo, hi, rng = arm.lower, arm.upper, arm.joint_ranges
    singular_penalty = np.square(np.maximum(0.0, 1.0 - singular_distance / w.singular_margin))
    limit_penalty = np.zeros(q.shape[1])
    for j in arm.limited_joints:
        m = np.minimum(q[j] - lo[j], hi[j] - q[j]) / rng[j]
        limit_penalty += np.square(np.maximum(0.0, 1.0 - m / w.limit_margin))
    a = action
    return {
        "deviation": -w.deviation * deviation,
        "singular": -w.singular * singular_penalty,
        "limit": -w.limit * limit_penalty,
        "action": -w.action * (a[0] * a[0] + a[1] * a[1] + a[2] * a[2] + a[3] * a[3]) / 4,
        "progress": w.progress * progress_gain,
        "success": w.success * success,
    }


def total_reward(terms: Mapping[str, float | np.ndarray]) -> float | np.ndarray:
    """The reward: the terms summed in :data:`REWARD_TERMS` order (floats, or arrays of N sub-envs).

    Written out rather than looped: it runs every step, and the fixed order keeps the sum's bits the same in
    both envs.
    """
    return (terms["deviation"] + terms["singular"] + terms["limit"] + terms["action"] + terms["progress"]
            + terms["success"])


def goal_reward(w: RewardWeights, success_tolerance: float, tip: np.ndarray, goal: np.ndarray,
                start: np.ndarray) -> np.ndarray:
    """The reward of ``observation_mode="goal"`` for tips at ``tip`` on the lines from ``start`` to ``goal``.

    ``r = −w_dev·deviation_mm − dist_mm / length_mm + w_succ·[dist ≤ success_tolerance]``: the deviation of the tip
    from the segment, its distance to the goal point relative to the segment's length, and the success bonus. It
    depends on the three points alone, so a relabelled goal (HER) gets the reward of the same line ending there.

    Args:
        w: the weights (``deviation``, ``success``); success_tolerance: mm.
        tip, goal, start: (..., 3) mm, broadcast together.
    Returns:
        (...) float64 rewards.
    """
    axis = goal - start
    length2 = np.maximum(np.sum(axis * axis, axis=-1), 1e-12)
    t = np.clip(np.sum((tip - start) * axis, axis=-1) / length2, 0.0, 1.0)
    deviation = np.linalg.norm(tip - (start + t[..., None] * axis), axis=-1)
    dist = np.linalg.norm(goal - tip, axis=-1)
    return -w.deviation * deviation - dist / np.sqrt(length2) + w.success * (dist <= success_tolerance)


def goal_reward_single(w: RewardWeights, success_tolerance: float, tip: Sequence[float], goal: Sequence[float],
                       start: Sequence[float]) -> float:
    """:func:`goal_reward` of one tip in plain floats (the single env's goal-mode step: numpy on 3-vectors costs ~10x
    the arithmetic); the same operations in the same order, so the two agree bit for bit (``tests/test_contract.py``).

    Args:
        w: the weights; success_tolerance: mm; tip, goal, start: 3 floats each, mm.
    """
    ax, ay, az = goal[0] - start[0], goal[1] - start[1], goal[2] - start[2]
    length2 = max(ax * ax + ay * ay + az * az, 1e-12)
    t = ((tip[0] - start[0]) * ax + (tip[1] - start[1]) * ay + (tip[2] - start[2]) * az) / length2
    t = 0.0 if t < 0.0 else (min(t, 1.0))
    dx, dy, dz = tip[0] - (start[0] + t * ax), tip[1] - (start[1] + t * ay), tip[2] - (start[2] + t * az)
    gx, gy, gz = goal[0] - tip[0], goal[1] - tip[1], goal[2] - tip[2]
    dist = math.sqrt(gx * gx + gy * gy + gz * gz)
    return (-w.deviation * math.sqrt(dx * dx + dy * dy + dz * dz) - dist / math.sqrt(length2)
            + w.success * (dist <= success_tolerance))
