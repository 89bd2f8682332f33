"""A native batched ``Sph4StraightPath-v0`` (both backends), a drop-in for Gymnasium's ``SyncVectorEnv`` of it.

``gymnasium.make_vec("Sph4StraightPath-v0", num_envs=N)`` builds :class:`Sph4StraightPathVectorEnv`:
N arms stepped together with numpy (one FK, one line projection, one catalogue distance per step for the
whole batch), in the style of Gymnasium's ``CartPoleVectorEnv``. With ``backend="mujoco"`` the joints come
from N MuJoCo simulations stepped in one ``mujoco.batch.Batch`` call (``backends.mujoco.MujocoBatch``, on
all CPUs) instead of the exact integration; everything after the joints is shared. Its dynamics,
observation and reward are the single env's (:class:`~sph4_env.env.Sph4StraightPathEnv`) term for term.

It returns what ``gymnasium.make_vec(..., vectorization_mode="sync")`` returns for the same seed and actions
(``tests/test_vector_parity.py``): sub-env ``k`` of ``reset(seed=s)`` draws the tasks of a single env reset with
seed ``s + k`` (``task_seeding="per_env"``, the default); infos are Gymnasium's vector infos (a dict of arrays,
each key with its ``_key`` mask); it truncates itself at ``max_episode_steps`` and resets finished sub-envs on the
next step (``AutoresetMode.NEXT_STEP``, the Gymnasium default) or in the same step (``SAME_STEP``: the last
observation and info in ``info["final_obs"]`` / ``info["final_info"]``, as ``SyncVectorEnv`` gives them).

stable-baselines3 refuses a Gymnasium ``VectorEnv``: :class:`agents.training.sb3.SB3VecEnv` adapts this one to its
``VecEnv`` (``terminal_observation``, ``TimeLimit.truncated`` and ``is_success`` in the per-env infos).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from .arm import N_JOINTS, ArmSpec
from .backends import make_batch
from .env import OBSERVATION_MODES
from .env import TASK_BUFFER as SINGLE_TASK_BUFFER
from .kinematics import forward, forward_rows
from .params import (
    GOAL,
    EnvParams,
    EnvParamsView,
    action_space,
    goal_space,
    observation_space,
    observe_batch,
    step_info,
)
from .planner import BatchPlan, plan_batch
from .reachability import trackable
from .reward import REWARD_TERMS, goal_reward, reward_terms_batch, segment_state_batch, total_reward
from .sensor import Encoders
from .singular import catalogue
from .tasks import Task, TaskBatch, TaskDistribution, pinned_options, pinned_task, sample_task_batch

__all__ = ["TASK_SEEDINGS", "Sph4StraightPathVectorEnv", "make_vector_env", "sample_env_buffers"]

#: ``task_seeding="shared"``: tasks sampled (and planned) at once for the coming resets (more when one reset
#: needs more). ``"per_env"`` sub-envs keep the single env's buffer of ``sph4_env.env.TASK_BUFFER`` each instead.
TASK_BUFFER = 1024
#: The values of ``task_seeding``.
TASK_SEEDINGS = ("per_env", "shared")
_TERM_MASKS = tuple(f"_{t}" for t in REWARD_TERMS)  # info["reward_terms"]'s masks


def sample_env_buffers(rngs: Sequence[np.random.Generator], count: int, *, spec: ArmSpec,
                       distribution: TaskDistribution, max_rows: int = 16384) -> list[TaskBatch]:
    """``[sample_task_batch(rng, count, spec=spec, distribution=distribution) for rng in rngs]``, planned together.

    Each RNG draws exactly what :func:`~sph4_env.tasks.sample_task_batch` draws from it (its rounds of uniform
    pairs, sized by what it still needs) and gets the same tasks bit for bit, but each round's FK and plan run
    once for many RNGs (up to ``max_rows`` draws a call): a plan call costs ~1.5 ms whatever its size, more than
    half of a single env's 64-task batch, so the per-sub-env buffers of a first reset cost 2-3x less together.
    Every row of a batched FK and plan is computed on its own, so the batch it sits in does not change it
    (``tests/test_vector_parity.py`` checks the tasks and the RNG states against ``sample_task_batch``).

    Args:
        rngs: one Generator per buffer (advanced as ``sample_task_batch`` advances it).
        count: tasks per buffer. spec, distribution: as ``sample_task_batch``'s.
        max_rows: draws planned in one call at most (bounds the memory of a call, ~2 kB a draw).
    Returns:
        One :class:`~sph4_env.tasks.TaskBatch` of ``count`` tasks per RNG, in order.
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
            draws = max(need + need // 8 + 8, 16)  # sample_task_batch's round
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
                    found[k].append(BatchPlan(**{f.name: getattr(b, f.name)[idx] for f in fields(BatchPlan)}))
                    have[k] += len(idx)
        done = {k for k in group if have[k] >= count}
        active = [k for k in active if k not in done]
    return [TaskBatch(parts[0] if len(parts) == 1 else
                      BatchPlan(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                                   for f in fields(BatchPlan)})) for parts in found]


class _SubEnvNormals:
    """Stands in for a ``Generator`` in :meth:`Encoders.read` under ``task_seeding="per_env"``: column ``j`` of
    ``standard_normal((4, k))`` comes from ``rngs[j]``, the RNG of the sub-env read in that column, and only where
    it is not ``None`` (that sub-env's encoders are noisy), zeros elsewhere: the draws a single env makes (it reads
    its noise from its own ``np_random``, and only when its encoders have noise)."""

    def __init__(self, rngs: list[np.random.Generator | None]):
        self.rngs = rngs

    def standard_normal(self, shape: tuple[int, int]) -> np.ndarray:
        out = np.zeros(shape)
        for j, rng in enumerate(self.rngs):
            if rng is not None:
                out[:, j] = rng.standard_normal(shape[0])  # = a single env's standard_normal((4, 1))
        return out


