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

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO

import gymnasium as gym
import numpy as np

__all__ = ["ANALYTIC_REFERENCE", "CACHE_VARIABLE", "MUJOCO_REFERENCES", "RANDOM_AGENT", "SCORES_FILE", "RandomAgent",
           "add_normalized_scores", "normalized_score", "reference_agents", "score_references", "score_results",
           "scores_cache", "scores_markdown", "write_scores"]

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
    found there is not run again (a report that ran ``paper_ik_optimal`` pays for it once). A reference run that an
    earlier evaluation made on the same tasks, settings and code is read back from the cache
    (:func:`scores_cache`) instead of run again.

    Returns:
        A dict: ``random_return``, ``reference_return`` (the best candidate's mean return), ``reference_agent``
        (its name), ``candidates`` (each candidate's mean return by name), ``backend``, ``n_tasks``, ``seed``.
    """
    from agents.evaluation.episodes import run_agents
    from agents.trackers import EnvTracker

    backend_name = backend or (env_kwargs or {}).get("backend") or "analytic"
    names = (RANDOM_AGENT, *reference_agents(backend_name))
    means = {n: float(results[n]["metrics"]["mean_return"]) for n in names if results and n in results}
    cache = scores_cache()
    # the references act in joints whatever the evaluated model's mode (agent_env_kwargs): one key for both modes
    acting = {**(env_kwargs or {}), "action_mode": "joints"}
    keys = {n: _run_key(n, tasks, acting, backend_name, seed) for n in names}
    for n in names:
        if n not in means and cache is not None and (hit := _read_mean(cache / f"{keys[n]}.json")) is not None:
            means[n] = hit
    todo = [RandomAgent() if n == RANDOM_AGENT else EnvTracker(n) for n in names if n not in means]
    if todo:
        ran = run_agents(todo, tasks, env_kwargs=env_kwargs, backend=backend, seed=seed, progress=progress,
                         label="score references")
        for n, res in ran.items():
            means[n] = float(res["metrics"]["mean_return"])
            if cache is not None:
                _write_mean(cache / f"{keys[n]}.json", means[n], [r.episode_return for r in res["episodes"]])
    candidates = {n: means[n] for n in names[1:]}
    best = max(candidates, key=candidates.get)
    return {"random_return": means[RANDOM_AGENT], "reference_return": candidates[best], "reference_agent": best,
            "candidates": candidates, "backend": backend_name, "n_tasks": len(tasks), "seed": int(seed)}


#: The environment variable naming the reference runs' cache folder; ``off`` turns the cache off.
CACHE_VARIABLE = "SPH4_SCORES_CACHE"
_FINGERPRINT: str | None = None


def scores_cache() -> Path | None:
    """The folder where reference runs are kept (``$SPH4_SCORES_CACHE``, else ``$XDG_CACHE_HOME/sph4-env/scores``
    or ``~/.cache/sph4-env/scores``), or None where ``$SPH4_SCORES_CACHE`` is ``off``.

    Why a cache of our own: a reference run (``paper_ik_optimal`` plans ~1.4 s a task) is the same for every model
    evaluated on the same tasks, and the next evaluation of a suite (another model, a sweep's next trial) should not
    pay for it again. An entry is keyed by everything its returns depend on: the agent, the tasks in order, the env
    settings, the backend, the seed, and a fingerprint of the code (every source file of ``sph4_env`` and
    ``agents.trackers``, this module and the episode runner, and the versions of NumPy, MuJoCo and Gymnasium), so a
    change to the code or the stack is a miss, never a stale score.
    """
    value = os.environ.get(CACHE_VARIABLE)
    if value == "off":
        return None
    if value:
        return Path(value)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "sph4-env" / "scores"


def _code_fingerprint() -> str:
    global _FINGERPRINT
    if _FINGERPRINT is None:
        import gymnasium
        import mujoco

        import agents.trackers
        import sph4_env

        digest = hashlib.sha256(f"{np.__version__} {mujoco.__version__} {gymnasium.__version__}".encode())
        files = [*sorted(Path(sph4_env.__file__).parent.rglob("*.py")),
                 *sorted(Path(agents.trackers.__file__).parent.rglob("*.py")),
                 Path(__file__), Path(__file__).with_name("episodes.py")]
        for path in files:
            digest.update(path.read_bytes())
        _FINGERPRINT = digest.hexdigest()
    return _FINGERPRINT


def _run_key(agent: str, tasks: Sequence[Mapping], env_kwargs: Mapping | None, backend: str, seed: int) -> str:
    what = {"agent": agent, "tasks": [[list(t["q_initial"]), list(t["q_goal"])] for t in tasks],
            "env": dict(env_kwargs or {}), "backend": backend, "seed": int(seed), "code": _code_fingerprint()}
    return hashlib.sha256(json.dumps(what, sort_keys=True, default=repr).encode()).hexdigest()[:32]


def _read_mean(path: Path) -> float | None:
    try:
        return float(json.loads(path.read_text())["mean_return"])
    except (OSError, ValueError, KeyError, TypeError):  # absent, or cut short by a kill: run it again
        return None


def _write_mean(path: Path, mean: float, returns: list[float]) -> None:
    from sph4_env.files import atomic_write_text

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps({"mean_return": mean, "returns": returns}))
    except OSError:  # a cache that cannot be written only costs the next evaluation the run
        pass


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
    from sph4_env.files import atomic_write_text

    folder = Path(folder)
    report = folder / "eval.md"
    atomic_write_text(report, report.read_text() + scores_markdown(references))
    atomic_write_text(folder / SCORES_FILE, json.dumps(dict(references), indent=1) + "\n")
