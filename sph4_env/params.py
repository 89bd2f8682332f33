"""The env's contract: one frozen parameter object, the observation and goal layouts, the observation kernels, the info.

:class:`EnvParams` holds everything that defines the dynamics, the observation and the reward of
``Sph4StraightPath-v0`` (arm, backend, control period, joint speeds, success ball, reward weights, task
distribution), validated once, with the derived constants (step sizes, scales) every consumer reads: the
single env (:mod:`sph4_env.env`), the native vector env (:mod:`sph4_env.vector_env`), the goal env's
``compute_reward`` and the policy features (:mod:`agents.policy.features`). :data:`OBS` names the slices of the
observation vector; nothing else in the code base writes an observation index as a number.

The observation is computed by two kernels side by side, :func:`observe_single` (plain floats, the single
env's ``step``) and :func:`observe_batch` (numpy rows of N sub-envs, the vector env), as Gymnasium's
CartPole keeps its scalar and vectorized physics: a numpy call on a 4-vector costs about what the whole
scalar step does. ``tests/test_contract.py`` checks that both give the same values entry by entry.

Both envs also build their ``info`` with the one function :func:`step_info`.

Units: joints [rad, mm, rad, mm], lengths mm, times s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import cached_property
from types import MappingProxyType

import numpy as np
from gymnasium import spaces

from .arm import DEFAULT_JOINT_SPEEDS, N_JOINTS, PAPER_ARM, ArmSpec
from .plants import PlantDistribution
from .reward import RewardWeights
from .task_space import TASK_ACTION_SIZE, check_action_mode
from .tasks import TaskDistribution

__all__ = ["BACKENDS", "DEFAULT_CONTROL_PERIOD", "DEFAULT_SUCCESS_TOLERANCE", "GOAL", "OBS", "OBS_SIZE", "EnvParams",
           "EnvParamsView", "GoalLayout", "ObservationLayout", "action_space", "goal_space", "observation_space",
           "observe_batch", "observe_single", "step_info"]

DEFAULT_CONTROL_PERIOD = 0.05  # s
DEFAULT_SUCCESS_TOLERANCE = 2.0  # mm
BACKENDS = ("analytic", "mujoco")


class ObservationLayout:
    """Where each quantity sits in the observation vector (slices for vectors, ints for scalars).

    Scaling (R = :attr:`EnvParams.reach`): ``joints`` are q2, q3, q4 mapped from their ranges to [−1, 1];
    ``tip`` / R; ``deviation`` (tip − nearest point of the segment) and ``goal`` (goal − tip) / 2R;
    ``direction`` the segment's unit vector; ``progress`` t ∈ [0, 1]; ``goal_distance`` / (2√3 R);
    ``singular_distance`` capped at 1; ``previous_action`` the last action (clipped).
    """

    sin_cos_q1 = slice(0, 2)
    joints = slice(2, 5)
    tip = slice(5, 8)
    deviation = slice(8, 11)
    goal = slice(11, 14)
    direction = slice(14, 17)
    progress = 17
    goal_distance = 18
    singular_distance = 19
    previous_action = slice(20, 24)

    NAMES = ("sin_cos_q1", "joints", "tip", "deviation", "goal", "direction", "progress", "goal_distance",
             "singular_distance", "previous_action")

    def entries(self) -> dict[str, slice | int]:
        """``{name: slice or index}`` in order."""
        return {name: getattr(self, name) for name in self.NAMES}

    @property
    def size(self) -> int:
        """Length of the observation vector."""
        return max((e.stop if isinstance(e, slice) else e + 1) for e in self.entries().values())


#: The observation layout of ``Sph4StraightPath-v0``.
OBS = ObservationLayout()
OBS_SIZE = OBS.size


class GoalLayout:
    """Where each point sits in goal mode's ``achieved_goal`` and ``desired_goal`` (6 values each, / R).

    ``point`` is the tip (``achieved_goal``) or the segment's end (``desired_goal``); ``segment_start`` travels
    with both, so that a relabelled goal still names the line to follow.
    """

    point = slice(0, 3)
    segment_start = slice(3, 6)
    size = 6


#: The goal layout of ``observation_mode="goal"``.
GOAL = GoalLayout()


def action_space(action_mode: str = "joints") -> spaces.Box:
    """The env's action space (a new object): joint-velocity commands as fractions of the joint speeds (4,), or
    with ``action_mode="task"`` the speed along the line and q2's rate (2,) (:mod:`sph4_env.task_space`)."""
    size = N_JOINTS if check_action_mode(action_mode) == "joints" else TASK_ACTION_SIZE
    return spaces.Box(-1.0, 1.0, (size,), np.float32)


def observation_space() -> spaces.Box:
    """The env's observation space (a new object) in ``observation_mode="vector"``: :data:`OBS`, bounded."""
    return spaces.Box(-1.0, 1.0, (OBS_SIZE,), np.float32)


