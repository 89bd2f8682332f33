"""Compare the configurations of finished sweeps (algorithms, seeds): final quality on the suite and held-out tasks,
env steps and wall time to reach it, with the sweeps' statistics, a table and a time-to-quality plot.

    sph4-compare-algorithms sweeps/ppo_comparison sweeps/offpolicy_comparison --out docs/comparison
    sph4-compare-algorithms SWEEP_DIR ... --held-out-tasks 400 --held-out-seed 99 --json

From a checkout, ``python scripts/compare_algorithms.py`` and ``python -m agents.commands.compare_algorithms`` are
the same command.
The command line of :mod:`agents.sweeps.compare`: every finished trial is evaluated on the suite at each checkpoint
it kept and at its end, and its final model on the held-out tasks (trackable ones); ``comparison.json``,
``comparison.md`` and ``comparison.png`` go to ``--out`` (a folder that holds a comparison already only with
``--force``). Evaluations are cached in the trial folders: run it again after an interrupt and it goes on. A sweep
named twice is refused; what an unfinished sweep lacks is said per configuration. SECURITY: the trials' models are unpickled: only compare sweeps you trust.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from agents.support.cli import ArgumentParser, main_guard
from sph4_env.files import output_folder

PROG = "sph4-compare-algorithms"


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-compare-algorithms``: exit status 0 once the comparison is written (a mistake exits with 2)."""
    run(argv)
    return 0


def run(argv: Sequence[str] | None = None) -> dict:
    """What :func:`main` does; returns the comparison (``comparison.json``'s content)."""
    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0] + " SECURITY: every "
                       "trial's checkpoints and models are unpickled: only compare sweeps you trust.")
    p.add_argument("sweeps", nargs="+", type=Path, metavar="SWEEP_DIR",
                   help="finished sweep folders (sph4-sweep); their models are UNPICKLED: trusted sweeps only")
    p.add_argument("--out", type=Path, default=Path("comparison"), help="folder of the report (default comparison/)")
    p.add_argument("--force", action="store_true", help="replace a comparison already in --out")
    p.add_argument("--suite-tasks", type=int, default=50, help="sampled tasks of the suite, beside the paper's two")
    p.add_argument("--suite-seed", type=int, default=2024, help="seed of the suite (the trials' final evaluation's)")
    p.add_argument("--held-out-tasks", type=int, default=400, help="tasks drawn for the held-out set (trackable run)")
    p.add_argument("--held-out-seed", type=int, default=99, help="seed of the held-out draw")
    p.add_argument("--slack", type=float, default=0.02,
                   help="success below the final that still counts as final quality (default 0.02: 1 of 52 tasks)")
    p.add_argument("--reach", type=float, nargs="+", default=[0.5, 0.9], metavar="LEVEL",
                   help="suite success levels to time every run to (default 0.5 0.9)")
    p.add_argument("--no-plot", action="store_true", help="skip comparison.png")
    p.add_argument("--json", action="store_true", help="print comparison.json's content on stdout (progress on stderr)")
    args = p.parse_args(argv)
    for name in ("suite_tasks", "held_out_tasks"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} {getattr(args, name)!r} must be >= 1")
    if not 0.0 <= args.slack < 1.0:
        p.error(f"--slack {args.slack!r} must be in [0, 1)")
    for level in args.reach:
        if not 0.0 < level <= 1.0:
            p.error(f"--reach {level!r} must be in (0, 1]")
    with main_guard(PROG):
        # The sweep extra's (scipy for the statistics) and the train extra's (the models): imported here, under the
        # guard, so that --help works without them and a run without them is one line naming the extra.
        from agents.sweeps.compare import COMPARISON_FILES, compare_sweeps, write_comparison

        output_folder(args.out, holds=COMPARISON_FILES, force=args.force, what="a comparison")
        redirect = contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext()
        with redirect:
            comparison = compare_sweeps(args.sweeps, suite_tasks=args.suite_tasks, suite_seed=args.suite_seed,
                                        held_out_tasks=args.held_out_tasks, held_out_seed=args.held_out_seed,
                                        slack=args.slack, reach_levels=args.reach, progress=lambda line: print(line, flush=True))
            files = write_comparison(comparison, args.out, plot=not args.no_plot)
        if args.json:
            print(json.dumps(comparison, indent=2))
        else:
            print(files["markdown"].read_text())
            print(f"wrote {', '.join(str(f) for f in files.values())}")
        return comparison


if __name__ == "__main__":
    sys.exit(main())
