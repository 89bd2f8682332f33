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
Figures are microseconds per call (``*_us``) or per configuration of a batch (``*_us_per_config``).

Parts (``--only``):

* ``kinematics`` — :func:`~sph4_env.kinematics.forward` and :func:`~sph4_env.kinematics.jacobian` on one
  configuration and on a batch (``--batch``, 100 000 by default).
* ``singular`` — :meth:`~sph4_env.singular.Catalogue.distance` on one configuration and on a batch, and
  :meth:`~sph4_env.singular.Catalogue.distance_single` (the env's per-step path).

Adding a part: write ``def bench_<name>(ctx: Context) -> list[Figure]`` and add it to :data:`PARTS`. Its
figures appear in the table and in the JSON object under their keys; keys must be unique across parts.
Configurations are drawn uniformly inside the arm's joint box from a seeded numpy Generator (``--seed``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import timeit
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sph4_env import kinematics
from sph4_env.arm import PAPER_ARM, ArmSpec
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
        value: The number, in ``unit``.
        unit: ``"us/call"``, ``"us/config"`` or ``""`` for counts and ratios.
        label: What was measured, for the table.
    """

    key: str
    value: float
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


#: The selectable parts, in the order they run. Keys are the names ``--only`` accepts.
PARTS: dict[str, Callable[[Context], list[Figure]]] = {
    "kinematics": bench_kinematics,
    "singular": bench_singular,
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
)


# ---------------------------------------------------------------------------------------------- report
def ratios(values: dict[str, float]) -> list[Figure]:
    """The :data:`RATIOS` whose figures are present, plus every per-call figure over the numpy reference."""
    out = [Figure(key, values[num] / values[den], "", text)
           for key, num, den, text in RATIOS if num in values and den in values]
    ref = values.get("numpy_call_us")
    if ref:
        out += [Figure(f"{key.removesuffix('_us')}_over_numpy_call", value / ref, "", f"{key} / numpy_call_us")
                for key, value in values.items() if key.endswith("_us") and key != "numpy_call_us"]
    return out


def table(figures: Sequence[Figure], derived: Sequence[Figure], ref_us: float) -> str:
    """The human-readable report: figures with their cost in numpy calls, then the ratios."""
    lines = [f"{'figure':<42} {'value':>10}  {'unit':<9} {'x numpy call':>12}  what", "-" * 118]
    for f in figures:
        in_calls = f"{f.value / ref_us:12.1f}" if f.unit == "us/call" and ref_us else " " * 12
        value = f"{f.value:10.4g}" if f.unit else f"{f.value:10g}"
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
