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
the ``generator`` part reports throughputs (``*_points_per_s``). A figure that could not be measured (an
optional package missing) is ``null`` in the JSON object and ``n/a`` in the table.

Parts (``--only``):

* ``kinematics`` — :func:`~sph4_env.kinematics.forward` and :func:`~sph4_env.kinematics.jacobian` on one
  configuration and on a batch (``--batch``, 100 000 by default).
* ``singular`` — :meth:`~sph4_env.singular.Catalogue.distance` on one configuration and on a batch, and
  :meth:`~sph4_env.singular.Catalogue.distance_single` (the env's per-step path).
* ``generator`` — the paper's geometric path generator (``sph4_env.geometric.plan_batch``) against the
  Robotics Toolbox for Python solving the same Cartesian path points with Levenberg–Marquardt IK
  (``ikine_LM`` in Python, ``ik_LM`` in C++), in points per second. Needs the ``bench`` extra
  (``pip install -e .[bench]``); without it the RTB figures are ``null`` and the part says so.
  See :func:`bench_generator` for what exactly is timed.

Adding a part: write ``def bench_<name>(ctx: Context) -> list[Figure]`` and add it to :data:`PARTS`. Its
figures appear in the table and in the JSON object under their keys; keys must be unique across parts.
Configurations are drawn uniformly inside the arm's joint box from a seeded numpy Generator (``--seed``).
"""

from __future__ import annotations

import argparse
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
from sph4_env.arm import PAPER_ARM, REVOLUTE, ArmSpec
from sph4_env.singular import catalogue


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", action="append", choices=sorted(PARTS), metavar="PART",
                        help=f"run only this part (repeatable); one of {', '.join(PARTS)}; default: all")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object with every figure to stdout (the table goes to stderr)")
    parser.add_argument("--repeat", type=int, default=5, help="rounds per figure; the best round is reported")
    parser.add_argument("--min-time", type=float, default=0.05, help="seconds each round loops for, at least")
    parser.add_argument("--batch", type=int, default=100_000, help="configurations in a batched call")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random configurations")
    args = parser.parse_args(argv)
    if args.repeat < 1 or args.batch < 1 or args.min_time < 0:
        parser.error("--repeat and --batch must be >= 1 and --min-time >= 0")
    return args


# ---------------------------------------------------------------------------------------------- framework
@dataclass(frozen=True)
class Figure:
    """One measured (or counted) number.

    Attributes:
        key: JSON key, unique across parts (e.g. ``"fk_single_us"``).
        value: The number, in ``unit``; ``None`` where it could not be measured (JSON ``null``).
        unit: ``"us/call"``, ``"us/config"``, ``"points/s"``, ``"mm"`` or ``""`` for counts and ratios.
        label: What was measured, for the table.
    """

    key: str
    value: float | None
    unit: str
    label: str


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
#: Tip tolerance asked of RTB's LM solvers, mm. Their ``tol`` bounds the residual ``E = ½ eᵀ W e`` with ``e``
#: in metres, so ``tol = ½ (RTB_TIP_TOL_MM · 1e-3)²`` (RTB's default 1e-6 would accept 1.4 mm).
RTB_TIP_TOL_MM = 1e-6
#: RTB's ``fkine`` must reproduce :func:`~sph4_env.kinematics.forward` to this, mm.
RTB_FKINE_TOL_MM = 1e-9
#: Configurations of the fkine check.
RTB_FKINE_SAMPLES = 1000
#: Position-only IK: RTB's Cartesian weights (x, y, z, rx, ry, rz); the 4-DOF arm cannot hold an orientation.
RTB_POSITION_MASK = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
#: Metres per millimetre. The RTB model is built in SI units: its LM solvers are tuned for them (in mm
#: the same warm-started solves took some 70x more iterations, with random restarts, and some failed).
_M_PER_MM = 1e-3


def rtb_joint_scale() -> np.ndarray:
    """Factors (4,) taking the package's joint vectors [rad, mm, rad, mm] to RTB's [rad, m, rad, m]."""
    return np.where(REVOLUTE, 1.0, _M_PER_MM)


def rtb_model(spec: ArmSpec = PAPER_ARM):
    """The arm as a ``roboticstoolbox.DHRobot`` (metres and radians), built from ``spec``.

    Every constant comes from :func:`~sph4_env.kinematics.dh_parameters` evaluated at ``q = 0``, so the model
    is the package's standard-DH table (module docstring of :mod:`sph4_env.kinematics`) by construction:
    at ``q = 0`` the joint's own parameter is its offset. RTB's conventions: a ``RevoluteDH`` has θ as its
    variable, ``θ = q + offset`` (link 3: offset +90°); a ``PrismaticDH`` has d as its variable with θ fixed,
    ``d = q + offset`` (link 4: offset d4). RTB joint vectors are ``q * rtb_joint_scale()``.

    Joint limits are the spec's, except that a continuous joint (q1) gets its range widened by 2π on either
    side: RTB knows no continuous joint, and its solvers reject a solution outside ``qlim`` and restart
    from a random configuration, which a base angle stepping across 0° would trigger. Wrap the result
    with :meth:`ArmSpec.wrap`.

    Raises:
        ImportError: if roboticstoolbox-python is not installed (the ``bench`` extra).
    """
    import roboticstoolbox as rtb

    scale = rtb_joint_scale()
    widen = np.where(spec.continuous, 2 * math.pi, 0.0)
    lower, upper = (spec.lower_array - widen) * scale, (spec.upper_array + widen) * scale
    theta, d, a, alpha = (np.asarray(v, dtype=np.float64) for v in kinematics.dh_parameters(np.zeros(4), spec=spec))
    links = []
    for i, revolute in enumerate(REVOLUTE):
        qlim = [float(lower[i]), float(upper[i])]
        if revolute:
            links.append(rtb.RevoluteDH(d=d[i] * _M_PER_MM, a=a[i] * _M_PER_MM, alpha=alpha[i], offset=theta[i],
                                        qlim=qlim))
        else:
            links.append(rtb.PrismaticDH(theta=theta[i], a=a[i] * _M_PER_MM, alpha=alpha[i],
                                         offset=d[i] * _M_PER_MM, qlim=qlim))
    return rtb.DHRobot(links, name="sph4 (from ArmSpec)")


def rtb_fkine_mm(robot, q: np.ndarray) -> np.ndarray:
    """Tip positions (n, 3) in mm from RTB's ``fkine`` on package joint vectors ``q`` (n, 4)."""
    poses = robot.fkine(np.asarray(q, dtype=np.float64).reshape(-1, 4) * rtb_joint_scale())
    return np.asarray(poses.A).reshape(-1, 4, 4)[:, :3, 3] / _M_PER_MM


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
    from sph4_env.geometric import plan_batch  # imported here: the other parts do not need it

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
    poses[..., :3, 3] = targets * _M_PER_MM
    starts = q_start[:n_seg] * scale
    mask = np.array(RTB_POSITION_MASK)
    tol = 0.5 * (RTB_TIP_TOL_MM * _M_PER_MM) ** 2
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


#: The selectable parts, in the order they run. Keys are the names ``--only`` accepts.
PARTS: dict[str, Callable[[Context], list[Figure]]] = {
    "kinematics": bench_kinematics,
    "singular": bench_singular,
    "generator": bench_generator,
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
        lines.append(f"{f.key:<42} {value}  {f.unit:<9} {in_calls}  {f.label}")
    named = [f for f in derived if not f.key.endswith("_over_numpy_call")]
    if named:
        lines += ["", "ratios (same run):"]
        lines += [f"  {f.key:<40} {f.value:10.3g}  {f.label}" for f in named]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict:
    args = parse_args(argv)
    ctx = Context(args=args, spec=PAPER_ARM, rng=np.random.default_rng(args.seed))
    selected = [name for name in PARTS if args.only is None or name in args.only]

    figures = bench_reference(ctx)
    ctx.numpy_call_us = figures[0].value
    for name in selected:
        figures += PARTS[name](ctx)
    values = {f.key: f.value for f in figures}
    if len(values) != len(figures):
        raise RuntimeError("two parts report the same figure key")
    derived = ratios(values)

    report = table(figures, derived, ctx.numpy_call_us)
    header = (f"sph4_env bench: parts {', '.join(selected)}; best of {args.repeat} rounds of >= {args.min_time:g} s; "
              f"batch {args.batch}; {platform.machine()} with {os.cpu_count()} CPUs, shared: compare ratios only")
    result = {
        **values,
        **{f.key: f.value for f in derived},
        "meta": {"parts": selected, "repeat": args.repeat, "min_time_s": args.min_time, "batch": args.batch,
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
