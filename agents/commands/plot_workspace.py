"""Plot the arm's workspace and its singular surfaces Ψ_i (the paper's Fig. 2 and Fig. 3 in one PNG).

    sph4-plot-workspace --out workspace.png --samples 200000 --dpi 120

From a checkout, ``python scripts/plot_workspace.py`` and ``python -m agents.commands.plot_workspace`` are the same
command.
The command line of :func:`sph4_env.plots.workspace.plot_workspace` (what each panel shows is documented
there); the flags are the fields of :class:`~sph4_env.plots.workspace.WorkspacePlotOptions`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from agents.support.cli import ArgumentParser, main_guard
from sph4_env.files import OutputError, output_file

PROG = "sph4-plot-workspace"


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("workspace.png"), help="PNG file to write")
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")
    parser.add_argument("--dpi", type=int, default=110, help="resolution of the PNG")
    parser.add_argument("--samples", type=int, default=2_000_000,
                        help="random joint vectors for the workspace section (left panel)")
    parser.add_argument("--face-fraction", type=float, default=0.4,
                        help="fraction of the section's samples with one joint pinned at a limit (fills the rim)")
    parser.add_argument("--cloud", type=int, default=6_000, help="points of the faint 3-D workspace cloud")
    parser.add_argument("--bins", type=int, default=0,
                        help="histogram bins per axis for the section (0: chosen from --samples)")
    parser.add_argument("--grid", type=int, default=41, help="points per free joint on each singular surface")
    parser.add_argument("--sweep-deg", type=float, default=90.0,
                        help="q1 range of the 3-D view, degrees from the lower q1 limit (90: a quarter turn)")
    parser.add_argument("--elev", type=float, default=24.0, help="3-D view elevation, degrees")
    parser.add_argument("--azim", type=float, default=-50.0, help="3-D view azimuth, degrees")
    parser.add_argument("--seed", type=int, default=0, help="seed of the joint sampling")
    args = parser.parse_args(argv)
    # matplotlib (the plot extra's) comes with the options: imported after the parsing, so that --help works
    # without it (run() calls this under its guard, where a missing extra is one line).
    from sph4_env.plots.workspace import WorkspacePlotOptions

    try:  # the options and the output, checked before anything is sampled
        args.options = WorkspacePlotOptions(**{k: v for k, v in vars(args).items() if k not in ("out", "force")})
        output_file(args.out, force=args.force)
    except (ValueError, OutputError) as err:
        parser.exit(2, f"{parser.prog}: error: {err}\n")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-plot-workspace``: exit status 0 once the PNG is written (a mistake exits with 2)."""
    run(argv)
    return 0


def run(argv: Sequence[str] | None = None) -> Path:
    """What :func:`main` does; returns the PNG's path."""
    with main_guard(PROG):
        args = parse_args(argv)
        from sph4_env.plots.workspace import plot_workspace

        return plot_workspace(args.out, args.options)


if __name__ == "__main__":
    sys.exit(main())
