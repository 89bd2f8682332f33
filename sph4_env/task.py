"""The straight-path task: which segment to follow, how it is sampled, and how the tip is scored on it.

A task is a pair of configurations (q_initial, q_goal); the end-effector must follow the straight segment
from FK(q_initial) to FK(q_goal) and arrive at the goal. Sampled tasks are those the paper's geometric
generator can plan (re-planning included: then the re-planned start is the episode's start and the
segment runs from there), so every task has an expert plan.

Everything here is shared by the single env, the vector env and the evaluation: scalar helpers (plain
floats, for ``env.step``) and batched ones (numpy, for the vector env) compute the same quantities.
Units: joints internal [rad, mm, rad, mm]; lengths mm.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .arm import PAPER_ARM, ArmSpec
from .geometric import Plan, plan, plan_batch
from .kinematics import forward

__all__ = ["RewardWeights", "Task", "TaskDistribution", "pinned_task", "sample_task", "sample_tasks"]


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
    progress: float = 20.0
    success: float = 10.0
    singular_margin: float = 0.05
    limit_margin: float = 0.02

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"reward weight {name} = {value!r} must be finite and >= 0")
        for name in ("singular_margin", "limit_margin"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} = {getattr(self, name)!r} must be > 0")


@dataclass(frozen=True)
class TaskDistribution:
    """Where sampled tasks come from: both configurations uniform in a sub-box of the joint box.

    Attributes:
        lower, upper: the sub-box in paper units [deg, mm, deg, mm]; ``None`` means the arm's limits.
        min_length_mm: shortest segment accepted (shorter draws are rejected).
        n_div: resolution of the expert plan (plan points per task minus one).
        max_tries: rejection-sampling budget before giving up with an error.
    """

    lower: tuple[float, float, float, float] | None = None
    upper: tuple[float, float, float, float] | None = None
    min_length_mm: float = 50.0
    n_div: int = 20
    max_tries: int = 1000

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
    """One episode's task. ``q_initial`` is the start actually used (the re-planned one if re-planned)."""

    q_initial: np.ndarray
    q_goal: np.ndarray
    start: np.ndarray  # (3,) mm, FK(q_initial)
    end: np.ndarray  # (3,) mm, FK(q_goal)
    plan: Plan = field(repr=False)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    def to_paper(self) -> dict:
        return {"q_initial": ArmSpec.to_paper_units(self.q_initial).tolist(),
                "q_goal": ArmSpec.to_paper_units(self.q_goal).tolist()}


def _task_from_plan(p: Plan, spec: ArmSpec) -> Task:
    return Task(q_initial=p.q_initial.copy(), q_goal=p.q_goal.copy(), start=forward(p.q_initial, spec=spec),
                end=forward(p.q_goal, spec=spec), plan=p)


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


def sample_tasks(rng: np.random.Generator, count: int, *, spec: ArmSpec = PAPER_ARM,
                 distribution: TaskDistribution = TaskDistribution()) -> list[Task]:
    """``count`` tasks drawn with ``rng`` (rejection sampling, batched plans)."""
    lo, hi = distribution.box(spec)
    tasks: list[Task] = []
    tries = 0
    while len(tasks) < count:
        if tries >= distribution.max_tries:
            raise RuntimeError(f"no feasible task found in {distribution.max_tries} draws from {distribution}")
        need = count - len(tasks)
        batch = max(2 * need, 8)
        q_i = rng.uniform(lo, hi, (batch, 4))
        q_g = rng.uniform(lo, hi, (batch, 4))
        tries += batch
        length = np.linalg.norm(forward(q_g, spec=spec) - forward(q_i, spec=spec), axis=-1)
        keep = length >= max(distribution.min_length_mm, 1e-6)
        if not keep.any():
            continue
        b = plan_batch(q_i[keep], q_g[keep], distribution.n_div, spec=spec)
        for k in np.flatnonzero(b.feasible)[:need]:
            p = Plan(points=b.points[k], q=b.q[k], tip=b.tip[k], feasible=True, replanned=bool(b.replanned[k]),
                     q3_new=float(b.q3_new[k]) if b.replanned[k] else None, q_initial=b.q_initial[k],
                     q_goal=b.q_goal[k], reason=None)
            tasks.append(_task_from_plan(p, spec))
    return tasks


def sample_task(rng: np.random.Generator, *, spec: ArmSpec = PAPER_ARM,
                distribution: TaskDistribution = TaskDistribution()) -> Task:
    """One task drawn with ``rng``."""
    return sample_tasks(rng, 1, spec=spec, distribution=distribution)[0]
