"""Whole CLIK rollouts on the plain kinematic model: :func:`track` and what it returns.

Units: joints [rad, mm, rad, mm], joint rates [rad/s, mm/s, rad/s, mm/s], Cartesian mm, times s.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

from sph4_env import kinematics as kin
from sph4_env.arm import N_JOINTS, PAPER_ARM, ArmSpec
from sph4_env.singular import catalogue

from .config import ClikConfig
from .law import ClikController
from .reference import segment_deviation

__all__ = ["SETTLE_TIME", "ClikResult", "ClikSummary", "track"]

#: Extra time (s) :func:`track` allows after ``2 T`` before it gives up (see ``max_steps``).
SETTLE_TIME = 10.0


@dataclass(frozen=True)
class ClikSummary:
    """Figures of one :func:`track` run (mm, s; ratios dimensionless).

    Attributes:
        method: The law used.
        success: Final tip within ``goal_tolerance`` of the goal.
        final_error: Final distance of the tip from the goal, mm.
        max_deviation, mean_deviation: Of the tip from the closed segment over the run, mm.
        max_error: Largest distance of the tip from the reference, mm.
        max_rate_ratio: ``max_k,j |q̇_j| / max_joint_speed_j`` (≤ 1 by construction).
        min_singular_distance: Smallest catalogue distance along the run (dimensionless).
        steps: Number of control steps taken.
        time: Time of the last sample, s.
        duration: Duration T of the reference, s.
    """

    method: str
    success: bool
    final_error: float
    max_deviation: float
    mean_deviation: float
    max_error: float
    max_rate_ratio: float
    min_singular_distance: float
    steps: int
    time: float
    duration: float

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ClikResult:
    """A :func:`track` run, sampled at the control instants ``t_k = k dt``, ``k = 0 … n−1``.

    Attributes:
        t: Times (n,), s.
        q: Joints (n, 4) [rad, mm, rad, mm], q1 wrapped into the spec's range.
        x: Tip positions (n, 3), mm.
        x_desired: Reference positions (n, 3), mm (``reference="projection"``: each tip's projection).
        deviation: Distance of the tip from the closed segment (n,), mm.
        error: Distance of the tip from the reference (n,), mm.
        joint_rates: Commanded rates (n−1, 4) [rad/s, mm/s, rad/s, mm/s]; ``q[k+1] = wrap(q[k] + dt · rates[k])``.
        singular_distance: Catalogue distance of each ``q`` (n,), dimensionless.
        success: Final tip within ``config.goal_tolerance`` of the goal.
        x_goal: The goal tip (3,), mm.
        config: The configuration used.
        duration: Duration T of the reference, s.
    """

    t: np.ndarray
    q: np.ndarray
    x: np.ndarray
    x_desired: np.ndarray
    deviation: np.ndarray
    error: np.ndarray
    joint_rates: np.ndarray
    singular_distance: np.ndarray
    success: bool
    x_goal: np.ndarray
    config: ClikConfig
    duration: float

    @property
    def rate_ratio(self) -> np.ndarray:
        """``|joint_rates| / max_joint_speed`` (n−1, 4)."""
        return np.abs(self.joint_rates) / np.array(self.config.max_joint_speed)

    @property
    def summary(self) -> ClikSummary:
        """The run's figures (:class:`ClikSummary`)."""
        return ClikSummary(
            method=self.config.method,
            success=self.success,
            final_error=float(np.linalg.norm(self.x[-1] - self.x_goal)),
            max_deviation=float(self.deviation.max()),
            mean_deviation=float(self.deviation.mean()),
            max_error=float(self.error.max()),
            max_rate_ratio=float(self.rate_ratio.max()) if len(self.joint_rates) else 0.0,
            min_singular_distance=float(self.singular_distance.min()),
            steps=len(self.joint_rates),
            time=float(self.t[-1]),
            duration=self.duration,
        )


def track(
    q_initial: ArrayLike,
    q_goal: ArrayLike,
    config: ClikConfig | None = None,
    spec: ArmSpec = PAPER_ARM,
    max_steps: int | None = None,
) -> ClikResult:
    """Track the segment ``FK(q_initial) → FK(q_goal)`` with a :class:`ClikController`.

    The joints are integrated with explicit Euler at ``config.dt`` (``q ← wrap(q + q̇ dt)``, the plain kinematic
    model). The run stops at the first sample with ``t ≥ T`` (any time, with ``reference="projection"``) and the
    tip within ``goal_tolerance`` of the goal (success), or after ``max_steps`` steps (success only if the last
    sample is within tolerance).

    Args:
        q_initial, q_goal: Joints (4,) [rad, mm, rad, mm] inside the limits; only ``FK(q_goal)`` is the goal.
        config: :class:`ClikConfig` (default: DLS with the defaults).
        spec: The arm.
        max_steps: Step budget (≥ 1); default ``ceil((2 T + SETTLE_TIME) / dt)``.

    Returns:
        :class:`ClikResult`.

    Raises:
        ValueError: for bad configurations (see :meth:`ClikController.reset`) or ``max_steps < 1``.
    """
    controller = ClikController(config, spec)
    cfg = controller.config
    q = controller.checked_joints(q_initial, "q_initial")
    reference = controller.reset(q, q_goal)
    if max_steps is None:
        max_steps = math.ceil((2.0 * reference.duration + SETTLE_TIME) / cfg.dt)
    elif isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps = {max_steps!r} must be an integer in [1, inf)")
    x_goal = reference.x_goal
    projected = cfg.reference == "projection"
    qs, xs, rates = [q], [kin.forward(q, spec=spec)], []
    tol2 = cfg.goal_tolerance**2
    for k in range(max_steps):
        gap = xs[-1] - x_goal
        on_time = projected or k * cfg.dt >= reference.duration  # a projection reference has no clock to wait for
        if on_time and float(gap @ gap) <= tol2:
            break
        qdot = controller.act(q)
        q = spec.wrap(q + qdot * cfg.dt)
        rates.append(qdot)
        qs.append(q)
        xs.append(kin.forward(q, spec=spec))
    q_arr, x_arr = np.array(qs), np.array(xs)
    t = np.arange(len(qs)) * cfg.dt
    if projected:
        x_d = np.array([controller.projected_reference(x)[0] for x in x_arr])
    else:
        x_d, _ = reference.sample(t)
    return ClikResult(
        t=t,
        q=q_arr,
        x=x_arr,
        x_desired=x_d,
        deviation=segment_deviation(x_arr, reference.x_start, x_goal),
        error=np.linalg.norm(x_arr - x_d, axis=-1),
        joint_rates=np.array(rates).reshape(-1, N_JOINTS),
        singular_distance=catalogue(spec).distance(q_arr),
        success=bool(np.linalg.norm(x_arr[-1] - x_goal) <= cfg.goal_tolerance),
        x_goal=x_goal.copy(),
        config=cfg,
        duration=reference.duration,
    )
