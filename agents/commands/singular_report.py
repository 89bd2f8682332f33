"""Run the generic singular-set analysis on the source papers' models and report counts and runtime.

    sph4-singular-report  # all models
    sph4-singular-report --model fingertip_7dof --list

Models: the arm of the straight-path paper (eq. 19), the lecture's planar two-link and anthropomorphic arms, and
the reach-envelope paper's 7-DOF fingertip model (eq. 26). Nothing in the analysis knows these models. From a
checkout, ``python scripts/singular_report.py`` and ``python -m agents.commands.singular_report`` are the same command.
"""

from __future__ import annotations

import importlib
import sys
import time
from collections import Counter
from collections.abc import Sequence

from agents.support.cli import ArgumentParser, main_guard

PROG = "sph4-singular-report"

#: The models by name: the module and function that build each (its position map and joint limits). They are
#: sympy (the analysis extra's), imported when a model is analysed, so that ``--help`` works without it.
MODELS = {
    "spherical_arm": ("sph4_env.analysis.catalogue", "arm_model"),
    "planar_two_link": ("sph4_env.analysis.reference_models", "planar_two_link"),
    "anthropomorphic_arm": ("sph4_env.analysis.reference_models", "anthropomorphic_arm"),
    "fingertip_7dof": ("sph4_env.analysis.reference_models", "fingertip_7dof"),
}


def report(name: str, show: bool) -> None:
    from sph4_env.analysis.rank_deficiency import analyse

    module, function = MODELS[name]
    model = getattr(importlib.import_module(module), function)  # imported before the clock starts, as it was
    start = time.perf_counter()
    result = analyse(*model())
    elapsed = time.perf_counter() - start
    sets = result.sets
    minimal = [s for s in sets if s.implied_by is None]
    by_type = Counter(s.type for s in sets)
    by_type_min = Counter(s.type for s in minimal)
    print(f"== {name}: {len(sets)} sets ({len(minimal)} not implied by another) in {elapsed:.1f} s; "
          f"{result.systems_solved} rank systems, {result.branches} branches")
    for t in (1, 2, 3):
        print(f"   type {t}: {by_type[t]:4d} sets, {by_type_min[t]:4d} not implied")
    n_rel = sum(bool(s.relations) for s in sets)
    n_inc = sum(not s.complete for s in sets)
    print(f"   constant-coordinate sets: {len(sets) - n_rel}; with relations among free joints: {n_rel} "
          f"(of which {n_inc} left as unsolved minors)")
    if result.inert_joints:
        print(f"   joints absent from phi (left out): {', '.join(map(str, result.inert_joints))}")
    if show:
        for i, s in enumerate(sets):
            text = s.describe()
            print(f"   #{i}: {text if len(text) < 200 else text[:197] + '...'}")


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-singular-report``: exit status 0 once every model is reported (a mistake exits with 2)."""
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    parser.add_argument("--model", choices=sorted(MODELS), action="append", help="model(s) to analyse (default all)")
    parser.add_argument("--list", action="store_true", help="list every set")
    args = parser.parse_args(argv)
    with main_guard(PROG):
        for name in args.model or list(MODELS):
            report(name, args.list)
    return 0


if __name__ == "__main__":
    sys.exit(main())
