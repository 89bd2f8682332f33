"""Evaluate trained PPO models and the baselines (geometric expert, CLIK) on a set of straight-path tasks.

    sph4-evaluate --model runs/ppo-0/model.zip --agents geometric clik [--tasks tasks.json]
                  [--backend analytic] [--out DIR] [--force] [--seed 2024] [--json]

From a checkout, ``python scripts/evaluate.py`` and ``python -m agents.commands.evaluate`` are the same command.
The command line of :func:`agents.evaluation.evaluate` (agents, tasks and the metrics are documented in
:mod:`agents.evaluation`). Agents: ``--model PATH`` (repeatable; the ``vecnormalize.pkl`` and ``config.yaml``
beside it are read, and the first model's env settings apply to every agent), ``--agents geometric clik paper_ik``
(the baselines; ``--agents`` with no names for none). Tasks: ``--tasks FILE``, a JSON list of
``{"q_initial": [q1 deg, q2 mm, q3 deg, q4 mm], "q_goal": [...]}``, else the paper's two cases and
``--n-tasks`` tasks sampled with ``--seed``.

Writes into ``--out`` (default: ``eval/`` beside the first model, else ``./eval``; a default folder that
already holds a report is not replaced: ``eval-2``, ``eval-3``, ... is used instead, and ``--out`` on one is
an error unless ``--force``): ``eval.md``, ``eval.csv``, ``episodes.csv`` and the plots of the paper's first
case. ``--json`` prints ``{"agents": {"<name>": {metric: value}}, "n_tasks", "backend", "seed", "report"}``.
``--frontier`` adds the classical speed–accuracy frontier on the same tasks (CLIK with both references at
50–400 mm/s, the paper's IK closed loop), says in ``eval.md`` which settings dominate each model, plots
``frontier_mean.png`` and ``frontier_largest.png``, and adds ``"frontier": [{"agent", "cartesian_speed",
"success_rate", "mean_deviation_mm", "max_deviation_mm", "episode_length"}]`` and ``"dominated_by"`` to the
JSON. ``--trackable-only`` keeps the tasks that can be followed along the whole segment (the held-out benchmark:
``--n-tasks 400 --seed 99 --trackable-only``; ``--near-singular-only`` keeps those whose line brings the exact
tracker inside the singular margin, the near-singular split); ``--mujoco-options "{servo_lag: 0.05}"`` perturbs the
plant for every agent; ``--plants FILE`` runs every agent on every plant of a named set (a per-plant table and
``robustness.png``; ``configs/plants/evaluation.yaml`` ships one), and an interrupted ``--plants`` run is finished by
the same command with ``--resume``, which keeps the plants it finished. ``--animations`` writes a GIF of each of the paper's cases per agent and lists them in ``eval.md``. A
mistake (a missing model, a task file that is not a task list, a report in the way) is one line on
stderr and exit status 2.

SECURITY: a model zip and the ``vecnormalize.pkl`` beside it are unpickled, which runs arbitrary code: only
load files you trust (your own runs).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from agents.evaluation.defaults import BASELINES, DEFAULT_BASELINES, DEFAULT_N_TASKS, DEFAULT_SEED
from agents.support.cli import ArgumentParser, main_guard

PROG = "sph4-evaluate"


def _yaml_mapping(text: str) -> dict:
    """``--mujoco-options``: a YAML mapping (argparse prints the error as a one-line usage error). yaml is imported
    here, under :func:`run`'s guard: without the train extra the flag is one line naming it, and ``--help`` works."""
    import yaml

    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise argparse.ArgumentTypeError(f"{text!r} is not YAML ({str(err).splitlines()[0]})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"{text!r} is not a YAML mapping such as '{{servo_lag: 0.05}}'")
    return value


def build_parser() -> ArgumentParser:
    p = ArgumentParser(
        prog=PROG,
        description="Evaluate PPO models and baselines on straight-path tasks (metrics: agents.evaluation). "
                    "SECURITY: --model zips and the vecnormalize.pkl beside them are unpickled, which runs arbitrary "
                    "code: only load paths you trust.")
    p.add_argument("--model", action="append", default=[], metavar="PATH",
                   help="SB3 model zip, or a shipped model's name (ppo_analytic, ppo_mujoco; repeatable); loads "
                        "vecnormalize.pkl from its folder. UNPICKLES: trusted files only")
    p.add_argument("--agents", nargs="*", default=None, choices=BASELINES,
                   help="baselines to run (default: geometric clik paper_ik; paper_ik_servo, the model-based one, by name; "
                        "pass --agents with no names for none)")
    p.add_argument("--tasks", type=Path, help='JSON list of {"q_initial": [deg, mm, deg, mm], "q_goal": [...]}')
    p.add_argument("--n-tasks", type=int, default=DEFAULT_N_TASKS, help="sampled tasks of the default suite")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="seed of the default suite and the env")
    p.add_argument("--backend", choices=("analytic", "mujoco"), default=None,
                   help="env backend (default: the first model's config, else analytic)")
    p.add_argument("--out", type=Path, help="output folder (default: eval/ beside the first model, else ./eval)")
    p.add_argument("--force", action="store_true", help="replace a report already in the output folder")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--device", default="cpu")
    p.add_argument("--frontier", action="store_true",
                   help="also run CLIK (clock and projection references) at 50-400 mm/s and the paper's IK closed "
                        "loop, and say which settings dominate each model (table in eval.md, frontier_*.png)")
    p.add_argument("--animations", action="store_true",
                   help="also write a GIF of each of the paper's cases per agent (case<k>_<agent>.gif; needs imageio)")
    p.add_argument("--trackable-only", action="store_true",
                   help="keep only the tasks whose whole segment can be followed on the start's branch "
                        "(the held-out benchmark: --n-tasks 400 --seed 99 --trackable-only)")
    p.add_argument("--margin-bounds", action="store_true",
                   help="also compute each task's path bound on the singular margin (a plan per task, ~0.3 s each; "
                        "margin_bounds.csv, eval.md)")
    p.add_argument("--no-scores", action="store_true",
                   help="skip the normalized score (0 = random actions, 100 = paper_ik_optimal on analytic, the best "
                        "of paper_ik and paper_ik_servo on MuJoCo: both run on the same tasks, ~1.4 s a task for "
                        "paper_ik_optimal's plan, unless cached from an earlier evaluation of the same tasks)")
    p.add_argument("--return-bounds", type=int, default=None, metavar="N",
                   help="also plan the first N tasks for paper_ik_optimal and on a finer grid within its step budget "
                        "(analytic; a few seconds per task): return_bounds.csv, eval.md")
    p.add_argument("--near-singular-only", action="store_true",
                   help="keep only the tasks whose line brings paper_ik inside the singular margin (the "
                        "near-singular split: --n-tasks 400 --seed 99 --trackable-only --near-singular-only)")
    p.add_argument("--mujoco-options", type=_yaml_mapping, default=None, metavar="YAML",
                   help='merged over the env\'s mujoco_options for every agent, e.g. "{servo_lag: 0.05, '
                        'plant_mass_scale: 1.5}" (a perturbed plant: sph4_env.backends.mujoco.MujocoParams)')
    p.add_argument("--plants", type=Path, default=None, metavar="FILE",
                   help="run every agent on every plant of FILE (a YAML list of {name, mujoco_options}; MuJoCo): a "
                        "per-plant table in eval.md, robustness.png, each plant's report in plants/<name>/ "
                        "(e.g. configs/plants/evaluation.yaml)")
    p.add_argument("--resume", action="store_true",
                   help="with --plants: finish an interrupted run into --out, keeping each plant it finished with the "
                        "same agents, tasks, seed and options, running the rest")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON to stdout")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-evaluate``: exit status 0 once the report is written (a mistake exits with 2)."""
    run(argv)
    return 0


