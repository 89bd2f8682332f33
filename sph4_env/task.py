"""The straight-path task: which segment to follow, how it is sampled, and how the tip is scored on it.

A task is a pair of configurations (q_initial, q_goal); the end-effector must follow the straight segment
from FK(q_initial) to FK(q_goal) and arrive at the goal. Sampled tasks are those the paper's geometric
generator can plan (re-planning included: then the re-planned start is the episode's start and the
segment runs from there), so every task has an expert plan.

The scoring is defined here once, for the single env, the vector env and the goal env's
``compute_reward``: the tip's state relative to the segment (:func:`segment_state_single` /
:func:`segment_state_batch`) and the reward terms (:data:`REWARD_TERMS`, :func:`reward_terms_single` /
:func:`reward_terms_batch`). Each comes as a scalar kernel on plain floats (``env.step``, where a numpy call
on a 3-vector costs more than the arithmetic) and a batched one on rows of N sub-envs; they compute the same
formulas, and ``tests/test_contract.py`` checks them against each other.
Units: joints internal [rad, mm, rad, mm]; lengths mm.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING

import numpy as np

from .arm import PAPER_ARM, ArmSpec
from .geometric import BatchPlan, Plan, plan, plan_batch
from .kinematics import forward

if TYPE_CHECKING:
    from .params import EnvParams

__all__ = ["REWARD_TERMS", "RewardWeights", "Task", "TaskBatch", "TaskDistribution", "pinned_options", "pinned_task",
           "reachable_on_branch", "reward_terms_batch", "reward_terms_single", "sample_task", "sample_task_batch",
           "sample_tasks", "segment_state_batch", "segment_state_single", "trackable"]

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


def reward_terms_single(p: EnvParams, q: Sequence[float], action: Sequence[float], deviation: float,
                        singular_distance: float, progress_gain: float, success: bool) -> dict[str, float]:
    """The signed reward terms of one step (their sum is the reward), plain floats.

    Args:
        p: the env's parameters (weights, joint limits).
        q: joints after the step (4,); action: the clipped action (4,); deviation: mm from the segment;
        singular_distance: normalized; progress_gain: increase of the progress t in this step; success: the
        tip is in the success ball.
    """
    w, lo, hi, rng = p.reward_weights, p.arm.lower, p.arm.upper, p.joint_ranges
    margin = w.limit_margin
    s = 1.0 - singular_distance / w.singular_margin
    singular_penalty = s**2 if s > 0.0 else 0.0  # max(0, s)² without the builtin call
    limit_penalty = 0.0
    for j in p.limited_joints:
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


def reward_terms_batch(p: EnvParams, q: np.ndarray, action: np.ndarray, deviation: np.ndarray,
                       singular_distance: np.ndarray, progress_gain: np.ndarray,
                       success: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`reward_terms_single` for N sub-envs: ``q`` and ``action`` (4, N), the rest (N,)."""
    w, lo, hi, rng = p.reward_weights, p.arm.lower, p.arm.upper, p.joint_ranges
    singular_penalty = np.square(np.maximum(0.0, 1.0 - singular_distance / w.singular_margin))
    limit_penalty = np.zeros(q.shape[1])
    for j in p.limited_joints:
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


