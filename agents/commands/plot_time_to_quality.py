"""Time to quality: the evaluation suite's success and deviation against the wall time of training runs.

    sph4-plot-time-to-quality runs/old=old-default runs/new=new-default --out docs/time_to_quality.png

From a checkout, ``python scripts/plot_time_to_quality.py`` and ``python -m agents.commands.plot_time_to_quality``
are the same command.
The command line of :func:`agents.evaluation.curves.suite_over_time`: every checkpoint kept in each run folder
(train with ``--set train.keep_checkpoints=100`` to keep them all) and the final model are evaluated on the
default suite; their points are plotted against the run's wall seconds (imitation included). The table goes
to stdout, the PNG is written atomically. SECURITY: the checkpoints are unpickled: only plot runs you trust.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from agents.support.cli import ArgumentParser, main_guard
from sph4_env.files import output_file

PROG = "sph4-plot-time-to-quality"


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-plot-time-to-quality``: exit status 0 once the PNG is written (a mistake exits with 2)."""
    run(argv)
    return 0


def run(argv: Sequence[str] | None = None) -> dict[str, list[dict]]:
    """What :func:`main` does; returns each run's points (by label)."""
    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0] + " SECURITY: every "
                       "checkpoint of the runs is unpickled: only plot runs you trust.")
    p.add_argument("runs", nargs="+", metavar="DIR[=LABEL]",
                   help="finished training run folders (their checkpoints are UNPICKLED: trusted runs only)")
    p.add_argument("--out", type=Path, default=Path("time_to_quality.png"), help="PNG to write")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.add_argument("--n-tasks", type=int, default=50, help="sampled tasks of the suite (plus the paper's two)")
    args = p.parse_args(argv)
    result = {}
    with main_guard(PROG):
        # The train extra's (the checkpoints' models) and the plot extra's: imported here, under the guard.
        from agents.evaluation.curves import plot_time_to_quality, suite_over_time

        output_file(args.out, force=args.force)
        for item in args.runs:
            folder, _, label = item.partition("=")
            result[label or Path(folder).name] = suite_over_time(Path(folder), n_tasks=args.n_tasks)
        print("| run | PPO env steps | wall s | success | mean deviation mm | largest deviation mm |")
        print("|---|---|---|---|---|---|")
        for label, rows in result.items():
            for r in rows:
                print(f"| {label} | {r['steps']:,} | {r['wall_s']:.0f} | {r['success_rate']:.3f} | "
                      f"{r['mean_deviation_mm']:.2f} | {r['max_deviation_mm']:.2f} |")
        print(f"wrote {plot_time_to_quality(list(result.items()), args.out)}")  # matplotlib, under the guard too
    return result


if __name__ == "__main__":
    sys.exit(main())
