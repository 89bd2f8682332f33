"""Train PPO (warm-started by imitating an expert, or not), SAC, TD3 or TQC on ``Sph4StraightPath-v0``.

    sph4-train                                    # configs/ppo.yaml: DAgger of CLIK, then PPO
    sph4-train --algo sac                         # configs/sac.yaml (td3.yaml, tqc.yaml alike)
    sph4-train --config configs/ppo_scratch.yaml  # PPO from scratch (or --no-imitation)
    sph4-train --config configs/ppo_mujoco.yaml   # the same on the MuJoCo backend
    sph4-train --dagger --expert geometric --total-timesteps 4.67e6 --out runs/dagger-geo
    sph4-train --set ppo.learning_rate=3e-4 --set train.n_envs=32
    sph4-train --resume runs/ppo-0                # continue from the last checkpoint

From a checkout, ``python scripts/train.py`` and ``python -m agents.commands.train`` are the same command.
The command line of :mod:`agents.training` (config keys, run folder, checkpoints and resume are documented
there). The flags are shorthands for config keys: ``--algo`` (``train.algo``; without ``--config`` it also
picks ``configs/<algo>.yaml``), ``--total-timesteps``, ``--seed``, ``--backend``,
``--n-envs``, ``--device``, ``--bc`` / ``--dagger`` / ``--no-imitation``, ``--expert``, and ``--set
SECTION.KEY=VALUE`` for any key (VALUE parsed as YAML; ``SECTION.KEY.FIELD=VALUE`` sets one field of
``env.reward_weights`` or ``env.task_distribution``). A mistake in any of them is one line on stderr and exit
status 2; Ctrl-C writes a checkpoint and exits with 130. A run folder is never shared: ``--out`` on a folder that
holds a run is refused unless ``--force`` (which removes that run's files first), and the default folder moves on to
``-2``, ``-3``, ... and says so.

SECURITY: ``--resume`` unpickles the files of the run folder: only resume runs you trust.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from agents.support.cli import ArgumentParser, main_guard
from agents.support.errors import ConfigError
from agents.support.shipped import recipe_path
from agents.trackers.factory import IMITATION_EXPERTS
from agents.training.algorithms import ALGORITHMS

if TYPE_CHECKING:  # agents.training needs the train extra: imported in run(), under its guard
    from agents.training import TrainResult

PROG = "sph4-train"


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Train PPO, SAC, TD3 or TQC on Sph4StraightPath-v0 (see "
                       "agents.training). SECURITY: --resume unpickles the run's files: only resume runs you trust.")
    p.add_argument("--algo", choices=ALGORITHMS, default=None,
                   help="train.algo; without --config, configs/<algo>.yaml (default ppo)")
    p.add_argument("--config", type=Path, default=None, help="YAML config file, or a shipped recipe's name (ppo_mujoco, sac_her, ...: agents.support.shipped.recipes; "
                        "default ppo)")
    p.add_argument("--total-timesteps", type=float, default=None,
                   help="PPO's env steps (train.total_timesteps). Below the recipe's, the imitation's episodes and "
                        "the final report's tasks shrink in proportion (no imitation under 32 expert episodes, at "
                        "least 5 report tasks; --set one of them to choose it): --total-timesteps 4096 is a smoke "
                        "run of seconds")
    p.add_argument("--seed", type=int, default=None, help="train.seed")
    p.add_argument("--backend", choices=("analytic", "mujoco"), default=None, help="env.backend")
    p.add_argument("--n-envs", type=int, default=None, help="train.n_envs")
    p.add_argument("--device", default=None, help="torch device (train.device; default the config's, cpu)")
    p.add_argument("--out", type=Path, default=None,
                   help="run folder (default runs/<config stem>-<seed>, or -2, -3, ... where that one holds a run)")
    p.add_argument("--force", action="store_true", help="replace the run already in --out (its files are removed)")
    p.add_argument("--resume", type=Path, default=None, metavar="DIR", help="continue the run in DIR")
    p.add_argument("--bc", action="store_true", help="behaviour cloning only before PPO (bc.enabled, no DAgger)")
    p.add_argument("--dagger", action="store_true", help="BC, then DAgger (bc.enabled, dagger.enabled)")
    p.add_argument("--expert", choices=IMITATION_EXPERTS, default=None,
                   help="the expert BC and DAgger imitate (bc.expert)")
    p.add_argument("--no-imitation", action="store_true",
                   help="PPO from scratch: no BC, no DAgger (bc.enabled = dagger.enabled = false)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override any config key (VALUE parsed as YAML; SECTION.KEY.FIELD=VALUE for one field of "
                        "env.reward_weights or env.task_distribution); repeatable")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-train``: exit status 0 once the run is trained (a mistake exits with 2, Ctrl-C with 130)."""
    run(argv)
    return 0


def run(argv: Sequence[str] | None = None) -> TrainResult:
    """What :func:`main` does; returns the trained run."""
    args = build_parser().parse_args(argv)
    with main_guard(PROG):
        from agents.training import default_run_folder, load_config, overrides_from_cli, resume_config, train
        from agents.training.config import scale_to_budget

        overrides = overrides_from_cli(args.set, total_timesteps=args.total_timesteps, seed=args.seed,
                                       n_envs=args.n_envs, device=args.device, backend=args.backend, bc=args.bc,
                                       dagger=args.dagger, expert=args.expert, no_imitation=args.no_imitation)
        if args.resume is not None:
            if args.config is not None or args.out is not None or args.algo is not None or args.force:
                raise ConfigError("--resume takes the run's own config, algorithm and folder: drop --config / "
                                  "--algo / --out / --force")
            return train(resume_config(args.resume, overrides), args.resume, resume=True)
        config = args.config
        if args.algo is not None:
            overrides.setdefault("train", {})["algo"] = args.algo
            if config is None:
                config = recipe_path(args.algo)
        cfg = load_config(config, overrides)
        if "total_timesteps" in overrides.get("train", {}):  # a smoke run of N steps is not the recipe's minutes
            cfg, scaled = scale_to_budget(cfg, load_config(config).train.total_timesteps, overrides)
            if scaled:
                print(scaled, file=sys.stderr)
        out = args.out
        if out is None:
            out = default_run_folder(cfg, config)
            taken = default_run_folder(cfg, config, fresh=False)
            if out != taken:
                print(f"{taken} holds a run already: this one goes to {out}", file=sys.stderr)
        return train(cfg, out, force=args.force)


if __name__ == "__main__":
    sys.exit(main())