def goal_space() -> spaces.Box:
    """The space of ``achieved_goal`` and ``desired_goal`` (a new object): :data:`GOAL`, bounded."""
    return spaces.Box(-1.0, 1.0, (GOAL.size,), np.float32)


def refuse_unknown_keywords(who: str, kwargs: dict, valid: list[str]) -> None:
    """The entry points' keyword check (``gymnasium.make`` and ``make_vec``): a ``TypeError`` naming every keyword of
    ``kwargs`` not in ``valid`` and listing the valid ones, or nothing.

    Each unknown keyword is named in Python's own words ("got an unexpected keyword argument 'frameskip'"): clients
    that probe an env with a keyword and retry without it match that wording (TorchRL's ``GymEnv`` does, for
    ``frameskip``), as they do for a Gymnasium env whose ``__init__`` lacks the keyword."""
    unknown = sorted(set(kwargs) - set(valid))
    if unknown:
        named = ", ".join(f"an unexpected keyword argument {k!r}" for k in unknown)
        raise TypeError(f"{who} got {named}; valid keywords: {valid}")


def _positive_finite(name: str, value, unit: str) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} must be a number ({unit})") from None
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r} {unit} must be finite and > 0")
    return value


@dataclass(frozen=True)
class EnvParams:
    """The validated parameters of ``Sph4StraightPath-v0`` and the constants derived from them.

    Args:
        backend: ``"analytic"`` or ``"mujoco"``.
        arm: The arm.
        reward_weights: :class:`~sph4_env.reward.RewardWeights` (or a dict of its fields).
        control_period: Seconds per env step (> 0).
        joint_speeds: What a full action (±1) commands, (4,) [rad/s, mm/s, rad/s, mm/s], each > 0.
        success_tolerance: Success ball around the goal, mm (> 0).
        task_distribution: :class:`~sph4_env.tasks.TaskDistribution` (or a dict of its fields), checked
            against the arm's limits.
        mujoco_options: ``backend="mujoco"`` only: ``timestep`` and fields of
            :class:`~sph4_env.backends.mujoco.params.MujocoParams` (checked when the backend is built).
        plant_distribution: ``backend="mujoco"`` only: plants drawn per episode, a
            :class:`~sph4_env.plants.PlantDistribution` or its mapping (their fields over ``mujoco_options``).
        action_mode: ``"joints"`` (joint-velocity fractions (4,), the default) or ``"task"`` (the speed along the
            line and q2's rate (2,), mapped by :mod:`sph4_env.task_space`).

    Raises:
        ValueError: naming the argument, its value and what is allowed.
    """

    backend: str = "analytic"
    arm: ArmSpec = PAPER_ARM
    reward_weights: RewardWeights | Mapping | None = field(default_factory=RewardWeights)
    control_period: float = DEFAULT_CONTROL_PERIOD
    joint_speeds: tuple[float, float, float, float] = DEFAULT_JOINT_SPEEDS
    success_tolerance: float = DEFAULT_SUCCESS_TOLERANCE
    task_distribution: TaskDistribution | Mapping | None = field(default_factory=TaskDistribution)
    mujoco_options: Mapping | None = None
    plant_distribution: PlantDistribution | Mapping | None = None
    action_mode: str = "joints"

    def __post_init__(self) -> None:
        check_action_mode(self.action_mode)
        if self.backend not in BACKENDS:
            raise ValueError(f"backend = {self.backend!r} is not one of {list(BACKENDS)}")
        if self.mujoco_options and self.backend != "mujoco":
            raise ValueError(f"mujoco_options = {dict(self.mujoco_options)!r} given with backend = {self.backend!r}; "
                             "they need backend='mujoco'")
        if not isinstance(self.arm, ArmSpec):
            raise TypeError(f"arm = {self.arm!r} must be an ArmSpec")
        set_ = object.__setattr__  # frozen: normalise the fields once, here
        set_(self, "control_period", _positive_finite("control_period", self.control_period, "s"))
        set_(self, "success_tolerance", _positive_finite("success_tolerance", self.success_tolerance, "mm"))
        speeds = np.asarray(self.joint_speeds, dtype=np.float64)
        if speeds.shape != (N_JOINTS,) or not np.all(np.isfinite(speeds) & (speeds > 0)):
            raise ValueError(f"joint_speeds = {self.joint_speeds!r} must be 4 finite values > 0 "
                             "(rad/s, mm/s, rad/s, mm/s)")
        set_(self, "joint_speeds", tuple(float(v) for v in speeds))
        if not isinstance(self.reward_weights, RewardWeights):
            set_(self, "reward_weights", RewardWeights(**dict(self.reward_weights or {})))
        if not isinstance(self.task_distribution, TaskDistribution):
            set_(self, "task_distribution", TaskDistribution(**dict(self.task_distribution or {})))
        self.task_distribution.box(self.arm)  # validated now, not at the first reset
        set_(self, "mujoco_options", MappingProxyType(dict(self.mujoco_options)) if self.mujoco_options else None)
        set_(self, "plant_distribution", PlantDistribution.from_option(self.plant_distribution))
        if self.plant_distribution is not None and self.backend != "mujoco":
            raise ValueError(f"plant_distribution given with backend = {self.backend!r}; it needs backend='mujoco'")

    @classmethod
    def from_kwargs(cls, **kwargs) -> EnvParams:
        """From the env's keyword arguments; an unknown keyword is a ``TypeError`` listing the valid ones."""
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(kwargs) - set(valid))
        if unknown:
            raise TypeError(f"unknown env parameter(s) {unknown}; valid: {valid}")
        return cls(**kwargs)

    def replace(self, **changes) -> EnvParams:
        """A copy with some fields changed (validated again)."""
        return EnvParams.from_kwargs(**{**self.as_kwargs(), **changes})

    def design(self) -> dict:
        """What a controller of this env's arm knows of it (plain values, compared with ``==``): the backend, the arm,
        the control period and joint speeds and, on MuJoCo, the model's design, the timestep and every
        ``MujocoParams`` field but the plant's (:data:`~sph4_env.plants.PLANT_FIELDS`). A learned module is valid for
        the designs it was trained on; the plant is what it must infer."""
        design = {"backend": self.backend, "arm": self.arm, "control_period": self.control_period,
                  "joint_speeds": self.joint_speeds}
        if self.backend == "mujoco":
            from .backends.mujoco import DEFAULT_TIMESTEP, MujocoParams
            from .plants import PLANT_FIELDS

            options = dict(self.mujoco_options or {})
            design["timestep"] = float(options.pop("timestep", DEFAULT_TIMESTEP))
            model = MujocoParams(**options)
            design.update({f: getattr(model, f) for f in MujocoParams.__dataclass_fields__ if f not in PLANT_FIELDS})
        return design

    def as_kwargs(self) -> dict:
        """The fields as keyword arguments of the env (or of :class:`EnvParams`)."""
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        kw["mujoco_options"] = dict(self.mujoco_options) if self.mujoco_options else None
        kw["plant_distribution"] = self.plant_distribution.as_option() if self.plant_distribution else None
        return kw

    # ------------------------------------------------------------------ derived constants
    @cached_property
    def step_size(self) -> tuple[float, float, float, float]:
        """Joint motion of a full action over one control period, ``joint_speeds · control_period``."""
        return tuple(v * self.control_period for v in self.joint_speeds)

    @cached_property
    def reach(self) -> float:
        """R = d1 + d4 + q2_max + q4_max, mm: the observation's length scale (860 mm for the paper's arm)."""
        arm = self.arm
        return arm.d1 + arm.d4 + arm.upper[1] + arm.upper[3]

    @cached_property
    def two_reach(self) -> float:
        """2R, mm: the scale of the deviation and goal vectors in the observation."""
        return 2.0 * self.reach

    @cached_property
    def goal_distance_scale(self) -> float:
        """2√3 R, mm: the scale of the goal distance in the observation."""
        return 2.0 * math.sqrt(3.0) * self.reach

    @cached_property
    def soft_limits(self) -> bool:
        """Whether joints may pass a stop slightly (MuJoCo's soft constraints): the observation clamps them."""
        return self.backend == "mujoco"


