"""Where a vector env's random draws come from: the tasks, the plants of a pool and the encoders' noise.

The native vector env has one stream of its own, :class:`PerEnvStream`, the one that makes it a drop-in for
``SyncVectorEnv``: each sub-env its own RNG and task buffer, sub-env ``k`` of ``reset(seed=s)`` seeded ``s + k``, so
it draws what a single env seeded ``s + k`` draws. A library that needs another stream gives the env a
:class:`TaskStream` of its own (``task_stream=``, a callable ``(num_envs, spec=, distribution=)`` that builds it).
:class:`SharedStream` is the one the training library passes: one RNG for the whole batch and one buffer of
:data:`SHARED_BUFFER` tasks handed out in sub-env order, the stream the models under ``models/`` were trained on
(they are reproduced bit for bit from it); a first reset of N sub-envs costs one planning call instead of N buffers
(~20 ms at any N, against ~5 s at N = 4096). The SB3 adapter, the imitation env and the adaptation job pass it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from gymnasium.utils import seeding

from .arm import ArmSpec
from .line_task import LineTask, TaskBuffers
from .tasks import TaskBatch, TaskDistribution, sample_task_batch

__all__ = ["SHARED_BUFFER", "PerEnvStream", "SharedStream", "TaskStream"]


@runtime_checkable
class TaskStream(Protocol):
    """What a vector env asks of its stream (N sub-envs; ``idx`` arrays of sub-env indices)."""

    #: A name saved with the env's state (a state is set only on an env with a stream of the same kind).
    kind: str

    @property
    def np_random(self):
        """The env's ``np_random``: the RNG(s) the draws come from."""

    @property
    def np_random_seed(self):
        """The seed(s) of :attr:`np_random` (-1 where unknown)."""

    def seed(self, seed, mask: np.ndarray, pinned: bool) -> None:
        """Apply ``reset(seed=...)`` to the sub-envs of ``mask`` (bool (N,)) before their tasks are drawn
        (``pinned``: their tasks are given, not drawn); a ``TypeError`` / ``ValueError`` naming a seed it cannot
        take, before anything changes."""

    def next(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
        """The next sampled task of each sub-env of ``idx`` (k,): ``q_initial`` (k, 4), ``start`` and ``end``
        (k, 3) mm, and one task ref per sub-env (:meth:`~sph4_env.line_task.TaskBuffers.task_of`)."""

    def plant_choices(self, idx: np.ndarray, count: int) -> np.ndarray:
        """Which of a pool's ``count`` plants each sub-env of ``idx`` runs in its new episode, (k,) ints."""

    def noise_rng(self, rows: np.ndarray, noisy: np.ndarray):
        """The RNG the encoders read the sub-envs ``rows`` with (``noisy``: bool, which have noise)."""

    def get_state(self) -> dict: ...

    def set_state(self, state: dict) -> None: ...


class PerEnvStream:
    """Each sub-env its own RNG and task buffer, as ``SyncVectorEnv``'s single envs have them.

    ``reset(seed=s)`` seeds sub-env ``k`` with ``s + k`` (``seed=[s0, s1, ...]``: one each, ``None`` keeping that
    sub-env's RNG), and sub-env ``k`` then draws, episode after episode, the tasks and encoder noise of
    ``gymnasium.make("Sph4StraightPath-v0", ...)`` reset with that seed: its buffer of
    :data:`~sph4_env.line_task.TASK_BUFFER` (64) tasks at its first reset and every 64 episodes (~110 kB a sub-env,
    470 MB at N = 4096), the buffers due in the same call planned together: a first reset of 64 / 256 / 4096
    sub-envs takes ~0.1 / 0.25 / 5 s, a sub-env's refill ~2.6 ms when it falls alone. With a plant pool
    (``plant_distribution``) each sub-env draws its plant from its own RNG after its task; a single env draws a
    fresh plant instead of one of a pool, so those episodes are not a single env's.

    An RNG is created unseeded on first use if no seed came before, as a single env's ``np_random``.
    """

    kind = "per_env"

    def __init__(self, num_envs: int, *, spec: ArmSpec, distribution: TaskDistribution):
        self.num_envs = n = int(num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._seeds: list[int | None] = [None] * n
        self.buffers = TaskBuffers(n, spec=spec, distribution=distribution)

    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:
        """The N sub-envs' RNGs (a tuple, as ``SyncVectorEnv.np_random``)."""
        return tuple(self.rng(k) for k in range(self.num_envs))

    @np_random.setter
    def np_random(self, value) -> None:
        rngs = list(value) if isinstance(value, Sequence) else []
        if len(rngs) != self.num_envs or not all(isinstance(r, np.random.Generator) for r in rngs):
            raise ValueError(f"np_random takes {self.num_envs} Generators, one per sub-env")
        self._rngs, self._seeds = rngs, [-1] * self.num_envs  # -1: seed unknown, as Gymnasium says

    @property
    def np_random_seed(self) -> tuple[int, ...]:
        """One seed per sub-env (-1 where unknown)."""
        for k in range(self.num_envs):
            self.rng(k)
        return tuple(self._seeds)

    def rng(self, k: int) -> np.random.Generator:
        """Sub-env ``k``'s RNG, created unseeded on first use."""
        if self._rngs[k] is None:
            self._rngs[k], self._seeds[k] = seeding.np_random()
        return self._rngs[k]

    def seed(self, seed, mask: np.ndarray, pinned: bool) -> None:
        seeds = self._parse(seed)
        for k in np.flatnonzero(mask):
            if seeds[k] is not None:
                self._rngs[k], self._seeds[k] = seeding.np_random(seeds[k])
                if not pinned:  # the single env drops its buffer when a seeded reset samples its task
                    self.buffers.drop(k)

    def _parse(self, seed) -> list[int | None]:
        """``reset``'s ``seed`` as N seeds: ``s + k`` for an int, a list as given."""
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + k for k in range(n)]
        if isinstance(seed, (str, bytes, Mapping)) or not isinstance(seed, (Sequence, np.ndarray)):
            raise TypeError(f"seed = {seed!r} must be an int (sub-env k gets seed + k), a list of {n} ints or None "
                            "entries, or None")
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"seed is a list of length {len(seeds)} for num_envs = {n}: give one seed (or None) per "
                             "sub-env")
        for k, s in enumerate(seeds):
            if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer))):
                raise TypeError(f"seed[{k}] = {s!r} must be an int or None")
        return [None if s is None else int(s) for s in seeds]

    def next(self, idx: np.ndarray):
        return self.buffers.next(idx, self.rng)

    def plant_choices(self, idx: np.ndarray, count: int) -> np.ndarray:
        return np.array([self.rng(k).integers(count) for k in idx.tolist()], dtype=np.int64)

    def noise_rng(self, rows: np.ndarray, noisy: np.ndarray):
        return LineTask.row_normals([self.rng(k) if on else None for k, on in zip(rows.tolist(), noisy.tolist())])

    def get_state(self) -> dict:
        return {"buffers": self.buffers.get_state(), "seeds": list(self._seeds),
                "rngs": [None if r is None else r.bit_generator.state for r in self._rngs]}

    def set_state(self, state: dict) -> None:
        self.buffers.set_state(state["buffers"])
        self._rngs = [None if r is None else np.random.Generator(np.random.PCG64()) for r in state["rngs"]]
        for rng, saved in zip(self._rngs, state["rngs"]):
            if rng is not None:
                rng.bit_generator.state = saved
        self._seeds = list(state["seeds"])


