"""A native batched ``Sph4StraightPath-v0`` (both backends), a drop-in for Gymnasium's ``SyncVectorEnv`` of it.

``gymnasium.make_vec("Sph4StraightPath-v0", num_envs=N)`` builds :class:`Sph4StraightPathVectorEnv`:
N arms stepped together with numpy (one FK, one line projection, one catalogue distance per step for the
whole batch), in the style of Gymnasium's ``CartPoleVectorEnv``. With ``backend="mujoco"`` the joints come
from N MuJoCo simulations stepped in one ``mujoco.batch.Batch`` call (``backends.mujoco.batch.MujocoBatch``, on
all CPUs) instead of the exact integration; everything after the joints is shared. Its dynamics,
observation and reward are the single env's (:class:`~sph4_env.env.Sph4StraightPathEnv`) term for term.

It returns what ``gymnasium.make_vec(..., vectorization_mode="sync")`` returns for the same seed and actions
(``tests/test_vector_parity.py``): sub-env ``k`` of ``reset(seed=s)`` draws the tasks of a single env reset with
seed ``s + k`` (:class:`~sph4_env.streams.PerEnvStream`, the default); infos are Gymnasium's vector infos (a dict of arrays,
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
from gymnasium.vector import AutoresetMode, VectorEnv

from .arm import N_JOINTS
from .backends import make_batch
from .line_task import LineTask, TaskBuffers, goal_reward_of_goals, single_observation_space
from .params import EnvParams, EnvParamsView, action_space, refuse_unknown_keywords
from .reward import REWARD_TERMS
from .sensor import Encoders
from .streams import PerEnvStream, TaskStream
from .task_space import TASK_ACTION_SIZE, TaskSpaceMap
from .tasks import Task, pinned_options, pinned_task

__all__ = ["Sph4StraightPathVectorEnv", "make_vector_env"]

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
            ``[{}, {"servo_lag": 0.05}, {"plant_mass_scale": 1.5}]`` (``backends.mujoco.plants.MujocoMixture``).
        task_stream: where the sub-envs' random draws (tasks, a pool's plants, encoder noise) come from: a callable
            ``(num_envs, spec=, distribution=)`` building a :class:`~sph4_env.streams.TaskStream`. The default,
            :class:`~sph4_env.streams.PerEnvStream`, gives each sub-env its own RNG and task buffer, as
            ``SyncVectorEnv`` has them: ``reset(seed=s)`` seeds sub-env ``k`` with ``s + k`` (``seed=[s0, s1, ...]``:
            one each, ``None`` keeping that sub-env's RNG), and sub-env ``k`` then draws the tasks and encoder noise
            of a single env reset with that seed (its first reset plans its buffer of 64 tasks: ~0.1 / 0.25 / 5 s
            for 64 / 256 / 4096 sub-envs). The training library passes its own one-RNG stream
            (``sph4_env.streams.SharedStream``), the one its shipped models were trained on.
        **env_params: the single env's keywords (``backend``, ``arm``, ``reward_weights``, ``control_period``,
            ``joint_speeds``, ``success_tolerance``, ``task_distribution``, ``mujoco_options``,
            ``plant_distribution``, ``action_mode``): the fields of :class:`~sph4_env.params.EnvParams`, which validates them (an
            unknown one is a ``TypeError``).

    MuJoCo backend: the physics is bit-identical to N single MuJoCo envs given the same actions; the tip
    is the closed-form FK of the simulated joints (equal to the tip site within 1e-12 mm, tested in
    test_mujoco_backend.py), so observations and rewards agree with the single env's to round-off.

    ``reset(options={"q_initial": Q, "q_goal": Q})`` pins tasks: ``Q`` of shape (4,) (the same task for
    every sub-env) or (N, 4), paper units. ``options={"reset_mask": m}`` (a bool array (N,), as
    ``SyncVectorEnv`` takes it) resets only the sub-envs of ``m``.

    Infos (``reset`` and ``step``) are ``SyncVectorEnv``'s: the single env's keys, each an array over the sub-envs
    ((N,) or (N, 3) mm for ``ee_position_mm``) with its ``_key`` mask, ``reward_terms`` a dict of such arrays with
    its own masks; ``line_start`` (N, 3) mm. The same keys, dtypes and shapes (``tests/test_vector_parity.py``
    compares them). In ``SAME_STEP`` a finished sub-env's row of the observation and of
    the info is its new episode's (its reset), and ``info["final_obs"]`` (an object array: the last observation of
    each finished sub-env, ``None`` elsewhere), ``info["final_info"]`` (its last step's info, zeros elsewhere) and
    their masks ``_final_obs`` / ``_final_info`` hold the finished episode's end.
    """

    metadata: ClassVar[dict] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int = 200,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, observation_mode: str = "vector",
                 render_mode: str | None = None, plant_variants: Sequence[Mapping] | None = None,
                 task_stream=None, **env_params):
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
        #: ``"vector"`` or ``"goal"``.
        self.observation_mode = observation_mode
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        #: The task of the N sub-envs (:class:`~sph4_env.line_task.LineTask`): segments, observation, reward, info.
        self.line = LineTask(self.params, self.num_envs, observation_mode)
        self.catalogue = self.line.catalogue
        #: ``"joints"`` or ``"task"`` (the single env's :attr:`~sph4_env.env.Sph4StraightPathEnv.action_mode`).
        self.action_mode = self.params.action_mode
        #: Task mode's map of its actions to joint actions (:class:`~sph4_env.task_space.TaskSpaceMap`), else None.
        self.task_map = TaskSpaceMap(self.arm, self.params.step_size) if self.action_mode == "task" else None
        self.single_action_space = action_space(self.action_mode)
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
        #: Where the sub-envs' draws come from (:class:`~sph4_env.streams.TaskStream`; the default
        #: :class:`~sph4_env.streams.PerEnvStream` is ``SyncVectorEnv``'s).
        self.stream = (task_stream or PerEnvStream)(n, spec=self.arm, distribution=self.task_distribution)
        if not isinstance(self.stream, TaskStream):
            raise TypeError(f"task_stream = {task_stream!r} built {self.stream!r}, which is not a TaskStream "
                            "(sph4_env.streams)")
        self._reset_done = False  # no task before the first reset: step() refuses until then
        pool_noise, pool_delay = self.simulation.pool_encoders()  # may a sub-env move to an inexact plant later?
        #: The sub-envs' encoders (None where every one is exact): the observation and ``joints`` show their reading.
        self._encoders = Encoders.of(self.arm, *self.simulation.encoders(),
                                     may_change=bool(pool_noise.any() or pool_delay.any()))

    # ================================================================== RNG
    @property
    def np_random(self) -> tuple[np.random.Generator, ...] | np.random.Generator:
        """The stream's RNGs: the N sub-envs' (a tuple, as ``SyncVectorEnv.np_random``), each created unseeded on
        first use if no seed came before (another stream: its own)."""
        return self.stream.np_random

    @np_random.setter
    def np_random(self, value) -> None:
        self.stream.np_random = value

    @property
    def np_random_seed(self) -> tuple[int, ...] | int:
        """The seeds of :attr:`np_random` (one per sub-env; -1 where unknown)."""
        return self.stream.np_random_seed

    # ================================================================== API
    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        """Start new episodes in every sub-env (or those of ``options["reset_mask"]``).

        Args:
            seed: ``None`` (continue the RNG streams; unseeded before any seed), an int ``s`` (sub-env ``k`` gets
                ``s + k``, as ``SyncVectorEnv``) or a list of N ints or ``None`` entries (another ``task_stream``
                says what it takes).
            options: ``q_initial`` and ``q_goal`` (paper units, (4,) or (N, 4)) pin the tasks; ``reset_mask`` (bool
                (N,)) resets only those sub-envs (the others keep their episode, their row of the observation and
                their seed; their info rows are zeros with a ``False`` mask).
        Returns:
            ``(obs, info)``: observations (N, 24) float32 (goal mode: a dict of arrays) and the vector info.
        """
        options = dict(options or {})
        mask = self._reset_mask(options.pop("reset_mask", None))
        pinned = pinned_options(options)
        tasks = None
        if pinned is not None:  # planned before any RNG is touched: a task that cannot be planned changes nothing
            q_i, q_g = (self._pinned_rows(name, value) for name, value in zip(("q_initial", "q_goal"), pinned))
            tasks = {k: pinned_task(q_i[k], q_g[k], spec=self.arm, n_div=self.task_distribution.n_div)
                     for k in np.flatnonzero(mask)}
        self.stream.seed(seed, mask, pinned is not None)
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
            actions: (N, 4) in [-1, 1] (clipped), fractions of the joint speeds; task mode: (N, 2), the speed along
                the line and q2's rate, mapped to joint actions from the settled joints (:mod:`sph4_env.task_space`).
        Returns:
            ``(obs, reward (N,) float64, terminated (N,) bool, truncated (N,) bool, info)``, as ``SyncVectorEnv``.
        """
        if not self._reset_done:
            raise gym.error.ResetNeeded("call reset() before step()")
        raw = np.asarray(actions)
        size = N_JOINTS if self.task_map is None else TASK_ACTION_SIZE
        if raw.dtype.kind not in "biuf":  # a complex value would lose its imaginary part to the cast in silence
            raise TypeError(f"actions have dtype {raw.dtype}: an action is {size} real fractions in "
                            "[-1, 1] per sub-env; state unchanged")
        actions = raw.astype(np.float64, copy=False)
        if actions.shape != (self.num_envs, size):
            raise ValueError(f"actions must have shape ({self.num_envs}, {size}), got {actions.shape}")
        if not np.isfinite(actions).all():
            bad = np.argwhere(~np.isfinite(actions))[0]
            raise ValueError(f"actions[{bad[0]}, {bad[1]}] = {float(actions[tuple(bad)])!r} is not finite "
                             "(allowed range [-1, 1]); state unchanged")
        a = np.clip(actions.T, -1.0, 1.0)  # (4, N); clipped as Gymnasium's Box actions
        if self.task_map is not None:  # task mode: the joint actions its map commands from the settled joints
            line = self.line
            a = self.task_map.joint_action(self.simulation.settled_joints(self._read()), a, line.start,
                                           line.direction, line.length)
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
    #: The task's arrays that make its state (``line_start`` is ``start`` again, as rows).
    _LINE_ARRAYS = ("start", "end", "direction", "length", "progress", "previous_action")

    def get_state(self) -> dict:
        """Everything the next steps depend on, as copies (picklable): arrays, tasks, RNG, simulation state.

        :meth:`set_state` on an env made with the same arguments continues bit for bit (what a resumed
        training run needs).
        """
        state = {name: getattr(self, name).copy() for name in self._STATE_ARRAYS}
        state["line"] = {name: getattr(self.line, name).copy() for name in self._LINE_ARRAYS}
        state["task_refs"] = list(self._task_refs)
        state["stream"] = (self.stream.kind, self.stream.get_state())
        state["backend"] = self.backend
        state["simulation"] = self.simulation.get_state()
        state["encoders"] = None if self._encoders is None else self._encoders.get_state()
        return state

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state` (``ValueError`` if it is another backend's, another size's or another
        stream's)."""
        if state.get("backend") != self.backend or state["_q"].shape != self._q.shape:
            raise ValueError(f"state of a {state.get('backend')} vector env with {state['_q'].shape[1]} sub-envs "
                             f"cannot be set on this {self.backend} one with {self.num_envs}")
        if "stream" not in state:
            raise ValueError("this state was saved by a vector env of sph4-env before 0.3 (task_seeding): it cannot be "
                             "set on this one; start the run again")
        kind, stream_state = state["stream"]
        if kind != self.stream.kind:
            raise ValueError(f"state of a vector env with a {kind!r} task stream cannot be set on this one, whose "
                             f"stream is {self.stream.kind!r}")
        for name in self._STATE_ARRAYS:
            setattr(self, name, state[name].copy())
        for name in self._LINE_ARRAYS:
            setattr(self.line, name, state["line"][name].copy())
        self.line.line_start = np.ascontiguousarray(self.line.start.T)
        self._task_refs = list(state["task_refs"])
        self.stream.set_state(stream_state)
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
        return self.simulation.plants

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
        else:
            q0, start, end, refs = self.stream.next(idx)
            for k, ref in zip(idx.tolist(), refs):
                self._task_refs[k] = ref
        if self.params.plant_distribution is not None:  # each new episode on a plant of the pool, from the stream
            self.simulation.assign(idx, self.stream.plant_choices(idx, len(self.simulation.pool_plants)))
        self.simulation.reset(idx, q0.T)
        self._q[:, idx] = self.simulation.joints()[:, idx]  # MuJoCo: after its own reset (round-off clipped)
        if self._encoders is not None:
            noise, delay = self.simulation.encoders()
            self._encoders.configure(idx, noise[:, idx], delay[idx])
            self._encoders.start(idx, self._q[:, idx])
        self.line.set_lines(idx, start, end)
        self._steps[idx] = 0

    def _observe(self, sing: np.ndarray, rows: np.ndarray | None = None):
        """The task's observations of the last measure (:meth:`LineTask.observe`); with encoders, of their reading
        (read again for ``rows`` only, when given: the sub-envs just restarted)."""
        if self._encoders is None:
            return self.line.observe(self._q, sing)
        return self.line.observe(self._q, sing, self._encoders, self._noise_rng(rows), rows)

    def _noise_rng(self, rows: np.ndarray | None):
        """The RNG the encoders draw the noise of ``rows`` (every sub-env when ``None``) from: the stream's."""
        read = np.arange(self.num_envs) if rows is None else np.asarray(rows)
        return self.stream.noise_rng(read, (self._encoders.noise[:, read] > 0).any(axis=0))

    def _goal_reward(self, obs: dict) -> np.ndarray:
        """Goal mode's reward (N,) from the observation's goals: the goal env's ``compute_reward``."""
        return goal_reward_of_goals(self.params, obs["achieved_goal"], obs["desired_goal"])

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
            # VectorEnv._add_info is the helper Gymnasium gives its vector envs (SyncVectorEnv builds every info
            # with it) and has no public name: called so that this key's format is exactly Sync's.
            self._add_info(info, {"plant": plants[k]}, int(k))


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