# ============================================================================================ tasks
@dataclass(frozen=True)
class TaskDistribution:
    """Where sampled tasks come from: both configurations uniform in a sub-box of the joint box.

    Attributes:
        lower, upper: the sub-box in paper units [deg, mm, deg, mm]; ``None`` means the arm's limits.
        min_length_mm: shortest segment accepted (shorter draws are rejected).
        n_div: resolution of the expert plan (plan points per task minus one).
        max_tries: rejection-sampling budget before giving up with an error.
        trackable_only: also reject tasks whose segment cannot be followed without leaving it: a point of
            the segment the tip cannot reach on the branch it starts on (:func:`trackable`). About 3 % of
            the default draws; the paper's plan reaches their goals by leaving the line. Off by default.
    """

    lower: tuple[float, float, float, float] | None = None
    upper: tuple[float, float, float, float] | None = None
    min_length_mm: float = 50.0
    n_div: int = 20
    max_tries: int = 1000
    trackable_only: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.n_div, numbers.Integral) and not isinstance(self.n_div, bool) and self.n_div >= 1):
            raise ValueError(f"task distribution n_div = {self.n_div!r} must be an integer >= 1")
        if not (isinstance(self.max_tries, numbers.Integral) and not isinstance(self.max_tries, bool)
                and self.max_tries >= 1):
            raise ValueError(f"task distribution max_tries = {self.max_tries!r} must be an integer >= 1")
        if not (math.isfinite(self.min_length_mm) and self.min_length_mm >= 0):
            raise ValueError(f"task distribution min_length_mm = {self.min_length_mm!r} must be finite and >= 0")

    def box(self, spec: ArmSpec) -> tuple[np.ndarray, np.ndarray]:
        """The sampling box in internal units, checked against the arm's limits."""
        lo_paper, hi_paper = spec.paper_limits()
        lo = np.array(self.lower if self.lower is not None else lo_paper, dtype=np.float64)
        hi = np.array(self.upper if self.upper is not None else hi_paper, dtype=np.float64)
        if lo.shape != (4,) or hi.shape != (4,) or not np.all(lo < hi):
            raise ValueError(f"task box lower {lo.tolist()} / upper {hi.tolist()} must be 4 values each with lower < upper")
        lo_i, hi_i = ArmSpec.from_paper_joints(lo), ArmSpec.from_paper_joints(hi)
        spec.validate_joints(lo_i, name="task box lower")
        spec.validate_joints(hi_i, name="task box upper")
        return lo_i, hi_i


@dataclass(frozen=True)
class Task:
    """One episode's task. ``q_initial`` is the start actually used (the re-planned one if re-planned).

    The expert plan is built on first access from the batch it was sampled in (most episodes never
    need it as an object).
    """

    q_initial: np.ndarray
    q_goal: np.ndarray
    start: np.ndarray  # (3,) mm, FK(q_initial)
    end: np.ndarray  # (3,) mm, FK(q_goal)
    _plan: Plan | None = field(default=None, repr=False)
    _source: tuple[BatchPlan, int] | None = field(default=None, repr=False, compare=False)

    @property
    def plan(self) -> Plan:
        """The geometric generator's plan of this task (:class:`~sph4_env.geometric.Plan`)."""
        if self._plan is None:
            b, k = self._source
            object.__setattr__(self, "_plan", Plan(
                points=b.points[k], q=b.q[k], tip=b.tip[k], feasible=True, replanned=bool(b.replanned[k]),
                q3_new=float(b.q3_new[k]) if b.replanned[k] else None, q_initial=b.q_initial[k],
                q_goal=b.q_goal[k], reason=None))
        return self._plan

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    def to_paper(self) -> dict:
        return {"q_initial": ArmSpec.to_paper_units(self.q_initial).tolist(),
                "q_goal": ArmSpec.to_paper_units(self.q_goal).tolist()}


def _task_from_plan(p: Plan, spec: ArmSpec) -> Task:
    return Task(q_initial=p.q_initial.copy(), q_goal=p.q_goal.copy(), start=forward(p.q_initial, spec=spec),
                end=forward(p.q_goal, spec=spec), _plan=p)


@dataclass(frozen=True)
class TaskBatch:
    """Sampled tasks as arrays (what the vector env installs), with their batched plans.

    Attributes:
        plans: the :class:`~sph4_env.geometric.BatchPlan` of the tasks (all feasible).
    """

    plans: BatchPlan

    def __len__(self) -> int:
        return len(self.plans.q_initial)

    @property
    def q_initial(self) -> np.ndarray:
        """(K, 4) starts actually used, internal units."""
        return self.plans.q_initial

    @property
    def q_goal(self) -> np.ndarray:
        return self.plans.q_goal

    @property
    def start(self) -> np.ndarray:
        """(K, 3) mm: the plans' first points, FK(q_initial)."""
        return self.plans.points[:, 0]

    @property
    def end(self) -> np.ndarray:
        """(K, 3) mm: the plans' last points, FK(q_goal)."""
        return self.plans.points[:, -1]

    def task(self, k: int) -> Task:
        """Task ``k`` as an object (its plan built on demand)."""
        b = self.plans
        return Task(q_initial=b.q_initial[k], q_goal=b.q_goal[k], start=b.points[k, 0], end=b.points[k, -1],
                    _source=(b, k))


