"""A native batched ``Sph4StraightPath-v0`` (both backends), and an SB3 ``VecEnv`` adapter.

``gymnasium.make_vec("Sph4StraightPath-v0", num_envs=N)`` builds :class:`Sph4StraightPathVectorEnv`:
N arms stepped together with numpy (one FK, one line projection, one catalogue distance per step for the
whole batch), in the style of Gymnasium's ``CartPoleVectorEnv``. With ``backend="mujoco"`` the joints come
from N MuJoCo simulations stepped in one ``mujoco.batch.Batch`` call (``backends.mujoco.MujocoBatch``, on
all CPUs) instead of the exact integration; everything after the joints is shared. Its dynamics,
observation and reward are the single env's (:class:`~sph4_env.env.Sph4StraightPathEnv`) term for term;
it truncates itself at ``max_episode_steps`` and resets finished sub-envs on the next step
(``AutoresetMode.NEXT_STEP``, the Gymnasium default) or in the same step (``SAME_STEP``, with the last
observation in ``info["final_obs"]``, which is what the SB3 adapter uses).

:class:`SB3VecEnv` adapts it to stable-baselines3's ``VecEnv`` (SB3 refuses a Gymnasium ``VectorEnv``):
``terminal_observation``, ``TimeLimit.truncated`` and ``is_success`` in the per-env infos.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from .arm import N_JOINTS, PAPER_ARM, ArmSpec
from .env import (
    DEFAULT_CONTROL_PERIOD,
    DEFAULT_JOINT_SPEEDS,
    DEFAULT_SUCCESS_TOLERANCE,
    OBS_SIZE,
    Sph4StraightPathEnv,
)
from .singular import catalogue
from .task import RewardWeights, Task, TaskDistribution, pinned_task, sample_task_batch

__all__ = ["SB3VecEnv", "Sph4StraightPathVectorEnv", "make_vector_env"]

TERMS = ("deviation", "singular", "limit", "action", "progress", "success")


class Sph4StraightPathVectorEnv(VectorEnv):
    """N independent straight-path tasks, stepped as arrays.

    Args:
        num_envs: N.
        max_episode_steps: truncation length (the vector env truncates itself; no TimeLimit wrapper).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``AutoresetMode.SAME_STEP``.
        The remaining keywords are the single env's (``arm``, ``reward_weights``, ``control_period``,
        ``joint_speeds``, ``success_tolerance``, ``task_distribution``, ``backend``, ``mujoco_options``);
        ``observation_mode`` must be ``"vector"``.

    MuJoCo backend: the physics is bit-identical to N single MuJoCo envs given the same actions; the tip
    is the closed-form FK of the simulated joints (equal to the tip site within 1e-12 mm, tested in
    test_mujoco_backend.py), so observations and rewards agree with the single env's to round-off.

    ``reset(options={"q_initial": Q, "q_goal": Q})`` pins tasks: ``Q`` of shape (4,) (the same task for
    every sub-env) or (N, 4), paper units.
    """

    metadata: ClassVar[dict] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        max_episode_steps: int = 200,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        backend: str = "analytic",
        arm: ArmSpec = PAPER_ARM,
        reward_weights: RewardWeights | dict | None = None,
        control_period: float = DEFAULT_CONTROL_PERIOD,
        joint_speeds: Sequence[float] = DEFAULT_JOINT_SPEEDS,
        success_tolerance: float = DEFAULT_SUCCESS_TOLERANCE,
        task_distribution: TaskDistribution | dict | None = None,
        observation_mode: str = "vector",
        render_mode: str | None = None,
        mujoco_options: dict | None = None,
    ):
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
        # The single env validates every shared keyword and holds the derived constants.
        self._proto = Sph4StraightPathEnv(arm=arm, reward_weights=reward_weights, control_period=control_period,
                                          joint_speeds=joint_speeds, success_tolerance=success_tolerance,
                                          task_distribution=task_distribution, backend=backend,
                                          mujoco_options=mujoco_options)
        self.backend = backend
        self.arm = arm
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.weights = self._proto.weights
        self.task_distribution = self._proto.task_distribution
        self.success_tolerance = self._proto.success_tolerance
        self.catalogue = catalogue(arm)
        self.single_action_space = self._proto.action_space
        self.single_observation_space = self._proto.observation_space
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)

        n = self.num_envs
        self._step_size = [float(v) for v in np.asarray(self._proto.joint_speeds) * self._proto.control_period]
        self._lo, self._hi = list(arm.lower), list(arm.upper)
        self._range = [h - lo for lo, h in zip(self._lo, self._hi)]
        self._limited = arm.limited_mask
        self._reach = self._proto._reach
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
        self._mujoco = None
        if backend == "mujoco":
            from .backends.mujoco import MujocoBatch

            self._mujoco = MujocoBatch(self._proto._backend, n)

    # ================================================================== API
    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            if not isinstance(seed, (int, np.integer)):
                raise ValueError("seed must be one int (the vector env has one RNG)")
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(int(seed))
        options = dict(options or {})
        pinned = {k: options.pop(k) for k in ("q_initial", "q_goal") if k in options}
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; valid: ['q_initial', 'q_goal']")
        everyone = np.ones(self.num_envs, dtype=bool)
        if pinned:
            if set(pinned) != {"q_initial", "q_goal"}:
                raise ValueError("reset options must give both 'q_initial' and 'q_goal' (paper units)")
            q_i = np.broadcast_to(np.asarray(pinned["q_initial"], dtype=np.float64), (self.num_envs, 4))
            q_g = np.broadcast_to(np.asarray(pinned["q_goal"], dtype=np.float64), (self.num_envs, 4))
            tasks = [pinned_task(q_i[k], q_g[k], spec=self.arm, n_div=self.task_distribution.n_div)
                     for k in range(self.num_envs)]
            self._install(everyone, tasks)
        else:
            self._install(everyone, None)
        self._autoreset[:] = False
        sing = self.singular_distance()
        dev, _, _ = self._line()
        obs = self._observe(sing)
        return obs, self._info(dev, sing, {t: np.zeros(self.num_envs) for t in TERMS},
                               np.zeros(self.num_envs, dtype=bool))

    def step(self, actions):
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
        q = self._q
        if self._mujoco is not None:  # the servo targets integrate the actions; the joints are the physics'
            self._mujoco.step(a, None if everyone else np.flatnonzero(stepping))
            q[:] = self._mujoco.joints()
        else:
            for j in range(N_JOINTS):
                x = q[j] + a[j] * self._step_size[j]
                if self._limited[j]:  # mechanical stop
                    np.clip(x, self._lo[j], self._hi[j], out=x)
                else:
                    x = self._lo[j] + np.mod(x - self._lo[j], 2 * math.pi)
                q[j] = x if everyone else np.where(stepping, x, q[j])
        sing = self.singular_distance()
        dev, prog, goal_dist = self._line()
        w = self.weights
        sing_pen = np.square(np.maximum(0.0, 1.0 - sing / w.singular_margin))
        lim_pen = np.zeros(self.num_envs)
        for j in np.flatnonzero(self._limited):
            m = np.minimum(q[j] - self._lo[j], self._hi[j] - q[j]) / self._range[j]
            lim_pen += np.square(np.maximum(0.0, 1.0 - m / w.limit_margin))
        success = goal_dist <= self.success_tolerance
        terms = {
            "deviation": -w.deviation * dev,
            "singular": -w.singular * sing_pen,
            "limit": -w.limit * lim_pen,
            "action": -w.action * (a[0] * a[0] + a[1] * a[1] + a[2] * a[2] + a[3] * a[3]) / N_JOINTS,
            "progress": w.progress * (prog - self._progress),
            "success": w.success * success,
        }
        reward = terms["deviation"] + terms["singular"] + terms["limit"] + terms["action"] + terms["progress"] \
            + terms["success"]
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
            for t in TERMS:
                terms[t] = np.where(stepping, terms[t], 0.0)

        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            if not everyone:
                self._install(~stepping, None)
                sing = self.singular_distance()
                dev, _, _ = self._line()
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
                self._line()
                obs = np.where(done[:, None], self._observe(sing), obs)
        return obs, reward, terminated, truncated, info

    # ================================================================== state views
    #: Arrays that make the env's state between steps (the line caches are recomputed by every step).
    _STATE_ARRAYS = ("_q", "_start", "_end", "_dir", "_length", "_progress", "_prev_action", "_steps", "_autoreset")

    def get_state(self) -> dict:
        """Everything the next steps depend on, as copies (picklable): arrays, tasks, RNG, MuJoCo state.

        :meth:`set_state` on an env made with the same arguments continues bit for bit (what a resumed
        training run needs).
        """
        state = {name: getattr(self, name).copy() for name in self._STATE_ARRAYS}
        state["task_refs"] = list(self._task_refs)
        state["rng"] = self.np_random.bit_generator.state
        state["mujoco"] = self._mujoco.get_state() if self._mujoco is not None else None
        return state

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state` (``ValueError`` if it is another backend's or another size's)."""
        if (state["mujoco"] is None) != (self._mujoco is None) or state["_q"].shape != self._q.shape:
            raise ValueError(f"state of a {'mujoco' if state['mujoco'] is not None else 'analytic'} vector env "
                             f"with {state['_q'].shape[1]} sub-envs cannot be set on this {self.backend} one "
                             f"with {self.num_envs}")
        for name in self._STATE_ARRAYS:
            setattr(self, name, state[name].copy())
        self._task_refs = list(state["task_refs"])
        self.np_random.bit_generator.state = state["rng"]
        if self._mujoco is not None:
            self._mujoco.set_state(state["mujoco"])

    @property
    def q(self) -> np.ndarray:
        """Joints of every sub-env, (N, 4) internal units (a copy)."""
        return self._q.T.copy()

    @property
    def progress(self) -> np.ndarray:
        return self._progress.copy()

    # ================================================================== internals
    def singular_distance(self) -> np.ndarray:
        """Normalized distance to the nearest catalogued set, (N,); same pairs/sets as Catalogue.distance."""
        cat = self.catalogue
        squared = [np.square((self._q[j] - v) * inv) if not wrap else
                   np.square((np.remainder(self._q[j] - v + math.pi, 2 * math.pi) - math.pi) * inv)
                   for j, v, inv, wrap in cat._pair_list]
        best = None
        for members in cat._set_pairs:
            total = squared[members[0]]
            for k in members[1:]:
                total = total + squared[k]
            best = total if best is None else np.minimum(best, total)
        return np.sqrt(best)

    def _install(self, mask: np.ndarray, tasks: list[Task] | None) -> None:
        """Start new episodes in the sub-envs of ``mask`` (sampled tasks unless ``tasks`` is given)."""
        idx = np.flatnonzero(mask)
        if not len(idx):
            return
        if tasks is None:
            batch = sample_task_batch(self.np_random, len(idx), spec=self.arm, distribution=self.task_distribution)
            q0, start, end = batch.q_initial, batch.start, batch.end
            for j, k in enumerate(idx):
                self._task_refs[k] = (batch, j)
        else:
            chosen = [tasks[k] for k in idx]
            q0 = np.array([t.q_initial for t in chosen])
            start = np.array([t.start for t in chosen])
            end = np.array([t.end for t in chosen])
            for k, t in zip(idx, chosen):
                self._task_refs[k] = t
        self._q[:, idx] = q0.T
        if self._mujoco is not None:
            self._mujoco.reset(idx, q0.T)
            self._q[:, idx] = self._mujoco.joints()[:, idx]
        self._start[:, idx] = start.T
        self._end[:, idx] = end.T
        axis = self._end[:, idx] - self._start[:, idx]
        self._length[idx] = np.sqrt(np.sum(axis * axis, axis=0))
        self._dir[:, idx] = axis / self._length[idx]
        self._prev_action[:, idx] = 0.0
        self._steps[idx] = 0
        self._progress[idx] = 0.0  # every task starts at its segment's start: FK(q_initial) = start

    def task(self, i: int) -> Task:
        """Sub-env ``i``'s current task (built on demand)."""
        ref = self._task_refs[i]
        return ref if isinstance(ref, Task) else ref[0].task(ref[1])

    def _line(self):
        """Tip, deviation vector and goal vector (cached for :meth:`_observe`); returns (dev, t, goal dist)."""
        q1, q2, q3, q4 = self._q
        r = q4 + self.arm.d4
        c3 = np.cos(q3)
        rc3 = r * c3
        tip = self._tip = (rc3 * np.cos(q1), rc3 * np.sin(q1), r * np.sin(q3) + q2 + self.arm.d1)
        st, u = self._start, self._dir
        rel = (tip[0] - st[0], tip[1] - st[1], tip[2] - st[2])
        s = np.clip(rel[0] * u[0] + rel[1] * u[1] + rel[2] * u[2], 0.0, self._length)
        dv = self._dv = (rel[0] - s * u[0], rel[1] - s * u[1], rel[2] - s * u[2])
        g = self._g = (self._end[0] - tip[0], self._end[1] - tip[1], self._end[2] - tip[2])
        dev = np.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
        self._goal_dist = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
        return dev, s / self._length, self._goal_dist

    def _observe(self, sing: np.ndarray) -> np.ndarray:
        """Observations (N, 24) from the state and the line quantities of the last :meth:`_line` call."""
        r, two_r = self._reach, 2.0 * self._reach
        q = self._q
        rows = np.empty((OBS_SIZE, self.num_envs), dtype=np.float32)  # filled row by row (contiguous), then .T
        rows[0] = np.sin(q[0])
        rows[1] = np.cos(q[0])
        for j in (1, 2, 3):
            rows[1 + j] = 2.0 * (q[j] - self._lo[j]) / self._range[j] - 1.0
        if self._mujoco is not None:  # soft limits: a joint may pass a stop slightly (as the single env)
            np.clip(rows[2:5], -1.0, 1.0, out=rows[2:5])
        for i in range(3):
            rows[5 + i] = self._tip[i] / r
            rows[8 + i] = self._dv[i] / two_r
            rows[11 + i] = self._g[i] / two_r
            rows[14 + i] = self._dir[i]
        rows[17] = self._progress
        rows[18] = self._goal_dist / self._proto._dist_scale
        rows[19] = np.minimum(sing, 1.0)
        rows[20:24] = self._prev_action
        return np.ascontiguousarray(rows.T)

    def _info(self, dev, sing, terms, success) -> dict:
        on = np.ones(self.num_envs, dtype=bool)
        return {
            "deviation_mm": dev, "_deviation_mm": on,
            "singular_distance": sing, "_singular_distance": on,
            "is_success": np.asarray(success, dtype=bool), "_is_success": on,
            "ee_position_mm": np.stack(self._tip, axis=1), "_ee_position_mm": on,
            "progress": self._progress.copy(), "_progress": on,
            "reward_terms": terms, "_reward_terms": on,
        }