class EnvParamsView:
    """Read-only attributes of an env's :attr:`params` (the single env and the vector env share them).

    They are views, not copies: the parameters are frozen, so an env cannot drift from what it was built with.
    """

    params: EnvParams

    @property
    def arm(self) -> ArmSpec:
        return self.params.arm

    @property
    def backend(self) -> str:
        """The backend's name, ``"analytic"`` or ``"mujoco"`` (the backend object is the env's ``simulation``)."""
        return self.params.backend

    @property
    def reward_weights(self) -> RewardWeights:
        """The reward's weights (:class:`~sph4_env.reward.RewardWeights`), as the ``reward_weights`` keyword gave them."""
        return self.params.reward_weights

    @property
    def task_distribution(self) -> TaskDistribution:
        return self.params.task_distribution

    @property
    def control_period(self) -> float:
        """Seconds per step."""
        return self.params.control_period

    @property
    def joint_speeds(self) -> np.ndarray:
        """What a full action commands (4,) [rad/s, mm/s, rad/s, mm/s] (a new array)."""
        return np.array(self.params.joint_speeds)

    @property
    def success_tolerance(self) -> float:
        """Success ball around the goal, mm."""
        return self.params.success_tolerance


# ============================================================================================ kernels
def observe_single(p: EnvParams, q: Sequence[float], tip: Sequence[float], deviation: Sequence[float],
                   goal: Sequence[float], direction: Sequence[float], progress: float, goal_distance: float,
                   singular_distance: float, previous_action: Sequence[float]) -> np.ndarray:
    """One observation (24,) float32 from plain floats (the layout :data:`OBS`).

    Args:
        q: joints (4,); tip (3,) mm; deviation: tip − nearest point of the segment (3,) mm; goal: goal − tip
        (3,) mm; direction: the segment's unit vector (3,); progress t; goal_distance mm; singular_distance
        (normalized); previous_action (4,).
    """
    lo, rng, r, two_r = p.arm.lower, p.arm.joint_ranges, p.reach, p.two_reach
    n2 = 2.0 * (q[1] - lo[1]) / rng[1] - 1.0
    n3 = 2.0 * (q[2] - lo[2]) / rng[2] - 1.0
    n4 = 2.0 * (q[3] - lo[3]) / rng[3] - 1.0
    if p.soft_limits:  # a joint may pass a stop by ~1.5 mm: clamped, so the observation stays in its Box
        n2 = -1.0 if n2 < -1.0 else min(n2, 1.0)
        n3 = -1.0 if n3 < -1.0 else min(n3, 1.0)
        n4 = -1.0 if n4 < -1.0 else min(n4, 1.0)
    # One literal in OBS order: a write per named slice would cost more than the rest of the step.
    # tests/test_contract.py checks it entry by entry against observe_batch, which fills by name.
    return np.array([
        math.sin(q[0]), math.cos(q[0]), n2, n3, n4,
        tip[0] / r, tip[1] / r, tip[2] / r,
        deviation[0] / two_r, deviation[1] / two_r, deviation[2] / two_r,
        goal[0] / two_r, goal[1] / two_r, goal[2] / two_r,
        direction[0], direction[1], direction[2],
        progress, goal_distance / p.goal_distance_scale, min(1.0, singular_distance),
        *previous_action,
    ], dtype=np.float32)  # every entry is within [-1, 1] by construction