class Sph4StraightPathVectorEnv(EnvParamsView, VectorEnv):
    """N independent straight-path tasks, stepped as arrays.

    Args:
        num_envs: N.
        max_episode_steps: truncation length (the vector env truncates itself; no TimeLimit wrapper).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``AutoresetMode.SAME_STEP``.
        observation_mode: ``"vector"`` (observations (N, 24) float32) or ``"goal"`` (a dict of ``observation``
            (N, 24), ``achieved_goal`` and ``desired_goal`` (N, 6) float32, the single env's ``Dict`` space batched
            as ``gymnasium.vector.utils.batch_space`` does; the reward is the goal env's ``compute_reward``).
        render_mode: must be ``None``: the native env does not render (``make_vec(..., vectorization_mode="sync")``
            renders, or render a single env).
        plant_variants: MuJoCo only, domain randomisation: a list of ``mujoco_options`` dicts (each merged over
            ``mujoco_options``); sub-env ``k`` simulates plant ``k mod len(plant_variants)``, e.g.
            ``[{}, {"servo_lag": 0.05}, {"plant_mass_scale": 1.5}]`` (``backends.mujoco.MujocoMixture``).
        task_seeding: where the sub-envs' random draws (tasks, encoder noise, plants) come from:

            * ``"per_env"`` (default): one RNG and one task buffer per sub-env, as ``SyncVectorEnv`` has them:
              ``reset(seed=s)`` seeds sub-env ``k`` with ``s + k`` (``reset(seed=[s0, s1, ...])``: one each, ``None``
              keeping that sub-env's RNG), and sub-env ``k`` then draws, episode after episode, the tasks (and
              encoder noise) of ``gymnasium.make("Sph4StraightPath-v0", ...)`` reset with that seed. Each sub-env
              samples the single env's buffer of ``sph4_env.env.TASK_BUFFER`` (64) tasks at its first reset and
              every 64 episodes (the draws of a batch are part of the stream, so its size is too) and holds it
              (~110 kB a sub-env, 470 MB at N = 4096); buffers due in the same call are planned together
              (:func:`sample_env_buffers`): a first reset of 64 / 256 / 4096 sub-envs takes ~0.1 / 0.25 / 5 s
              (``"shared"``: ~20 ms), and a sub-env's refill ~2.6 ms when it falls alone.
            * ``"shared"``: the historical stream: one RNG for all sub-envs and one buffer of :data:`TASK_BUFFER`
              tasks, handed out in sub-env order; ``reset`` takes one int seed. It exists because the training
              library (``agents.training.sb3.SB3VecEnv``, ``agents.training.envs.make_imitation_env``,
              ``agents.training.adaptation``) seeds this env and the shipped models under ``models/`` are reproduced bit for
              bit from those streams; they pass it.
            * ``None``: ``"per_env"``, or ``"shared"`` with ``plant_distribution``: its plants come from a pool
              drawn once, where a single env draws a fresh plant at every reset, so no sub-env can follow a single
              env's stream (``"per_env"`` with ``plant_distribution`` is a ``ValueError``).
        **env_params: the single env's keywords (``backend``, ``arm``, ``reward_weights``, ``control_period``,
            ``joint_speeds``, ``success_tolerance``, ``task_distribution``, ``mujoco_options``,
            ``plant_distribution``): the fields of :class:`~sph4_env.params.EnvParams`, which validates them (an
            unknown one is a ``TypeError``).

    MuJoCo backend: the physics is bit-identical to N single MuJoCo envs given the same actions; the tip
    is the closed-form FK of the simulated joints (equal to the tip site within 1e-12 mm, tested in
    test_mujoco_backend.py), so observations and rewards agree with the single env's to round-off.

    ``reset(options={"q_initial": Q, "q_goal": Q})`` pins tasks: ``Q`` of shape (4,) (the same task for
    every sub-env) or (N, 4), paper units. ``options={"reset_mask": m}`` (a bool array (N,), as
    ``SyncVectorEnv`` takes it) resets only the sub-envs of ``m``.

    Infos (``reset`` and ``step``) are ``SyncVectorEnv``'s: the single env's keys, each an array over the sub-envs
    ((N,) or (N, 3) mm for ``ee_position_mm``) with its ``_key`` mask, ``reward_terms`` a dict of such arrays with
    its own masks. The one difference: ``line_start`` is an (N, 3) float array (mm), where ``SyncVectorEnv`` gives an
    object array of the single envs' tuples. In ``SAME_STEP`` a finished sub-env's row of the observation and of
    the info is its new episode's (its reset), and ``info["final_obs"]`` (an object array: the last observation of
    each finished sub-env, ``None`` elsewhere), ``info["final_info"]`` (its last step's info, zeros elsewhere) and
    their masks ``_final_obs`` / ``_final_info`` hold the finished episode's end.
    """

    metadata: ClassVar[dict] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int = 200,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, observation_mode: str = "vector",
                 render_mode: str | None = None, plant_variants: Sequence[Mapping] | None = None,
                 task_seeding: str | None = None, **env_params):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r} must be an integer >= 1")
        if observation_mode not in OBSERVATION_MODES:
            raise ValueError(f"observation_mode = {observation_mode!r} is not one of {list(OBSERVATION_MODES)}")
        if render_mode is not None:
            raise ValueError(f"the native vector env does not render (render_mode = {render_mode!r}): use "
                             'gymnasium.make_vec(..., vectorization_mode="sync"), or render a single env')
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)) \
                or max_episode_steps < 1:
            raise ValueError(f"max_episode_steps = {max_episode_steps!r} must be an integer >= 1")
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode = {autoreset_mode!r} must be NEXT_STEP or SAME_STEP")
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        #: The validated parameters, the same object type the single env reads.
        self.params = EnvParams.from_kwargs(**env_params)
        pooled = self.params.plant_distribution is not None
        if task_seeding is None:
            task_seeding = "shared" if pooled else "per_env"
        if task_seeding not in TASK_SEEDINGS:
            raise ValueError(f"task_seeding = {task_seeding!r} is not one of {list(TASK_SEEDINGS)} or None")
        if task_seeding == "per_env" and pooled:
            raise ValueError("task_seeding='per_env' reproduces single envs, which draw a fresh plant at every reset; "
                             "with plant_distribution the native vector env takes its plants from a pool drawn once, "
                             "so pass task_seeding='shared' (or None)")
        #: ``"per_env"`` or ``"shared"`` (see the class docstring).
        self.task_seeding = task_seeding
        #: ``"vector"`` or ``"goal"``.
        self.observation_mode = observation_mode
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.catalogue = catalogue(self.params.arm)
        self.single_action_space = action_space()
        if observation_mode == "vector":
            self.single_observation_space = observation_space()
        else:  # built as the single env builds it, so that the spaces compare equal
            self.single_observation_space = spaces.Dict({"observation": observation_space(),
                                                         "achieved_goal": goal_space(), "desired_goal": goal_space()})
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        if plant_variants is not None and (isinstance(plant_variants, Mapping) or not plant_variants
                                           or not all(isinstance(v, Mapping) for v in plant_variants)):
            raise ValueError(f"plant_variants = {plant_variants!r} must be a non-empty list of mujoco_options mappings")
        if plant_variants is not None and len(plant_variants) > self.num_envs:
            raise ValueError(f"plant_variants has {len(plant_variants)} plants for num_envs = {self.num_envs}: "
                             "needs at most one per sub-env")
        #: The batch backend (:func:`sph4_env.backends.make_batch`): N integrators, or N MuJoCo simulations
        #: (over several plants with ``plant_variants``).
        self.simulation = make_batch(self.params, self.num_envs, plant_variants)

        n = self.num_envs
        # State as structure of arrays, (joint or coordinate, N): every operation runs on contiguous rows.
        self._q = np.zeros((N_JOINTS, n))
        self._start = np.zeros((3, n))
        self._line_start = np.zeros((n, 3))
        self._end = np.zeros((3, n))
        self._dir = np.zeros((3, n))
        self._length = np.ones(n)
        self._progress = np.zeros(n)
        self._prev_action = np.zeros((N_JOINTS, n))
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._task_refs: list = [None] * n  # per sub-env: a Task, or (TaskBatch, index) built on demand
        # task_seeding="shared": tasks sampled ahead for the coming resets, from the one RNG (VectorEnv's).
        self._task_buffer: TaskBatch | None = None
        self._buffer_pos = 0
        # task_seeding="per_env": each sub-env's RNG (None until seeded or first used: then unseeded, as a single
        # env's), and its buffer, as a single env keeps them. Its rows are also stacked in (N, 64, ·) arrays so
        # that a reset of many sub-envs gathers its tasks in one indexing; a position of SINGLE_TASK_BUFFER means
        # "refill first" (no buffer yet, or it was dropped by a seed).
        self._env_rngs: list[np.random.Generator | None] = [None] * n
        self._env_seeds: list[int | None] = [None] * n
        self._env_buffers: list[TaskBatch | None] = [None] * n
        self._env_pos = np.full(n, SINGLE_TASK_BUFFER, dtype=np.int64)
        self._env_rows: dict[str, np.ndarray] = {}
        if task_seeding == "per_env":
            self._env_rows = {"q_initial": np.zeros((n, SINGLE_TASK_BUFFER, N_JOINTS)),
                              "start": np.zeros((n, SINGLE_TASK_BUFFER, 3)), "end": np.zeros((n, SINGLE_TASK_BUFFER, 3))}
        self._reset_done = False  # no task before the first reset: step() refuses until then
        #: The sub-envs' encoders (None where every one is exact): the observation and ``joints`` show their reading.
        self._encoders = None
        if hasattr(self.simulation, "encoders"):
            encoders = Encoders(self.arm, *self.simulation.encoders())
            if encoders.active or (pooled and any(b.encoder_noise.any() or b.observation_delay
                                                  for b in self.simulation.backends)):
                self._encoders = encoders

    # ================================================================== RNG
    @property
    def np_random(self) -> np.random.Generator | tuple[np.random.Generator, ...]:
        """``"shared"``: the one ``Generator`` (``VectorEnv``'s); ``"per_env"``: the N sub-envs' (a tuple, as
        ``SyncVectorEnv.np_random``), each created unseeded on first use if no seed came before."""
        if self.task_seeding == "shared":
            return VectorEnv.np_random.fget(self)
        return tuple(self._env_rng(k) for k in range(self.num_envs))

    @np_random.setter
    def np_random(self, value) -> None:
        if self.task_seeding == "shared":
            VectorEnv.np_random.fset(self, value)
            return
        rngs = list(value) if isinstance(value, Sequence) else []
        if len(rngs) != self.num_envs or not all(isinstance(r, np.random.Generator) for r in rngs):
            raise ValueError(f"task_seeding='per_env': np_random takes {self.num_envs} Generators, one per sub-env")
        self._env_rngs, self._env_seeds = rngs, [-1] * self.num_envs  # -1: seed unknown, as Gymnasium says

    @property
    def np_random_seed(self) -> int | tuple[int, ...]:
        """The seed of :attr:`np_random` (``"per_env"``: a tuple, one per sub-env; -1 where unknown)."""
        if self.task_seeding == "shared":
            return VectorEnv.np_random_seed.fget(self)
        for k in range(self.num_envs):
            self._env_rng(k)
        return tuple(self._env_seeds)

    def _env_rng(self, k: int) -> np.random.Generator:
        """Sub-env ``k``'s RNG (``"per_env"``), created unseeded on first use, as a single env's ``np_random``."""
        if self._env_rngs[k] is None:
            self._env_rngs[k], self._env_seeds[k] = seeding.np_random()
        return self._env_rngs[k]

    def _seeds(self, seed) -> list[int | None] | int | None:
        """``reset``'s ``seed`` as N seeds (``"per_env"``: ``s + k`` for an int, a list as given) or one
        (``"shared"``); ``TypeError`` for another type, ``ValueError`` for a list of the wrong length or under
        ``"shared"``, each naming it."""
        n = self.num_envs
        if seed is None:
            return None if self.task_seeding == "shared" else [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return int(seed) if self.task_seeding == "shared" else [int(seed) + k for k in range(n)]
        if isinstance(seed, (str, bytes, Mapping)) or not isinstance(seed, (Sequence, np.ndarray)):
            raise TypeError(f"seed = {seed!r} must be an int (sub-env k gets seed + k), a list of {n} ints or None "
                             "entries, or None")
        seeds = list(seed)
        if self.task_seeding == "shared":
            raise ValueError(f"task_seeding='shared' has one RNG for all sub-envs: seed must be one int or None, "
                             f"got a list of {len(seeds)}")
        if len(seeds) != n:
            raise ValueError(f"seed is a list of length {len(seeds)} for num_envs = {n}: give one seed (or None) per "
                             "sub-env")
        for k, s in enumerate(seeds):
            if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer))):
                raise TypeError(f"seed[{k}] = {s!r} must be an int or None")
        return [None if s is None else int(s) for s in seeds]

    # ================================================================== API
    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        """Start new episodes in every sub-env (or those of ``options["reset_mask"]``).

        Args:
            seed: ``None`` (continue the RNG streams; unseeded before any seed), an int ``s`` (``"per_env"``: sub-env
                ``k`` gets ``s + k``, as ``SyncVectorEnv``; ``"shared"``: the one RNG gets ``s``) or, ``"per_env"``
                only, a list of N ints or ``None`` entries.
            options: ``q_initial`` and ``q_goal`` (paper units, (4,) or (N, 4)) pin the tasks; ``reset_mask`` (bool
                (N,)) resets only those sub-envs (the others keep their episode, their row of the observation and
                their seed; their info rows are zeros with a ``False`` mask).
        Returns:
            ``(obs, info)``: observations (N, 24) float32 (goal mode: a dict of arrays) and the vector info.
        """
        options = dict(options or {})
        mask = self._reset_mask(options.pop("reset_mask", None))
        seeds = self._seeds(seed)
        pinned = pinned_options(options)
        tasks = None
        if pinned is not None:  # planned before any RNG is touched: a task that cannot be planned changes nothing
            q_i, q_g = (self._pinned_rows(name, value) for name, value in zip(("q_initial", "q_goal"), pinned))
            tasks = {k: pinned_task(q_i[k], q_g[k], spec=self.arm, n_div=self.task_distribution.n_div)
                     for k in np.flatnonzero(mask)}
        if self.task_seeding == "shared":
            if seeds is not None:
                self._np_random, self._np_random_seed = seeding.np_random(seeds)
                self._task_buffer = None  # a seed fixes the tasks from here on
        else:
            for k in np.flatnonzero(mask):
                if seeds[k] is not None:
                    self._env_rngs[k], self._env_seeds[k] = seeding.np_random(seeds[k])
                    if pinned is None:  # the single env drops its buffer when a seeded reset samples its task
                        self._drop_buffer(k)
        self._install(mask, tasks)
        self._autoreset[mask] = False
        self._reset_done = True
        sing = self.singular_distance()
        dev, _, _ = self._measure()
        everyone = bool(mask.all())
        obs = self._observe(sing, None if everyone else np.flatnonzero(mask))
        info = self._info(dev, sing, {t: np.zeros(self.num_envs) for t in REWARD_TERMS},
                          np.zeros(self.num_envs, dtype=bool))
        if not everyone:
            info = self._masked(info, mask)
        self._add_plants(info, mask)
        return obs, info

    def step(self, actions):
        """Step every sub-env (NEXT_STEP: those that finished last step reset instead, reward 0).

        Args:
            actions: (N, 4) in [-1, 1] (clipped), fractions of the joint speeds.
        Returns:
            ``(obs, reward (N,) float64, terminated (N,) bool, truncated (N,) bool, info)``, as ``SyncVectorEnv``.
        """
        if not self._reset_done:
            raise gym.error.ResetNeeded("call reset() before step()")
        raw = np.asarray(actions)
        if raw.dtype.kind not in "biuf":  # a complex value would lose its imaginary part to the cast in silence
            raise TypeError(f"actions have dtype {raw.dtype}: an action is {N_JOINTS} real joint-velocity fractions in "
                            "[-1, 1] per sub-env; state unchanged")
        actions = raw.astype(np.float64, copy=False)
        if actions.shape != (self.num_envs, N_JOINTS):
            raise ValueError(f"actions must have shape ({self.num_envs}, {N_JOINTS}), got {actions.shape}")
        if not np.isfinite(actions).all():
            bad = np.argwhere(~np.isfinite(actions))[0]
            raise ValueError(f"actions[{bad[0]}, {bad[1]}] = {float(actions[tuple(bad)])!r} is not finite "
                             "(allowed range [-1, 1]); state unchanged")
        a = np.clip(actions.T, -1.0, 1.0)  # (4, N); clipped as Gymnasium's Box actions
        stepping = ~self._autoreset  # NEXT_STEP: sub-envs that finished last step reset instead
        everyone = bool(stepping.all())  # the common case: skip the masking
        self.simulation.step(a, None if everyone else np.flatnonzero(stepping))
        q = self.simulation.joints(out=self._q)
        sing = self.singular_distance()
        dev, prog, goal_dist = self._measure()
        success = goal_dist <= self.params.success_tolerance
        p = self.params
        terms = reward_terms_batch(p.reward_weights, p.arm, q, a, dev, sing, prog - self._progress, success)
        reward = total_reward(terms)
        if everyone:
            self._progress, self._prev_action = prog, a
        else:
            self._progress = np.where(stepping, prog, self._progress)
            self._prev_action = np.where(stepping, a, self._prev_action)
        self._steps += stepping
        terminated = success & stepping
        # Gymnasium's TimeLimit: truncated at the last allowed step whether or not the episode also terminated there
        truncated = (self._steps >= self.max_episode_steps) & stepping
        if not everyone:
            reward = np.where(stepping, reward, 0.0)
            for t in REWARD_TERMS:
                terms[t] = np.where(stepping, terms[t], 0.0)

        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            if not everyone:
                self._install(~stepping, None)
                sing = self.singular_distance()
                dev, _, _ = self._measure()
            obs = self._observe(sing)
            if self.observation_mode == "goal":
                reward = np.where(stepping, self._goal_reward(obs), 0.0)
            info = self._info(dev, sing, terms, success & stepping)
            if not everyone:
                self._add_plants(info, ~stepping)
            self._autoreset = terminated | truncated
        else:  # SAME_STEP: finished sub-envs report their end in final_obs / final_info and restart now
            obs = self._observe(sing)
            if self.observation_mode == "goal":
                reward = self._goal_reward(obs)
            info = self._info(dev, sing, terms, success)
            done = terminated | truncated
            if done.any():
                rows = np.flatnonzero(done)
                final_obs = np.full(self.num_envs, None, dtype=object)  # SyncVectorEnv's: None where not done
                for k in rows:
                    final_obs[k] = self._obs_row(obs, k)
                final_info = self._masked(info, done)
                self._install(done, None)
                sing = self.singular_distance()
                dev, _, _ = self._measure()
                restarted = self._observe(sing, rows)
                obs = self._merge_rows(obs, restarted, done)
                info = self._info(dev, sing, {t: np.where(done, 0.0, terms[t]) for t in REWARD_TERMS},
                                  success & ~done)  # a finished sub-env's row is its reset's info
                self._add_plants(info, done)
                info["final_obs"], info["_final_obs"] = final_obs, done.copy()
                info["final_info"], info["_final_info"] = final_info, done.copy()
        return obs, reward, terminated, truncated, info

    # ================================================================== state
    #: Arrays that make the env's state between steps (the line caches are recomputed by every step).
    _STATE_ARRAYS = ("_q", "_start", "_end", "_dir", "_length", "_progress", "_prev_action", "_steps", "_autoreset")

    def get_state(self) -> dict:
        """Everything the next steps depend on, as copies (picklable): arrays, tasks, RNG, simulation state.

        :meth:`set_state` on an env made with the same arguments continues bit for bit (what a resumed
        training run needs).
        """
        state = {name: getattr(self, name).copy() for name in self._STATE_ARRAYS}
        state["task_refs"] = list(self._task_refs)
        state["task_seeding"] = self.task_seeding
        if self.task_seeding == "shared":
            state["task_buffer"] = (self._task_buffer, self._buffer_pos)
            state["rng"] = self.np_random.bit_generator.state
        else:
            state["env_buffers"] = (list(self._env_buffers), self._env_pos.copy())
            state["env_rngs"] = [None if r is None else r.bit_generator.state for r in self._env_rngs]
            state["env_seeds"] = list(self._env_seeds)
        state["backend"] = self.backend
        state["simulation"] = self.simulation.get_state()
        state["encoders"] = None if self._encoders is None else self._encoders.get_state()
        return state

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state` (``ValueError`` if it is another backend's, another size's or another
        ``task_seeding``'s; a state saved before ``task_seeding`` existed is ``"shared"``'s)."""
        if state.get("backend") != self.backend or state["_q"].shape != self._q.shape:
            raise ValueError(f"state of a {state.get('backend')} vector env with {state['_q'].shape[1]} sub-envs "
                             f"cannot be set on this {self.backend} one with {self.num_envs}")
        seeding_of_state = state.get("task_seeding", "shared")
        if seeding_of_state != self.task_seeding:
            raise ValueError(f"state of a task_seeding={seeding_of_state!r} vector env cannot be set on this "
                             f"task_seeding={self.task_seeding!r} one")
        for name in self._STATE_ARRAYS:
            setattr(self, name, state[name].copy())
        self._line_start = np.ascontiguousarray(self._start.T)
        self._task_refs = list(state["task_refs"])
        if self.task_seeding == "shared":
            self._task_buffer, self._buffer_pos = state["task_buffer"]
            self.np_random.bit_generator.state = state["rng"]
        else:
            buffers, pos = state["env_buffers"]
            for k, batch in enumerate(buffers):
                if batch is None:
                    self._drop_buffer(k)
                else:
                    self._fill_rows(k, batch)
            self._env_pos = pos.copy()
            self._env_rngs = [None if r is None else np.random.Generator(np.random.PCG64()) for r in state["env_rngs"]]
            for rng, saved in zip(self._env_rngs, state["env_rngs"]):
                if rng is not None:
                    rng.bit_generator.state = saved
            self._env_seeds = list(state["env_seeds"])
        self.simulation.set_state(state["simulation"])
        if self._encoders is not None:
            self._encoders.set_state(state["encoders"])
        self._reset_done = True

    @property
    def joints(self) -> np.ndarray:
        """Joints of every sub-env, (N, 4) internal units (a copy), as the encoders read them (the single env's
        :attr:`~sph4_env.env.Sph4StraightPathEnv.joints`)."""
        return self._read().T.copy()

    @property
    def settled_joints(self) -> np.ndarray:
        """Where every sub-env's joints come to rest if the commands stop now, (N, 4) internal units: MuJoCo's servo
        targets less the design's gravity sag at the joints read (``MujocoBatch.settled_joints``), the joints on the
        analytic backend."""
        return self.simulation.settled_joints(self._read()).T.copy()

    @property
    def plants(self) -> list[dict]:
        """Each sub-env's plant in its current episode: N dicts of plant fields (``mujoco_options`` keys), drawn
        from ``plant_distribution``'s pool; ``{}`` for the plant of ``mujoco_options`` (no distribution)."""
        pool = getattr(self.simulation, "plants", None)
        return pool if pool is not None else [{} for _ in range(self.num_envs)]

    @property
    def plant_settled_joints(self) -> np.ndarray:
        """:attr:`settled_joints` with each sub-env's plant's own sag: an oracle's knowledge, (N, 4)."""
        return self.simulation.plant_settled_joints(self._read()).T.copy()

    @property
    def commanded_joints(self) -> np.ndarray:
        """Where the actions so far have commanded every sub-env's joints, (N, 4): MuJoCo's servo targets, the joints
        on the analytic backend (the single env's :attr:`~sph4_env.env.Sph4StraightPathEnv.commanded_joints`)."""
        return self.simulation.targets().T.copy()

    @property
    def servo_readings(self) -> np.ndarray:
        """What a servo-level controller reads, (N, 8): the commanded joints, then the joints read."""
        return np.concatenate([self.simulation.targets(), self._read()]).T.copy()

    def _read(self) -> np.ndarray:
        """The joints (4, N) as the encoders read them at the last observation (the joints where they are exact)."""
        return self._q if self._encoders is None else self._encoders.reading

    #: Former names of :attr:`joints` and :attr:`settled_joints` (deprecated, removed in 0.3).
    q = joints
    settled_q = settled_joints

    @property
    def progress(self) -> np.ndarray:
        """Progress t of every sub-env along its segment, (N,) (a copy)."""
        return self._progress.copy()

    def task(self, i: int) -> Task:
        """Sub-env ``i``'s current task (built on demand)."""
        ref = self._task_refs[i]
        return ref if isinstance(ref, Task) else ref[0].task(ref[1])

    def singular_distance(self) -> np.ndarray:
        """Normalized distance of every sub-env to the nearest catalogued set, (N,) (``Catalogue.distance``'s)."""
        return self.catalogue.distance_rows(self._q)

    # ================================================================== internals
    def _reset_mask(self, value) -> np.ndarray:
        """``options["reset_mask"]`` as ``SyncVectorEnv`` checks it (bool (N,), one True at least), or every sub-env."""
        if value is None:
            return np.ones(self.num_envs, dtype=bool)
        if not isinstance(value, np.ndarray):
            raise TypeError(f"options['reset_mask'] must be a numpy array, got {type(value)}")
        if value.shape != (self.num_envs,) or value.dtype != np.bool_:
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), got "
                             f"{value.dtype} {value.shape}")
        if not value.any():
            raise ValueError("options['reset_mask'] must reset at least one sub-env")
        if not self._reset_done and not value.all():
            raise gym.error.ResetNeeded("reset every sub-env once before a reset with a reset_mask")
        return value.copy()

    def _pinned_rows(self, name: str, value) -> np.ndarray:
        """A pinned configuration of ``reset(options=...)``: (4,) for every sub-env or (N, 4), as (N, 4)."""
        try:
            q = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):  # ragged lists, strings
            q = np.empty((0,))
        if q.shape not in ((4,), (self.num_envs, 4)):
            got = f"shape {q.shape}" if q.size else repr(value)[:80]
            raise ValueError(f"reset option {name} must have shape (4,) (the same task for every sub-env) or "
                             f"({self.num_envs}, 4) (one per sub-env), paper units; got {got}")
        return np.broadcast_to(q, (self.num_envs, 4))

    def _install(self, mask: np.ndarray, tasks: Mapping[int, Task] | None) -> None:
        """Start new episodes in the sub-envs of ``mask`` (sampled tasks unless ``tasks``, one per sub-env of
        ``mask``, is given). The RNG draws follow the single env's reset: the task, then (``"shared"`` pool) the
        plant; the encoders' first reading is :meth:`_observe`'s."""
        idx = np.flatnonzero(mask)
        if not len(idx):
            return
        if tasks is not None:
            chosen = [tasks[k] for k in idx]
            q0 = np.array([t.q_initial for t in chosen])
            start = np.array([t.start for t in chosen])
            end = np.array([t.end for t in chosen])
            for k, t in zip(idx, chosen):
                self._task_refs[k] = t
        elif self.task_seeding == "per_env":
            q0, start, end = self._next_env_tasks(idx)
        else:
            batch, first = self._next_tasks(len(idx))
            take = slice(first, first + len(idx))
            q0, start, end = batch.q_initial[take], batch.start[take], batch.end[take]
            for j, k in enumerate(idx):
                self._task_refs[k] = (batch, first + j)
        if self.params.plant_distribution is not None:  # each new episode on a plant of the pool, from the env's RNG
            self.simulation.assign(idx, self.np_random.integers(len(self.simulation.backends), size=len(idx)))
        self.simulation.reset(idx, q0.T)
        self._q[:, idx] = self.simulation.joints()[:, idx]  # MuJoCo: after its own reset (round-off clipped)
        if self._encoders is not None:
            noise, delay = self.simulation.encoders()
            self._encoders.configure(idx, noise[:, idx], delay[idx])
            self._encoders.start(idx, self._q[:, idx])
        self._start[:, idx] = start.T
        self._line_start[idx] = start  # the start again as rows (N, 3): info's line_start, copied contiguously
        self._end[:, idx] = end.T
        axis = self._end[:, idx] - self._start[:, idx]
        self._length[idx] = np.sqrt(np.sum(axis * axis, axis=0))
        self._dir[:, idx] = axis / self._length[idx]
        self._prev_action[:, idx] = 0.0
        self._steps[idx] = 0
        self._progress[idx] = 0.0  # every task starts at its segment's start: FK(q_initial) = start

    def _next_tasks(self, count: int) -> tuple[TaskBatch, int]:
        """``"shared"``: ``count`` sampled tasks for the coming resets: ``(batch, first index)``, from a buffer of at
        least :data:`TASK_BUFFER` tasks drawn from the env's RNG at once (one planning call costs ~1 ms whatever its
        size, and finished episodes would otherwise pay it at nearly every step)."""
        buffer = self._task_buffer
        if buffer is None or self._buffer_pos + count > len(buffer):
            size = max(count, TASK_BUFFER)
            buffer = self._task_buffer = sample_task_batch(self.np_random, size, spec=self.arm,
                                                           distribution=self.task_distribution)
            self._buffer_pos = 0
        first = self._buffer_pos
        self._buffer_pos += count
        return buffer, first

    def _next_env_tasks(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``"per_env"``: the next task of each sub-env of ``idx`` from its own buffer, refilled as the single env's
        ``_next_sampled_task`` refills it (:data:`sph4_env.env.TASK_BUFFER` tasks from that sub-env's RNG when it is
        used up or was dropped by a seed). Returns q_initial (k, 4), start and end (k, 3) mm."""
        stale = idx[self._env_pos[idx] >= SINGLE_TASK_BUFFER].tolist()
        if stale:
            batches = sample_env_buffers([self._env_rng(k) for k in stale], SINGLE_TASK_BUFFER, spec=self.arm,
                                         distribution=self.task_distribution)
            for k, batch in zip(stale, batches):
                self._fill_rows(k, batch)
                self._env_pos[k] = 0
        pos = self._env_pos[idx]
        self._env_pos[idx] += 1
        for k, j in zip(idx.tolist(), pos.tolist()):
            self._task_refs[k] = (self._env_buffers[k], j)
        rows = self._env_rows
        return rows["q_initial"][idx, pos], rows["start"][idx, pos], rows["end"][idx, pos]

    def _fill_rows(self, k: int, batch: TaskBatch) -> None:
        """Sub-env ``k``'s buffer is ``batch``: kept for :meth:`task`, its rows copied into the stacked arrays."""
        if len(batch) != SINGLE_TASK_BUFFER:  # sample_task_batch returns exactly the count asked for
            raise RuntimeError(f"a task buffer of {len(batch)} tasks, expected {SINGLE_TASK_BUFFER}")
        self._env_buffers[k] = batch
        self._env_rows["q_initial"][k] = batch.q_initial
        self._env_rows["start"][k] = batch.start
        self._env_rows["end"][k] = batch.end

    def _drop_buffer(self, k: int) -> None:
        """Sub-env ``k`` samples a fresh buffer at its next sampled task (its RNG was reseeded)."""
        self._env_buffers[k] = None
        self._env_pos[k] = SINGLE_TASK_BUFFER

    def _measure(self):
        """Tip, deviation and goal vectors of the current joints (cached for :meth:`_observe`);
        returns (deviation, progress, goal distance), each (N,)."""
        tip = self._tip = forward_rows(self._q, self.arm)
        dev, self._dv, prog, self._g, self._goal_dist = segment_state_batch(tip, self._start, self._dir, self._end,
                                                                           self._length)
        return dev, prog, self._goal_dist

    def _observe(self, sing: np.ndarray, rows: np.ndarray | None = None):
        """Observations (N, 24) float32 (goal mode: the dict of them and the goals (N, 6)) from the state and the
        line quantities of the last :meth:`_measure` call; with encoders, of their reading (read again for ``rows``
        only, when given: the sub-envs just restarted)."""
        if self._encoders is None:
            obs = observe_batch(self.params, self._q, self._tip, self._dv, self._g, self._dir, self._progress,
                                self._goal_dist, sing, self._prev_action)
        else:
            reading = self._encoders.read(self._q, self._noise_rng(rows), rows)
            tip = forward_rows(reading, self.arm)
            _, dv, progress, g, goal_dist = segment_state_batch(tip, self._start, self._dir, self._end, self._length)
            obs = observe_batch(self.params, reading, tip, dv, g, self._dir, progress, goal_dist,
                                self.catalogue.distance_rows(reading), self._prev_action)
        if self.observation_mode == "vector":
            return obs
        return {"observation": obs, **self._goals()}

    def _noise_rng(self, rows: np.ndarray | None):
        """The RNG the encoders draw their noise from: the one RNG (``"shared"``), or each noisy sub-env's own
        (``"per_env"``, :class:`_SubEnvNormals`)."""
        if self.task_seeding == "shared":
            return self.np_random
        read = np.arange(self.num_envs) if rows is None else np.asarray(rows)
        noisy = (self._encoders.noise[:, read] > 0).any(axis=0)
        return _SubEnvNormals([self._env_rng(k) if on else None for k, on in zip(read.tolist(), noisy.tolist())])

    def _goals(self) -> dict[str, np.ndarray]:
        """Goal mode's ``achieved_goal`` [tip, segment start] / R and ``desired_goal`` [goal, segment start] / R,
        (N, 6) float32 each: the single env's :meth:`~sph4_env.env.Sph4StraightPathEnv.goals` (the true tip)."""
        r = self.params.reach
        achieved = np.empty((self.num_envs, GOAL.size), dtype=np.float32)
        desired = np.empty((self.num_envs, GOAL.size), dtype=np.float32)
        achieved[:, GOAL.point] = np.stack(self._tip, axis=1) / r
        desired[:, GOAL.point] = self._end.T / r
        achieved[:, GOAL.segment_start] = desired[:, GOAL.segment_start] = self._start.T / r
        return {"achieved_goal": achieved, "desired_goal": desired}

    def _goal_reward(self, obs: dict) -> np.ndarray:
        """Goal mode's reward (N,): the goal env's ``compute_reward`` of the float32 goals, as the single env
        computes it from its observation."""
        reach = self.params.reach
        achieved = np.asarray(obs["achieved_goal"], dtype=np.float64)
        desired = np.asarray(obs["desired_goal"], dtype=np.float64)
        return goal_reward(self.weights, self.success_tolerance, achieved[:, GOAL.point] * reach,
                           desired[:, GOAL.point] * reach, desired[:, GOAL.segment_start] * reach)

    def _obs_row(self, obs, k: int):
        """Sub-env ``k``'s observation, as its single env returns it (a copy): (24,), or goal mode's dict."""
        if isinstance(obs, dict):
            return {key: value[k].copy() for key, value in obs.items()}
        return obs[k].copy()

    @staticmethod
    def _merge_rows(obs, new, rows: np.ndarray):
        """``obs`` with the sub-envs of ``rows`` (bool (N,)) taken from ``new`` (arrays, or goal mode's dicts)."""
        if isinstance(obs, dict):
            return {key: np.where(rows[:, None], new[key], value) for key, value in obs.items()}
        return np.where(rows[:, None], new, obs)

    def _info(self, dev, sing, terms, success) -> dict:
        """:func:`~sph4_env.params.step_info` of every sub-env and the segment's start (``line_start`` (N, 3) mm), in
        ``SyncVectorEnv``'s format: every key with its ``_key`` mask (all set), ``reward_terms`` with its own."""
        on = np.ones(self.num_envs, dtype=bool)
        terms = dict(terms)
        terms.update(dict.fromkeys(_TERM_MASKS, on))
        info = step_info(terms, dev, sing, np.asarray(success, dtype=bool), np.stack(self._tip, axis=1),
                         self._progress.copy())
        info["line_start"] = self._line_start.copy()
        info.update(dict.fromkeys([f"_{key}" for key in info], on))
        return info

    def _masked(self, info: dict, mask: np.ndarray) -> dict:
        """``info`` as Gymnasium's ``VectorEnv._add_info`` builds it from the sub-envs of ``mask`` only: their rows,
        zeros (False) in the others, each key's ``_key`` mask ``mask`` (nested dicts alike)."""
        out = {}
        for key, value in info.items():
            if key.startswith("_"):
                continue
            if isinstance(value, dict):
                out[key] = self._masked(value, mask)
            else:
                out[key] = np.where(mask.reshape(-1, *([1] * (value.ndim - 1))), value, np.zeros_like(value))
            out[f"_{key}"] = mask.copy()
        return out

    def _add_plants(self, info: dict, mask: np.ndarray) -> None:
        """With ``plant_distribution``: the single env's reset key ``plant`` (each plant field an array with its
        mask) for the sub-envs of ``mask``, which have just started an episode."""
        if self.params.plant_distribution is None:
            return
        plants = self.plants
        for k in np.flatnonzero(mask):
            self._add_info(info, {"plant": plants[k]}, int(k))  # Gymnasium's own, so the format is exactly its


def make_vector_env(num_envs: int = 1, max_episode_steps: int | None = None, **kwargs):
    """Vector entry point for ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``.

    Both backends get the native :class:`Sph4StraightPathVectorEnv` (MuJoCo: one ``mujoco.batch.Batch`` for
    all sub-envs, whose physics runs ~2x faster on 2 threads than a loop over MjData: ``scripts/bench.py
    --only mujoco``, ``mujoco_batch_speedup``). ``vectorization_mode="sync"``/``"async"`` still give
    Gymnasium's vector envs of single envs.
    """
    import inspect

    own = [p for p, v in inspect.signature(Sph4StraightPathVectorEnv.__init__).parameters.items()
           if p != "self" and v.kind is not inspect.Parameter.VAR_KEYWORD]
    valid = own + [f.name for f in fields(EnvParams)]
    unknown = sorted(set(kwargs) - set(valid))
    if unknown:
        raise TypeError(f"Sph4StraightPath-v0 (vector) got unknown keyword(s) {unknown}; valid keywords: {valid}")
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    return Sph4StraightPathVectorEnv(num_envs, **kwargs)
