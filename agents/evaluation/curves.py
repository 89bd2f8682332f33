"""Learning curves of training runs: validation success rate, deviation and episode length against env steps.

Reads a run folder's ``progress.csv`` (the ``eval/*`` columns are the validation of
:class:`agents.training.callbacks.ValidationCallback` on the fixed seeded task set). Runs that started from
imitation (``summary.json`` has an ``imitation`` entry) are shifted by the env steps their demonstrations and
DAgger rollouts took (``imitation/env_steps``), so every curve's x-axis counts all env steps the run consumed.
``scripts/plot_learning_curves.py`` is the command line over it.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from agents.errors import RunDataError, RunFolderError
from sph4_env.files import atomic_path

__all__ = ["COLUMNS", "Curve", "first_reach", "plot", "reach_table", "read_curve"]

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
        RunFolderError: if the folder has no progress.csv.
        RunDataError: if it has no validation rows (eval.freq = 0, or a run stopped before the first one).
    """
    folder = Path(folder)
    path = folder / "progress.csv"
    if not path.is_file():
        raise RunFolderError(f"{path} does not exist: is {folder} a scripts/train.py run folder?")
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
        raise RunDataError(f"{path} has no validation rows ({COLUMNS['success']} empty): was eval.freq 0?")
    return Curve(label or folder.name, steps, success, deviation, length, offset)


def first_reach(curve: Curve, level: float) -> float | None:
    """First env step whose validation success rate is >= ``level`` (None if never)."""
    return next((s for s, v in zip(curve.steps, curve.success) if v >= level - 1e-12), None)


def plot(curves: Sequence[Curve], out: Path, reach: float | None = None, dpi: int = 110) -> Path:
    """Three panels (success, deviation, episode length) against env steps; written atomically to ``out``."""
    import matplotlib

    matplotlib.use("Agg")  # files only; no display needed
    import matplotlib.pyplot as plt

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
    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return Path(out)


def reach_table(curves: Sequence[Curve], reach: float) -> tuple[list[dict], str]:
    """Per run: imitation steps, final steps, success and deviation, and the first env step whose validation
    success rate reached ``reach`` (also as a fraction of the first run's steps). Returns the rows and the same
    as a markdown table."""
    rows = []
    header = (f"| run | imitation env steps | final env steps | final success | final deviation mm "
              f"| first step with success >= {reach:g} | fraction of the first run's steps |")
    lines = [header, "|---|---|---|---|---|---|---|"]
    for c in curves:
        hit = first_reach(c, reach)
        frac = None if hit is None else hit / curves[0].steps[-1]
        rows.append({"run": c.label, "imitation_env_steps": c.offset, "final_env_steps": c.steps[-1],
                     "final_success": c.success[-1], "final_deviation_mm": c.deviation[-1], "first_reach": hit,
                     "fraction_of_first": frac})
        lines.append(f"| {c.label} | {c.offset:,.0f} | {c.steps[-1]:,.0f} | {c.success[-1]:.2f} | "
                     f"{c.deviation[-1]:.2f} | {'never' if hit is None else f'{hit:,.0f}'} | "
                     f"{'-' if frac is None else f'{frac:.2f}'} |")
    return rows, "\n".join(lines)
