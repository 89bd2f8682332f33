"""Train paper_ik_learned's adaptation module: an MLP that infers the plant's sag from the last steps' servo errors.

    sph4-train-adaptation --config configs/adaptation/mujoco.yaml --out runs/adaptation
                          [--seed 1] [--history 1] [--force | --resume]

From a checkout, ``python scripts/train_adaptation.py`` and ``python -m agents.commands.train_adaptation`` are the
same command.
The command line of :func:`agents.training.adaptation.train_adaptation` (the method: :mod:`agents.training.adaptation`;
the tracker that uses the result: :mod:`agents.trackers.learned`). Writes into ``--out``: ``estimator.npz`` (the module:
plain arrays, no pickle), ``config.yaml``, ``summary.json``, ``progress.csv`` (one row per DAgger round: the driver's
deviation, the fit's validation error) and ``rounds/`` (each round's data and estimator, saved before the next
round starts). A folder that holds a run is refused unless ``--force`` (replace it) or ``--resume`` (finish it
with the run's own config: the rounds saved are read back, a round whose files are cut short and the others run; the
result equals an uninterrupted run's). Evaluate the
estimator with ``agents.trackers.EnvTracker("paper_ik_learned", estimator=PATH)``; the tracker by name
(``sph4-evaluate --agents paper_ik_learned``) uses ``models/adaptation_mujoco/estimator.npz``. A mistake
(a bad config value, a run in the way) is one line on stderr and exit status 2; Ctrl-C keeps the rounds saved and
names the command that finishes the run.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence

from agents.support.cli import ArgumentParser, main_guard

PROG = "sph4-train-adaptation"


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default=None,
                   help="the run's config (YAML, or a recipe's name; default: the recipe adaptation/mujoco, the "
                        "shipped module's; with --resume, the run's own config.yaml)")
    p.add_argument("--out", required=True, help="the run folder")
    p.add_argument("--seed", type=int, help="override the config's seed")
    p.add_argument("--history", type=int, help="override the config's history (control steps the module sees)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--force", action="store_true", help="replace a run already in --out")
    mode.add_argument("--resume", action="store_true", help="finish the run in --out (its saved rounds are kept)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-train-adaptation``: exit status 0 once the estimator is written (a mistake exits with 2)."""
    run(argv)
    return 0


def run(argv: Sequence[str] | None = None) -> dict:
    """What :func:`main` does; returns the run's summary (``summary.json``'s content)."""
    args = build_parser().parse_args(argv)
    with main_guard(PROG):
        # agents.training.adaptation needs the train extra's yaml: imported here, under the guard, so that --help works
        # without it and a run without it is one line naming it (the default --config is that module's too).
        from agents.training.adaptation import (
            DEFAULT_ADAPTATION_CONFIG,
            load_adaptation_config,
            resume_adaptation_config,
            train_adaptation,
        )

        overrides = {k: v for k, v in (("seed", args.seed), ("history", args.history)) if v is not None}
        if args.resume and args.config is None:  # the run's own config (overrides must agree with it to resume)
            cfg = dataclasses.replace(resume_adaptation_config(args.out), **overrides)
        else:
            cfg = load_adaptation_config(str(DEFAULT_ADAPTATION_CONFIG) if args.config is None else args.config,
                                         overrides)
        summary = train_adaptation(cfg, args.out, force=args.force, resume=args.resume, progress=not args.quiet)
        last = summary["rounds"][-1]
        print(f"wrote {summary['estimator']} ({len(summary['rounds'])} rounds, {last['samples']:,} samples, "
              f"validation RMS of (a, b kg) {[round(v, 3) for v in last['validation_rms']]})")
    return summary


if __name__ == "__main__":
    sys.exit(main())
