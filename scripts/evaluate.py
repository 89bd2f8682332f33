"""Evaluate trained PPO models and the baselines (geometric expert, CLIK) on a set of straight-path tasks.

    python scripts/evaluate.py --model runs/ppo-0/model.zip --agents geometric clik [--tasks tasks.json]
                               [--backend analytic] [--out DIR] [--seed 2024] [--json]

SECURITY: a model (``model.zip``) and its normalisation statistics (``vecnormalize.pkl``, read from the
model's folder) are loaded with pickle (stable-baselines3 and ``pickle.load``). Unpickling runs arbitrary
code: only load files you trust (your own runs).

Agents:
    ``--model PATH`` (repeatable): an SB3 PPO zip; ``vecnormalize.pkl`` beside it (if present) normalises its
    observations, ``config.yaml`` beside the first model (if present) gives the env settings for every agent
    (joint speeds, control period, reward weights, episode length), so all agents run under the same
    conditions; ``policy.fine_features_mm`` and ``policy.joint_features`` there add the inputs the policy was
    trained with (agents/sb3_adapter.py). Deterministic actions (the policy's mean). Named by the file's stem (``model``;
    the parent folder is prefixed when two stems collide).
    ``geometric``: the paper's generator, :class:`agents.geometric.PlanFollower` on the task's plan.
    ``clik``: :class:`agents.clik.ClikController` with the damped-least-squares law, ``act_normalized``.

Tasks: ``--tasks FILE`` is a JSON list of ``{"q_initial": [q1 deg, q2 mm, q3 deg, q4 mm], "q_goal": [...]}``.
Default: the paper's two printed cases ([100, 120, 110, 30] -> [10, 40, -15, 120] and
[300, 0, 80, 30] -> [47, 400, -75, 100]) followed by ``--n-tasks`` (50) tasks from
:func:`sph4_env.task.sample_tasks` with ``--seed``. Every episode is pinned with
``reset(options={"q_initial": ..., "q_goal": ...})`` and runs until success or ``max_episode_steps``.

Metrics per agent (the means are over episodes; "step" = one control period):

================== =================================================================================
success_rate       fraction of episodes that ended with the tip within the success tolerance of the goal
mean_deviation_mm  mean over episodes of the per-step mean distance of the tip from the segment (mm)
max_deviation_mm   mean over episodes of each episode's largest distance of the tip from the segment (mm)
final_error_mm     mean over episodes of the final distance of the tip from the goal (mm)
min_singular_distance  mean over episodes of each episode's smallest normalized singular distance
                   (:mod:`sph4_env.singular`; 0 = on a singular set)
limit_contacts     mean over episodes of the number of steps that end with a limited joint (q2, q3, q4)
                   on one of its limits
max_joint_step     the largest per-step joint change |q_j(k+1) - q_j(k)| over every joint, step and
                   episode, each joint in its paper unit (degrees for q1, q3; mm for q2, q4; q1 measured
                   the short way round). With the default speeds the env allows at most 4.5 deg / 10 mm.
max_joint_step_ratio  the same change over the joint's largest step (joint_speed * control_period), 0..1
episode_length     mean number of steps per episode
mean_return        mean over episodes of the undiscounted env reward
================== =================================================================================

Writes into ``--out`` (default: ``eval/`` in the first model's folder, else ``./eval``): ``eval.md`` (markdown
table), ``eval.csv`` (one row per agent), ``episodes.csv`` (one row per agent and episode), and PNG plots of
the paper's first case (``path_3d.png``: each agent's tip path against the segment; ``deviation.png`` and
``singular_distance.png`` over time). ``--json`` prints ``{"agents": {"<name>": {metric: value}}, ...}`` to
stdout. The result is deterministic for a given seed and task set.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import pickle
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import gymnasium as gym
import numpy as np

import sph4_env  # noqa: F401 - registers the env
from agents.clik import ClikConfig, ClikController
from agents.geometric import PlanFollower
from agents.sb3_adapter import PolicyFeatures
from sph4_env.arm import ArmSpec
from sph4_env.env import DEFAULT_CONTROL_PERIOD, DEFAULT_JOINT_SPEEDS, OBS_SIZE

# ----------------------------------------------------------------------------- defaults (paper units)
DEFAULT_SEED = 2024
DEFAULT_N_TASKS = 50
#: The paper's printed cases, [q1 deg, q2 mm, q3 deg, q4 mm].
PAPER_CASES: tuple[dict, ...] = (
    {"q_initial": [100.0, 120.0, 110.0, 30.0], "q_goal": [10.0, 40.0, -15.0, 120.0]},
    {"q_initial": [300.0, 0.0, 80.0, 30.0], "q_goal": [47.0, 400.0, -75.0, 100.0]},
)
BASELINES = ("geometric", "clik")
METRICS = ("success_rate", "mean_deviation_mm", "max_deviation_mm", "final_error_mm", "min_singular_distance",
           "limit_contacts", "max_joint_step", "max_joint_step_ratio", "episode_length", "mean_return")
#: A limited joint within this distance (rad or mm) of a limit is "on" it (the env stops it exactly there).
LIMIT_CONTACT_TOL = 1e-9
#: Env keys of a run's config.yaml ``env`` section that are not env constructor keywords.
_MAKE_KEYS = ("max_episode_steps",)

__all__ = ["BASELINES", "METRICS", "PAPER_CASES", "ClikAgent", "EpisodeRecord", "GeometricAgent", "ModelAgent",
           "default_tasks", "evaluate", "load_tasks", "main", "plot_case", "summarize", "write_report"]


# ============================================================================= tasks
def default_tasks(seed: int = DEFAULT_SEED, n_tasks: int = DEFAULT_N_TASKS, env_kwargs: dict | None = None) -> list[dict]:
    """The paper's two cases, then ``n_tasks`` tasks of :func:`sample_tasks` drawn with ``seed`` (paper units).

    ``env_kwargs["task_distribution"]`` gives the box; its ``trackable_only`` is ignored (see below).
    """
    from sph4_env.task import TaskDistribution, sample_tasks

    dist = (env_kwargs or {}).get("task_distribution") or {}
    dist = dist if isinstance(dist, TaskDistribution) else TaskDistribution(**dist)
    # The suite is every plannable task of the box, also the untrackable ones a run may train without:
    # a training choice must not change the benchmark it is scored on.
    dist = replace(dist, trackable_only=False)
    sampled = sample_tasks(np.random.default_rng(seed), n_tasks, distribution=dist) if n_tasks else []
    return [dict(c) for c in PAPER_CASES] + [t.to_paper() for t in sampled]


def load_tasks(path: str | os.PathLike) -> list[dict]:
    """Read a JSON task list ``[{"q_initial": [4 values], "q_goal": [4 values]}, ...]`` (paper units)."""
    with open(path) as f:
        data = json.load(f)
    if not isinstance(data, list) or not data:
        raise ValueError(f"{path}: expected a non-empty JSON list of tasks, got {type(data).__name__}")
    tasks = []
    for i, item in enumerate(data):
        if not isinstance(item, dict) or set(item) != {"q_initial", "q_goal"}:
            raise ValueError(f"{path}: task {i} must be an object with exactly 'q_initial' and 'q_goal', got {item!r}")
        for key in ("q_initial", "q_goal"):
            q = item[key]
            if not (isinstance(q, list) and len(q) == 4 and all(isinstance(v, (int, float)) for v in q)):
                raise ValueError(f"{path}: task {i} {key} must be 4 numbers [q1 deg, q2 mm, q3 deg, q4 mm], got {q!r}")
        tasks.append({"q_initial": [float(v) for v in item["q_initial"]], "q_goal": [float(v) for v in item["q_goal"]]})
    return tasks


# ============================================================================= agents
class GeometricAgent:
    """The paper's generator: :class:`PlanFollower` on the episode's plan (analytic backend).

    PlanFollower moves on to the next plan point only once the joints stand on the current one exactly,
    which a dynamic backend (MuJoCo's servos) never does; there the expert is
    :class:`agents.imitation.ExpertLabeler` (the next plan point ahead of the tip's progress).
    """

    name = "geometric"

    def reset(self, env: gym.Env) -> None:
        u = env.unwrapped
        if getattr(u, "backend", "analytic") == "analytic":
            self._follower = PlanFollower(u.task.plan, u.joint_speeds, u.control_period)
        else:
            from agents.imitation import ExpertLabeler

            self._follower = ExpertLabeler()
            self._follower.reset(env)

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return self._follower.act(env.unwrapped.joints)


class ClikAgent:
    """Closed-loop inverse kinematics, damped least squares (``ClikController(method="dls")``)."""

    name = "clik"

    def reset(self, env: gym.Env) -> None:
        u = env.unwrapped
        cfg = ClikConfig(method="dls", dt=u.control_period, max_joint_speed=tuple(float(v) for v in u.joint_speeds))
        self._controller = ClikController(cfg, u.arm)
        self._controller.reset(u.task.q_initial, u.task.q_goal)

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return self._controller.act_normalized(env.unwrapped.joints)


class ModelAgent:
    """An SB3 PPO model with the VecNormalize statistics saved beside it (deterministic actions).

    SECURITY: loads ``path`` and ``vecnormalize.pkl`` with pickle; only load files you trust.
    """

    def __init__(self, path: str | os.PathLike, name: str | None = None, device: str = "cpu"):
        from stable_baselines3 import PPO

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"model {path} does not exist")
        self.path = path
        self.name = name or path.stem
        self.model = PPO.load(path, device=device)
        stats = path.parent / "vecnormalize.pkl"
        self.obs_rms = None
        if stats.is_file():
            with open(stats, "rb") as f:  # a VecNormalize without its venv: normalize_obs works on arrays
                vecnorm = pickle.load(f)
            if getattr(vecnorm, "norm_obs", False):
                self.obs_rms, self._clip, self._eps = vecnorm.obs_rms, vecnorm.clip_obs, vecnorm.epsilon
        else:
            warnings.warn(f"{stats} not found: {path} is evaluated on raw observations", stacklevel=2)
        # The extra inputs (agents/sb3_adapter.py) the policy was trained with: its config says which.
        self.features = PolicyFeatures()
        n_obs = self.model.observation_space.shape[0]
        if n_obs != OBS_SIZE:
            run_cfg = _read_run_config(path) or {}
            policy, env = run_cfg.get("policy") or {}, run_cfg.get("env") or {}
            self.features = PolicyFeatures.from_env(
                float(policy.get("fine_features_mm") or 0.0), bool(policy.get("joint_features", False)),
                env.get("joint_speeds", DEFAULT_JOINT_SPEEDS), float(env.get("control_period", DEFAULT_CONTROL_PERIOD)),
                null_space=bool(policy.get("null_features", False)))
            if self.features.size(OBS_SIZE) != n_obs:
                raise ValueError(f"{path} takes {n_obs} observations; the env gives {OBS_SIZE} and "
                                 f"{path.parent / 'config.yaml'}'s policy.fine_features_mm / policy.joint_features / policy.null_features "
                                 f"add {self.features.size(OBS_SIZE) - OBS_SIZE}")

    def reset(self, env: gym.Env) -> None:
        pass

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.features.enabled:
            obs = self.features(obs)
        if self.obs_rms is None:
            return obs
        out = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self._eps)
        return np.clip(out, -self._clip, self._clip).astype(np.float32)

    def act(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        action, _ = self.model.predict(self.normalize(obs), deterministic=True)
        return action


# ============================================================================= episodes
@dataclass
class EpisodeRecord:
    """One episode of one agent (paper units in the summary fields; traces in mm, internal joints)."""

    agent: str
    task: int
    success: bool
    length: int
    mean_deviation_mm: float
    max_deviation_mm: float
    final_error_mm: float
    min_singular_distance: float
    limit_contacts: int
    max_joint_step: float
    max_joint_step_ratio: float
    episode_return: float
    tip: np.ndarray = field(repr=False)  # (T+1, 3) mm, reset included
    deviation: np.ndarray = field(repr=False)  # (T,) mm, after each step
    singular_distance: np.ndarray = field(repr=False)  # (T,)
    line: np.ndarray = field(repr=False)  # (2, 3) mm: the segment's start and end


def run_episode(env: gym.Env, agent, task: dict, index: int = 0, seed: int | None = None) -> EpisodeRecord:
    """Run ``agent`` on the pinned ``task`` until the env terminates or truncates."""
    obs, info = env.reset(seed=seed, options={"q_initial": task["q_initial"], "q_goal": task["q_goal"]})
    u = env.unwrapped
    agent.reset(env)
    arm: ArmSpec = u.arm
    limited = np.asarray(arm.limited_mask)
    lo, hi = arm.lower_array, arm.upper_array
    step_size = np.asarray(u.joint_speeds, dtype=np.float64) * u.control_period
    q_prev = u.joints
    tips, devs, sings = [np.asarray(info["ee_position_mm"], dtype=np.float64)], [], []
    contacts, max_step, max_ratio, ret = 0, 0.0, 0.0, 0.0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(agent.act(obs, env))
        q = u.joints
        dq = np.abs(q - q_prev)
        dq[0] = abs((q[0] - q_prev[0] + math.pi) % (2 * math.pi) - math.pi)  # q1 the short way round
        max_step = max(max_step, float(np.max(ArmSpec.to_paper_units(dq))))
        max_ratio = max(max_ratio, float(np.max(dq / step_size)))
        at_limit = limited & ((q - lo <= LIMIT_CONTACT_TOL) | (hi - q <= LIMIT_CONTACT_TOL))
        contacts += bool(at_limit.any())
        q_prev = q
        ret += float(reward)
        tips.append(np.asarray(info["ee_position_mm"], dtype=np.float64))
        devs.append(float(info["deviation_mm"]))
        sings.append(float(info["singular_distance"]))
    tip = np.array(tips)
    end = np.asarray(u.task.end, dtype=np.float64)
    return EpisodeRecord(
        agent=agent.name, task=index, success=bool(info["is_success"]), length=len(devs),
        mean_deviation_mm=float(np.mean(devs)), max_deviation_mm=float(np.max(devs)),
        final_error_mm=float(np.linalg.norm(tip[-1] - end)), min_singular_distance=float(np.min(sings)),
        limit_contacts=int(contacts), max_joint_step=max_step, max_joint_step_ratio=max_ratio, episode_return=ret,
        tip=tip, deviation=np.array(devs), singular_distance=np.array(sings),
        line=np.stack([np.asarray(u.task.start, dtype=np.float64), end]))


def summarize(records: Sequence[EpisodeRecord]) -> dict[str, float]:
    """The metrics of the module docstring from one agent's episodes."""
    def mean(key):
        return float(np.mean([getattr(r, key) for r in records]))

    return {
        "success_rate": mean("success"),
        "mean_deviation_mm": mean("mean_deviation_mm"),
        "max_deviation_mm": mean("max_deviation_mm"),
        "final_error_mm": mean("final_error_mm"),
        "min_singular_distance": mean("min_singular_distance"),
        "limit_contacts": mean("limit_contacts"),
        "max_joint_step": float(max(r.max_joint_step for r in records)),
        "max_joint_step_ratio": float(max(r.max_joint_step_ratio for r in records)),
        "episode_length": mean("length"),
        "mean_return": mean("episode_return"),
    }


def make_eval_env(env_kwargs: dict | None = None, backend: str | None = None) -> gym.Env:
    """A single ``Sph4StraightPath-v0`` from a run's ``env`` config section (``max_episode_steps`` included)."""
    kwargs = dict(env_kwargs or {})
    if backend is not None:
        kwargs["backend"] = backend
    make = {k: kwargs.pop(k) for k in _MAKE_KEYS if k in kwargs}
    kwargs = {k: v for k, v in kwargs.items() if v is not None}  # None = the env's default
    if "joint_speeds" in kwargs:
        kwargs["joint_speeds"] = tuple(kwargs["joint_speeds"])
    return gym.make("Sph4StraightPath-v0", max_episode_steps=make.get("max_episode_steps", 200), **kwargs)


def evaluate(agents: Sequence, tasks: Sequence[dict], *, env_kwargs: dict | None = None, backend: str | None = None,
             seed: int = DEFAULT_SEED) -> dict[str, dict]:
    """Run every agent on every task; returns ``{name: {"metrics": {...}, "episodes": [EpisodeRecord]}}``."""
    env = make_eval_env(env_kwargs, backend)
    results: dict[str, dict] = {}
    try:
        for agent in agents:
            episodes = [run_episode(env, agent, task, i, seed=seed + i) for i, task in enumerate(tasks)]
            results[agent.name] = {"metrics": summarize(episodes), "episodes": episodes}
    finally:
        env.close()
    return results


# ============================================================================= report
def _fmt(value: float) -> str:
    return f"{value:.3f}" if abs(value) < 1000 else f"{value:.1f}"


def write_report(results: dict[str, dict], out: str | os.PathLike, *, title: str = "Evaluation",
                 note: str = "") -> dict[str, Path]:
    """Write ``eval.md``, ``eval.csv`` and ``episodes.csv`` into ``out``; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"markdown": out / "eval.md", "csv": out / "eval.csv", "episodes": out / "episodes.csv"}
    lines = [f"# {title}", ""]
    if note:
        lines += [note, ""]
    lines += ["| agent | " + " | ".join(METRICS) + " |", "|---" * (len(METRICS) + 1) + "|"]
    for name, res in results.items():
        lines.append(f"| {name} | " + " | ".join(_fmt(res["metrics"][m]) for m in METRICS) + " |")
    units = ("Units: mm; singular distance normalized; max_joint_step in degrees (q1, q3) or mm (q2, q4); "
             "limit_contacts and episode_length in steps per episode. See scripts/evaluate.py for definitions.")
    lines += ["", units, ""]
    paths["markdown"].write_text("\n".join(lines))
    with open(paths["csv"], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["agent", *METRICS])
        for name, res in results.items():
            w.writerow([name, *(repr(res["metrics"][m]) for m in METRICS)])
    keys = [k for k in EpisodeRecord.__dataclass_fields__ if k not in ("tip", "deviation", "singular_distance", "line")]
    with open(paths["episodes"], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        for res in results.values():
            for r in res["episodes"]:
                w.writerow([getattr(r, k) for k in keys])
    return paths


def plot_case(records: dict[str, EpisodeRecord], out: str | os.PathLike, *, control_period: float,
              title: str = "") -> list[Path]:
    """PNGs of one task for several agents: 3-D tip paths with the segment, deviation and singular distance."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    line = next(iter(records.values())).line
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*line.T, "k--", lw=2, label="segment")
    for name, r in records.items():
        ax.plot(*r.tip.T, lw=1.5, label=f"{name} ({'ok' if r.success else 'fail'})")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_title(title or "tip path")
    ax.legend(loc="upper left", fontsize=8)
    written.append(out / "path_3d.png")
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)
    for key, ylabel, fname in (("deviation", "distance from the segment [mm]", "deviation.png"),
                               ("singular_distance", "normalized singular distance", "singular_distance.png")):
        fig, ax = plt.subplots(figsize=(7, 4))
        for name, r in records.items():
            values = getattr(r, key)
            ax.plot(np.arange(1, len(values) + 1) * control_period, values, label=name)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        written.append(out / fname)
        fig.savefig(written[-1], dpi=100)
        plt.close(fig)
    return written


