"""Normalized scores, as D4RL and Minari report them: 0 = uniformly random actions on the same tasks, 100 = the
reference tracker on the same tasks.

    score = 100 · (R − R_random) / (R_reference − R_random)

where each R is a mean undiscounted return per episode over the same tasks (each task reset with the same seed)
under the same env settings (reward weights, backend, plant). The reference is the best of what the project knows
how to do without learning:

* analytic backend: :data:`ANALYTIC_REFERENCE`, ``paper_ik_optimal`` (the return's optimum within the step budget
  of ``paper_ik_safe``: :mod:`agents.trackers.optimal`);
* MuJoCo: the best mean return of :data:`MUJOCO_REFERENCES` on that plant (``paper_ik``, the kinematic loop, and
  ``paper_ik_servo``, the loop through the design's servo model): a fixed set, so that a score does not depend on
  which other agents an evaluation ran.

The random agent (:class:`RandomAgent`) samples the env's action space with its own generator, episode ``k`` of an
evaluation seeded with ``[0, k]``, so the zero of the scale is reproducible. A score above 100 beats the
reference; one below 0 is worse than random. Unlike D4RL's fixed per-dataset constants, the two returns are
measured on the evaluation's own tasks (they depend on the tasks, the weights and the plant): every report states
them beside the scores (``scores.json``, and the section of ``eval.md``), as the Atari and DMC practice publishes the
reference returns beside every score.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import IO

import gymnasium as gym
import numpy as np

__all__ = ["ANALYTIC_REFERENCE", "MUJOCO_REFERENCES", "RANDOM_AGENT", "SCORES_FILE", "RandomAgent",
           "add_normalized_scores", "normalized_score", "reference_agents", "score_references", "score_results",
           "scores_markdown", "write_scores"]

#: The name of the random agent (a baseline of :data:`agents.evaluation.defaults.BASELINES`).
RANDOM_AGENT = "random"
#: The file of a report folder that states the scale (:func:`write_scores`).
SCORES_FILE = "scores.json"
#: The score's 100 on the analytic backend.
ANALYTIC_REFERENCE = "paper_ik_optimal"
#: The candidates for the score's 100 on MuJoCo: the best of them on the plant.
MUJOCO_REFERENCES = ("paper_ik", "paper_ik_servo")


class RandomAgent:
    """Uniformly random actions: ``env.action_space``'s own ``sample`` law (uniform on the Box), drawn from this
    agent's generator, which episode ``k`` (the ``k``-th :meth:`reset`) seeds with ``[seed, k]``.

    Args:
        seed: The generator's seed (an evaluation passes its own).
        name: The agent's name in reports.
    """

    def __init__(self, seed: int = 0, *, name: str = RANDOM_AGENT):
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed = {seed!r} must be an integer >= 0")
        self.seed, self.name, self._episodes = int(seed), name, 0
        self._space: gym.spaces.Box | None = None

    def reset(self, env: gym.Env) -> None:
        """Start an episode: a fresh copy of ``env``'s action space seeded for this episode."""
        space = env.action_space
        rng = np.random.default_rng([self.seed, self._episodes])
        self._space = gym.spaces.Box(space.low, space.high, dtype=space.dtype, seed=rng)
        self._episodes += 1

    def act(self, obs, env: gym.Env) -> np.ndarray:
        """One uniformly random action of the env's action space (its shape and dtype)."""
        if self._space is None:
            raise RuntimeError("RandomAgent.act before reset(env)")
        return self._space.sample()


def normalized_score(mean_return: float, random_return: float, reference_return: float) -> float:
    """``100 (mean_return − random_return) / (reference_return − random_return)``.

    Raises:
        ValueError: a return that is not finite, or a reference no better than random (the scale has no unit).
    """
    values = {"mean_return": mean_return, "random_return": random_return, "reference_return": reference_return}
    for name, value in values.items():
        if not np.isfinite(value):
            raise ValueError(f"{name} = {value!r} must be finite")
    if reference_return <= random_return:
        raise ValueError(f"reference_return = {reference_return!r} must exceed random_return = {random_return!r}: "
                         "a reference no better than random actions gives the score no unit")
    return float(100.0 * (mean_return - random_return) / (reference_return - random_return))