def run(argv: Sequence[str] | None = None) -> dict:
    """What :func:`main` does; returns the ``--json`` object."""
    with main_guard(PROG):  # the parsing too: --mujoco-options imports yaml (argparse's exits pass through)
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.n_tasks < 0:
            parser.error(f"--n-tasks {args.n_tasks} must be >= 0")
        if args.return_bounds is not None and args.return_bounds < 1:
            parser.error(f"--return-bounds {args.return_bounds} must be >= 1 (the number of tasks)")
        from agents.evaluation import evaluate, load_tasks  # the train extra's stack, loaded here, under the guard
        from agents.evaluation.plants import load_plants

        result = evaluate(args.model, DEFAULT_BASELINES if args.agents is None else args.agents,
                          tasks=load_tasks(args.tasks) if args.tasks else None, backend=args.backend, out=args.out,
                          force=args.force, seed=args.seed, n_tasks=args.n_tasks, plots=not args.no_plots,
                          device=args.device, progress=sys.stderr, frontier=args.frontier,
                          animations=args.animations, trackable_only=args.trackable_only,
                          near_singular_only=args.near_singular_only, margin_bounds=args.margin_bounds,
                          scores=not args.no_scores,
                          mujoco_options=args.mujoco_options,
                          plants=load_plants(args.plants) if args.plants else None, resume=args.resume,
                          return_bounds=args.return_bounds)
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(Path(result["report"]).read_text())
    return result


if __name__ == "__main__":
    sys.exit(main())
