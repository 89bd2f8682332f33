"""The singular margin of a report: what each agent keeps, and what each task's line allows.

* :func:`task_margin_bounds` — per task, the margin its line allows an exact tracker
  (:meth:`agents.trackers.safe.SafeProfilePlanner.margin_bounds`: ``pointwise``, the best distance at the line's
  worst point; ``path``, the best episode minimum of an exact path from the task's start, continuous inside the
  speed box, in at most :data:`PATH_BUDGET` times the fewest steps; ``evaluate.py --margin-bounds``). A task whose
  ``path`` bound is inside the margin is one no exact tracker at that pace can keep out of it.
* :func:`margin_markdown` — the report's section: per agent the median episode-minimum distance, the episodes and
  steps inside the margin, the singular penalty per episode and the return; and the bounds' summary.
* :func:`plot_deviation_vs_margin` — mean deviation against the median episode-minimum distance, a point per agent.

Distances are the catalogue's normalized distance (:mod:`sph4_env.singular`); the margin is the reward's
``RewardWeights.singular_margin``.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from agents.evaluation.episodes import make_eval_env
from agents.evaluation.report import save_png
from agents.evaluation.tasks import kinematic_settings, planning_settings
from agents.trackers.safe import SafeProfilePlanner
from sph4_env.files import atomic_write_text
from sph4_env.tasks import pinned_task

__all__ = ["PATH_BUDGET", "margin_markdown", "plot_deviation_vs_margin", "task_margin_bounds",
           "write_margin_bounds"]

#: The path bound's pace: an exact path from the start in at most this many times the fewest steps.
PATH_BUDGET = 1.10


def task_margin_bounds(tasks: Sequence[Mapping], env_kwargs: Mapping | None = None, *,
                       path: bool = False) -> list[dict[str, float]]:
    """``[{"pointwise": d}]`` per task (paper units, planned as the env plans them), with the env's arm and joint
    speeds; with ``path`` also ``"path"`` (a plan per task: about 0.3 s each)."""
    spec, n_div = planning_settings(env_kwargs)
    env = make_eval_env(kinematic_settings(env_kwargs))
    params = env.unwrapped.params
    env.close()
    planner = SafeProfilePlanner(params.step_size, spec, budget=PATH_BUDGET)
    bounds = []
    for task in tasks:
        planned = pinned_task(task["q_initial"], task["q_goal"], spec=spec, n_div=n_div)
        bounds.append(planner.margin_bounds(planned.q_initial, planned.q_goal, path=path))
    return bounds


def margin_markdown(metrics: Mapping[str, Mapping[str, float]], bounds: Sequence[Mapping[str, float]],
                    margin: float) -> str:
    """The report's singular-margin section (``metrics``: ``{agent: metrics}``; ``bounds``: per task)."""
    lines = ["", "## Singular margin", "",
             (f"Per agent: the median over episodes of the smallest normalized singular distance, the episodes and "
              f"the steps that come inside the reward's margin ({margin:g}), the singular penalty paid per episode "
              "and the mean return."), "",
             ("| agent | median episode minimum | episodes inside | steps inside | singular penalty | return | "
              "mean deviation (mm) |"), "|---|---|---|---|---|---|---|"]
    for name, m in metrics.items():
        lines.append(f"| {name} | {m['median_min_singular_distance']:.4f} | {m['episodes_inside_margin']:.3f} | "
                     f"{m['inside_margin_fraction']:.3f} | {m['singular_penalty']:.2f} | {m['mean_return']:.2f} | "
                     f"{m['mean_deviation_mm']:.4f} |")
    if bounds:
        pointwise = np.array([b["pointwise"] for b in bounds])
        text = (f"What the lines allow an exact tracker (per task in `margin_bounds.csv`): the best distance at a "
                f"line's worst point has median {np.median(pointwise):.4f} ({int(np.sum(pointwise < margin))} of "
                f"{len(bounds)} tasks inside the margin whatever the tracker)")
        if "path" in bounds[0]:
            path = np.array([b["path"] for b in bounds])
            text += (f"; an exact path from the task's start, continuous inside the speed box, in at most "
                     f"{PATH_BUDGET:g}× the fewest steps, keeps at best a median {np.median(path):.4f} "
                     f"({int(np.sum(path < margin))} of {len(bounds)} inside: no exact tracker at that pace keeps "
                     "those out)")
        lines += ["", text + "."]
    return "\n".join(lines) + "\n"


def write_margin_bounds(bounds: Sequence[Mapping[str, float]], path: str | os.PathLike) -> Path:
    """``margin_bounds.csv``: task, pointwise bound (and path bound where computed)."""
    buffer = io.StringIO(newline="")
    writer = csv.writer(buffer)
    keys = [k for k in ("pointwise", "path") if bounds and k in bounds[0]]
    writer.writerow(["task", *(f"{k}_bound" for k in keys)])
    writer.writerows([i, *(repr(b[k]) for k in keys)] for i, b in enumerate(bounds))
    return atomic_write_text(path, buffer.getvalue())


def plot_deviation_vs_margin(metrics: Mapping[str, Mapping[str, float]], path: str | os.PathLike, *, margin: float,
                             title: str) -> Path:
    """Mean deviation (log) against the median episode-minimum distance, one labelled point per agent, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for name, m in metrics.items():
        x, y = m["median_min_singular_distance"], max(m["mean_deviation_mm"], 1e-5)
        ax.scatter([x], [y], s=30)
        ax.annotate(name, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.axvline(margin, color="0.5", ls="--", lw=1.0, label=f"reward's margin {margin:g}")
    ax.set_yscale("log")
    ax.set_xlabel("median episode-minimum singular distance (normalized)")
    ax.set_ylabel("mean deviation (mm)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    return save_png(fig, path)
