"""Learning curves of training runs: validation success rate and deviation against environment steps.

    sph4-plot-learning-curves runs/ppo-0 runs/bc-0 runs/dagger-0 --out curves.png
    sph4-plot-learning-curves runs/ppo-0=scratch runs/dagger-0=DAgger+PPO --reach 0.8

From a checkout, ``python scripts/plot_learning_curves.py`` and ``python -m agents.commands.plot_learning_curves``
are the same command.
The command line of :mod:`agents.evaluation.curves`: each run folder's validation curve (imitation's env
steps counted), plotted against env steps; a run named ``DIR=LABEL`` is labelled LABEL, else by its folder
name. ``--reach R`` also prints, per run, the first env step at which the validation success rate reached R
(default: the first run's final validation success rate), i.e. the figure of "reaches from-scratch PPO's final
success in a third of its steps". The table goes to stdout; the PNG is written atomically (an existing one only
with --force).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from agents.support.cli import ArgumentParser, main_guard
from sph4_env.files import output_file

PROG = "sph4-plot-learning-curves"


def parse_args(argv: Sequence[str] | None = None):
    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", metavar="DIR[=LABEL]", help="sph4-train run folders")
    p.add_argument("--out", type=Path, default=Path("learning_curves.png"), help="PNG to write")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.add_argument("--reach", type=float, default=None,
                   help="success level for the 'first step reaching' column (default: the first run's final)")
    args = p.parse_args(argv)
    if args.reach is not None and not 0.0 <= args.reach <= 1.0:
        p.error(f"--reach {args.reach!r} must be in [0, 1]")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-plot-learning-curves``: exit status 0 once the PNG is written (a mistake exits with 2)."""
    run(argv)
    return 0


def run(argv: Sequence[str] | None = None) -> list[dict]:
    """What :func:`main` does; returns the table's rows."""
    args = parse_args(argv)
    with main_guard(PROG):
        from agents.evaluation.curves import plot, reach_table, read_curve  # matplotlib: the plot extra's

        output_file(args.out, force=args.force)
        curves = [read_curve(Path(folder), label or None)
                  for folder, _, label in (item.partition("=") for item in args.runs)]
        reach = args.reach if args.reach is not None else curves[0].success[-1]
        rows, table = reach_table(curves, reach)
        print(table)
        print(f"wrote {plot(curves, args.out, reach)}")
    return rows


if __name__ == "__main__":
    sys.exit(main())
