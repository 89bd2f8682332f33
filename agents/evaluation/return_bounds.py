"""The return a task allows: per task, ``paper_ik_optimal``'s plan beside the optimum of a finer grid.

:func:`task_return_bounds` plans each task twice on the analytic model with the env's reward weights: the
tracker's own plan (:class:`agents.trackers.optimal.OptimalTracker` at its defaults, its candidates rolled out) and
the same programme on a finer grid (:data:`FINE_GRID`: twice the points and the azimuth cut twice as fine, the same
slide positions) **within the coarse plan's step budget** (its horizon) and with the same candidate motions. The fine
grid holds every node and step of the coarse one (to round-off), so the fine optimum is at least the coarse plan's
return; it is not a proof that no motion does better (a grid's optimum is the best motion *on that grid*, a lower
bound of the continuous optimum), but the best return known within that budget, and how far the coarse plan is from
it. ``evaluate.py --return-bounds N`` writes ``return_bounds.csv`` for the first N tasks and a section of ``eval.md``
(:func:`return_bounds_markdown`). Returns are undiscounted episode returns (the env's sum of every term).
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from agents.evaluation.episodes import make_eval_env
from agents.evaluation.tasks import kinematic_settings, planning_settings
from agents.trackers.optimal import CANDIDATES, OptimalProfilePlanner, OptimalTracker
from sph4_env.files import atomic_write_text
from sph4_env.tasks import pinned_task

__all__ = ["FINE_GRID", "GAMMA", "return_bounds_markdown", "task_return_bounds", "write_return_bounds"]

#: The bound's grid: :class:`~agents.trackers.optimal.OptimalProfilePlanner` arguments (the tracker's default is
#: 64 points × 81 slide positions, azimuth split 4).
FINE_GRID = {"points": 128, "q2_grid": 81, "azimuth_split": 8}
#: The discount of the discounted columns (``ppo.gamma`` of ``configs/ppo.yaml``).
GAMMA = 0.99


def task_return_bounds(tasks: Sequence[Mapping], env_kwargs: Mapping | None = None, *,
                       fine: Mapping | None = None, progress=None) -> list[dict]:
    """Per task (paper units, planned as the env plans them): ``bound`` (the fine grid's best return within the
    coarse plan's ``horizon``, the candidates included) and its ``bound_source``, the coarse ``plan_return``,
    ``plan_source``, ``plan_steps``, ``fewest_steps``, ``grid_return`` (the coarse grid's optimum, ``nan`` without a
    grid path), each candidate's return (``paper_ik``, ``paper_ik_safe``: their exact episodes), the discounted
    returns (γ :data:`GAMMA`) of the plan and of the candidates (``plan_discounted``, ``<candidate>_discounted``),
    and the seconds of the coarse plan's reset (``plan_seconds``: candidates' rollouts and programme), of its
    rollouts alone (``rollout_seconds``) and of the fine plan (``fine_seconds``).
    ``fine``: the fine grid's planner arguments (default :data:`FINE_GRID`). ``progress``: a stream for a line per
    task."""
    spec, n_div = planning_settings(env_kwargs)
    settings = kinematic_settings(env_kwargs)
    env = make_eval_env(settings)
    params = env.unwrapped.params
    max_steps = int(env.spec.max_episode_steps or 200)
    env.close()
    tracker = OptimalTracker(params, 1, max_steps=max_steps, report_gamma=GAMMA)
    fine_planner = OptimalProfilePlanner(params.step_size, params.reward_weights, params.arm,
                                         success_tolerance=params.success_tolerance, max_steps=max_steps,
                                         **{**FINE_GRID, **dict(fine or {})})
    rows = []
    for index, task in enumerate(tasks):
        planned = pinned_task(task["q_initial"], task["q_goal"], spec=spec, n_div=n_div)
        t0 = time.perf_counter()
        tracker.reset([0], [planned])
        t1 = time.perf_counter()
        plan, candidates = tracker.plans[0], tracker.candidate_motions[0]
        row = {"task": index, "bound": math.nan, "bound_source": "", "horizon": 0, "plan_return": math.nan,
               "plan_source": "", "plan_steps": 0, "fewest_steps": 0, "grid_return": math.nan,
               **{c: math.nan for c in CANDIDATES}, "plan_discounted": math.nan,
               **{f"{c}_discounted": math.nan for c in CANDIDATES}, "plan_seconds": t1 - t0,
               "rollout_seconds": float(tracker.rollout_seconds[0]), "fine_seconds": math.nan}
        for name, motion in candidates.items():
            scored = tracker.planner.motion_return(motion, planned.start, planned.end, GAMMA)
            row[f"{name}_discounted"] = scored["discounted"] if scored["success"] else math.nan
        if plan is not None:
            bound = fine_planner.plan(planned.q_initial, planned.q_goal, candidates, start=planned.start,
                                      end=planned.end, horizon=plan.horizon)
            row.update(bound=bound.return_, bound_source=bound.source, horizon=plan.horizon,
                       plan_return=plan.return_, plan_source=plan.source, plan_steps=plan.steps,
                       fewest_steps=plan.fewest_steps, grid_return=plan.grid_return,
                       plan_discounted=plan.discounted_return, **plan.candidate_returns)
            row["fine_seconds"] = time.perf_counter() - t1
        rows.append(row)
        if progress is not None:
            print(f"return bound {index + 1}/{len(tasks)}: bound {row['bound']:.4f}, plan {row['plan_return']:.4f} "
                  f"({row['plan_seconds']:.2f} s + {row['fine_seconds']:.2f} s)", file=progress, flush=True)
    return rows


def write_return_bounds(rows: Sequence[Mapping], path: str | os.PathLike,
                        returns: Mapping[str, Sequence[float]] | None = None) -> Path:
    """``return_bounds.csv``: :func:`task_return_bounds`' columns and, per agent of ``returns`` (``{agent: per-task
    episode returns}``), ``<agent>_return``."""
    returns = dict(returns or {})
    buffer = io.StringIO(newline="")
    writer = csv.writer(buffer)
    keys = list(rows[0]) if rows else ["task", "bound"]
    writer.writerow([*keys, *(f"{a}_return" for a in returns)])
    for i, row in enumerate(rows):
        writer.writerow([*(repr(row[k]) if isinstance(row[k], float) else row[k] for k in keys),
                         *(repr(float(r[i])) for r in returns.values())])
    return atomic_write_text(path, buffer.getvalue())


def return_bounds_markdown(rows: Sequence[Mapping], returns: Mapping[str, Sequence[float]], *,
                           fine: Mapping | None = None) -> str:
    """The report's section: per agent, over the tasks with a bound, the mean return, the mean and largest gap to
    the bound (in % of the bound) and the tasks above it; and how long the plans took."""
    grid = {**FINE_GRID, **dict(fine or {})}
    have = [i for i, r in enumerate(rows) if math.isfinite(r["bound"])]
    bound = np.array([rows[i]["bound"] for i in have])
    lines = ["", "## Return bound", "",
             (f"Per task (`return_bounds.csv`, the first {len(rows)} tasks, {len(have)} with a plan): the best undiscounted "
              f"return of `paper_ik_optimal`'s programme on a finer grid ({grid['points']} points × {grid['q2_grid']} "
              f"slide positions, azimuth split {grid['azimuth_split']}) within the tracker's own plan's step budget, "
              "the candidate motions included: the best return known within that budget (a grid optimum, not a proof "
              "of an upper bound). Gap: (bound − return) / bound."), "",
             "| agent | mean return | mean bound | mean gap (%) | largest gap (%) | tasks above the bound |",
             "|---|---|---|---|---|---|"]
    for name, values in returns.items():
        ret = np.array([values[i] for i in have], dtype=np.float64)
        gap = 100.0 * (bound - ret) / np.abs(bound)
        lines.append(f"| {name} | {ret.mean():.3f} | {bound.mean():.3f} | {gap.mean():.4f} | {gap.max():.4f} | "
                     f"{int(np.sum(ret > bound + 1e-9))} |")
    if have:
        plan_s = np.array([rows[i]["plan_seconds"] for i in have])
        fine_s = np.array([rows[i]["fine_seconds"] for i in have])
        sources = [rows[i]["plan_source"] for i in have]
        lines += ["", (f"The tracker's plan (its candidates' rollouts included) took {plan_s.mean():.2f} s on average "
                       f"(median {np.median(plan_s):.2f} s, at most {plan_s.max():.2f} s), the fine grid's "
                       f"{fine_s.mean():.2f} s; the plan's motion came from "
                       + ", ".join(f"{s} on {sources.count(s)}" for s in dict.fromkeys(sources)) + " tasks.")]
    return "\n".join(lines) + "\n"
