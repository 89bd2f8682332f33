"""Drive the geometric expert through Sph4StraightPath-v0 on a task and save frames (PNG) of the episode.

    python scripts/render_episode.py --out frames/ [--q-initial 100 120 110 30 --q-goal 10 40 -15 120]

Writes ``frame_XXXX.png`` every ``--every`` steps plus ``last.png``, and prints the tracking figures.
Needs matplotlib (``pip install "sph4-env[plot]"``) only to write PNGs; the frames come from the env.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import sph4_env  # noqa: F401 - registers the env
from agents.geometric import PlanFollower


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--q-initial", nargs=4, type=float, default=[100, 120, 110, 30], metavar="Q")
    parser.add_argument("--q-goal", nargs=4, type=float, default=[10, 40, -15, 120], metavar="Q")
    parser.add_argument("--out", type=Path, default=Path("frames"))
    parser.add_argument("--every", type=int, default=5, help="save every N-th frame")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    env = gym.make("Sph4StraightPath-v0", render_mode="rgb_array")
    env.reset(seed=0, options={"q_initial": args.q_initial, "q_goal": args.q_goal})
    u = env.unwrapped
    follower = PlanFollower(u.task.plan, u.joint_speeds, u.control_period)
    deviations, step = [], 0
    while True:
        _, _, term, trunc, info = env.step(follower.act(u.joints))
        deviations.append(info["deviation_mm"])
        step += 1
        if step % args.every == 0:
            plt.imsave(args.out / f"frame_{step:04d}.png", env.render())
        if term or trunc:
            break
    plt.imsave(args.out / "last.png", env.render())
    print(f"{step} steps, success={info['is_success']}, mean deviation {sum(deviations) / len(deviations):.2f} mm, "
          f"max {max(deviations):.2f} mm; frames in {args.out}/")


if __name__ == "__main__":
    main()
