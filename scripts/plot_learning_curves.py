"""Learning curves of training runs: validation success rate and deviation against environment steps.

    python scripts/plot_learning_curves.py runs/ppo-0 runs/bc-0 runs/dagger-0 --out curves.png
    python scripts/plot_learning_curves.py runs/ppo-0=scratch runs/dagger-0=DAgger+PPO --reach 0.8

Reads each run folder's ``progress.csv`` (written by scripts/train.py: the ``eval/*`` columns are the
EvalCallback's validation on the fixed seeded task set) and plots, against ``time/total_timesteps``:
validation success rate, mean deviation from the line (mm) and mean episode length. A run named
``DIR=LABEL`` is labelled LABEL, else by its folder name. Runs that started from imitation
(``summary.json`` has an ``imitation`` entry) are shifted by the environment steps their
demonstrations and DAgger rollouts took (``imitation/env_steps``), so every curve's x-axis counts all
environment steps the run consumed.

``--reach R`` also prints, per run, the first environment step at which the validation success rate
reached R (default: the first run's final validation success rate), i.e. the figure of "reaches
from-scratch PPO's final success in a third of its steps". The table goes to stdout; the PNG is written
atomically (temporary file, then rename).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display needed

import matplotlib.pyplot as plt

COLUMNS = {"success": "eval/success_rate", "deviation": "eval/mean_deviation_mm", "length": "eval/mean_ep_length"}


@dataclass
class Curve:
    """One run's validation curve. ``steps`` (n,) env steps incl. imitation; the rest (n,) per validation."""

    label: str
    steps: list[float]
    success: list[float]
    deviation: list[float]
    length: list[float]
    offset: float  # env steps spent on imitation before PPO


def read_curve(folder: Path, label: str | None = None) -> Curve:
    """The validation rows of ``folder/progress.csv``.

    Raises:
        FileNotFoundError: if the folder has no progress.csv.
        ValueError: if it has no validation rows (eval.freq = 0, or a run stopped before the first one).
    """
    path = folder / "progress.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: is {folder} a scripts/train.py run folder?")
    offset = 0.0
    summary = folder / "summary.json"
    if summary.is_file():
        imitation = json.loads(summary.read_text()).get("imitation") or {}
        offset = float(imitation.get("imitation/env_steps", 0) or 0)
    steps, success, deviation, length = [], [], [], []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if not row.get(COLUMNS["success"]):
                continue
            steps.append(float(row["time/total_timesteps"]) + offset)
            success.append(float(row[COLUMNS["success"]]))
            deviation.append(float(row.get(COLUMNS["deviation"]) or math.nan))
            length.append(float(row.get(COLUMNS["length"]) or math.nan))
    if not steps:
        raise ValueError(f"{path} has no validation rows ({COLUMNS['success']} empty): was eval.freq 0?")
    return Curve(label or folder.name, steps, success, deviation, length, offset)


def first_reach(curve: Curve, level: float) -> float | None:
    """First env step whose validation success rate is >= ``level`` (None if never)."""
    return next((s for s, v in zip(curve.steps, curve.success) if v >= level - 1e-12), None)


def plot(curves: Sequence[Curve], out: Path, reach: float | None = None, dpi: int = 110) -> Path:
    """Three panels (success, deviation, episode length) against env steps; written atomically to ``out``."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for c in curves:
        millions = [s / 1e6 for s in c.steps]
        for ax, values in zip(axes, (c.success, c.deviation, c.length)):
            ax.plot(millions, values, lw=1.6, label=c.label)
    if reach is not None:
        axes[0].axhline(reach, color="k", ls=":", lw=1, label=f"success {reach:g}")
    for ax, ylabel in zip(axes, ("validation success rate", "mean deviation from the line [mm]",
                                 "mean episode length [steps]")):
        ax.set_xlabel("environment steps [millions]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.02, 1.02)
    axes[1].set_yscale("log")
    axes[0].legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format="png", dpi=dpi)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    return out


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", metavar="DIR[=LABEL]", help="scripts/train.py run folders")
    p.add_argument("--out", type=Path, default=Path("learning_curves.png"), help="PNG to write")
    p.add_argument("--reach", type=float, default=None,
                   help="success level for the 'first step reaching' column (default: the first run's final)")
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> list[dict]:
    args = parse_args(argv)
    curves = []
    for item in args.runs:
        folder, _, label = item.partition("=")
        curves.append(read_curve(Path(folder), label or None))
    reach = args.reach if args.reach is not None else curves[0].success[-1]
    if not 0.0 <= reach <= 1.0:
        raise SystemExit(f"--reach {reach!r} must be in [0, 1]")
    rows = []
    print(f"| run | imitation env steps | final env steps | final success | final deviation mm "
          f"| first step with success >= {reach:g} | fraction of the first run's steps |")
    print("|---|---|---|---|---|---|---|")
    for c in curves:
        hit = first_reach(c, reach)
        frac = None if hit is None else hit / curves[0].steps[-1]
        rows.append({"run": c.label, "imitation_env_steps": c.offset, "final_env_steps": c.steps[-1],
                     "final_success": c.success[-1], "final_deviation_mm": c.deviation[-1], "first_reach": hit,
                     "fraction_of_first": frac})
        print(f"| {c.label} | {c.offset:,.0f} | {c.steps[-1]:,.0f} | {c.success[-1]:.2f} | {c.deviation[-1]:.2f} | "
              f"{'never' if hit is None else f'{hit:,.0f}'} | {'-' if frac is None else f'{frac:.2f}'} |")
    print(f"wrote {plot(curves, args.out, reach)}")
    return rows


if __name__ == "__main__":
    main()