def make_vector_env(num_envs: int = 1, max_episode_steps: int | None = None, **kwargs):
    """Vector entry point for ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``.

    Both backends get the native :class:`Sph4StraightPathVectorEnv` (MuJoCo: one ``mujoco.batch.Batch`` for
    all sub-envs, whose physics runs ~2x faster on 2 threads than a loop over MjData: ``scripts/bench.py
    --only mujoco``, ``mujoco_batch_speedup``). ``vectorization_mode="sync"``/``"async"`` still give
    Gymnasium's vector envs of single envs.
    """
    import inspect

    valid = [p for p in inspect.signature(Sph4StraightPathVectorEnv.__init__).parameters if p not in ("self",)]
    unknown = sorted(set(kwargs) - set(valid))
    if unknown:
        raise TypeError(f"Sph4StraightPath-v0 (vector) got unknown keyword(s) {unknown}; valid keywords: {valid}")
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    return Sph4StraightPathVectorEnv(num_envs, **kwargs)


class SB3VecEnv:
    """stable-baselines3 ``VecEnv`` over :class:`Sph4StraightPathVectorEnv` (created lazily as SB3's class).

    Use :func:`SB3VecEnv.create` — it subclasses SB3's ``VecEnv`` only when SB3 is installed, so the core
    package does not depend on it.
    """

    @staticmethod
    def create(num_envs: int, seed: int | None = None, **kwargs):
        from stable_baselines3.common.vec_env.base_vec_env import VecEnv

        class _Adapter(VecEnv):
            def __init__(self):
                self.venv = Sph4StraightPathVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
                super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
                self._seed = seed
                self._actions = None

            def reset(self):
                obs, _ = self.venv.reset(seed=self._seed)
                self._seed = None  # seed once; later resets continue the RNG stream
                self.reset_infos = [{} for _ in range(self.num_envs)]
                return obs

            def step_async(self, actions):
                self._actions = np.asarray(actions)

            def step_wait(self):
                obs, reward, terminated, truncated, info = self.venv.step(self._actions)
                done = terminated | truncated
                infos = [{"is_success": bool(info["is_success"][k]),
                          "TimeLimit.truncated": bool(truncated[k] and not terminated[k]),
                          "deviation_mm": float(info["deviation_mm"][k])} for k in range(self.num_envs)]
                if done.any():
                    final = info["final_obs"]
                    for k in np.flatnonzero(done):
                        infos[k]["terminal_observation"] = final[k]
                return obs, reward.astype(np.float32), done, infos

            def close(self):
                self.venv.close()

            def get_attr(self, attr_name, indices=None):
                return [getattr(self.venv, attr_name) for _ in self._indices(indices)]

            def set_attr(self, attr_name, value, indices=None):
                setattr(self.venv, attr_name, value)

            def env_method(self, method_name, *args, indices=None, **kw):
                return [getattr(self.venv, method_name)(*args, **kw) for _ in self._indices(indices)]

            def env_is_wrapped(self, wrapper_class, indices=None):
                return [False for _ in self._indices(indices)]

            def _indices(self, indices):
                if indices is None:
                    return range(self.num_envs)
                return [indices] if isinstance(indices, int) else indices

            def seed(self, seed=None):
                self._seed = seed
                return [seed] * self.num_envs

        return _Adapter()