def pinned_task(q_initial_paper: Sequence[float], q_goal_paper: Sequence[float], *, spec: ArmSpec = PAPER_ARM,
                n_div: int = 20) -> Task:
    """A task from configurations in paper units; ``ValueError`` if they are invalid or cannot be planned."""
    for name, q in (("q_initial", q_initial_paper), ("q_goal", q_goal_paper)):
        if np.shape(q) != (4,):
            raise ValueError(f"{name} must be 4 values [q1 deg, q2 mm, q3 deg, q4 mm], got {q!r}")
    p = plan(ArmSpec.from_paper_joints(q_initial_paper), ArmSpec.from_paper_joints(q_goal_paper), n_div, spec=spec)
    if not p.feasible:
        raise ValueError(f"the segment from q_initial {list(q_initial_paper)} to q_goal {list(q_goal_paper)} "
                         f"cannot be planned: {p.reason}")
    return _task_from_plan(p, spec)


def pinned_options(options: dict | None) -> tuple | None:
    """``(q_initial, q_goal)`` of an env's ``reset(options=...)`` (paper units, as given), or ``None`` when no task is
    pinned; ``ValueError`` for an unknown option or only one of the two."""
    options = dict(options or {})
    pinned = {k: options.pop(k) for k in ("q_initial", "q_goal") if k in options}
    if options:
        raise ValueError(f"unknown reset options {sorted(options)}; valid: ['q_initial', 'q_goal']")
    if not pinned:
        return None
    if set(pinned) != {"q_initial", "q_goal"}:
        raise ValueError("reset options must give both 'q_initial' and 'q_goal' (paper units)")
    return pinned["q_initial"], pinned["q_goal"]


