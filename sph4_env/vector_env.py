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

stable-baselines3 refuses a Gymnasium ``VectorEnv``: :class:`agents.sb3.SB3VecEnv` adapts this one to its
``VecEnv`` (``terminal_observation``, ``TimeLimit.truncated`` and ``is_success`` in the per-env infos).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from .arm import N_JOINTS
from .backends import make_batch
from .line_task import LineTask, TaskBuffers, goal_reward_of_goals, single_observation_space
from .params import EnvParams, EnvParamsView, action_space, refuse_unknown_keywords
from .reward import REWARD_TERMS
from .sensor import Encoders
from .tasks import Task, TaskBatch, pinned_options, pinned_task, sample_task_batch

__all__ = ["TASK_SEEDINGS", "Sph4StraightPathVectorEnv", "make_vector_env"]

#: ``task_seeding="shared"``: tasks sampled (and planned) at once for the coming resets (more when one reset
#: needs more). ``"per_env"`` sub-envs keep the single env's buffer of ``sph4_env.line_task.TASK_BUFFER`` each instead.
TASK_BUFFER = 1024
#: The values of ``task_seeding``.
TASK_SEEDINGS = ("per_env", "shared")
_TERM_MASKS = tuple(f"_{t}" for t in REWARD_TERMS)  # info["reward_terms"]'s masks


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
              samples the single env's buffer of ``sph4_env.line_task.TASK_BUFFER`` (64) tasks at its first reset and
              every 64 episodes (the draws of a batch are part of the stream, so its size is too) and holds it
              (~110 kB a sub-env, 470 MB at N = 4096); buffers due in the same call are planned together
              (:func:`~sph4_env.tasks.sample_task_batches`): a first reset of 64 / 256 / 4096 sub-envs takes ~0.1 / 0.25 / 5 s
              (``"shared"``: ~20 ms), and a sub-env's refill ~2.6 ms when it falls alone.
            * ``"shared"``: the historical stream: one RNG for all sub-envs and one buffer of :data:`TASK_BUFFER`
              tasks, handed out in sub-env order; ``reset`` takes one int seed. It exists because the training
              library (``agents.sb3.SB3VecEnv``, ``agents.training.envs.make_imitation_env``,
              ``agents.adaptation``) seeds this env and the shipped models under ``models/`` are reproduced bit for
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
        self.single_observation_space = single_observation_space(observation_mode)  # checks the mode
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
        #: The task of the N sub-envs (:class:`~sph4_env.line_task.LineTask`): segments, observation, reward, info.
        self.line = LineTask(self.params, self.num_envs, observation_mode)
        self.catalogue = self.line.catalogue
        self.single_action_space = action_space()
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
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._task_refs: list = [None] * n  # per sub-env: a Task, or (TaskBatch, index) built on demand
        # task_seeding="shared": tasks sampled ahead for the coming resets, from the one RNG (VectorEnv's).
        self._task_buffer: TaskBatch | None = None
        self._buffer_pos = 0
        # task_seeding="per_env": each sub-env's RNG (None until seeded or first used: then unseeded, as a single
        # env's), and its buffer of tasks, as a single env keeps them (the task's TaskBuffers).
        self._env_rngs: list[np.random.Generator | None] = [None] * n
        self._env_seeds: list[int | None] = [None] * n
        self._env_buffers = (TaskBuffers(n, spec=self.arm, distribution=self.task_distribution)
                             if task_seeding == "per_env" else None)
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
                        self._env_buffers.drop(k)
        self._install(mask, tasks)
        self._autoreset[mask] = False
        self._reset_done = True
        sing = self.singular_distance()
        dev, _, _ = self.line.measure(self._q)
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
        line = self.line
        dev, prog, goal_dist = line.measure(q)
        terms, reward, success = line.score(q, a, dev, sing, prog, goal_dist)
        if everyone:
            line.progress, line.previous_action = prog, a
        else:
            line.progress = np.where(stepping, prog, line.progress)
            line.previous_action = np.where(stepping, a, line.previous_action)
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
                dev, _, _ = self.line.measure(self._q)
            obs = self._observe(sing)
            if self.observation_mode == "goal":
                reward = np.where(stepping, goal_reward_of_goals(self.params, obs["achieved_goal"], obs["desired_goal"]), 0.0)
            info = self._info(dev, sing, terms, success & stepping)
            if not everyone:
                self._add_plants(info, ~stepping)
            self._autoreset = terminated | truncated
        else:  # SAME_STEP: finished sub-envs report their end in final_obs / final_info and restart now
            obs = self._observe(sing)
            if self.observation_mode == "goal":
                reward = goal_reward_of_goals(self.params, obs["achieved_goal"], obs["desired_goal"])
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
                dev, _, _ = self.line.measure(self._q)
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
    _STATE_ARRAYS = ("_q", "_steps", "_autoreset")
    #: The task's arrays, under the names a saved state keeps them by.
    _LINE_ARRAYS: ClassVar[dict[str, str]] = {"_start": "start", "_end": "end", "_dir": "direction", "_length": "length",
                                              "_progress": "progress", "_prev_action": "previous_action"}

    def get_state(self) -> dict:
        """Everything the next steps depend on, as copies (picklable): arrays, tasks, RNG, simulation state.

        :meth:`set_state` on an env made with the same arguments continues bit for bit (what a resumed
        training run needs).
        """
        state = {name: getattr(self, name).copy() for name in self._STATE_ARRAYS}
        state.update({key: getattr(self.line, name).copy() for key, name in self._LINE_ARRAYS.items()})
        state["task_refs"] = list(self._task_refs)
        state["task_seeding"] = self.task_seeding
        if self.task_seeding == "shared":
            state["task_buffer"] = (self._task_buffer, self._buffer_pos)
            state["rng"] = self.np_random.bit_generator.state
        else:
            state["env_buffers"] = self._env_buffers.get_state()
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
        for key, name in self._LINE_ARRAYS.items():
            setattr(self.line, name, state[key].copy())
        self.line.line_start = np.ascontiguousarray(self.line.start.T)
        self._task_refs = list(state["task_refs"])
        if self.task_seeding == "shared":
            self._task_buffer, self._buffer_pos = state["task_buffer"]
            self.np_random.bit_generator.state = state["rng"]
        else:
            self._env_buffers.set_state(state["env_buffers"])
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
        return self.line.progress.copy()

    def task(self, i: int) -> Task:
        """Sub-env ``i``'s current task (built on demand)."""
        return TaskBuffers.task_of(self._task_refs[i])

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
            q0, start, end, refs = self._env_buffers.next(idx, self._env_rng)
            for k, ref in zip(idx.tolist(), refs):
                self._task_refs[k] = ref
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
        self.line.set_lines(idx, start, end)
        self._steps[idx] = 0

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

    def _observe(self, sing: np.ndarray, rows: np.ndarray | None = None):
        """The task's observations of the last measure (:meth:`LineTask.observe`); with encoders, of their reading
        (read again for ``rows`` only, when given: the sub-envs just restarted)."""
        if self._encoders is None:
            return self.line.observe(self._q, sing)
        return self.line.observe(self._q, sing, self._encoders, self._noise_rng(rows), rows)

    def _noise_rng(self, rows: np.ndarray | None):
        """The RNG the encoders draw their noise from: the one RNG (``"shared"``), or each noisy sub-env's own
        (``"per_env"``, :meth:`LineTask.row_normals`)."""
        if self.task_seeding == "shared":
            return self.np_random
        read = np.arange(self.num_envs) if rows is None else np.asarray(rows)
        noisy = (self._encoders.noise[:, read] > 0).any(axis=0)
        return self.line.row_normals([self._env_rng(k) if on else None for k, on in zip(read.tolist(), noisy.tolist())])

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
        info = self.line.info(terms, dev, sing, success)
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
    refuse_unknown_keywords("Sph4StraightPath-v0 (vector)", kwargs, valid)
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    return Sph4StraightPathVectorEnv(num_envs, **kwargs)
