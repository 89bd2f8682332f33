"""Micro-benchmarks of the package's hot paths (timings stay out of the test suite; they live here).

Usage::

    python scripts/bench.py                       # every part, a table on stdout
    python scripts/bench.py --only singular       # one part (repeat --only for several)
    python scripts/bench.py --json > bench.json   # one JSON object on stdout, the table on stderr

Read the numbers with care: the machines this runs on are shared and noisy (a few cores, other jobs),
so absolute microseconds move by tens of percent between runs. Compare only figures, and ratios of
figures, measured in the same run. Every run therefore also times a reference, one plain numpy call
(``np.sin`` on a 4-vector, key ``numpy_call_us``), and the table states each single-call cost as a
multiple of it: a single-configuration function cannot be cheaper than the few numpy calls it makes.

Timing is timeit's best-of-N: each figure is the smallest of ``--repeat`` rounds, each round looping the
call until it has run for at least ``--min-time`` seconds (garbage collection off, ``time.perf_counter``).
Figures are microseconds per call (``*_us``) or per configuration of a batch (``*_us_per_config``);
the ``generator`` part reports throughputs (``*_points_per_s``), the ``vector`` part env-steps per second.
A figure that could not be measured (an optional package missing) is ``null`` in the JSON object and
``n/a`` in the table. A figure with a sub-key (``Figure.sub``, e.g. one per number of sub-envs) is
``key[sub]`` in the table and ``{"key": {"sub": value, ...}}`` in the JSON object.

Parts (``--only``):

* ``kinematics`` — :func:`~sph4_env.kinematics.forward` and :func:`~sph4_env.kinematics.jacobian` on one
  configuration and on a batch (``--batch``, 100 000 by default).
* ``singular`` — :meth:`~sph4_env.singular.Catalogue.distance` on one configuration and on a batch, and
  :meth:`~sph4_env.singular.Catalogue.distance_single` (the env's per-step path).
* ``generator`` — the paper's geometric path generator (``sph4_env.planner.plan_batch``) against the
  Robotics Toolbox for Python solving the same Cartesian path points with Levenberg–Marquardt IK
  (``ikine_LM`` in Python, ``ik_LM`` in C++), in points per second. Needs the ``bench`` extra
  (``pip install -e .[bench]``); without it the RTB figures are ``null`` and the part says so.
  See :func:`bench_generator` for what exactly is timed.
* ``env`` — one ``gymnasium.make("Sph4StraightPath-v0")`` env (default wrappers) against Gymnasium's
  ``Pendulum-v1`` and ``Reacher-v5`` (MuJoCo; needs ``mujoco`` and ``imageio``, else ``null``), timed the same
  way in interleaved rounds: µs per ``env.step(action)`` with pre-generated actions, resets on episode end
  included in the average. See :func:`bench_env`.
* ``trackers`` — the batched experts per arm and step at N = 256: the paper's IK closed loop and the CLIK
  expert, against a native vector-env step. See :func:`bench_trackers`.
* ``train`` — the default config's PPO and imitation throughput against SB3's PPO defaults on Pendulum-v1
  (``--train-steps``; ``--imitation-episodes`` and ``--torch-threads`` size it down for a test, the figures are
  the defaults'). See :func:`bench_train`.
* ``vector`` — env-steps/s of the native vector env (``make_vec(..., "vector_entry_point")``) and of a
  ``SyncVectorEnv`` of the single env at N = 1, 64, 4096 sub-envs (``--batch`` caps N), auto-resets
  included, and the native env's peak memory at the largest N. See :func:`bench_vector`.

Adding a part: write ``def bench_<name>(ctx: Context) -> list[Figure]`` and add it to :data:`PARTS`. Its
figures appear in the table and in the JSON object under their keys; keys must be unique across parts.
Configurations are drawn uniformly inside the arm's joint box from a seeded numpy Generator (``--seed``).
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import itertools
import json
import math
import os
import platform
import sys
import time
import timeit
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sph4_env import kinematics
from sph4_env.analysis.robotics_toolbox import (
    M_PER_MM,
    RTB_POSITION_MASK,
    RTB_TIP_TOL_MM,
    rtb_fkine_mm,
    rtb_joint_scale,
    rtb_model,
)
from sph4_env.arm import PAPER_ARM, ArmSpec
from sph4_env.cli import ArgumentParser
from sph4_env.singular import catalogue

#: The longest round a flag may ask for, s (a figure is the best of --repeat rounds: minutes would add nothing).
MAX_ROUND_SECONDS = 60.0


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = ArgumentParser(prog="bench.py", description=__doc__.split("\n")[0])
    parser.add_argument("--only", action="append", choices=sorted(PARTS), metavar="PART",
                        help=f"run only this part (repeatable); one of {', '.join(PARTS)}; default: all")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object with every figure to stdout (the table goes to stderr)")
    parser.add_argument("--repeat", type=int, default=5, help="rounds per figure; the best round is reported")
    parser.add_argument("--min-time", type=float, default=0.05, help="seconds each round loops for, at least")
    parser.add_argument("--batch", type=int, default=100_000, help="configurations in a batched call")
    parser.add_argument("--round-time", type=float, default=0.2,
                        help="seconds each round of the env and vector parts loops for, at least")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random configurations")
    parser.add_argument("--train-steps", type=int, default=262_144,
                        help="env steps of the train part's PPO measurement (whole rollouts, at least one)")
    parser.add_argument("--torch-threads", type=int, default=None, metavar="N",
                        help="torch threads of the train part (default the config's train.torch_threads, 2)")
    parser.add_argument("--imitation-episodes", type=int, default=None, metavar="N",
                        help="expert episodes of the train part's imitation measurement (default the config's "
                             "bc.n_episodes, 800; DAgger's rounds scaled with it)")
    args = parser.parse_args(argv)
    for flag in ("repeat", "batch", "train_steps", "imitation_episodes", "torch_threads"):
        if getattr(args, flag) is not None and getattr(args, flag) < 1:
            parser.error(f"--{flag.replace('_', '-')} {getattr(args, flag)} must be >= 1")
    for flag in ("min_time", "round_time"):  # a round loops until it has run this long: inf would never end
        value = getattr(args, flag)
        if not (math.isfinite(value) and 0.0 <= value <= MAX_ROUND_SECONDS):
            parser.error(f"--{flag.replace('_', '-')} {value!r} must be in [0, {MAX_ROUND_SECONDS:g}] seconds")
    return args


# ---------------------------------------------------------------------------------------------- framework
@dataclass(frozen=True)
class Figure:
    """One measured (or counted) number.

    Attributes:
        key: JSON key, unique across parts (e.g. ``"fk_single_us"``).
        value: The number, in ``unit``; ``None`` where it could not be measured (JSON ``null``).
        unit: ``"us/call"``, ``"us/config"``, ``"points/s"``, ``"steps/s"``, ``"mm"``, ``"MB"`` or ``""`` for
            counts and ratios.
        label: What was measured, for the table.
        sub: ``None``, or the figure's entry in the JSON object ``key`` (e.g. the number of sub-envs, as a
            string): figures sharing a key and differing in ``sub`` form one JSON object.
    """

    key: str
    value: float | None
    unit: str
    label: str
    sub: str | None = None

    @property
    def name(self) -> str:
        """``key``, or ``key[sub]``: unique across the run."""
        return self.key if self.sub is None else f"{self.key}[{self.sub}]"


@dataclass
class Context:
    """What every part gets: the options, the arm, a seeded Generator and the reference call cost."""

    args: argparse.Namespace
    spec: ArmSpec
    rng: np.random.Generator
    numpy_call_us: float = float("nan")

    def configurations(self, n: int) -> np.ndarray:
        """``n`` joint vectors (n, 4) [rad, mm, rad, mm] drawn uniformly inside the spec's joint box."""
        return self.spec.lower_array + self.rng.random((n, 4)) * self.spec.range_array


