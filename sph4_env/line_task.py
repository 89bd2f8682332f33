"""The straight-line task, written once for the single env and the vector env: N rows of segments.

panda-gym composes a robot and a task; here the robot half is the backend (:mod:`sph4_env.backends`: joints from
actions) and this module is the task half. :class:`LineTask` holds, for N arms, the segment each follows, the
progress along it and the previous action; it measures the tip against the segment, builds the observation (through
the encoders' reading where the plant has them), scores the step (the reward terms, their total, success), gives goal
mode's goals and reward, and builds the info. :class:`TaskBuffers` is where sampled tasks come from: one buffer of
:data:`TASK_BUFFER` tasks per row, refilled from that row's RNG.

The vector env (:class:`~sph4_env.vector_env.Sph4StraightPathVectorEnv`) is this task with N rows; the single env
(:class:`~sph4_env.env.Sph4StraightPathEnv`) is the task with N = 1, whose reset and step take the scalar fast path
(:meth:`LineTask.begin_single`, :meth:`LineTask.step_single`): the same rules through the scalar kernels of
:mod:`sph4_env.reward` and :mod:`sph4_env.params`, because numpy on a 3-vector costs more than the arithmetic (``tests/test_contract.py`` checks the kernels against the batched ones, and
``tests/test_vector_parity.py`` the two envs against each other).

Units: joints internal [rad, mm, rad, mm]; lengths mm; rows are structure of arrays, (3, N) or (4, N).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from gymnasium import spaces

from .arm import N_JOINTS
from .kinematics import forward_rows, forward_single
from .params import (
    GOAL,
    EnvParams,
    goal_space,
    observation_space,
    observe_batch,
    observe_single,
    step_info,
)
from .reward import (
    REWARD_TERMS,
    goal_reward,
    goal_reward_single,
    reward_terms_batch,
    reward_terms_single,
    segment_state_batch,
    segment_state_single,
    total_reward,
)
from .sensor import Encoders
from .singular import catalogue
from .tasks import Task, TaskBatch, sample_task_batches

__all__ = ["OBSERVATION_MODES", "TASK_BUFFER", "LineTask", "TaskBuffers", "check_observation_mode",
           "goal_reward_of_goals", "single_observation_space"]

#: ``observation_mode`` values: a (24,) vector, or goal mode's ``Dict`` (observation, achieved and desired goal).
OBSERVATION_MODES = ("vector", "goal")
#: Tasks sampled (and planned) at once per row: planning one task costs ~0.4 ms, 64 together ~25 µs each. The
#: draws of a batch are part of a seed's stream, so its size is too.
TASK_BUFFER = 64


def check_observation_mode(observation_mode: str) -> str:
    """``observation_mode`` if it is one of :data:`OBSERVATION_MODES`, else a ``ValueError`` naming it."""
    if observation_mode not in OBSERVATION_MODES:
        raise ValueError(f"observation_mode = {observation_mode!r} is not one of {list(OBSERVATION_MODES)}")
    return observation_mode


def single_observation_space(observation_mode: str) -> spaces.Space:
    """One arm's observation space: ``Box(-1, 1, (24,))``, or goal mode's ``Dict`` of it and the two goals."""
    vector = observation_space()
    if check_observation_mode(observation_mode) == "vector":
        return vector
    return spaces.Dict({"observation": vector, "achieved_goal": goal_space(), "desired_goal": goal_space()})


def goal_reward_of_goals(params: EnvParams, achieved_goal, desired_goal) -> np.ndarray:
    """Goal mode's reward from the goals alone (what ``compute_reward`` and HER relabel with).

    Args:
        params: the env's parameters (weights, success tolerance, the scale R).
        achieved_goal: (..., 6) [tip, segment start] / R (:data:`~sph4_env.params.GOAL`).
        desired_goal: (..., 6) [goal, segment start] / R.
    Returns:
        (...) float64: :func:`~sph4_env.reward.goal_reward` of the tip, the goal point and the segment start (mm).
    """
    reach = params.reach
    achieved = np.asarray(achieved_goal, dtype=np.float64)
    desired = np.asarray(desired_goal, dtype=np.float64)
    if achieved.shape[-1:] != (GOAL.size,) or desired.shape[-1:] != (GOAL.size,):
        raise ValueError(f"achieved_goal and desired_goal must end in {GOAL.size} values ([point, segment start] "
                         f"/ R), got shapes {achieved.shape} and {desired.shape}")
    return goal_reward(params.reward_weights, params.success_tolerance, achieved[..., GOAL.point] * reach,
                       desired[..., GOAL.point] * reach, desired[..., GOAL.segment_start] * reach)


class _RowNormals:
    """Stands in for a ``Generator`` in :meth:`Encoders.read` when each row draws its noise from its own RNG:
    column ``j`` of ``standard_normal((4, k))`` comes from ``rngs[j]``, and only where it is not ``None`` (that
    row's encoders are noisy), zeros elsewhere — the draws a single env makes (from its own ``np_random``, and only
    when its encoders have noise)."""

    def __init__(self, rngs: list[np.random.Generator | None]):
        self.rngs = rngs

    def standard_normal(self, shape: tuple[int, int]) -> np.ndarray:
        out = np.zeros(shape)
        for j, rng in enumerate(self.rngs):
            if rng is not None:
                out[:, j] = rng.standard_normal(shape[0])  # = a single env's standard_normal((4, 1))
        return out


class LineTask:
    """N arms' straight-line tasks: segments, progress, observation, reward, success, goals and info.

    Args:
        params: the validated env parameters (arm, weights, scales, success tolerance).
        num_envs: N, the rows.
        observation_mode: ``"vector"`` or ``"goal"``.

    Attributes (rows, set by :meth:`set_lines`, progress and previous action updated by the vector env's steps):
        start, end: (3, N) mm, each row's segment; direction: (3, N) unit vectors; length: (N,) mm;
        line_start: (N, 3) mm, the starts again as rows (``info["line_start"]``); progress: (N,) t ∈ [0, 1];
        previous_action: (4, N), the last clipped action (zeros after a reset).
        line0, progress0, previous_action0: the scalar path's row 0 (the single env's): its segment
        ``(start, direction, end, length)``, progress and previous action as plain floats, set by
        :meth:`begin_single` and updated by :meth:`step_single` (the arrays' row 0 then keeps the episode's start).
    """

    def __init__(self, params: EnvParams, num_envs: int, observation_mode: str):
        self.params = params
        self.num_envs = n = int(num_envs)
        self.observation_mode = check_observation_mode(observation_mode)
        #: The exact singular-set catalogue of the arm (:func:`sph4_env.singular.catalogue`).
        self.catalogue = catalogue(params.arm)
        self.start = np.zeros((3, n))
        self.end = np.zeros((3, n))
        self.direction = np.zeros((3, n))
        self.length = np.ones(n)
        self.line_start = np.zeros((n, 3))
        self.progress = np.zeros(n)
        self.previous_action = np.zeros((N_JOINTS, n))
        # The tip and its line quantities of the last measure() (rows), read by observe() and goals().
        self.tip: tuple[np.ndarray, ...] = (np.zeros(n),) * 3
        self._deviation_vector = self._goal_vector = self.tip
        self._goal_distance = np.zeros(n)

    # ------------------------------------------------------------------ episodes
    def set_lines(self, idx: np.ndarray, start: np.ndarray, end: np.ndarray) -> None:
        """Rows ``idx`` (k,) begin an episode on the segments ``start`` → ``end`` ((k, 3) mm each): progress 0 (every
        task starts at its segment's start, FK(q_initial) = start) and no previous action."""
        self.start[:, idx] = start.T
        self.line_start[idx] = start
        self.end[:, idx] = end.T
        axis = self.end[:, idx] - self.start[:, idx]
        self.length[idx] = np.sqrt(np.sum(axis * axis, axis=0))
        self.direction[:, idx] = axis / self.length[idx]
        self.previous_action[:, idx] = 0.0
        self.progress[idx] = 0.0

    # ------------------------------------------------------------------ batched (N rows)
    def measure(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tip of joints ``q`` (4, N) against each row's segment, kept for :meth:`observe` and :meth:`goals`.
        Returns ``(deviation mm, progress t, goal distance mm)``, each (N,)."""
        tip = self.tip = forward_rows(q, self.params.arm)
        dev, self._deviation_vector, prog, self._goal_vector, self._goal_distance = segment_state_batch(
            tip, self.start, self.direction, self.end, self.length)
        return dev, prog, self._goal_distance

    def observe(self, q: np.ndarray, singular_distance: np.ndarray, encoders: Encoders | None = None,
                rng=None, rows: np.ndarray | None = None):
        """Observations (N, 24) float32 (goal mode: the dict with the goals (N, 6)) of the last :meth:`measure`.

        With ``encoders``, of their reading of ``q`` instead (drawn with ``rng``: a ``Generator``, or
        :meth:`row_normals` for per-row RNGs; only ``rows`` are read again when given, the rows just restarted).
        The goals are always the true tip's: goal mode's reward reads them.
        """
        p = self.params
        if encoders is None:
            obs = observe_batch(p, q, self.tip, self._deviation_vector, self._goal_vector, self.direction,
                                self.progress, self._goal_distance, singular_distance, self.previous_action)
        else:
            reading = encoders.read(q, rng, rows)
            tip = forward_rows(reading, p.arm)
            _, dv, progress, g, goal_dist = segment_state_batch(tip, self.start, self.direction, self.end,
                                                                self.length)
            obs = observe_batch(p, reading, tip, dv, g, self.direction, progress, goal_dist,
                                self.catalogue.distance_rows(reading), self.previous_action)
        if self.observation_mode == "vector":
            return obs
        return {"observation": obs, **self.goals()}

    @staticmethod
    def row_normals(rngs: list[np.random.Generator | None]) -> _RowNormals:
        """An RNG for :meth:`observe` whose column ``j`` draws from ``rngs[j]`` (``None``: no draw, zeros)."""
        return _RowNormals(rngs)

    def goals(self) -> dict[str, np.ndarray]:
        """Goal mode's ``achieved_goal`` [tip, segment start] / R and ``desired_goal`` [goal, segment start] / R,
        (N, 6) float32 each, of the last :meth:`measure`."""
        r = self.params.reach
        achieved = np.empty((self.num_envs, GOAL.size), dtype=np.float32)
        desired = np.empty((self.num_envs, GOAL.size), dtype=np.float32)
        achieved[:, GOAL.point] = np.stack(self.tip, axis=1) / r
        desired[:, GOAL.point] = self.end.T / r
        achieved[:, GOAL.segment_start] = desired[:, GOAL.segment_start] = self.start.T / r
        return {"achieved_goal": achieved, "desired_goal": desired}

    def score(self, q: np.ndarray, action: np.ndarray, deviation: np.ndarray, singular_distance: np.ndarray,
              progress: np.ndarray, goal_distance: np.ndarray) -> tuple[dict, np.ndarray, np.ndarray]:
        """One step's reward terms (signed, (N,) each), their total (N,) and success (N,) bool, for joints ``q`` and
        clipped actions ``action`` (4, N) and the step's :meth:`measure`. The progress gain is against
        :attr:`progress` (not updated here: a vector env keeps it for the rows that did not step)."""
        p = self.params
        success = goal_distance <= p.success_tolerance
        terms = reward_terms_batch(p.reward_weights, p.arm, q, action, deviation, singular_distance,
                                   progress - self.progress, success)
        return terms, total_reward(terms), success

    def info(self, terms: dict, deviation: np.ndarray, singular_distance: np.ndarray, success: np.ndarray) -> dict:
        """The info of every row (arrays (N,), the tip and ``line_start`` (N, 3) mm): :func:`~sph4_env.params.step_info`
        of the last :meth:`measure` and the current progress, and the segment's start."""
        info = step_info(terms, deviation, singular_distance, np.asarray(success, dtype=bool),
                         np.stack(self.tip, axis=1), self.progress.copy())
        info["line_start"] = self.line_start.copy()
        return info

    # ------------------------------------------------------------------ the scalar path (N = 1)
    # The single env's reset and step: the rules above in plain floats through the scalar kernels, row 0's state
    # (its segment, progress and previous action) kept as floats beside the arrays (a numpy write and read per step
    # would cost ~10 % of it). set_lines() then begin_single() start an episode; step_single() scores a step.
    def begin_single(self, q: list[float], tip, singular_distance: float, encoders: Encoders | None = None, rng=None):
        """Row 0 begins the episode :meth:`set_lines` installed, at joints ``q`` (4,) with the tip ``tip`` (3,) mm:
        ``(observation, reading, info)`` as :meth:`step_single` returns them, every reward term 0."""
        self.line0 = (self.start[:, 0].tolist(), self.direction[:, 0].tolist(), self.end[:, 0].tolist(),
                      float(self.length[0]))
        self._line_start0 = self.line0[0]  # info["line_start"]: a new (3,) float64 array each call (below)
        # goal mode's fixed half of every step: the desired goal [end, start] / R (float32, as observed) and its
        # points back in mm as compute_reward reads them from the observation
        r = self.params.reach
        self._desired0 = np.array([c / r for c in (*self.line0[2], *self.line0[0])], dtype=np.float32)
        desired_mm = [c * r for c in self._desired0.tolist()]
        self._goal_mm0, self._start_mm0 = desired_mm[GOAL.point], desired_mm[GOAL.segment_start]
        self.previous_action0 = [0.0] * N_JOINTS
        dev, dv, self.progress0, g, goal_dist = segment_state_single(tip, *self.line0)
        obs, reading = self._observe_single(q, tip, dv, g, goal_dist, singular_distance, encoders, rng)
        info = step_info(dict.fromkeys(REWARD_TERMS, 0.0), dev, singular_distance, False, np.array(tip),
                         self.progress0)
        # (3,) float64 as the vector env's rows are: SyncVectorEnv stacks it into the native env's (N, 3) array
        info["line_start"] = np.array(self._line_start0)
        return obs, reading, info

    def step_single(self, q: list[float], action: list[float], tip, singular_distance: float,
                    encoders: Encoders | None = None, rng=None):
        """Row 0's step in plain floats: the joints ``q`` (4,) and tip ``tip`` (3,) mm after the clipped ``action``
        (4,). Returns ``(observation (24,) float32, reading, reward, success, info)``: the reading of the encoders
        (drawn with ``rng``), ``None`` where they are exact; the reward the terms' total (vector mode's)."""
        start, direction, end, length = self.line0
        dev, dv, progress, g, goal_dist = segment_state_single(tip, start, direction, end, length)
        p = self.params
        success = goal_dist <= p.success_tolerance
        terms = reward_terms_single(p.reward_weights, p.arm, q, action, dev, singular_distance,
                                    progress - self.progress0, success)
        self.progress0, self.previous_action0 = progress, action
        if encoders is None:  # written out (not _observe_single): a call is ~2 % of the step
            obs, reading = observe_single(p, q, tip, dv, g, direction, progress, goal_dist, singular_distance,
                                          action), None
        else:
            obs, reading = self._observe_single(q, tip, dv, g, goal_dist, singular_distance, encoders, rng)
        info = step_info(terms, dev, singular_distance, success, np.array(tip), progress)
        # (3,) float64 as the vector env's rows are: SyncVectorEnv stacks it into the native env's (N, 3) array
        info["line_start"] = np.array(self._line_start0)
        return obs, reading, total_reward(terms), success, info

    def _observe_single(self, q, tip, dv, g, goal_dist: float, singular_distance: float, encoders, rng):
        """:meth:`observe`'s vector part for row 0, of the encoders' reading where they are not exact."""
        p = self.params
        line = self.line0
        if encoders is None:
            return observe_single(p, q, tip, dv, g, line[1], self.progress0, goal_dist, singular_distance,
                                  self.previous_action0), None
        reading = encoders.read(np.array(q)[:, None], rng)[:, 0].tolist()
        tip_read = forward_single(reading, p.arm)
        _, dv_read, progress_read, g_read, goal_read = segment_state_single(tip_read, *line)
        obs = observe_single(p, reading, tip_read, dv_read, g_read, line[1], progress_read, goal_read,
                             self.catalogue.distance_single(reading), self.previous_action0)
        return obs, reading

    def goals_single(self, tip: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`goals` of row 0 for the tip ``tip`` (3,) mm: ``(achieved, desired)``, (6,) float32 each."""
        r = self.params.reach
        start = self.line0[0]  # GOAL's layout: [point, segment start]
        achieved = np.array([tip[0] / r, tip[1] / r, tip[2] / r, start[0] / r, start[1] / r, start[2] / r],
                            dtype=np.float32)
        return achieved, self._desired0.copy()

    def goal_reward_single(self, achieved_goal: np.ndarray) -> float:
        """Row 0's goal-mode reward for its ``achieved_goal`` (6,) float32 against the episode's desired goal:
        :func:`goal_reward_of_goals` of the two, bit for bit, in plain floats (the single env's step)."""
        r, p = self.params.reach, self.params
        a = achieved_goal.tolist()
        return goal_reward_single(p.reward_weights, p.success_tolerance, [a[0] * r, a[1] * r, a[2] * r],
                                  self._goal_mm0, self._start_mm0)


class TaskBuffers:
    """Where N rows' sampled tasks come from: each row a buffer of :data:`TASK_BUFFER` tasks drawn from its own RNG,
    handed out in order and refilled when used up or dropped (a seeded reset drops it: a seed fixes the tasks
    from there on). A row's tasks are those of :func:`~sph4_env.tasks.sample_task_batch` on its RNG, 64 at a time;
    the buffers due in the same call are planned together (:func:`~sph4_env.tasks.sample_task_batches`).

    The RNGs are the env's, passed to :meth:`next` (a single env's ``np_random`` can be replaced by its user).
    The rows are kept stacked ((N, 64, ·) arrays) so that a reset of many rows gathers its tasks in one indexing:
    ~110 kB a row.

    Args:
        num_envs: N. spec, distribution: the arm and the :class:`~sph4_env.tasks.TaskDistribution`.
    """

    def __init__(self, num_envs: int, *, spec, distribution):
        self.spec, self.distribution = spec, distribution
        n = self.num_envs = int(num_envs)
        self._batches: list[TaskBatch | None] = [None] * n
        self._pos = np.full(n, TASK_BUFFER, dtype=np.int64)  # TASK_BUFFER: "refill first"
        self._rows = {"q_initial": np.zeros((n, TASK_BUFFER, N_JOINTS)), "start": np.zeros((n, TASK_BUFFER, 3)),
                      "end": np.zeros((n, TASK_BUFFER, 3))}

    def drop(self, k: int) -> None:
        """Row ``k`` samples a fresh buffer at its next task (its RNG was reseeded)."""
        self._batches[k] = None
        self._pos[k] = TASK_BUFFER

    def next(self, idx: np.ndarray, rng_of: Callable[[int], np.random.Generator]):
        """The next task of each row of ``idx`` (k,): ``(q_initial (k, 4), start (k, 3), end (k, 3), refs)``, ``refs``
        one ``(TaskBatch, index)`` per row (:meth:`task_of` builds the :class:`~sph4_env.tasks.Task`). A row whose
        buffer is used up or dropped refills it from ``rng_of(row)`` first."""
        stale = [k for k in idx.tolist() if self._pos[k] >= TASK_BUFFER]
        if stale:
            batches = sample_task_batches([rng_of(k) for k in stale], TASK_BUFFER, spec=self.spec,
                                          distribution=self.distribution)
            for k, batch in zip(stale, batches):
                self._fill(k, batch)
                self._pos[k] = 0
        pos = self._pos[idx]
        self._pos[idx] += 1
        refs = [(self._batches[k], j) for k, j in zip(idx.tolist(), pos.tolist())]
        rows = self._rows
        return rows["q_initial"][idx, pos], rows["start"][idx, pos], rows["end"][idx, pos], refs

    @staticmethod
    def task_of(ref) -> Task:
        """The :class:`~sph4_env.tasks.Task` of a ref of :meth:`next` (or a Task itself), built on demand."""
        return ref if isinstance(ref, Task) else ref[0].task(ref[1])

    def _fill(self, k: int, batch: TaskBatch) -> None:
        if len(batch) != TASK_BUFFER:  # sample_task_batches returns exactly the count asked for
            raise RuntimeError(f"a task buffer of {len(batch)} tasks, expected {TASK_BUFFER}")
        self._batches[k] = batch
        for name, rows in self._rows.items():
            rows[k] = getattr(batch, name)

    def get_state(self) -> tuple[list, np.ndarray]:
        """The buffers and positions (picklable; the batches are shared, not copied: they are never written)."""
        return list(self._batches), self._pos.copy()

    def set_state(self, state) -> None:
        batches, pos = state
        for k, batch in enumerate(batches):
            if batch is None:
                self.drop(k)
            else:
                self._fill(k, batch)
        self._pos = np.array(pos, dtype=np.int64)