def run_paper_case_plots(agents: Sequence, results: dict[str, dict], tasks: Sequence[dict], out: Path, *,
                         env_kwargs: dict | None, backend: str | None, seed: int) -> list[Path]:
    """Plots of the paper's first case (taken from ``results`` when it is in the task set, else run now)."""
    case = PAPER_CASES[0]
    index = next((i for i, t in enumerate(tasks) if t == case), None)
    if index is not None:
        records = {name: res["episodes"][index] for name, res in results.items()}
    else:
        env = make_eval_env(env_kwargs, backend)
        records = {agent.name: run_episode(env, agent, case, 0, seed=seed) for agent in agents}
        env.close()
    env_dt = make_eval_env(env_kwargs, backend).unwrapped.control_period
    return plot_case(records, out, control_period=env_dt,
                     title=f"paper case {case['q_initial']} -> {case['q_goal']}")


# ============================================================================= CLI
def _read_run_config(model_path: Path) -> dict | None:
    """The ``config.yaml`` beside a model (scripts/train.py writes it), if any."""
    cfg = Path(model_path).parent / "config.yaml"
    if not cfg.is_file():
        return None
    import yaml

    with open(cfg) as f:
        return yaml.safe_load(f) or {}


def _read_run_env(model_path: Path) -> dict | None:
    """The ``env`` section of the ``config.yaml`` beside a model, if any."""
    data = _read_run_config(model_path)
    return None if data is None else dict(data.get("env") or {})