def best_of(fn: Callable[[], object], *, repeat: int, min_time: float) -> float:
    """Best time per call of ``fn()``, in seconds (timeit's best-of-``repeat``).

    The loop count is doubled until one round takes at least ``min_time`` seconds, then ``repeat`` rounds
    of that many calls are timed and the fastest round, divided by the count, is returned.
    """
    timer = timeit.Timer(fn, timer=time.perf_counter)
    number = 1
    while timer.timeit(number) < min_time and number < 1 << 24:
        number *= 2
    return min(timer.repeat(repeat=repeat, number=number)) / number


def time_us(ctx: Context, fn: Callable[[], object], per: int = 1) -> float:
    """Best time of ``fn()`` in microseconds, divided by ``per`` (the batch size for per-config figures)."""
    return best_of(fn, repeat=ctx.args.repeat, min_time=ctx.args.min_time) * 1e6 / per


def bench_reference(ctx: Context) -> list[Figure]:
    """The yardstick measured in every run: one numpy ufunc call on a 4-vector."""
    x = ctx.configurations(1)[0]
    return [Figure("numpy_call_us", time_us(ctx, lambda: np.sin(x)), "us/call", "np.sin(x), x of shape (4,)")]


# ---------------------------------------------------------------------------------------------- parts
def bench_kinematics(ctx: Context) -> list[Figure]:
    """Forward kinematics and Jacobian, one configuration and per configuration of a batch."""
    spec, n = ctx.spec, ctx.args.batch
    q = ctx.configurations(1)[0]
    qb = ctx.configurations(n)
    fk, jac = kinematics.forward, kinematics.jacobian
    return [
        Figure("fk_single_us", time_us(ctx, lambda: fk(q, spec=spec)), "us/call", "forward(q), q (4,)"),
        Figure("fk_batch_us_per_config", time_us(ctx, lambda: fk(qb, spec=spec), per=n), "us/config",
               f"forward(q), q ({n}, 4)"),
        Figure("jacobian_single_us", time_us(ctx, lambda: jac(q, spec=spec)), "us/call", "jacobian(q), q (4,)"),
        Figure("jacobian_batch_us_per_config", time_us(ctx, lambda: jac(qb, spec=spec), per=n), "us/config",
               f"jacobian(q), q ({n}, 4)"),
    ]


def bench_singular(ctx: Context) -> list[Figure]:
    """Proximity to the singular catalogue: the batched distance, on one and many configurations, and the
    plain-Python single-configuration path."""
    cat = catalogue(ctx.spec)
    n = ctx.args.batch
    q = ctx.configurations(1)[0]
    q_floats = q.tolist()
    qb = ctx.configurations(n)
    return [
        Figure("n_minimal_sets", len(cat.minimal_sets()), "", "minimal sets in the catalogue (rows of distance)"),
        Figure("singular_distance_single_us", time_us(ctx, lambda: cat.distance(q)), "us/call",
               "Catalogue.distance(q), q (4,)"),
        Figure("singular_distance_fast_single_us", time_us(ctx, lambda: cat.distance_single(q_floats)), "us/call",
               "Catalogue.distance_single(q), q a list of 4 floats"),
        Figure("singular_distance_fast_single_ndarray_us", time_us(ctx, lambda: cat.distance_single(q)), "us/call",
               "Catalogue.distance_single(q), q an ndarray (4,)"),
        Figure("singular_distance_batch_us_per_config", time_us(ctx, lambda: cat.distance(qb), per=n), "us/config",
               f"Catalogue.distance(q), q ({n}, 4)"),
    ]


# ---------------------------------------------------------------------------------------------- generator vs RTB
#: Divisions of each straight segment: the generator returns ``GENERATOR_N_DIV + 1`` joint vectors per task.
GENERATOR_N_DIV = 10
#: Tasks (random pairs of configurations) in the generator's batched call; ``--batch`` caps it.
GENERATOR_TASKS = 10_000
#: Feasible tasks whose path points the Robotics Toolbox solves one by one; ``--batch`` caps it.
RTB_SEGMENTS = 20
#: RTB's ``fkine`` must reproduce :func:`~sph4_env.kinematics.forward` to this, mm.
RTB_FKINE_TOL_MM = 1e-9
#: Configurations of the fkine check.
RTB_FKINE_SAMPLES = 1000


def _import_rtb() -> tuple[str, str] | None:
    """``None`` if roboticstoolbox imports, else ``(short reason, details)``."""
    try:
        import roboticstoolbox  # noqa: F401
    except ImportError as exc:
        return "roboticstoolbox-python not installed", f"{exc}; install the bench extra: pip install -e '.[bench]'"
    except Exception as exc:  # noqa: BLE001 - a broken install (e.g. a numpy ABI clash) must not stop the bench
        return "roboticstoolbox-python not importable", f"{type(exc).__name__}: {exc}"
    return None


#: The RTB solvers timed: figure-key stem, description.
_RTB_SOLVERS: tuple[tuple[str, str], ...] = (
    ("ikine_lm", "robot.ikine_LM (Python LM)"),
    ("ik_lm", "robot.ik_LM (C++ LM)"),
    ("ets_ik_lm", "ets.ik_LM (C++ LM, ETS built once)"),
)


def _rtb_keys() -> list[tuple[str, str]]:
    """(key, unit) of every RTB figure, in report order."""
    keys = [("rtb_fkine_max_error_mm", "mm"), ("rtb_points", "")]
    for stem, _ in _RTB_SOLVERS:
        keys += [(f"rtb_{stem}_points_per_s", "points/s"), (f"rtb_{stem}_success_fraction", ""),
                 (f"rtb_{stem}_max_tip_error_mm", "mm")]
    return keys


