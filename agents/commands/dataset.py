"""Write a Minari dataset of a classical tracker's episodes on ``Sph4StraightPath-v0`` (offline RL, imitation).

    sph4-dataset sph4/paper_ik-v0                                  # 100 episodes of paper_ik, vector observations
    sph4-dataset sph4/clik-goal-v0 --expert clik --observation-mode goal --episodes 500
    sph4-dataset sph4/paper_ik-mujoco-v0 --env backend=mujoco --data-path datasets/
    sph4-dataset sph4/clik-projection-v0 --expert clik --expert-option reference=projection

From a checkout, ``python -m agents.commands.dataset`` is the same command. The dataset goes to Minari's
datasets folder (``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``) or ``--data-path``, and is read back with
``minari.load_dataset(ID)`` (with ``MINARI_DATASETS_PATH`` set to that folder). Episode ``i`` is reset with
``--seed`` + i; the reference scores are the reports' normalized-score scale on the same tasks: the reference
tracker's mean return (``ref_max_score``: ``paper_ik_optimal`` on the analytic backend) and random actions'
(``ref_min_score``). What is stored: :mod:`agents.ecosystem.datasets`. ``--env KEY=VALUE`` passes a
keyword of ``gymnasium.make`` (VALUE parsed as YAML: ``--env backend=mujoco``, ``--env success_tolerance=1.0``,
``--env "reward_weights={deviation: 1.0}"``), ``--expert-option KEY=VALUE`` one of the tracker's options. A dataset
of that ID in the folder is refused unless ``--force`` (which deletes it first); every mistake is one line, exit
status 2. Needs the minari extra: ``pip install "sph4-env[minari]"``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from agents.ecosystem.datasets import (  # light: Minari is imported when it writes
    OBSERVATION_MODES,
    write_expert_dataset,
)
from agents.support.cli import ArgumentParser, main_guard
from agents.trackers import TRACKERS

PROG = "sph4-dataset"


def _key_value(flag: str):
    """``flag``'s type: ``KEY=VALUE`` with VALUE parsed as YAML. yaml is imported when a value is parsed, under
    :func:`run`'s guard: without the train extra the flag is one line naming it, and ``--help`` works."""
    def parse(item: str) -> tuple[str, object]:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise argparse.ArgumentTypeError(f"{flag} {item!r} must look like KEY=VALUE")
        import yaml

        try:
            return key, yaml.safe_load(value)
        except yaml.YAMLError:
            raise argparse.ArgumentTypeError(f"{flag} {item!r}: the value {value!r} is not valid YAML") from None
    return parse


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    p.add_argument("dataset_id", help="Minari's (namespace/)name-vN, e.g. sph4/paper_ik-v0")
    p.add_argument("--expert", choices=TRACKERS, default="paper_ik", help="the tracker (default paper_ik)")
    p.add_argument("--episodes", type=int, default=100, help="episodes to collect (default 100)")
    p.add_argument("--observation-mode", choices=OBSERVATION_MODES, default="vector",
                   help="vector (the 24-vector, default) or goal (the Dict observation of HER)")
    p.add_argument("--seed", type=int, default=0, help="episode i is reset with seed + i (default 0)")
    p.add_argument("--data-path", type=Path, default=None,
                   help="Minari's datasets folder (default $MINARI_DATASETS_PATH, else ~/.minari/datasets)")
    p.add_argument("--env", action="append", type=_key_value("--env"), default=[], metavar="KEY=VALUE",
                   help="a keyword of gymnasium.make('Sph4StraightPath-v0', ...) (VALUE parsed as YAML); repeatable")
    p.add_argument("--expert-option", action="append", type=_key_value("--expert-option"), default=[],
                   metavar="KEY=VALUE", help="an option of the tracker (VALUE parsed as YAML); repeatable")
    p.add_argument("--no-infos", action="store_true", help="do not store the step infos")
    p.add_argument("--format", choices=("hdf5", "arrow"), default=None,
                   help="Minari's storage format (default Minari's, hdf5; arrow needs pyarrow)")
    p.add_argument("--force", action="store_true", help="replace a dataset of that ID in the folder")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-dataset``: exit status 0 once the dataset is written (a mistake exits with 2)."""
    run(argv)
    return 0


def run(argv: Sequence[str] | None = None):
    """What :func:`main` does; returns the written ``minari.MinariDataset``."""
    with main_guard(PROG):  # the parsing too: --env and --expert-option import yaml (argparse's exits pass through)
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.episodes < 1:
            parser.error(f"--episodes {args.episodes} must be >= 1")
        dataset = write_expert_dataset(
            args.dataset_id, expert=args.expert, n_episodes=args.episodes, observation_mode=args.observation_mode,
            seed=args.seed, data_path=args.data_path, env_kwargs=dict(args.env),
            expert_options=dict(args.expert_option), record_infos=not args.no_infos, overwrite=args.force,
            data_format=args.format, progress=sys.stderr)
        meta = dataset.storage.metadata
        print(f"wrote {args.dataset_id} to {dataset.spec.data_path}: {dataset.total_episodes} episodes, "
              f"{dataset.total_steps} steps; ref_max_score {meta['ref_max_score']:.2f} (the reference tracker), "
              f"ref_min_score {meta['ref_min_score']:.2f} (random actions)")
        return dataset


if __name__ == "__main__":
    sys.exit(main())
