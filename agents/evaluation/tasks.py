"""The tasks an evaluation runs: the default suite, or a task file.

The default suite is the paper's two printed cases, ([100, 120, 110, 30] -> [10, 40, -15, 120] and
[300, 0, 80, 30] -> [47, 400, -75, 100]), followed by ``n_tasks`` tasks of
:func:`sph4_env.tasks.sample_tasks` drawn with ``seed`` from the env's task box. A task file is a JSON list of
``{"q_initial": [q1 deg, q2 mm, q3 deg, q4 mm], "q_goal": [...]}``. Paper units throughout.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from agents.evaluation.defaults import DEFAULT_N_TASKS, DEFAULT_SEED, PAPER_CASES
from agents.evaluation.episodes import run_agents
from agents.support.errors import TaskFileError
from agents.trackers.adapter import EnvTracker
from sph4_env.arm import PAPER_ARM
from sph4_env.reachability import trackable
from sph4_env.tasks import TaskDistribution, pinned_task, sample_tasks

__all__ = ["DEFAULT_N_TASKS", "DEFAULT_SEED", "PAPER_CASES", "check_tasks", "default_tasks", "kinematic_settings",
           "load_tasks", "near_singular_tasks", "planning_settings", "trackable_tasks"]



def default_tasks(seed: int = DEFAULT_SEED, n_tasks: int = DEFAULT_N_TASKS,
                  env_kwargs: Mapping | None = None) -> list[dict]:
    """The paper's two cases, then ``n_tasks`` tasks of :func:`sample_tasks` drawn with ``seed`` (paper units).

    ``env_kwargs["task_distribution"]`` gives the box; its ``trackable_only`` is ignored: the suite is every
    plannable task of the box, also the untrackable ones a run may train without, so a training choice does
    not change the benchmark it is scored on.
    """
    dist = (env_kwargs or {}).get("task_distribution") or {}
    dist = dist if isinstance(dist, TaskDistribution) else TaskDistribution(**dist)
    dist = replace(dist, trackable_only=False)
    sampled = sample_tasks(np.random.default_rng(seed), n_tasks, distribution=dist) if n_tasks else []
    return [dict(c) for c in PAPER_CASES] + [t.to_paper() for t in sampled]


def load_tasks(path: str | os.PathLike) -> list[dict]:
    """Read a JSON task list ``[{"q_initial": [4 values], "q_goal": [4 values]}, ...]`` (paper units).

    Raises:
        TaskFileError: a missing file, one that is not JSON, or not a non-empty list of such objects (naming
            the task and the key).
    """
    try:
        with open(path) as f:
            data = json.load(f)
    except FileNotFoundError:
        raise TaskFileError(f"task file {path} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise TaskFileError(f"task file {path} is not JSON ({err})") from None
    if not isinstance(data, list) or not data:
        raise TaskFileError(f"{path}: expected a non-empty JSON list of tasks, got {type(data).__name__}")
    tasks = []
    for i, item in enumerate(data):
        if not isinstance(item, dict) or set(item) != {"q_initial", "q_goal"}:
            raise TaskFileError(f"{path}: task {i} must be an object with exactly 'q_initial' and 'q_goal', "
                                f"got {item!r}")
        for key in ("q_initial", "q_goal"):
            q = item[key]
            if not (isinstance(q, list) and len(q) == 4
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in q)):
                raise TaskFileError(f"{path}: task {i} {key} must be 4 numbers [q1 deg, q2 mm, q3 deg, q4 mm], "
                                    f"got {q!r}")
        tasks.append({"q_initial": [float(v) for v in item["q_initial"]], "q_goal": [float(v) for v in item["q_goal"]]})
    return tasks


def planning_settings(env_kwargs: Mapping | None) -> tuple:
    """The arm and ``n_div`` the env plans tasks with, from its settings (defaults where they are not given)."""
    env_kwargs = env_kwargs or {}
    dist = env_kwargs.get("task_distribution") or {}
    n_div = dist.n_div if isinstance(dist, TaskDistribution) else TaskDistribution(**dist).n_div
    return env_kwargs.get("arm") or PAPER_ARM, n_div


def check_tasks(tasks: list[dict], env_kwargs: Mapping | None = None) -> None:
    """Plan every task as the env will (``reset(options=task)``), before any agent runs.

    Raises:
        TaskFileError: naming the first task whose joints are outside the limits or that cannot be planned.
    """
    spec, n_div = planning_settings(env_kwargs)
    for i, task in enumerate(tasks):
        try:
            pinned_task(task["q_initial"], task["q_goal"], spec=spec, n_div=n_div)
        except ValueError as err:
            raise TaskFileError(f"task {i} ({task['q_initial']} -> {task['q_goal']}): {err}") from None


def trackable_tasks(tasks: list[dict], env_kwargs: Mapping | None = None) -> list[dict]:
    """The tasks whose whole segment can be followed on the start's branch (:func:`sph4_env.reachability.trackable`,
    on the task as planned: a re-planned start counts), in order: the benchmark set of ``evaluate.py --trackable-only``."""
    spec, n_div = planning_settings(env_kwargs)
    planned = [pinned_task(t["q_initial"], t["q_goal"], spec=spec, n_div=n_div) for t in tasks]
    keep = trackable(np.array([p.q_initial for p in planned]).reshape(-1, 4),
                     np.array([p.start for p in planned]).reshape(-1, 3),
                     np.array([p.end for p in planned]).reshape(-1, 3), spec=spec)
    return [t for t, k in zip(tasks, keep) if k]


def kinematic_settings(env_kwargs: Mapping | None) -> dict:
    """The env settings with the analytic backend and without the MuJoCo-only keys: a task's line as such."""
    drop = ("mujoco_options", "plant_distribution")
    return {**{k: v for k, v in dict(env_kwargs or {}).items() if k not in drop}, "backend": "analytic"}


def near_singular_tasks(tasks: list[dict], env_kwargs: Mapping | None = None) -> list[dict]:
    """The tasks whose line brings the exact tracker (``paper_ik``, on the analytic backend: the line itself, not
    a plant's dynamics) inside the reward's singular margin (``RewardWeights.singular_margin``) at some step, in
    order: the near-singular split of ``evaluate.py --near-singular-only``, where the arm's redundancy matters.

    The env settings (arm, speeds, reward weights, episode length) are ``env_kwargs``'s, the backend analytic.
    """
    episodes = run_agents([EnvTracker("paper_ik")], tasks, env_kwargs=kinematic_settings(env_kwargs),
                          backend="analytic")["paper_ik"]["episodes"]
    return [t for t, e in zip(tasks, episodes) if e.inside_margin]