def bench_generator(ctx: Context) -> list[Figure]:
    """The paper's geometric path generator against the Robotics Toolbox's numerical IK, in points/s.

    Tasks are pairs ``(q_initial, q_goal)`` drawn uniformly in the joint box. The generator plans
    ``min(GENERATOR_TASKS, --batch)`` of them in one ``plan_batch(q_initial, q_goal, GENERATOR_N_DIV)`` call;
    every task counts ``n_div + 1`` points, feasible or not. It is also timed on a single task (B = 1).
    Its accuracy, over the feasible tasks: the largest distance of ``forward(plan.q)`` from the straight
    line through the task's two tips, and of the first/last point from those tips (the start tip is that of
    ``plan.q_initial``, the configuration actually used: a re-planned task's q3_initial is replaced).

    RTB then solves the same Cartesian points, ``forward(plan.q)`` of the first ``min(RTB_SEGMENTS,
    --batch)`` feasible tasks, position only (mask ``RTB_POSITION_MASK``, tip tolerance
    ``RTB_TIP_TOL_MM``), point after point as a tracker would: the first point starts from
    ``plan.q_initial``, each later one warm-starts from the previous solution (from the last successful one
    after a failure). All ``n_div + 1`` points of a segment are solved and counted, the first (already
    solved by its start) included. Timed per round of all segments, best of ``--repeat`` rounds. A success is
    RTB's own flag (residual under ``tol`` within the joint limits); the tip error is measured with
    :func:`~sph4_env.kinematics.forward` on RTB's solution. Before any of this, RTB's ``fkine`` is checked
    against ``forward`` on ``RTB_FKINE_SAMPLES`` configurations (``RuntimeError`` beyond
    ``RTB_FKINE_TOL_MM``).

    Without roboticstoolbox-python the generator figures are still measured and every RTB figure is
    ``None`` (JSON ``null``), with a line on stderr saying why.
    """
    from sph4_env.planner import plan_batch  # imported here: the other parts do not need it

    spec, n_div = ctx.spec, GENERATOR_N_DIV
    n_points = n_div + 1
    n_tasks = min(GENERATOR_TASKS, ctx.args.batch)
    q_initial, q_goal = ctx.configurations(n_tasks), ctx.configurations(n_tasks)

    plan = plan_batch(q_initial, q_goal, n_div, spec=spec)
    q_plan, feasible = np.asarray(plan.q, dtype=np.float64), np.asarray(plan.feasible, dtype=bool)
    if q_plan.shape != (n_tasks, n_points, 4) or feasible.shape != (n_tasks,):
        raise RuntimeError(f"plan_batch returned q {q_plan.shape}, feasible {feasible.shape}; expected "
                           f"({n_tasks}, {n_points}, 4) and ({n_tasks},)")
    # A re-planned task (eq. 30-34) starts from a replaced q3_initial: its segment starts at that tip.
    q_start = np.asarray(plan.q_initial, dtype=np.float64)[feasible]
    batch_us = time_us(ctx, lambda: plan_batch(q_initial, q_goal, n_div, spec=spec), per=n_tasks * n_points)
    qa1, qb1 = q_initial[:1], q_goal[:1]
    single_us = time_us(ctx, lambda: plan_batch(qa1, qb1, n_div, spec=spec), per=n_points)

    x = kinematics.forward(q_plan[feasible], spec=spec)  # (F, n_points, 3) mm
    xa, xb = kinematics.forward(q_start, spec=spec), kinematics.forward(q_goal[feasible], spec=spec)
    if len(x):
        chord = xb - xa
        length = np.linalg.norm(chord, axis=-1, keepdims=True)
        u = np.divide(chord, length, out=np.zeros_like(chord), where=length > 0)[:, None, :]
        rel = x - xa[:, None, :]
        line_error = float(np.linalg.norm(rel - (rel * u).sum(-1, keepdims=True) * u, axis=-1).max())
        end_error = float(max(np.linalg.norm(x[:, 0] - xa, axis=-1).max(),
                              np.linalg.norm(x[:, -1] - xb, axis=-1).max()))
    else:
        line_error = end_error = None
    figures = [
        Figure("generator_points_per_s", 1e6 / batch_us, "points/s",
               f"plan_batch: {n_tasks} tasks x {n_points} points, one call"),
        Figure("generator_single_points_per_s", 1e6 / single_us, "points/s",
               f"plan_batch: 1 task x {n_points} points, one call"),
        Figure("generator_feasible_fraction", float(feasible.mean()), "", "tasks the generator reports feasible"),
        Figure("generator_max_line_error_mm", line_error, "mm",
               "feasible tasks: largest distance of forward(plan.q) from the straight line"),
        Figure("generator_max_endpoint_error_mm", end_error, "mm",
               "feasible tasks: first/last point's distance from forward(plan.q_initial / q_goal)"),
    ]

    why_not = _import_rtb()
    n_seg = min(RTB_SEGMENTS, ctx.args.batch, int(feasible.sum()))
    if why_not is None and n_seg == 0:
        why_not = "no feasible task to give RTB", "every planned task is infeasible"
    if why_not is not None:
        print(f"generator: {why_not[0]} ({why_not[1]}): the RTB figures are null", file=sys.stderr)
        return figures + [Figure(key, None, unit, f"not measured: {why_not[0]}") for key, unit in _rtb_keys()]

    robot = rtb_model(spec)
    scale = rtb_joint_scale()
    q_check = ctx.configurations(RTB_FKINE_SAMPLES)
    fkine_error = float(np.abs(rtb_fkine_mm(robot, q_check) - kinematics.forward(q_check, spec=spec)).max())
    if not fkine_error <= RTB_FKINE_TOL_MM:
        raise RuntimeError(f"the RTB model's fkine differs from kinematics.forward by {fkine_error:.3g} mm "
                           f"(> {RTB_FKINE_TOL_MM:g} mm): rtb_model() does not match the DH table")

    targets = x[:n_seg]  # (S, n_points, 3) mm: the generator's own points
    poses = np.broadcast_to(np.eye(4), targets.shape[:2] + (4, 4)).copy()
    poses[..., :3, 3] = targets * M_PER_MM
    starts = q_start[:n_seg] * scale
    mask = np.array(RTB_POSITION_MASK)
    tol = 0.5 * (RTB_TIP_TOL_MM * M_PER_MM) ** 2
    ets = robot.ets()
    seed = ctx.args.seed
    solve = {
        "ikine_lm": lambda pose, q0: robot.ikine_LM(pose, q0=q0, mask=mask, tol=tol, seed=seed),
        "ik_lm": lambda pose, q0: robot.ik_LM(pose, q0=q0, mask=mask, tol=tol),
        "ets_ik_lm": lambda pose, q0: ets.ik_LM(pose, q0=q0, mask=mask, tol=tol),
    }

    def track(step: Callable) -> tuple[np.ndarray, np.ndarray]:
        q_out, ok = np.empty((n_seg, n_points, 4)), np.zeros((n_seg, n_points), dtype=bool)
        for s in range(n_seg):
            q = starts[s]
            for k in range(n_points):
                sol = step(poses[s, k], q)
                q_out[s, k], ok[s, k] = sol.q, sol.success
                if sol.success:
                    q = sol.q
        return q_out, ok

    figures += [Figure("rtb_fkine_max_error_mm", fkine_error, "mm",
                       f"RTB fkine vs kinematics.forward, {RTB_FKINE_SAMPLES} random configurations"),
                Figure("rtb_points", float(n_seg * n_points), "",
                       f"points RTB solves: {n_seg} feasible segments x {n_points}, warm-started")]
    for stem, text in _RTB_SOLVERS:
        q_rtb, ok = track(solve[stem])
        tip_error = np.linalg.norm(kinematics.forward(q_rtb / scale, spec=spec) - targets, axis=-1)
        seconds = best_of(lambda step=solve[stem]: track(step), repeat=ctx.args.repeat, min_time=0.0)
        figures += [
            Figure(f"rtb_{stem}_points_per_s", n_seg * n_points / seconds, "points/s",
                   f"{text}, mask {list(RTB_POSITION_MASK)}, tip tol {RTB_TIP_TOL_MM:g} mm"),
            Figure(f"rtb_{stem}_success_fraction", float(ok.mean()), "", f"{text}: points solved"),
            Figure(f"rtb_{stem}_max_tip_error_mm", float(tip_error[ok].max()) if ok.any() else None, "mm",
                   f"{text}: solved points' tip error"),
        ]
    return figures


# ---------------------------------------------------------------------------------------------- env and vector env
#: The env under test, as registered by ``import sph4_env``.
ENV_ID = "Sph4StraightPath-v0"
#: Gymnasium's envs timed beside it in the ``env`` part: (figure-key stem, id).
REFERENCE_ENVS: tuple[tuple[str, str], ...] = (("pendulum", "Pendulum-v1"), ("reacher", "Reacher-v5"))
#: Pre-generated actions each single env cycles through (drawn once, uniformly in its action space).
ACTION_POOL = 1024
#: Sub-env counts of the ``vector`` part (each capped by ``--batch``).
VECTOR_SIZES = (1, 64, 4096)
#: Pre-generated action batches each vector env cycles through.
VECTOR_ACTION_POOL = 32
#: A SyncVectorEnv with more sub-envs than this is timed on a short window only (:data:`SYNC_SHORT_CALLS`).
SYNC_FULL_MAX = 64
#: ``step`` calls per round of the short SyncVectorEnv window (no episode ends inside it).
SYNC_SHORT_CALLS = 8
#: Steps after the reset in the memory measurement of the native vector env.
MEMORY_STEPS = 100


