"""Sweep configurations × seeds of the training recipe on Ray Tune, and report their statistics.

    sph4-sweep configs/sweeps/recipes_analytic.yaml            # local Ray, sweeps/recipes_analytic/
    sph4-sweep SWEEP.yaml --out DIR --max-concurrent 2 --json  # report.json's content on stdout
    sph4-sweep --resume DIR                                    # finish an interrupted sweep
    sph4-sweep SWEEP.yaml --address auto                       # on a running Ray cluster

From a checkout, ``python scripts/sweep.py`` and ``python -m agents.commands.sweep`` are the same command.
The command line of :mod:`agents.sweeps` (the sweep file, the folder, resume and the report are documented
there). A mistake in the sweep file is one line on stderr and exit status 2, before any trial starts; Ctrl-C
checkpoints the running trials and exits with 130; failed trials exit with 1 after the report of the others.

SECURITY: --resume unpickles the trials' checkpoints: only resume sweeps you trust.
"""

from __future__ import annotations

import contextlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from agents.support.cli import ArgumentParser, main_guard

PROG = "sph4-sweep"


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Sweep configurations x seeds on Ray Tune (see agents.sweeps). "
                       "SECURITY: --resume unpickles the trials' checkpoints: only resume sweeps you trust.")
    p.add_argument("sweep", type=Path, nargs="?", default=None, help="the sweep file (YAML), or a shipped one's name (sweeps/singular_weight, ...)")
    p.add_argument("--out", type=Path, default=None, help="the sweep folder (default sweeps/<sweep file stem>)")
    p.add_argument("--resume", type=Path, default=None, metavar="DIR", help="finish the sweep in DIR")
    p.add_argument("--address", default=None, help="join a running Ray cluster: auto or HOST:PORT (default: a "
                   "local Ray on this machine)")
    p.add_argument("--max-concurrent", type=int, default=None, metavar="N",
                   help="trials at once (default: as many as the CPUs hold)")
    p.add_argument("--cpus-per-trial", type=float, default=1.0, metavar="C",
                   help="CPUs Ray reserves per trial, also its torch threads (default 1; fractions allowed)")
    p.add_argument("--json", action="store_true", help="print report.json's content on stdout (progress on stderr)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-sweep``: exit status 0 once every trial finished (failed trials exit with 1, a mistake with 2, Ctrl-C
    with 130)."""
    run(argv)
    return 0


def run(argv: Sequence[str] | None = None) -> dict:
    """What :func:`main` does; returns the report (``report.json``'s content)."""
    args = build_parser().parse_args(argv)
    with main_guard(PROG):
        # agents.sweeps needs the sweep extra (Ray Tune, scipy): imported here, under the guard, so that --help works
        # without it and a run without it is one line naming it.
        from agents.sweeps import SweepError, SweepInterrupted, SweepTrialsFailed, run_sweep

        if args.resume is not None and args.out not in (None, args.resume):
            raise SweepError("--resume DIR is the sweep folder: drop --out")
        if args.sweep is None and args.resume is None:
            raise SweepError("name a sweep file (see configs/sweeps/), or --resume DIR")
        out = args.resume or args.out or Path("sweeps") / args.sweep.stem
        # Ray and Tune print to stdout too: with --json, everything but the report goes to stderr.
        redirect = contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext()
        try:
            with redirect:
                report = run_sweep(args.sweep, out, resume=args.resume is not None, address=args.address,
                                   max_concurrent=args.max_concurrent, cpus_per_trial=args.cpus_per_trial,
                                   progress=lambda line: print(line, flush=True))
        except SweepTrialsFailed as err:
            print(f"{PROG}: {err}", file=sys.stderr)
            raise SystemExit(1) from None
        except SweepInterrupted as err:
            print(f"{PROG}: {err}", file=sys.stderr)
            raise SystemExit(130) from None
        if args.json:
            print(json.dumps(report, indent=2))
        else:
            print(f"report: {Path(out) / 'report.md'}")
        return report


if __name__ == "__main__":
    sys.exit(main())
