"""Regenerate the shipped symbolic data: the paper arm's singular-set catalogue and the reach-envelope paper's envelope sets.

Writes sph4_env/data/singular_catalogue.json (the spherical arm, a few seconds) and
sph4_env/data/envelope_7dof.json (the 7-DOF fingertip model's singular sets, its outer-boundary patches and
each patch's sweep sets, ~80 s). Run after changing the analysis (sph4_env/analysis/rank_deficiency.py), the paper
arm's numbers (sph4_env/arm.py) or the envelope's sampling (sph4_env/analysis/envelope.py); tests/test_singular.py and
tests/test_envelope.py fail until the shipped files match a fresh derivation. It writes into the package it
imports (the checkout, with an editable install). From a checkout, ``python scripts/generate_catalogue.py`` and
``python -m agents.commands.generate_catalogue`` are the same command.

    sph4-generate-catalogue             # both
    sph4-generate-catalogue --only arm  # or: --only envelope
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from agents.support.cli import ArgumentParser, main_guard

PROG = "sph4-generate-catalogue"


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-generate-catalogue``: exit status 0 once the files are written (a mistake exits with 2)."""
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--only", choices=("arm", "envelope"), help="regenerate one file only")
    args = parser.parse_args(argv)
    with main_guard(PROG):  # the derivations need sympy (the analysis extra): without it, one line naming it
        if args.only in (None, "arm"):
            from sph4_env.singular import catalogue, write_shipped_catalogue

            path = write_shipped_catalogue()
            catalogue.cache_clear()
            cat = catalogue()
            print(f"wrote {path}: {len(cat)} sets, {len(cat.minimal_sets())} not implied by another")
        if args.only in (None, "envelope"):
            from sph4_env.analysis.envelope import envelope_data, write_shipped_envelope_data

            path = write_shipped_envelope_data()
            envelope_data.cache_clear()
            data = envelope_data()
            print(f"wrote {path}: {len(data.sets)} sets ({len(data.minimal())} not implied), {len(data.patches)} "
                  f"outer-boundary patches swept into {sum(len(v) for v in data.sweep.values())} sweep sets "
                  f"({data.seconds['fingertip_analysis']:g} s + {data.seconds['sweep_analyses']:g} s of analysis)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