def _box_actions(space, count: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``count`` actions drawn uniformly in the Box ``space`` (its dtype), each its own (shape,) array."""
    low, high = np.broadcast_to(space.low, space.shape), np.broadcast_to(space.high, space.shape)
    draws = rng.uniform(low, high, (count, *space.shape)).astype(space.dtype)
    return [draws[k] for k in range(count)]


def _timed(fn: Callable[[], object]) -> float:
    """Seconds of one ``fn()`` call, garbage collection off (as timeit does)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        t0 = time.perf_counter()
        fn()
        return time.perf_counter() - t0
    finally:
        if enabled:
            gc.enable()


class _SingleEnvLoop:
    """Steps one env over a cycle of pre-generated actions, resetting when an episode ends (timed with it)."""

    def __init__(self, env, actions: list[np.ndarray]):
        self.env, self.actions = env, actions
        self.steps = self.ended = 0
        self._pos = 0

    def run(self, n: int) -> None:
        step, reset, actions, pool = self.env.step, self.env.reset, self.actions, len(self.actions)
        ended = 0
        start = self._pos
        for action in itertools.islice(itertools.cycle(actions[start:] + actions[:start]), n):
            _, _, terminated, truncated, _ = step(action)
            if terminated or truncated:
                reset()
                ended += 1
        self._pos = (start + n) % pool
        self.steps += n
        self.ended += ended

    def calibrate(self, round_time: float) -> int:
        """Steps per round: doubled until one round takes ``round_time`` (the doubling warms the env up)."""
        n = 64
        while _timed(lambda n=n: self.run(n)) < round_time and n < 1 << 24:
            n *= 2
        return n


def _make_env(env_id: str, **kwargs):
    """``(gymnasium.make(env_id, **kwargs), None)``, or ``(None, reason)`` if it cannot be made."""
    import gymnasium as gym

    import sph4_env  # noqa: F401 - registers Sph4StraightPath-v0

    try:
        return gym.make(env_id, **kwargs), None
    except Exception as exc:  # noqa: BLE001 - a missing optional dependency (mujoco, imageio) must not stop the bench
        return None, f"{type(exc).__name__}: {exc}"


def bench_env(ctx: Context) -> list[Figure]:
    """The single env's step and reset against Gymnasium's Pendulum-v1 and Reacher-v5, timed alike.

    Every env is built with ``gymnasium.make`` (its default wrappers: TimeLimit, OrderEnforcing,
    PassiveEnvChecker), reset with ``--seed``, and stepped over a pool of :data:`ACTION_POOL` actions drawn
    once, uniformly in its action space (sampling inside the loop would cost more than a Pendulum step).
    When an episode ends (terminated or truncated) the loop calls ``reset()`` and that time stays in the
    round: ``*_step_us`` is the average cost of a step *with its share of the resets*, which differs between
    the envs (this env and Pendulum truncate at 200 steps, Reacher at 50; this env's reset samples and plans a
    task, see ``env_reset_us``). Each env's steps per round are doubled until one round takes
    ``--round-time``; then ``--repeat`` rounds run interleaved (this env, Pendulum, Reacher, this env, ...),
    garbage collection off. ``*_step_us`` is each env's best round; ``env_over_pendulum`` and
    ``env_over_reacher`` are the *median over rounds* of the ratio of that round's two figures, which
    machine noise hits alike. ``*_reset_us`` times ``reset()`` alone (best of ``--repeat``, ``--min-time``).

    Without Reacher-v5 (mujoco or imageio missing) its figures are ``None``, with a line on stderr saying why.
    """
    import statistics

    stems = ["env", "env_task", "env_goal"] + [stem for stem, _ in REFERENCE_ENVS]
    ids = dict([("env", ENV_ID), ("env_task", ENV_ID), ("env_goal", ENV_ID), *REFERENCE_ENVS])
    # the task-space action mode (its map runs in every step), goal mode (its Dict and compute_reward's reward)
    options = {"env_task": {"action_mode": "task"}, "env_goal": {"observation_mode": "goal"}}
    loops: dict[str, _SingleEnvLoop] = {}
    for stem in stems:
        env, why = _make_env(ids[stem], **options.get(stem, {}))
        if env is None:
            if stem == "env":
                raise RuntimeError(f"gymnasium.make({ENV_ID!r}) failed: {why}")
            print(f"env: {ids[stem]} unavailable ({why}): its figures are null", file=sys.stderr)
            continue
        env.reset(seed=ctx.args.seed)
        env.action_space.seed(ctx.args.seed)
        loops[stem] = _SingleEnvLoop(env, _box_actions(env.action_space, ACTION_POOL, ctx.rng))

    counts = {stem: loop.calibrate(ctx.args.round_time) for stem, loop in loops.items()}
    for loop in loops.values():
        loop.steps = loop.ended = 0  # count episode ends over the timed rounds only
    rounds: dict[str, list[float]] = {stem: [] for stem in loops}
    for _ in range(ctx.args.repeat):
        for stem, loop in loops.items():
            rounds[stem].append(_timed(lambda loop=loop, n=counts[stem]: loop.run(n)) * 1e6 / counts[stem])

    figures = []
    for stem in stems:
        env_id = ids[stem]
        loop = loops.get(stem)
        if loop is None:
            figures.append(Figure(f"{stem}_step_us", None, "us/call", f"not measured: {env_id} unavailable"))
            continue
        per_1000 = 1000 * loop.ended / loop.steps
        mode = "".join(f" ({k}={v!r})" for k, v in options.get(stem, {}).items())
        figures.append(Figure(f"{stem}_step_us", min(rounds[stem]), "us/call",
                              f"{env_id}{mode} step, resets included ({per_1000:.1f} episode ends/1000 steps), "
                              f"{counts[stem]} steps/round"))
    for stem in stems:
        loop = loops.get(stem)
        value = time_us(ctx, loop.env.reset) if loop is not None else None
        figures.append(Figure(f"{stem}_reset_us", value, "us/call", f"{ids[stem]} reset() alone"))
    for stem, env_id in REFERENCE_ENVS:
        if stem in loops:
            per_round = [a / b for a, b in zip(rounds["env"], rounds[stem])]
            value = statistics.median(per_round)
            text = (f"env step / {env_id} step: median of {len(per_round)} interleaved rounds "
                    f"(range {min(per_round):.3g}-{max(per_round):.3g})")
        else:
            value, text = None, f"not measured: {env_id} unavailable"
        figures.append(Figure(f"env_over_{stem}", value, "", text))
    if "pendulum" in loops:
        per_round = [a / b for a, b in zip(rounds["env_task"], rounds["pendulum"])]
        figures.append(Figure("env_task_over_pendulum", statistics.median(per_round), "",
                              f"action_mode='task' step / Pendulum-v1 step: median of {len(per_round)} interleaved "
                              "rounds"))
    per_round = [a / b for a, b in zip(rounds["env_goal"], rounds["env"])]
    figures.append(Figure("env_goal_over_env", statistics.median(per_round), "",
                          f"observation_mode='goal' step / the vector mode's step: median of {len(per_round)} "
                          "interleaved rounds"))
    for loop in loops.values():
        loop.env.close()
    return figures


def _vector_rounds(venv, actions: list[np.ndarray], calls: int, repeat: int) -> float:
    """Best seconds of ``repeat`` rounds of ``calls`` ``venv.step`` calls cycling ``actions``; state carries on."""
    pool = len(actions)
    position = [0]

    def run() -> None:
        step, start = venv.step, position[0]
        for k in range(start, start + calls):
            step(actions[k % pool])
        position[0] = (start + calls) % pool

    return min(_timed(run) for _ in range(repeat))


def _vector_env(n: int, mode: str, **env_kwargs):
    import gymnasium as gym

    import sph4_env  # noqa: F401 - registers Sph4StraightPath-v0

    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode=mode, **env_kwargs)


