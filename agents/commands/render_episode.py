"""Run one episode of any agent or trained model on a task and save it as an MP4 and/or PNG frames.

    sph4-render-episode --video case0.mp4  # the geometric expert
    sph4-render-episode --agent models/ppo_mujoco/ppo_mujoco.zip --video mujoco.mp4
    sph4-render-episode --agent paper_ik --backend mujoco --case 1 --video ik.mp4
    sph4-render-episode --out frames/ --every 5 --q-initial 100 120 110 30 --q-goal 10 40 -15 120

From a checkout, ``python scripts/render_episode.py`` and ``python -m agents.commands.render_episode`` are the same
command.
--agent is a baseline (geometric, clik, paper_ik, paper_ik_servo) or a model zip of a training run (its run
config's env settings are used, its backend unless --backend names one). The task is a paper case (--case,
default 0) or --q-initial/--q-goal (paper units: degrees and mm). --video writes an MP4 through Gymnasium's
RecordVideo (needs the train and video extras: pip install "sph4-env[train,video]"); --out writes frame_XXXX.png every --every
steps plus last.png (needs matplotlib: the plot extra). Without either, frames go to frames/. Prints the
episode's tracking figures. An existing --video file, or an --out folder with frames in it, is refused unless
--force (which removes the old frames first, so none stay mixed in); every mistake is one line, exit status 2.

SECURITY: a model --agent is unpickled (its zip and the vecnormalize.pkl beside it): only load files you trust.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from agents.evaluation.defaults import BASELINES, PAPER_CASES
from agents.support.cli import ArgumentParser, main_guard
from sph4_env.files import output_file, output_folder, remove_held

#: The files --out writes (and --force replaces).
FRAME_FILES = ("frame_*.png", "last.png")

PROG = "sph4-render-episode"


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n")[0] + " SECURITY: a model "
                            "--agent and its vecnormalize.pkl are unpickled: only load files you trust.")
    parser.add_argument("--agent", default="geometric",
                        help=f"a baseline ({', '.join(BASELINES)}) or a trained model's .zip (default geometric; "
                             "UNPICKLES a model: trusted files only)")
    parser.add_argument("--backend", choices=("analytic", "mujoco"), help="default: the model's, else analytic")
    parser.add_argument("--case", type=int, choices=range(len(PAPER_CASES)), default=0, help="paper case (default 0)")
    parser.add_argument("--q-initial", nargs=4, type=float, metavar="Q", help="task start, paper units (with --q-goal)")
    parser.add_argument("--q-goal", nargs=4, type=float, metavar="Q", help="task end, paper units")
    parser.add_argument("--video", type=Path, help="write the episode as this .mp4")
    parser.add_argument("--out", type=Path, help="folder for PNG frames")
    parser.add_argument("--every", type=int, default=5, help="save every N-th frame (with --out)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the env's reset (>= 0)")
    parser.add_argument("--force", action="store_true", help="replace an existing --video file or --out frames")
    args = parser.parse_args(argv)
    if args.seed < 0:
        parser.error(f"--seed {args.seed} must be >= 0")
    if (args.q_initial is None) != (args.q_goal is None):
        parser.error("--q-initial and --q-goal go together")
    if args.video is not None and args.video.suffix.lower() != ".mp4":
        parser.error(f"--video {args.video} must end in .mp4")
    if args.every < 1:
        parser.error(f"--every {args.every} must be >= 1")
    is_model = args.agent.endswith(".zip")
    if not is_model and args.agent not in BASELINES:
        parser.error(f"--agent {args.agent!r} is neither a baseline ({', '.join(BASELINES)}) nor a model .zip")
    if is_model and not Path(args.agent).is_file():
        parser.error(f"--agent {args.agent}: no such model file")
    if args.video is None and args.out is None:
        args.out = Path("frames")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """``sph4-render-episode``: exit status 0 once the episode is written (a mistake exits with 2)."""
    run(argv)
    return 0


def run(argv: Sequence[str] | None = None) -> dict:
    """What :func:`main` does; returns the episode's length, success and mean deviation."""
    args = parse_args(argv)
    with main_guard(PROG):
        return _render(args)


def _render(args: argparse.Namespace) -> dict:
    # Where it writes, checked before anything is loaded or run.
    if args.video is not None:
        output_file(args.video, force=args.force, flag="--video")
    if args.out is not None:
        output_folder(args.out, holds=FRAME_FILES, force=args.force, what="frames")
    # The evaluation's agents and env (the train extra's stack for a model): imported here, under run()'s guard.
    from agents.evaluation import build_agents, check_tasks, make_eval_env, record_video
    from agents.evaluation.agents import read_run_config

    is_model = args.agent.endswith(".zip")
    (agent,) = build_agents([args.agent] if is_model else [], [] if is_model else [args.agent])
    env_kwargs = dict((read_run_config(args.agent) or {}).get("env") or {}) if is_model else {}
    task = (PAPER_CASES[args.case] if args.q_initial is None
            else {"q_initial": list(args.q_initial), "q_goal": list(args.q_goal)})
    check_tasks([task], env_kwargs)  # joints out of range, NaN, no segment: one line naming the value
    env = make_eval_env({**env_kwargs, "render_mode": "rgb_array"}, args.backend)
    try:
        if args.video is not None:
            path, record = record_video(env, agent, task, args.video, seed=args.seed)
            print(f"wrote {path}")
        if args.out is not None:
            remove_held(args.out, FRAME_FILES)  # only with --force is anything there
            record = _frames(env, agent, task, args.out, args.every, args.seed)
            print(f"wrote frames to {args.out}/")
    finally:
        env.close()
    print(f"{agent.name} on {env.unwrapped.backend}: {record.length} steps, success={record.success}, mean deviation "
          f"{record.mean_deviation_mm:.2f} mm, largest {record.max_deviation_mm:.2f} mm")
    return {"length": record.length, "success": record.success, "mean_deviation_mm": record.mean_deviation_mm}


def _frames(env, agent, task, out: Path, every: int, seed: int):
    """PNG frames every ``every`` steps and ``last.png``, from a wrapper around the episode runner's env."""
    import gymnasium as gym
    import matplotlib

    from agents.evaluation import run_episode

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)

    class Frames(gym.Wrapper):
        steps = 0

        def step(self, action):
            result = self.env.step(action)
            self.steps += 1
            if self.steps % every == 0:
                plt.imsave(out / f"frame_{self.steps:04d}.png", self.env.render())
            return result

    framed = Frames(env)
    record = run_episode(framed, agent, task, seed=seed)
    plt.imsave(out / "last.png", env.render())
    return record


if __name__ == "__main__":
    sys.exit(main())