def observe_batch(p: EnvParams, q: np.ndarray, tip: Sequence[np.ndarray], deviation: Sequence[np.ndarray],
                  goal: Sequence[np.ndarray], direction: np.ndarray, progress: np.ndarray, goal_distance: np.ndarray,
                  singular_distance: np.ndarray, previous_action: np.ndarray) -> np.ndarray:
    """Observations (N, 24) float32 of N sub-envs, from rows (structure of arrays, the layout :data:`OBS`).

    Args:
        q: joints (4, N); tip, deviation, goal: 3 arrays (N,) each, mm (as :func:`observe_single`);
        direction (3, N); progress, goal_distance, singular_distance (N,); previous_action (4, N).
    """
    lo, rng, r, two_r = p.arm.lower, p.arm.joint_ranges, p.reach, p.two_reach
    rows = np.empty((OBS_SIZE, q.shape[1]), dtype=np.float32)  # filled row by row (contiguous), then .T
    rows[OBS.sin_cos_q1.start] = np.sin(q[0])
    rows[OBS.sin_cos_q1.start + 1] = np.cos(q[0])
    for k, j in enumerate((1, 2, 3)):
        rows[OBS.joints.start + k] = 2.0 * (q[j] - lo[j]) / rng[j] - 1.0
    if p.soft_limits:
        np.clip(rows[OBS.joints], -1.0, 1.0, out=rows[OBS.joints])
    for i in range(3):
        rows[OBS.tip.start + i] = tip[i] / r
        rows[OBS.deviation.start + i] = deviation[i] / two_r
        rows[OBS.goal.start + i] = goal[i] / two_r
        rows[OBS.direction.start + i] = direction[i]
    rows[OBS.progress] = progress
    rows[OBS.goal_distance] = goal_distance / p.goal_distance_scale
    rows[OBS.singular_distance] = np.minimum(singular_distance, 1.0)
    rows[OBS.previous_action] = previous_action
    return np.ascontiguousarray(rows.T)


def step_info(terms: dict, deviation, singular_distance, success, tip, progress) -> dict:
    """The ``info`` of a reset or a step, for one env (floats) or N sub-envs (arrays (N,), the tip (N, 3)).

    Keys: ``reward_terms`` (signed, summing to the reward), ``deviation_mm``, ``singular_distance``,
    ``is_success``, ``ee_position_mm`` (the tip, mm) and ``progress``. The single env adds ``line_start``; the
    vector env adds Gymnasium's ``_key`` masks.
    """
    return {
        "reward_terms": terms,
        "deviation_mm": deviation,
        "singular_distance": singular_distance,
        "is_success": success,
        "ee_position_mm": tip,
        "progress": progress,
    }
