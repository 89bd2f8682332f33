"""Draw the reach-envelope paper's envelope: the 7-DOF singular surfaces, outer boundary, cross-sections, the 9-DOF sweep.

    sph4-plot-envelope --out docs/envelope
    sph4-plot-envelope --out /tmp/env --cloud 4000000 --plane-cloud 40000000

From a checkout, ``python scripts/plot_envelope.py`` and ``python -m agents.commands.plot_envelope`` are the same
command.
The command line of :func:`sph4_env.plots.envelope.plot_envelope` (what each image shows is documented
there, the method in :mod:`sph4_env.analysis.envelope`). Writes envelope_7dof_surfaces.png, envelope_7dof.png,
envelope_9dof.png, envelope.md and envelope.json into --out and prints the validation figures. The
symbolic part (the singular sets and the sweep's) is read from the package's shipped data; regenerate it
with ``sph4-generate-catalogue``. A folder that holds a report already is refused unless --force;
every mistake is one line, exit status 2, before anything is computed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from agents.support.cli import ArgumentParser, main_guard
from sph4_env.files import OutputError, output_folder

PROG = "sph4-plot-envelope"


def _count(text: str) -> int:
    """An integer count; accepts 1e6 and 1_000_000 as well as 1000000."""
    try:
        value = float(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a count such as 1000000 or 1e6, got {text!r}") from None
    if value < 1 or value != int(value):
        raise argparse.ArgumentTypeError(f"expected a positive whole count, got {text!r}")
    return int(value)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The options, checked (and where the report goes) before anything is computed. The computation's defaults
    come from :class:`~sph4_env.analysis.envelope.EnvelopeOptions` (numpy only); the plots' options, which bring
    matplotlib (the plot extra's), are imported after the parsing, so that ``--help`` works without it (:func:`run`
    calls this under its guard, where a missing extra is one line)."""
    from sph4_env.analysis.envelope import EnvelopeOptions

    d = EnvelopeOptions()
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("envelope"), help="folder for the images and the report")
    parser.add_argument("--cloud", type=_count, default=d.cloud,
                        help=f"joint samples checked against the 3-D outer boundary (default {d.cloud:.0e})")
    parser.add_argument("--plane-cloud", type=_count, default=d.plane_cloud,
                        help=f"joint samples whose slabs at the planes are checked along rays (default {d.plane_cloud:.0e})")
    parser.add_argument("--planes", type=float, nargs="+", default=list(d.planes), help="cross-section heights z")
    parser.add_argument("--rays", type=_count, default=d.rays, help="rays per cross-section plane")
    parser.add_argument("--seed", type=int, default=d.seed, help="seed of the Monte-Carlo clouds")
    parser.add_argument("--dpi", type=int, default=None, help="resolution of the PNGs")
    parser.add_argument("--force", action="store_true", help="replace a report already in --out")
    args = parser.parse_args(argv)
    if len(set(args.planes)) != len(args.planes):
        parser.error(f"--planes must be distinct heights, got {args.planes}")
    from sph4_env.plots.envelope import ENVELOPE_FILES, EnvelopePlotOptions

    try:  # every option, and where the report goes, checked before the computation
        args.options = EnvelopeOptions(planes=tuple(args.planes), rays=args.rays, cloud=args.cloud,
                                       plane_cloud=args.plane_cloud, seed=args.seed)
        args.plot_options = EnvelopePlotOptions() if args.dpi is None else EnvelopePlotOptions(dpi=args.dpi)
        output_folder(args.out, holds=ENVELOPE_FILES, force=args.force, what="an envelope report")
    except (ValueError, OutputError) as err:
        parser.exit(2, f"{parser.prog}: error: {err}\n")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-plot-envelope``: exit status 0 once the report is written (a mistake exits with 2)."""
    run(argv)
    return 0


def run(argv: Sequence[str] | None = None) -> dict:
    """What :func:`main` does; returns :func:`~sph4_env.plots.envelope.plot_envelope`'s result."""
    with main_guard(PROG):
        args = parse_args(argv)
        from sph4_env.plots.envelope import plot_envelope

        return plot_envelope(args.out, args.options, args.plot_options, force=args.force)


if __name__ == "__main__":
    sys.exit(main())
