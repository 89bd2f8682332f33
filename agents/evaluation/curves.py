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

import numpy as np

from agents.evaluation.report import save_png
from agents.support.errors import RunDataError, RunFolderError

__all__ = ["COLUMNS", "SUITE_METRICS", "Curve", "first_reach", "plot", "plot_time_to_quality", "reach_table",
           "read_curve", "run_points", "suite_over_time"]

#: The suite's metrics that :func:`suite_over_time` reports at each point.
SUITE_METRICS = ("success_rate", "mean_deviation_mm", "max_deviation_mm", "final_error_mm", "episode_length")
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
        raise RunFolderError(f"{path} does not exist: is {folder} a sph4-train run folder?")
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
    return save_png(fig, out, dpi)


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


def run_points(run: Path) -> list[tuple[int, float, Path]]:
    """Every checkpoint kept in a finished run folder, and its final model, as ``(env steps, wall s, model.zip)``,
    in order of steps.

    A checkpoint's wall time is the imitation's seconds (``summary.json``) plus the algorithm's
    ``time/time_elapsed`` (``progress.csv``) interpolated linearly at its step between the logged steps, 0 s at
    step 0 and ``train_seconds`` at the end; the final model's is imitation plus ``train_seconds``. A resumed
    run's ``time_elapsed`` restarts with each segment (and ``train_seconds`` is its last segment's): each segment
    starts where the logged time of the one before it ended (the seconds between a segment's last log dump and
    its interrupt are not counted). Env steps are the algorithm's (``num_timesteps``; imitation's are not counted).

    Raises:
        RunFolderError: not a finished run folder (no ``summary.json``).
    """
    run = Path(run)
    summary_path = run / "summary.json"
    if not summary_path.is_file():
        raise RunFolderError(f"{summary_path} does not exist: is {run} a finished run folder?")
    summary = json.loads(summary_path.read_text())
    imitation = float((summary.get("imitation") or {}).get("bc/seconds", 0.0))
    elapsed: list[tuple[float, float]] = []
    offset = last = 0.0  # a resumed run's time/time_elapsed restarts with each segment: carry the ones before
    with open(run / "progress.csv", newline="") as f:
        for row in csv.DictReader(f):
            if row.get("time/time_elapsed"):
                t = float(row["time/time_elapsed"])
                offset, last = offset + (last if t < last else 0.0), t
                elapsed.append((float(row["time/total_timesteps"]), offset + t))
    points = [(int(p.name), p / "model.zip") for p in sorted((run / "checkpoints").glob("[0-9]*"))
              if (p / "model.zip").is_file() and (p / "config.yaml").is_file()]
    # Interpolated between the logged steps (0 s at step 0, train_seconds at the end): a checkpoint falls between
    # log dumps, and a short run may dump nothing before its end.
    end, train_s = int(summary["num_timesteps"]), offset + float(summary["train_seconds"])
    logged = sorted({0.0: 0.0, **{e: t for e, t in elapsed if 0 < e < end}, float(end): train_s}.items())
    rows = [(s, imitation + float(np.interp(s, *zip(*logged))), m) for s, m in sorted(points) if s < end]
    return [*rows, (end, imitation + train_s, run / "model.zip")]


def suite_over_time(run: Path, *, n_tasks: int = 50, seed: int = 2024) -> list[dict]:
    """The evaluation suite's success and deviation at every checkpoint kept in a run folder, and at its end,
    against the wall seconds of the run at that point (:func:`run_points`: imitation included, the final report
    excluded).

    Keep the checkpoints (``train.keep_checkpoints``) of a run meant for this. Returns rows of ``steps``
    (the algorithm's), ``wall_s``, and the suite's ``success_rate``, ``mean_deviation_mm``, ``max_deviation_mm``,
    ``final_error_mm``, ``episode_length``.
    """
    from agents.evaluation.runner import evaluate

    rows = []
    for steps, wall, model in run_points(run):
        metrics = evaluate([model], [], n_tasks=n_tasks, seed=seed, plots=False, force=True, scores=False,
                           out=Path(run) / "time_to_quality" / f"{steps:012d}")["agents"]["model"]
        rows.append({"steps": steps, "wall_s": wall, **{k: metrics[k] for k in SUITE_METRICS}})
    return rows


def plot_time_to_quality(runs: Sequence[tuple[str, list[dict]]], out: Path, dpi: int = 110) -> Path:
    """Suite success and mean deviation against wall seconds for several runs (:func:`suite_over_time` rows)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for label, rows in runs:
        wall = [r["wall_s"] / 60.0 for r in rows]
        axes[0].plot(wall, [r["success_rate"] for r in rows], "o-", lw=1.6, label=label)
        axes[1].plot(wall, [r["mean_deviation_mm"] for r in rows], "o-", lw=1.6, label=label)
    for ax, ylabel in zip(axes, ("suite success rate", "suite mean deviation [mm]")):
        ax.set_xlabel("wall time of the run [min] (imitation included)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return save_png(fig, out, dpi)