def build_agents(models: Sequence[str | os.PathLike], baselines: Sequence[str], device: str = "cpu") -> list:
    """Model agents (named by file stem, parent folder prefixed on collisions) then the baselines."""
    paths = [Path(m) for m in models]
    stems = [p.stem for p in paths]
    agents = []
    for p, stem in zip(paths, stems):
        name = stem if stems.count(stem) == 1 else f"{p.parent.name}/{stem}"
        agents.append(ModelAgent(p, name=name, device=device))
    for b in baselines:
        if b not in BASELINES:
            raise ValueError(f"unknown agent {b!r}; baselines are {list(BASELINES)}")
        agents.append(GeometricAgent() if b == "geometric" else ClikAgent())
    names = [a.name for a in agents]
    if len(set(names)) != len(names):
        raise ValueError(f"agent names collide: {names}")
    return agents


def run(models: Sequence[str | os.PathLike] = (), baselines: Sequence[str] = BASELINES, *, tasks: Sequence[dict] | None = None,
        backend: str | None = None, out: str | os.PathLike | None = None, seed: int = DEFAULT_SEED,
        n_tasks: int = DEFAULT_N_TASKS, env_kwargs: dict | None = None, plots: bool = True, device: str = "cpu",
        title: str = "Evaluation") -> dict:
    """Evaluate, write the report and plots; returns ``{"agents": {name: metrics}, ...}`` (the ``--json`` object).

    ``env_kwargs`` defaults to the ``env`` section of the first model's ``config.yaml`` (if any).
    """
    agents = build_agents(models, baselines, device)
    if not agents:
        raise ValueError("nothing to evaluate: give --model and/or --agents")
    if env_kwargs is None and models:
        env_kwargs = _read_run_env(Path(models[0]))
        for m in models[1:]:
            other = _read_run_env(Path(m))
            if other is not None and other != env_kwargs:
                warnings.warn(f"{m} was trained with other env settings than {models[0]}; evaluating all agents "
                              f"with those of {models[0]}", stacklevel=2)
    env_kwargs = dict(env_kwargs or {})
    if tasks is None:
        tasks = default_tasks(seed, n_tasks, env_kwargs)
    if out is None:
        out = Path(models[0]).parent / "eval" if models else Path("eval")
    out = Path(out)
    results = evaluate(agents, tasks, env_kwargs=env_kwargs, backend=backend, seed=seed)
    backend_name = backend or env_kwargs.get("backend") or "analytic"
    note = (f"{len(tasks)} tasks, backend {backend_name}, seed {seed}; "
            f"agents: {', '.join(results)}.")
    files = write_report(results, out, title=title, note=note)
    if plots:
        run_paper_case_plots(agents, results, tasks, out, env_kwargs=env_kwargs, backend=backend, seed=seed)
    return {"agents": {name: res["metrics"] for name, res in results.items()}, "n_tasks": len(tasks),
            "backend": backend_name, "seed": seed, "report": str(files["markdown"])}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description="Evaluate PPO models and baselines on straight-path tasks (metrics: see the module docstring). "
                    "SECURITY: --model zips and the vecnormalize.pkl beside them are unpickled, which runs arbitrary "
                    "code: only load paths you trust.")
    p.add_argument("--model", action="append", default=[], metavar="PATH",
                   help="SB3 PPO zip (repeatable); loads vecnormalize.pkl from its folder. UNPICKLES: trusted files only")
    p.add_argument("--agents", nargs="*", default=None, choices=BASELINES,
                   help="baselines to run (default: geometric clik; pass --agents with no names for none)")
    p.add_argument("--tasks", type=Path, help='JSON list of {"q_initial": [deg, mm, deg, mm], "q_goal": [...]}')
    p.add_argument("--n-tasks", type=int, default=DEFAULT_N_TASKS, help="sampled tasks of the default suite")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="seed of the default suite and the env")
    p.add_argument("--backend", choices=("analytic", "mujoco"), default=None,
                   help="env backend (default: the first model's config, else analytic)")
    p.add_argument("--out", type=Path, help="output folder (default: eval/ beside the first model, else ./eval)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON to stdout")
    return p


def main(argv: Sequence[str] | None = None) -> dict:
    args = build_parser().parse_args(argv)
    baselines = list(BASELINES) if args.agents is None else args.agents
    tasks = load_tasks(args.tasks) if args.tasks else None
    result = run(args.model, baselines, tasks=tasks, backend=args.backend, out=args.out, seed=args.seed,
                 n_tasks=args.n_tasks, plots=not args.no_plots, device=args.device)
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(Path(result["report"]).read_text())
    return result


if __name__ == "__main__":
    main()