def _throughput(ctx: Context, n: int, mode: str, period: int, **env_kwargs) -> tuple[float, str]:
    """Env-steps/s of ``make_vec(ENV_ID, n, mode, **env_kwargs)`` and a description of the window timed.

    Full protocol: rounds of a multiple of ``period`` calls (an episode plus its NEXT_STEP reset call), at
    least two periods and ``--round-time``, so that every round holds the auto-resets at their steady rate
    (every sub-env ends an episode at least once per period: truncation). Short window (a SyncVectorEnv with
    more than :data:`SYNC_FULL_MAX` sub-envs): rounds of :data:`SYNC_SHORT_CALLS` calls, all inside the first
    episode, so no reset is timed.
    """
    venv = _vector_env(n, mode, **env_kwargs)
    try:
        venv.reset(seed=ctx.args.seed)
        actions = _box_actions(venv.action_space, VECTOR_ACTION_POOL, ctx.rng)
        if mode == "sync" and n > SYNC_FULL_MAX:
            venv.step(actions[-1])  # one warm-up call
            rounds = max(1, min(ctx.args.repeat, (period - 3) // SYNC_SHORT_CALLS))
            seconds = _vector_rounds(venv, actions, SYNC_SHORT_CALLS, rounds)
            return (n * SYNC_SHORT_CALLS / seconds,
                    f"{SYNC_SHORT_CALLS} calls x best of {rounds} rounds inside the first episode: no reset timed")
        warm = _vector_rounds(venv, actions, 2 * period, 1)  # warm-up, and the cost of a period
        periods = max(2, math.ceil(ctx.args.round_time / (warm / 2)))
        calls = periods * period
        seconds = _vector_rounds(venv, actions, calls, ctx.args.repeat)
        return n * calls / seconds, f"{calls} calls/round ({periods} x {period}): auto-resets included"
    finally:
        venv.close()


def _traced_peak_mb(ctx: Context, n: int) -> float:
    """tracemalloc's peak (MB, 1e6 bytes) over ``reset()`` + :data:`MEMORY_STEPS` steps of the native env."""
    import tracemalloc

    venv = _vector_env(n, "vector_entry_point")
    actions = _box_actions(venv.action_space, min(VECTOR_ACTION_POOL, MEMORY_STEPS), ctx.rng)
    gc.collect()
    tracing = tracemalloc.is_tracing()
    if not tracing:
        tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        venv.reset(seed=ctx.args.seed)
        for k in range(MEMORY_STEPS):
            venv.step(actions[k % len(actions)])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        if not tracing:
            tracemalloc.stop()
        venv.close()
    return (peak - base) / 1e6


#: Run in a fresh interpreter by :func:`_rss_delta_mb`: argv n, seed, steps; prints ``<bytes> <method>``.
#: On Linux the high-water mark is reset (``/proc/self/clear_refs``) and the growth is ``VmHWM`` after the calls
#: minus ``VmRSS`` before. Elsewhere it is the growth of ``getrusage``'s ``ru_maxrss``, which only moves once
#: the process passes its earlier peak (the imports; or, after a fork, the parent's size): a lower bound.
_RSS_PROBE = """
import re, resource, sys
import gymnasium as gym
import numpy as np
import sph4_env
n, seed, steps = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
venv = gym.make_vec("Sph4StraightPath-v0", num_envs=n, vectorization_mode="vector_entry_point")
actions = np.random.default_rng(seed).uniform(-1, 1, (8, n, 4)).astype(np.float32)
def status(key):
    with open("/proc/self/status") as f:
        return int(re.search(key + r":\\s+(\\d+) kB", f.read()).group(1)) * 1024
try:
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    before, method = status("VmRSS"), "VmHWM"
except OSError:
    unit = 1 if sys.platform == "darwin" else 1024  # ru_maxrss: bytes on macOS, KiB on Linux
    before, method = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * unit, "ru_maxrss"
venv.reset(seed=seed)
for k in range(steps):
    venv.step(actions[k % 8])
after = status("VmHWM") if method == "VmHWM" else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * unit
print(after - before, method)
"""


def _rss_delta_mb(ctx: Context, n: int) -> tuple[float | None, str]:
    """Peak-RSS growth over ``reset()`` + :data:`MEMORY_STEPS` steps in a fresh interpreter (MB) and how it
    was read (``"VmHWM"`` or ``"ru_maxrss"``, see :data:`_RSS_PROBE`), or ``(None, why)``."""
    import subprocess

    cmd = [sys.executable, "-c", _RSS_PROBE, str(n), str(ctx.args.seed), str(MEMORY_STEPS)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=True)
        grown, method = proc.stdout.split()[-2:]
        return int(grown) / 1e6, method
    except Exception as exc:  # noqa: BLE001 - no resource module (Windows), a failed probe: report null
        detail = getattr(exc, "stderr", "") or ""
        return None, f"{type(exc).__name__}: {exc} {detail.strip()[-300:]}"


def bench_vector(ctx: Context) -> list[Figure]:
    """Env-steps/s of the native vector env and of a SyncVectorEnv of the single env; the native env's memory.

    N runs over :data:`VECTOR_SIZES` (1, 64, 4096), each capped by ``--batch``. An env-step is one sub-env
    advanced by one ``step`` call: a call on N sub-envs counts N, the calls in which a finished sub-env resets
    (NEXT_STEP auto-reset) included. Actions: :data:`VECTOR_ACTION_POOL` batches drawn once, uniformly in
    [-1, 1], cycled. The native env (``make_vec(..., vectorization_mode="vector_entry_point")``) is timed
    over whole periods of ``max_episode_steps + 1`` calls, at least two (402 calls at N = 4096): every sub-env
    is truncated at 200 steps if not done before, so each round holds its episode ends and the re-sampling of
    their tasks (``_install`` / ``sample_tasks``) at the steady rate. Best of ``--repeat`` rounds of at least
    ``--round-time``.

    The ``SyncVectorEnv`` (``vectorization_mode="sync"``: ``gymnasium.make`` envs with their wrappers) is timed
    the same way up to N = :data:`SYNC_FULL_MAX`; above, a step costs tens of ms and a reset wave seconds, so
    it is timed on :data:`SYNC_SHORT_CALLS`-call rounds inside the first episode, *without* resets. Its ratio
    ``vector_over_sync[4096]`` (native with resets / sync without) therefore understates the native env's lead.

    Memory at the largest N: ``vector_peak_memory_mb_<N>`` is tracemalloc's peak of traced allocations (Python
    objects and numpy buffers) over ``reset()`` + :data:`MEMORY_STEPS` steps of a freshly built env (its
    constructor's arrays not counted; 100 steps hold no auto-reset, the reset samples all N tasks), in
    10^6 bytes; ``vector_rss_delta_mb_<N>`` is the growth of the peak resident set over the same calls in a
    fresh interpreter, after the imports and the env's construction (``/proc``'s ``VmHWM`` reset before the
    calls on Linux, else ``getrusage``'s ``ru_maxrss``: a lower bound; see :data:`_RSS_PROBE`).
    """
    import gymnasium as gym

    import sph4_env  # noqa: F401 - registers Sph4StraightPath-v0

    period = gym.spec(ENV_ID).max_episode_steps + 1
    sizes = sorted({min(n, ctx.args.batch) for n in VECTOR_SIZES})
    figures: list[Figure] = []
    native: dict[int, float] = {}
    sync: dict[int, float] = {}
    for n in sizes:
        native[n], text = _throughput(ctx, n, "vector_entry_point", period)
        figures.append(Figure("vector_steps_per_s", native[n], "steps/s", f"native vector env, N={n}: {text}",
                              sub=str(n)))
    for n in sizes:
        sync[n], text = _throughput(ctx, n, "sync", period)
        figures.append(Figure("sync_vector_steps_per_s", sync[n], "steps/s", f"SyncVectorEnv, N={n}: {text}",
                              sub=str(n)))
    for n in sizes:
        short = n > SYNC_FULL_MAX
        figures.append(Figure("vector_over_sync", native[n] / sync[n], "",
                              f"env-steps/s, N={n}: native / SyncVectorEnv"
                              + (" (sync timed without resets: an underestimate)" if short else ""), sub=str(n)))
    figures += _policy_features_figures(ctx, native)
    n = sizes[-1]
    figures.append(Figure(f"vector_peak_memory_mb_{n}", _traced_peak_mb(ctx, n), "MB",
                          f"native, N={n}: tracemalloc peak over reset() + {MEMORY_STEPS} steps"))
    rss, how = _rss_delta_mb(ctx, n)
    if rss is None:
        print(f"vector: the RSS probe failed ({how}): vector_rss_delta_mb_{n} is null", file=sys.stderr)
        how = "probe failed"
    elif how != "VmHWM":
        how += ", a lower bound"
    figures.append(Figure(f"vector_rss_delta_mb_{n}", rss, "MB",
                          f"native, N={n}: peak-RSS growth over reset() + {MEMORY_STEPS} steps, fresh process ({how})"))
    return figures


def _policy_features_figures(ctx: Context, native: dict[int, float]) -> list[Figure]:
    """What the training pipeline adds per vector step: ``agents.policy.features.PolicyFeatures`` (fine goal,
    joint-space and null-space features, the default config's) on the N observations of one call, against that call.

    Observations: a reset of the native env, so some joints stand on their stops and the limit-aware
    re-solve runs as in training. N = 64 (``configs/ppo.yaml``'s n_envs) or the largest size timed.
    """
    import gymnasium as gym

    from agents.policy.features import PolicyFeatures

    n = 64 if 64 in native else max(native)
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=0)
    venv.close()
    features = PolicyFeatures(fine_mm=20.0, joint=True, null_space=True, params=venv.params)
    us = time_us(ctx, lambda: features(obs))
    step_us = n / native[n] * 1e6
    return [Figure("policy_features_us", us, "us/call", f"PolicyFeatures (fine + joint + null) on N={n} observations",
                   sub=str(n)),
            Figure("policy_features_over_vector_step", us / step_us, "",
                   f"N={n}: PolicyFeatures / one native vector-env step call", sub=str(n))]


#: Sub-envs of the MuJoCo vector-env figures.
MUJOCO_VECTOR_N = 64

#: The selectable parts, in the order they run. Keys are the names ``--only`` accepts.
def bench_mujoco(ctx: Context) -> list[Figure]:
    """The MuJoCo backend's env step against Reacher-v5, timed alike (interleaved rounds, resets included).

    Both through ``gymnasium.make``; the same loop as :func:`bench_env`. Note what a step is: here one
    0.05 s control period = 5 physics steps of 10 ms; Reacher-v5's is 0.02 s = 2 steps of 10 ms.
    ``mujoco_step_per_sim_s_over_reacher`` compares the cost per *simulated second* as well.
    """
    import statistics

    env, why = _make_env(ENV_ID, backend="mujoco")
    if env is None:
        raise RuntimeError(f"gymnasium.make({ENV_ID!r}, backend='mujoco') failed: {why}")
    reacher, why_r = _make_env("Reacher-v5")
    loops = {"mujoco": _SingleEnvLoop(env, _box_actions(env.action_space, ACTION_POOL, ctx.rng))}
    if reacher is None:
        print(f"mujoco: Reacher-v5 unavailable ({why_r}): its figures are null", file=sys.stderr)
    else:
        loops["reacher"] = _SingleEnvLoop(reacher, _box_actions(reacher.action_space, ACTION_POOL, ctx.rng))
    for loop in loops.values():
        loop.env.reset(seed=ctx.args.seed)
    counts = {stem: loop.calibrate(ctx.args.round_time) for stem, loop in loops.items()}
    rounds: dict[str, list[float]] = {stem: [] for stem in loops}
    for _ in range(ctx.args.repeat):
        for stem, loop in loops.items():
            rounds[stem].append(_timed(lambda loop=loop, n=counts[stem]: loop.run(n)) * 1e6 / counts[stem])
    step_s = {"mujoco": env.unwrapped.control_period}
    figures = [Figure("mujoco_step_us", min(rounds["mujoco"]), "us/call",
                      f"{ENV_ID} backend='mujoco' step (frame_skip {env.unwrapped.simulation.frame_skip}, "
                      f"timestep {env.unwrapped.simulation.timestep * 1e3:g} ms), resets included")]
    if "reacher" in loops:
        step_s["reacher"] = reacher.unwrapped.dt
        per_round = [a / b for a, b in zip(rounds["mujoco"], rounds["reacher"])]
        figures += [
            Figure("reacher_step_us", min(rounds["reacher"]), "us/call",
                   f"Reacher-v5 step (dt {reacher.unwrapped.dt * 1e3:g} ms), resets included"),
            Figure("mujoco_over_reacher", statistics.median(per_round), "",
                   f"mujoco step / Reacher-v5 step: median of {len(per_round)} interleaved rounds"),
            Figure("mujoco_step_per_sim_s_over_reacher",
                   statistics.median(per_round) * step_s["reacher"] / step_s["mujoco"], "",
                   "the same ratio per simulated second (a mujoco step simulates 2.5x longer)"),
        ]
    else:
        figures.append(Figure("reacher_step_us", None, "us/call", f"not measured: {why_r}"))
    for loop in loops.values():
        loop.env.close()
    figures += _bench_mujoco_batch(ctx, env.unwrapped.simulation)
    # The vector envs, with the env part's protocol (whole episodes, auto-resets included), at N = 64.
    import gymnasium as gym

    n, period = min(MUJOCO_VECTOR_N, ctx.args.batch), gym.spec(ENV_ID).max_episode_steps + 1
    rates = {}
    for mode in ("vector_entry_point", "sync"):
        rates[mode], text = _throughput(ctx, n, mode, period, backend="mujoco")
        figures.append(Figure("mujoco_vector_steps_per_s" if mode != "sync" else "mujoco_sync_vector_steps_per_s",
                              rates[mode], "steps/s",
                              f"{'native vector env (mujoco.batch)' if mode != 'sync' else 'SyncVectorEnv'}, "
                              f"backend='mujoco', N={n}: {text}"))
    figures.append(Figure("mujoco_vector_over_sync", rates["vector_entry_point"] / rates["sync"], "",
                          f"env-steps/s, backend='mujoco', N={n}: native / SyncVectorEnv"))
    return figures


def _bench_mujoco_batch(ctx: Context, backend, n_sims: int = 256) -> list[Figure]:
    """Physics only: ``n_sims`` copies stepped by ``mujoco.batch.Batch`` vs a Python loop over MjData.

    What a batched MuJoCo vector env could gain at most (both do ctrl write, ``frame_skip`` substeps,
    positions at the new state, qpos read back; the results are checked bit-identical).
    """
    import mujoco

    try:
        import mujoco.batch as mjbatch
    except ImportError as e:
        return [Figure("mujoco_batch_speedup", None, "", f"not measured: {e}")]
    m, fs = backend.model, backend.frame_skip
    q0 = backend.data.qpos.copy()
    ctrl = ctx.rng.uniform(-0.3, 0.3, (n_sims, m.nu)) * backend.ctrl_scale
    datas = [mujoco.MjData(m) for _ in range(n_sims)]
    for d in datas:
        d.qpos[:] = q0
        d.act[:] = q0

    def loop_round():
        for d, c in zip(datas, ctrl):
            d.ctrl[:] = c
            mujoco.mj_step(m, d, fs)
            mujoco.mj_kinematics(m, d)
        return np.array([d.qpos for d in datas])

    figures, results = [], {"loop": loop_round}
    for nthread in (1, os.cpu_count() or 1):
        batch = mjbatch.Batch(m, n_sims, nthread=nthread, persistent=True)
        qpos, act, bctrl = batch.bind("qpos"), batch.bind("act"), batch.bind("ctrl")
        qpos[:] = q0
        act[:] = q0
        batch.forward()

        def batch_round(batch=batch, qpos=qpos, bctrl=bctrl):
            bctrl[:] = ctrl
            batch.step(nstep=fs, stage=mujoco.mjtStage.mjSTAGE_POS)
            return qpos.copy()

        results[f"batch{nthread}"] = batch_round
    finals = {}
    times = {key: [] for key in results}
    for _ in range(ctx.args.repeat):
        for key, fn in results.items():
            t0 = time.perf_counter()
            for _ in range(4):
                finals[key] = fn()
            times[key].append((time.perf_counter() - t0) / (4 * n_sims) * 1e6)
    same = all(np.array_equal(finals["loop"], v) for v in finals.values())
    loop_us = min(times["loop"])
    figures.append(Figure("mujoco_loop_physics_us", loop_us, "us/env-step",
                          f"physics of one env step ({fs} substeps) in a Python loop over {n_sims} MjData"))
    for key, batch_times in times.items():
        if key != "loop":
            figures.append(Figure("mujoco_batch_speedup", loop_us / min(batch_times), "",
                                  f"loop / mujoco.batch.Batch with nthread={key[5:]}, {n_sims} sims "
                                  f"(bit-identical: {same})", sub=key[5:]))
    return figures



# ---------------------------------------------------------------------------------------------- trackers
#: Arms of the tracker figures (the default config's sub-envs).
TRACKER_N = 256


def bench_trackers(ctx: Context) -> list[Figure]:
    """The batched experts per arm and step, on ``TRACKER_N`` sub-envs of the native vector env mid-episode
    (reset, then 5 steps of the tracker): the paper's IK closed loop (:class:`agents.trackers.paper_ik.ClosedLoopTracker`,
    its scan, bisection and choice) and the CLIK law (:class:`agents.trackers.clik.ClikBatch`, the default imitation
    expert), against one native vector-env step of the same N."""
    import gymnasium as gym

    from agents.training.imitation import expert_tracker

    n = TRACKER_N
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    native = venv.unwrapped
    experts = {name: expert_tracker(name, native.params, n, {"null_gain": 2.0, "limit_weight": 5.0})
               for name in ("geometric", "clik")}
    for expert in experts.values():
        expert.reset_from(native, range(n))
    for _ in range(5):
        venv.step(experts["geometric"].act(native.joints))
    q = native.joints.copy()
    per_arm = {name: time_us(ctx, lambda e=e: e.act(q), per=n) for name, e in experts.items()}
    action = experts["clik"].act(q).astype(np.float32)
    step_us = time_us(ctx, lambda: venv.step(action), per=n)  # auto-resets included, as in bench_vector
    venv.close()
    return [
        Figure("paper_ik_us_per_arm", per_arm["geometric"], "us/config",
               f"ClosedLoopTracker.act on N={n} arms mid-episode, per arm"),
        Figure("clik_batch_us_per_arm", per_arm["clik"], "us/config",
               f"ClikBatch.act_normalized (the CLIK expert) on the same N={n} arms, per arm"),
        Figure("paper_ik_over_clik_batch", per_arm["geometric"] / per_arm["clik"], "",
               "paper_ik / CLIK expert, per arm"),
        Figure("paper_ik_over_vector_step", per_arm["geometric"] / step_us, "",
               f"paper_ik / one native vector-env step, per sub-env (N={n})"),
    ]

# ---------------------------------------------------------------------------------------------- training
def bench_train(ctx: Context) -> list[Figure]:
    """Training throughput of the default config (``configs/ppo.yaml``), against SB3's own PPO defaults.

    ``ppo_env_steps_per_s``: :func:`agents.training.build_model`'s PPO on the default config's training env
    (native vector env, policy features, VecMonitor, VecNormalize; the config's torch threads), learning
    ``--train-steps`` env steps after one warm-up rollout, without callbacks. ``imitation_env_steps_per_s``: the
    default config's whole imitation warm start (demonstrations, DAgger rounds, cloning, critic warm-up),
    its env steps over its wall time; ``imitation_rollout_env_steps_per_s``: the same env steps over the wall time
    of its rollouts alone (expert labels, learner actions, env steps; the cloning excluded). ``sb3_ppo_reference_steps_per_s``: ``PPO("MlpPolicy", "Pendulum-v1")`` with
    SB3's defaults (one env, 2048-step rollouts, 10 epochs of 64-sample minibatches), the ecosystem's baseline
    speed on a classic-control task, over 2 rollouts after one warm-up rollout.
    """
    import gymnasium as gym
    import torch as th
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure

    from agents.training import build_model, load_config
    from agents.training.envs import make_train_env
    from agents.training.warm_start import pretrain

    threads = th.get_num_threads()
    cfg = load_config(None, {"train": {"progress_bar": False, "verbose": 0}})
    episodes = ctx.args.imitation_episodes
    imitation_cfg = cfg if episodes is None else load_config(None, {
        "train": {"progress_bar": False, "verbose": 0}, "bc": {"n_episodes": episodes},
        "dagger": {"episodes_per_iteration": max(1, round(cfg.dagger.episodes_per_iteration * episodes
                                                          / cfg.bc.n_episodes))}})
    used_threads = ctx.args.torch_threads or cfg.train.torch_threads or threads
    th.set_num_threads(used_threads)
    venv = make_train_env(cfg)
    model = build_model(cfg, venv)
    rollout = cfg.ppo.n_steps * cfg.train.n_envs
    steps = max(rollout, ctx.args.train_steps // rollout * rollout)
    model.learn(rollout)  # warm-up: the first rollout builds the buffers
    ppo_s = _timed(lambda: model.learn(steps, reset_num_timesteps=False))
    fresh = make_train_env(cfg)
    t0 = time.perf_counter()
    stats = pretrain(build_model(imitation_cfg, fresh), fresh, imitation_cfg, configure(None, []))
    imitation_s = time.perf_counter() - t0
    th.set_num_threads(threads)
    reference = PPO("MlpPolicy", gym.make("Pendulum-v1"), seed=0, device="cpu")
    reference.learn(reference.n_steps)
    reference_steps = 2 * reference.n_steps
    reference_s = _timed(lambda: reference.learn(reference_steps, reset_num_timesteps=False))
    ppo = steps / ppo_s
    return [
        Figure("ppo_env_steps_per_s", ppo, "steps/s",
               f"default config's PPO: {steps} env steps, n_envs {cfg.train.n_envs}, rollout {rollout}, "
               f"batch {cfg.ppo.batch_size}, {cfg.ppo.n_epochs} epochs, {used_threads} torch threads"),
        Figure("imitation_env_steps_per_s", stats["imitation/env_steps"] / imitation_s, "steps/s",
               f"default warm start ({imitation_cfg.bc.n_episodes} expert episodes, {imitation_cfg.dagger.iterations} "
               f"DAgger rounds of {imitation_cfg.dagger.episodes_per_iteration}): {stats['imitation/env_steps']} env "
               f"steps in {imitation_s:.1f} s, cloning included"),
        Figure("imitation_rollout_env_steps_per_s", stats["imitation/env_steps"] / stats["imitation/rollout_seconds"],
               "steps/s", f"its rollouts alone: {stats['imitation/rollout_seconds']:.1f} s (the cloning excluded)"),
        Figure("sb3_ppo_reference_steps_per_s", reference_steps / reference_s, "steps/s",
               "SB3 PPO defaults on Pendulum-v1, one env"),
        Figure("ppo_over_reference", ppo / (reference_steps / reference_s), "",
               "ppo_env_steps_per_s / sb3_ppo_reference_steps_per_s"),
    ]


PARTS: dict[str, Callable[[Context], list[Figure]]] = {
    "kinematics": bench_kinematics,
    "singular": bench_singular,
    "generator": bench_generator,
    "env": bench_env,
    "vector": bench_vector,
    "mujoco": bench_mujoco,
    "trackers": bench_trackers,
    "train": bench_train,
}

#: Ratios worth a line of their own: (key, numerator key, denominator key, description). A ratio is
#: reported when both figures were measured in this run.
RATIOS: tuple[tuple[str, str, str, str], ...] = (
    ("fk_single_over_batch", "fk_single_us", "fk_batch_us_per_config", "forward: one call / one config of a batch"),
    ("jacobian_single_over_batch", "jacobian_single_us", "jacobian_batch_us_per_config",
     "jacobian: one call / one config of a batch"),
    ("singular_distance_single_over_fast", "singular_distance_single_us", "singular_distance_fast_single_us",
     "distance(q) / distance_single(q) on one config"),
    ("singular_distance_fast_over_batch", "singular_distance_fast_single_us", "singular_distance_batch_us_per_config",
     "distance_single(q) / one config of a batched distance"),
    ("generator_over_rtb_ik_lm", "generator_points_per_s", "rtb_ik_lm_points_per_s",
     "points/s: batched plan_batch / RTB robot.ik_LM (C++)"),
    ("generator_over_rtb_ikine_lm", "generator_points_per_s", "rtb_ikine_lm_points_per_s",
     "points/s: batched plan_batch / RTB robot.ikine_LM (Python)"),
    ("generator_over_rtb_ets_ik_lm", "generator_points_per_s", "rtb_ets_ik_lm_points_per_s",
     "points/s: batched plan_batch / RTB ets.ik_LM (C++, ETS built once)"),
    ("generator_single_over_rtb_ik_lm", "generator_single_points_per_s", "rtb_ik_lm_points_per_s",
     "points/s: plan_batch on one task / RTB robot.ik_LM (C++)"),
    ("rtb_ik_lm_over_ikine_lm", "rtb_ik_lm_points_per_s", "rtb_ikine_lm_points_per_s",
     "points/s: RTB C++ ik_LM / Python ikine_LM"),
)


# ---------------------------------------------------------------------------------------------- report
def ratios(values: dict[str, float | None]) -> list[Figure]:
    """The :data:`RATIOS` whose figures are present (and not ``None``), plus every per-call figure over the
    numpy reference."""
    out = [Figure(key, values[num] / values[den], "", text)
           for key, num, den, text in RATIOS if values.get(num) is not None and values.get(den)]
    ref = values.get("numpy_call_us")
    if ref:
        out += [Figure(f"{key.removesuffix('_us')}_over_numpy_call", value / ref, "", f"{key} / numpy_call_us")
                for key, value in values.items()
                if key.endswith("_us") and key != "numpy_call_us" and value is not None]
    return out


def table(figures: Sequence[Figure], derived: Sequence[Figure], ref_us: float) -> str:
    """The human-readable report: figures with their cost in numpy calls, then the ratios."""
    lines = [f"{'figure':<42} {'value':>10}  {'unit':<9} {'x numpy call':>12}  what", "-" * 118]
    for f in figures:
        measured = f.value is not None
        in_calls = f"{f.value / ref_us:12.1f}" if measured and f.unit == "us/call" and ref_us else " " * 12
        value = f"{'n/a':>10}" if not measured else f"{f.value:10.4g}" if f.unit else f"{f.value:10g}"
        lines.append(f"{f.name:<42} {value}  {f.unit:<9} {in_calls}  {f.label}")
    named = [f for f in derived if not f.key.endswith("_over_numpy_call")]
    if named:
        lines += ["", "ratios (same run):"]
        lines += [f"  {f.name:<40} {f.value:10.3g}  {f.label}" for f in named]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict:
    args = parse_args(argv)
    ctx = Context(args=args, spec=PAPER_ARM, rng=np.random.default_rng(args.seed))
    selected = [name for name in PARTS if args.only is None or name in args.only]

    figures = bench_reference(ctx)
    ctx.numpy_call_us = figures[0].value
    for name in selected:
        part = PARTS[name](ctx)
        taken = {f.name for f in figures}
        # A reference timed by two parts (Reacher-v5 in env and mujoco) keeps its plain key for the first;
        # the second part's own measurement is kept too, under "<key>_<part>".
        figures += [dataclasses.replace(f, key=f"{f.key}_{name}") if f.name in taken else f for f in part]
    names = {f.name for f in figures}
    values = {f.key: f.value for f in figures if f.sub is None}
    grouped: dict[str, dict[str, float | None]] = {}
    for f in figures:
        if f.sub is not None:
            grouped.setdefault(f.key, {})[f.sub] = f.value
    if len(names) != len(figures) or set(values) & set(grouped):
        raise RuntimeError("two parts report the same figure key")
    derived = ratios(values)

    report = table(figures, derived, ctx.numpy_call_us)
    header = (f"sph4_env bench: parts {', '.join(selected)}; best of {args.repeat} rounds of >= {args.min_time:g} s "
              f"(env, vector: >= {args.round_time:g} s); "
              f"batch {args.batch}; {platform.machine()} with {os.cpu_count()} CPUs, shared: compare ratios only")
    result = {
        **values,
        **grouped,
        **{f.key: f.value for f in derived},
        "meta": {"parts": selected, "repeat": args.repeat, "min_time_s": args.min_time,
                 "round_time_s": args.round_time, "batch": args.batch,
                 "seed": args.seed, "python": platform.python_version(), "numpy": np.__version__,
                 "machine": platform.machine(), "cpus": os.cpu_count()},
    }
    out = sys.stderr if args.json else sys.stdout
    print(header, report, sep="\n", file=out)
    if args.json:
        json.dump(result, sys.stdout, indent=1)
        sys.stdout.write("\n")
    return result


if __name__ == "__main__":
    main()