def sample_task_batch(rng: np.random.Generator, count: int, *, spec: ArmSpec = PAPER_ARM,
                      distribution: TaskDistribution = TaskDistribution()) -> TaskBatch:
    """``count`` tasks drawn with ``rng``: uniform pairs in the box, kept when long enough and plannable.

    One batched FK and one batched plan per round of draws (rounds repeat until ``count`` are found).
    """
    lo, hi = distribution.box(spec)
    found: list[BatchPlan] = []
    have = tries = 0
    while have < count:
        if tries >= distribution.max_tries * max(count, 1):
            raise RuntimeError(f"no feasible task found in {tries} draws from {distribution}")
        need = count - have
        draws = max(need + need // 8 + 8, 16)  # ~99 % of draws are kept: one round almost always suffices
        q_i = rng.uniform(lo, hi, (draws, 4))
        q_g = rng.uniform(lo, hi, (draws, 4))
        tries += draws
        ends = forward(np.concatenate([q_i, q_g]), spec=spec)
        keep = np.linalg.norm(ends[draws:] - ends[:draws], axis=-1) >= max(distribution.min_length_mm, 1e-6)
        if not keep.any():
            continue
        b = plan_batch(q_i[keep], q_g[keep], distribution.n_div, spec=spec)
        ok = b.feasible.copy()
        if distribution.trackable_only:  # on the plan's start: a re-planned start may be on the other branch
            ok[ok] = trackable(b.q_initial[ok], b.points[ok, 0], b.points[ok, -1], spec=spec)
        idx = np.flatnonzero(ok)[:need]
        if len(idx):
            found.append(_take(b, idx))
            have += len(idx)
    return TaskBatch(_concat(found))


#: Points of the segment tested by :func:`trackable` (a gap shorter than 1/64 of the segment can be missed).
TRACK_POINTS = 65


def reachable_on_branch(points: np.ndarray, back: np.ndarray, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """Whether the tip can be at ``points`` (..., 3) mm with cos q3 of the sign ``back`` (...) gives (bool).

    The front branch is q3 in [q3_min, 90°], the back branch [90°, q3_max] (tip behind the column as seen
    from q1). In the vertical half-plane of the point, at distance ρ from the z-axis and height ``h = z − d1 − q2``
    above the q3 pivot, the tip needs ``r = √(ρ² + h²)`` in [d4 + q4_min, d4 + q4_max] and the angle
    ``atan2(h, ±ρ)`` in the branch's q3 range; q2 slides h over ``[z − d1 − q2_max, z − d1 − q2_min]``. Solved
    per point in closed form: the annulus gives ``|h|`` in [a, b], the angle limit a lower bound on h
    (``h ≥ ρ tan q3_min`` in front; ``h ≥ ρ tan(180° − q3_max)`` behind), and the point is reachable if one of
    the two h intervals meets the slide's. Needs q3_min > −90° and 90° ≤ q3_max ≤ 180° (the paper's arm:
    −75°, 180°); another spec is a ``ValueError``.
    """
    lo, hi = spec.lower_array, spec.upper_array
    if not (-math.pi / 2 < lo[2] and math.pi / 2 <= hi[2] <= math.pi):
        raise ValueError(f"reachable_on_branch needs q3 limits with q3_min > -90 deg and 90 <= q3_max <= 180 deg, "
                         f"got [{math.degrees(lo[2]):g}, {math.degrees(hi[2]):g}] deg")
    p = np.asarray(points, dtype=np.float64)
    rho = np.hypot(p[..., 0], p[..., 1])
    r_min, r_max = spec.d4 + lo[3], spec.d4 + hi[3]
    a = np.sqrt(np.maximum(r_min**2 - rho**2, 0.0))
    b = np.sqrt(np.maximum(r_max**2 - rho**2, 0.0))
    h_angle = np.where(back, rho * math.tan(math.pi - hi[2]) if hi[2] < math.pi else 0.0, rho * math.tan(lo[2]))
    h_lo = p[..., 2] - spec.d1 - hi[1]
    h_hi = p[..., 2] - spec.d1 - lo[1]
    floor = np.maximum(h_lo, h_angle)
    upper_half = np.maximum(floor, a) <= np.minimum(h_hi, b)
    lower_half = np.maximum(floor, -b) <= np.minimum(h_hi, -a)
    return (rho <= r_max) & (upper_half | lower_half)


def trackable(q_initial: np.ndarray, start: np.ndarray, end: np.ndarray, *, spec: ArmSpec = PAPER_ARM) -> np.ndarray:
    """Whether the segments from ``start`` to ``end`` (K, 3) mm can be followed from ``q_initial`` (K, 4): (K,) bool.

    The sign of cos q3 changes only where the tip is on the z-axis (type-1 singular set, ρ = r |cos q3| with
    r ≥ d4 > 0), which a sampled segment almost never meets; so every point of the segment must be reachable on
    the branch q_initial is on (:func:`reachable_on_branch`, at :data:`TRACK_POINTS` points).
    """
    back = np.cos(np.asarray(q_initial, dtype=np.float64)[:, 2]) < 0.0
    t = np.linspace(0.0, 1.0, TRACK_POINTS)[None, :, None]
    points = start[:, None, :] + t * (end - start)[:, None, :]
    return reachable_on_branch(points, back[:, None], spec=spec).all(axis=1)


def _take(b: BatchPlan, idx: np.ndarray) -> BatchPlan:
    return BatchPlan(**{f.name: getattr(b, f.name)[idx] for f in fields(BatchPlan)})


def _concat(parts: list[BatchPlan]) -> BatchPlan:
    if len(parts) == 1:
        return parts[0]
    return BatchPlan(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(BatchPlan)})


def sample_tasks(rng: np.random.Generator, count: int, *, spec: ArmSpec = PAPER_ARM,
                 distribution: TaskDistribution = TaskDistribution()) -> list[Task]:
    """``count`` tasks drawn with ``rng``, as :class:`Task` objects (see :func:`sample_task_batch`)."""
    batch = sample_task_batch(rng, count, spec=spec, distribution=distribution)
    return [batch.task(k) for k in range(len(batch))]


def sample_task(rng: np.random.Generator, *, spec: ArmSpec = PAPER_ARM,
                distribution: TaskDistribution = TaskDistribution()) -> Task:
    """One task drawn with ``rng``."""
    return sample_tasks(rng, 1, spec=spec, distribution=distribution)[0]