#: Tasks sampled (and planned) at once for the coming resets of all sub-envs (more when one reset needs more).
SHARED_BUFFER = 1024


class SharedStream:
    """One RNG and one task buffer for N sub-envs: the training library's stream (a :class:`TaskStream`).

    ``reset(seed=s)`` takes one int (or ``None``); the tasks are handed out in sub-env order from a buffer of
    :data:`SHARED_BUFFER` drawn at once, a pool's plants and the encoders' noise from the same RNG.
    """

    kind = "shared"

    def __init__(self, num_envs: int, *, spec, distribution):
        self.num_envs = int(num_envs)
        self.spec, self.distribution = spec, distribution
        self._rng: np.random.Generator | None = None
        self._seed: int | None = None
        self._buffer: TaskBatch | None = None
        self._pos = 0

    @property
    def np_random(self) -> np.random.Generator:
        """The one RNG (created unseeded on first use)."""
        if self._rng is None:
            self._rng, self._seed = seeding.np_random()
        return self._rng

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        if not isinstance(value, np.random.Generator):
            raise TypeError(f"np_random takes one Generator (one RNG for all sub-envs), got {type(value)}")
        self._rng, self._seed = value, -1

    @property
    def np_random_seed(self) -> int:
        self.np_random  # noqa: B018 - creates it, as Gymnasium's np_random_seed does
        return self._seed

    def seed(self, seed, mask: np.ndarray, pinned: bool) -> None:
        if seed is None:
            return
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            if isinstance(seed, (Sequence, np.ndarray)) and not isinstance(seed, (str, bytes)):
                raise ValueError(  # noqa: TRY004 - a list is a value this stream refuses (the default takes one)
                    f"this env has one RNG for all sub-envs (the training stream): seed must be one int or None, got "
                    f"a list of {len(seed)}")
            raise TypeError(f"seed = {seed!r} must be an int or None")
        self._rng, self._seed = seeding.np_random(int(seed))
        self._buffer = None  # a seed fixes the tasks from here on

    def next(self, idx: np.ndarray):
        count = len(idx)
        buffer = self._buffer
        if buffer is None or self._pos + count > len(buffer):
            buffer = self._buffer = sample_task_batch(self.np_random, max(count, SHARED_BUFFER), spec=self.spec,
                                                      distribution=self.distribution)
            self._pos = 0
        first = self._pos
        self._pos += count
        take = slice(first, first + count)
        refs = [(buffer, first + j) for j in range(count)]
        return buffer.q_initial[take], buffer.start[take], buffer.end[take], refs

    def plant_choices(self, idx: np.ndarray, count: int) -> np.ndarray:
        return self.np_random.integers(count, size=len(idx))

    def noise_rng(self, rows: np.ndarray, noisy: np.ndarray) -> np.random.Generator:
        return self.np_random

    def get_state(self) -> dict:
        return {"buffer": (self._buffer, self._pos), "rng": self.np_random.bit_generator.state, "seed": self._seed}

    def set_state(self, state: dict) -> None:
        self._buffer, self._pos = state["buffer"]
        self.np_random.bit_generator.state = state["rng"]
        self._seed = state["seed"]