def reference_agents(backend: str) -> tuple[str, ...]:
    """The trackers whose best mean return is the score's 100 on ``backend`` (``"analytic"`` or ``"mujoco"``)."""
    if backend == "analytic":
        return (ANALYTIC_REFERENCE,)
    if backend == "mujoco":
        return MUJOCO_REFERENCES
    raise ValueError(f"backend = {backend!r} must be 'analytic' or 'mujoco'")


def score_references(tasks: Sequence[Mapping], *, env_kwargs: Mapping | None = None, backend: str | None = None,
                     seed: int = 2024, results: Mapping[str, dict] | None = None,
                     progress: bool | IO[str] = False) -> dict:
    """The two ends of the scale on ``tasks`` (task ``i`` reset with ``seed + i``, as
    :func:`~agents.evaluation.episodes.run_agents` runs them).

    ``results``: episodes already run on the same tasks and seeds (``{name: {"metrics", "episodes"}}``); an agent
    found there is not run again (a report that ran ``paper_ik_optimal`` pays for it once).

    Returns:
        A dict: ``random_return``, ``reference_return`` (the best candidate's mean return), ``reference_agent``
        (its name), ``candidates`` (each candidate's mean return by name), ``backend``, ``n_tasks``, ``seed``.
    """
    from agents.evaluation.episodes import run_agents
    from agents.trackers import EnvTracker

    backend_name = backend or (env_kwargs or {}).get("backend") or "analytic"
    results = dict(results or {})
    names = (RANDOM_AGENT, *reference_agents(backend_name))
    todo = [RandomAgent() if n == RANDOM_AGENT else EnvTracker(n) for n in names if n not in results]
    if todo:
        results.update(run_agents(todo, tasks, env_kwargs=env_kwargs, backend=backend, seed=seed, progress=progress,
                                  label="score references"))
    candidates = {n: float(results[n]["metrics"]["mean_return"]) for n in names[1:]}
    best = max(candidates, key=candidates.get)
    return {"random_return": float(results[RANDOM_AGENT]["metrics"]["mean_return"]),
            "reference_return": candidates[best], "reference_agent": best, "candidates": candidates,
            "backend": backend_name, "n_tasks": len(tasks), "seed": int(seed)}


def add_normalized_scores(metrics: Mapping[str, dict], references: Mapping) -> dict[str, dict]:
    """``metrics`` (``{agent: {metric: value}}``) with ``"normalized_score"`` added to each agent's (a new dict)."""
    return {name: {**m, "normalized_score": normalized_score(m["mean_return"], references["random_return"],
                                                             references["reference_return"])}
            for name, m in metrics.items()}


def scores_markdown(references: Mapping) -> str:
    """The report's section that states the scale: its two ends and where they come from."""
    candidates = ", ".join(f"`{n}` {r:.2f}" for n, r in references["candidates"].items())
    return ("\n## Normalized score\n\n"
            "`normalized_score` = 100 · (return − random) / (reference − random), D4RL's and Minari's scale, on these "
            f"{references['n_tasks']} tasks and settings: 0 = uniformly random actions (`random`, mean return "
            f"{references['random_return']:.2f}), 100 = `{references['reference_agent']}` (mean return "
            f"{references['reference_return']:.2f}; the best of {candidates} on backend {references['backend']}). "
            "Definition: agents/evaluation/scores.py.\n")


def score_results(results: Mapping[str, dict], tasks: Sequence[Mapping], *, env_kwargs: Mapping | None = None,
                  backend: str | None = None, seed: int = 2024, progress: bool | IO[str] = False) -> dict:
    """Add ``"normalized_score"`` to each agent's metrics in ``results`` (``{name: {"metrics", "episodes"}}``, run on
    ``tasks`` with ``seed``; changed in place) and return the scale (:func:`score_references`)."""
    references = score_references(tasks, env_kwargs=env_kwargs, backend=backend, seed=seed, results=results,
                                  progress=progress)
    for name, metrics in add_normalized_scores({n: r["metrics"] for n, r in results.items()}, references).items():
        results[name]["metrics"] = metrics
    return references


def write_scores(references: Mapping, folder) -> None:
    """Append the scale's section to ``folder/eval.md`` and write it as ``folder/scores.json`` (atomically)."""
    import json
    from pathlib import Path

    from sph4_env.files import atomic_write_text

    folder = Path(folder)
    report = folder / "eval.md"
    atomic_write_text(report, report.read_text() + scores_markdown(references))
    atomic_write_text(folder / SCORES_FILE, json.dumps(dict(references), indent=1) + "\n")
