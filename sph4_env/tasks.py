"""The straight-path task: which segment to follow and how tasks are sampled or pinned.

A task is a pair of configurations (q_initial, q_goal); the end-effector must follow the straight segment
from FK(q_initial) to FK(q_goal) and arrive at the goal. Sampled tasks are those the paper's geometric
generator can plan (re-planning included: then the re-planned start is the episode's start and the
segment runs from there), so every task has an expert plan. How the tip is scored on the segment is
:mod:`sph4_env.reward`; whether a segment can be followed at all from its start, :mod:`sph4_env.reachability`.
Units: joints internal [rad, mm, rad, mm]; lengths mm.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from .arm import PAPER_ARM, ArmSpec
from .kinematics import forward
from .planner import MAX_N_DIV, BatchPlan, Plan, plan, plan_batch
from .reachability import trackable

__all__ = ["Task", "TaskBatch", "TaskDistribution", "pinned_options", "pinned_task", "sample_task",
           "sample_task_batch", "sample_task_batches", "sample_tasks"]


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
        if self.n_div > MAX_N_DIV:
            raise ValueError(f"task distribution n_div = {self.n_div!r} is above the limit {MAX_N_DIV:,} (a plan's "
                             "memory grows with it)")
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
        """The geometric generator's plan of this task (:class:`~sph4_env.planner.Plan`)."""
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
        plans: the :class:`~sph4_env.planner.BatchPlan` of the tasks (all feasible).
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

    One batched FK and one batched plan per round of draws (rounds repeat until ``count`` are found); the same
    tasks as :func:`sample_task_batches` gives this RNG among others.
    """
    return sample_task_batches([rng], count, spec=spec, distribution=distribution)[0]


def sample_task_batches(rngs: Sequence[np.random.Generator], count: int, *, spec: ArmSpec = PAPER_ARM,
                        distribution: TaskDistribution = TaskDistribution(), max_rows: int = 16384) -> list[TaskBatch]:
    """``count`` tasks from each RNG of ``rngs``, planned together: the draw rule of every sampled task.

    Each RNG draws rounds of uniform pairs sized by what it still needs (``need + need // 8 + 8``, at least 16: ~99 %
    of the draws are kept, so one round almost always suffices); a pair is kept when its segment is at least
    ``min_length_mm`` long, the generator can plan it and (``trackable_only``) its segment can be followed. Each
    round's FK and plan run once for many RNGs (up to ``max_rows`` draws a call): a plan call costs ~1.5 ms whatever
    its size, more than half of a 64-task batch, so the buffers of a vector env's first reset cost 2-3x less
    together. Every row of a batched FK and plan is computed on its own, so an RNG gets the same tasks bit for bit
    whichever RNGs it is sampled with (``tests/test_vector_parity.py`` checks the tasks and the RNG states).

    Args:
        rngs: one Generator per batch (advanced by exactly its own draws).
        count: tasks per batch. spec, distribution: the arm and the :class:`TaskDistribution`.
        max_rows: draws planned in one call at most (bounds the memory of a call, ~2 kB a draw).
    Returns:
        One :class:`TaskBatch` of ``count`` tasks per RNG, in order.
    Raises:
        RuntimeError: an RNG found no feasible tasks within ``distribution.max_tries · count`` draws.
    """
    lo, hi = distribution.box(spec)
    min_length = max(distribution.min_length_mm, 1e-6)
    found: list[list[BatchPlan]] = [[] for _ in rngs]
    have = [0] * len(rngs)
    tries = [0] * len(rngs)
    active = list(range(len(rngs)))
    while active:
        group, rows = [], 0  # the RNGs of this call: as many as fit in max_rows draws (one at least)
        q_i, q_g, owner = [], [], []
        for k in active:
            need = count - have[k]
            draws = max(need + need // 8 + 8, 16)
            if group and rows + draws > max_rows:
                break
            if tries[k] >= distribution.max_tries * max(count, 1):
                raise RuntimeError(f"no feasible task found in {tries[k]} draws from {distribution}")
            q_i.append(rngs[k].uniform(lo, hi, (draws, 4)))
            q_g.append(rngs[k].uniform(lo, hi, (draws, 4)))
            owner.append(np.full(draws, k))
            tries[k] += draws
            group.append(k)
            rows += draws
        qi, qg, owners = np.concatenate(q_i), np.concatenate(q_g), np.concatenate(owner)
        ends = forward(np.concatenate([qi, qg]), spec=spec)
        keep = np.linalg.norm(ends[rows:] - ends[:rows], axis=-1) >= min_length
        if keep.any():
            b = plan_batch(qi[keep], qg[keep], distribution.n_div, spec=spec)
            ok = b.feasible.copy()
            if distribution.trackable_only:  # on the plan's start: a re-planned start may be on the other branch
                ok[ok] = trackable(b.q_initial[ok], b.points[ok, 0], b.points[ok, -1], spec=spec)
            kept_owner = owners[keep]
            for k in group:
                idx = np.flatnonzero(ok & (kept_owner == k))[:count - have[k]]
                if len(idx):
                    found[k].append(_take(b, idx))
                    have[k] += len(idx)
        done = {k for k in group if have[k] >= count}
        active = [k for k in active if k not in done]
    return [TaskBatch(_concat(parts)) for parts in found]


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
