"""A native batched ``Sph4StraightPath-v0`` (both backends).

``gymnasium.make_vec("Sph4StraightPath-v0", num_envs=N)`` builds :class:`Sph4StraightPathVectorEnv`:
N arms stepped together with numpy (one FK, one line projection, one catalogue distance per step for the
whole batch), in the style of Gymnasium's ``CartPoleVectorEnv``. With ``backend="mujoco"`` the joints come
from N MuJoCo simulations stepped in one ``mujoco.batch.Batch`` call (``backends.mujoco.MujocoBatch``, on
all CPUs) instead of the exact integration; everything after the joints is shared. Its dynamics,
observation and reward are the single env's (:class:`~sph4_env.env.Sph4StraightPathEnv`) term for term;
it truncates itself at ``max_episode_steps`` and resets finished sub-envs on the next step
(``AutoresetMode.NEXT_STEP``, the Gymnasium default) or in the same step (``SAME_STEP``, with the last
observation in ``info["final_obs"]``, which is what the SB3 adapter uses).

stable-baselines3 refuses a Gymnasium ``VectorEnv``: :class:`agents.sb3.SB3VecEnv` adapts this one to its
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
from .kinematics import forward_rows
from .params import EnvParams, EnvParamsView, action_space, observation_space, observe_batch, step_info
from .reward import REWARD_TERMS, reward_terms_batch, segment_state_batch, total_reward
from .sensor import Encoders
from .singular import catalogue
from .tasks import Task, TaskBatch, pinned_options, pinned_task, sample_task_batch

__all__ = ["Sph4StraightPathVectorEnv", "make_vector_env"]

#: Tasks sampled (and planned) at once for the coming resets (more when one reset needs more).
TASK_BUFFER = 1024


class Sph4StraightPathVectorEnv(EnvParamsView, VectorEnv):
    """N independent straight-path tasks, stepped as arrays.

    Args:
        num_envs: N.
        max_episode_steps: truncation length (the vector env truncates itself; no TimeLimit wrapper).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``AutoresetMode.SAME_STEP``.
        observation_mode: must be ``"vector"``; render_mode: must be ``None`` (render a single env).
        plant_variants: MuJoCo only, domain randomisation: a list of ``mujoco_options`` dicts (each merged over
            ``mujoco_options``); sub-env ``k`` simulates plant ``k mod len(plant_variants)``, e.g.
            ``[{}, {"servo_lag": 0.05}, {"plant_mass_scale": 1.5}]`` (``backends.mujoco.MujocoMixture``).
        **env_params: the single env's keywords (``backend``, ``arm``, ``reward_weights``, ``control_period``,
            ``joint_speeds``, ``success_tolerance``, ``task_distribution``, ``mujoco_options``): the fields of
            :class:`~sph4_env.params.EnvParams`, which validates them (an unknown one is a ``TypeError``).

    MuJoCo backend: the physics is bit-identical to N single MuJoCo envs given the same actions; the tip
    is the closed-form FK of the simulated joints (equal to the tip site within 1e-12 mm, tested in
    test_mujoco_backend.py), so observations and rewards agree with the single env's to round-off.

    ``reset(options={"q_initial": Q, "q_goal": Q})`` pins tasks: ``Q`` of shape (4,) (the same task for
    every sub-env) or (N, 4), paper units.
    """

    metadata: ClassVar[dict] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int = 200,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, observation_mode: str = "vector",
                 render_mode: str | None = None, plant_variants: Sequence[Mapping] | None = None, **env_params):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r} must be an integer >= 1")
        if observation_mode != "vector":
            raise ValueError(f"the native vector env supports observation_mode='vector' only, got {observation_mode!r}")
        if render_mode is not None:
            raise ValueError("the native vector env does not render; render a single env instead")
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)) \
                or max_episode_steps < 1:
            raise ValueError(f"max_episode_steps = {max_episode_steps!r} must be an integer >= 1")
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode = {autoreset_mode!r} must be NEXT_STEP or SAME_STEP")
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        #: The validated parameters, the same object type the single env reads.
        self.params = EnvParams.from_kwargs(**env_params)
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.catalogue = catalogue(self.params.arm)
        self.single_action_space = action_space()
        self.single_observation_space = observation_space()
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
        self._end = np.zeros((3, n))
        self._dir = np.zeros((3, n))
        self._length = np.ones(n)
        self._progress = np.zeros(n)
        self._prev_action = np.zeros((N_JOINTS, n))
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._task_refs: list = [None] * n  # per sub-env: a Task, or (TaskBatch, index) built on demand
        self._task_buffer: TaskBatch | None = None  # tasks sampled ahead for the coming resets
        self._buffer_pos = 0
        self._reset_done = False  # no task before the first reset: step() refuses until then
        #: The sub-envs' encoders (None where every one is exact): the observation and ``joints`` show their reading.
        self._encoders = None
        if hasattr(self.simulation, "encoders"):
            encoders = Encoders(self.arm, *self.simulation.encoders())
            pooled = self.params.plant_distribution is not None
            if encoders.active or (pooled and any(b.encoder_noise.any() or b.observation_delay
                                                  for b in self.simulation.backends)):
                self._encoders = encoders

    # ================================================================== API
    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            if not isinstance(seed, (int, np.integer)):
                raise ValueError("seed must be one int (the vector env has one RNG)")
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(int(seed))
            self._task_buffer = None  # a seed fixes the tasks from here on
        pinned = pinned_options(options)
        everyone = np.ones(self.num_envs, dtype=bool)
        if pinned is not None:
            q_i, q_g = (self._pinned_rows(name, value) for name, value in zip(("q_initial", "q_goal"), pinned))
            tasks = [pinned_task(q_i[k], q_g[k], spec=self.arm, n_div=self.task_distribution.n_div)
                     for k in range(self.num_envs)]
            self._install(everyone, tasks)
        else:
            self._install(everyone, None)
        self._autoreset[:] = False
        self._reset_done = True
        sing = self.singular_distance()
        dev, _, _ = self._measure()
        obs = self._observe(sing)
        return obs, self._info(dev, sing, {t: np.zeros(self.num_envs) for t in REWARD_TERMS},
                               np.zeros(self.num_envs, dtype=bool))

    def step(self, actions):
        if not self._reset_done:
            raise gym.error.ResetNeeded("call reset() before step()")
        actions = np.asarray(actions, dtype=np.float64)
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
        truncated = (self._steps >= self.max_episode_steps) & stepping & ~terminated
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
            info = self._info(dev, sing, terms, success & stepping)
            self._autoreset = terminated | truncated
        else:  # SAME_STEP: finished sub-envs report their last observation in info and restart now
            obs = self._observe(sing)
            info = self._info(dev, sing, terms, success)
            done = terminated | truncated
            if done.any():
                info["final_obs"] = obs.copy()
                info["_final_obs"] = done.copy()
                self._install(done, None)
                sing = self.singular_distance()
                self._measure()
                obs = np.where(done[:, None], self._observe(sing, np.flatnonzero(done)), obs)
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
        state["task_buffer"] = (self._task_buffer, self._buffer_pos)
        state["rng"] = self.np_random.bit_generator.state
        state["backend"] = self.backend
        state["simulation"] = self.simulation.get_state()
        state["encoders"] = None if self._encoders is None else self._encoders.get_state()
        return state

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state` (``ValueError`` if it is another backend's or another size's)."""
        if state.get("backend") != self.backend or state["_q"].shape != self._q.shape:
            raise ValueError(f"state of a {state.get('backend')} vector env with {state['_q'].shape[1]} sub-envs "
                             f"cannot be set on this {self.backend} one with {self.num_envs}")
        for name in self._STATE_ARRAYS:
            setattr(self, name, state[name].copy())
        self._task_refs = list(state["task_refs"])
        self._task_buffer, self._buffer_pos = state["task_buffer"]
        self.np_random.bit_generator.state = state["rng"]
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

    def _install(self, mask: np.ndarray, tasks: list[Task] | None) -> None:
        """Start new episodes in the sub-envs of ``mask`` (sampled tasks unless ``tasks`` is given)."""
        idx = np.flatnonzero(mask)
        if not len(idx):
            return
        if tasks is None:
            batch, first = self._next_tasks(len(idx))
            take = slice(first, first + len(idx))
            q0, start, end = batch.q_initial[take], batch.start[take], batch.end[take]
            for j, k in enumerate(idx):
                self._task_refs[k] = (batch, first + j)
        else:
            chosen = [tasks[k] for k in idx]
            q0 = np.array([t.q_initial for t in chosen])
            start = np.array([t.start for t in chosen])
            end = np.array([t.end for t in chosen])
            for k, t in zip(idx, chosen):
                self._task_refs[k] = t
        if self.params.plant_distribution is not None:  # each new episode on a plant of the pool, from the env's RNG
            self.simulation.assign(idx, self.np_random.integers(len(self.simulation.backends), size=len(idx)))
        self.simulation.reset(idx, q0.T)
        self._q[:, idx] = self.simulation.joints()[:, idx]  # MuJoCo: after its own reset (round-off clipped)
        if self._encoders is not None:
            noise, delay = self.simulation.encoders()
            self._encoders.configure(idx, noise[:, idx], delay[idx])
            self._encoders.start(idx, self._q[:, idx])
        self._start[:, idx] = start.T
        self._end[:, idx] = end.T
        axis = self._end[:, idx] - self._start[:, idx]
        self._length[idx] = np.sqrt(np.sum(axis * axis, axis=0))
        self._dir[:, idx] = axis / self._length[idx]
        self._prev_action[:, idx] = 0.0
        self._steps[idx] = 0
        self._progress[idx] = 0.0  # every task starts at its segment's start: FK(q_initial) = start

    def _next_tasks(self, count: int) -> tuple[TaskBatch, int]:
        """``count`` sampled tasks for the coming resets: ``(batch, first index)``, from a buffer of at least
        :data:`TASK_BUFFER` tasks drawn from the env's RNG at once (one planning call costs ~1 ms whatever its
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

    def _measure(self):
        """Tip, deviation and goal vectors of the current joints (cached for :meth:`_observe`);
        returns (deviation, progress, goal distance), each (N,)."""
        tip = self._tip = forward_rows(self._q, self.arm)
        dev, self._dv, prog, self._g, self._goal_dist = segment_state_batch(tip, self._start, self._dir, self._end,
                                                                           self._length)
        return dev, prog, self._goal_dist

    def _observe(self, sing: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Observations (N, 24) from the state and the line quantities of the last :meth:`_measure` call; with
        encoders, of their reading (read again for ``rows`` only, when given: the sub-envs just restarted)."""
        if self._encoders is None:
            return observe_batch(self.params, self._q, self._tip, self._dv, self._g, self._dir, self._progress,
                                 self._goal_dist, sing, self._prev_action)
        reading = self._encoders.read(self._q, self.np_random, rows)
        tip = forward_rows(reading, self.arm)
        _, dv, progress, g, goal_dist = segment_state_batch(tip, self._start, self._dir, self._end, self._length)
        return observe_batch(self.params, reading, tip, dv, g, self._dir, progress, goal_dist,
                             self.catalogue.distance_rows(reading), self._prev_action)

    def _info(self, dev, sing, terms, success) -> dict:
        """:func:`~sph4_env.params.step_info` of every sub-env, with Gymnasium's ``_key`` masks (all set)."""
        info = step_info(terms, dev, sing, np.asarray(success, dtype=bool), np.stack(self._tip, axis=1),
                         self._progress.copy())
        on = np.ones(self.num_envs, dtype=bool)
        info.update({f"_{key}": on for key in list(info)})
        return info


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
