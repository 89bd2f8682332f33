"""Episodes and their metrics: run an agent on pinned tasks, record each episode, summarise per agent.

Metrics per agent (the means are over episodes; "step" = one control period):

==============================  =================================================================================
success_rate                    fraction of episodes that ended with the tip within the success tolerance of the goal
mean_deviation_mm               mean over episodes of the per-step mean distance of the tip from the segment (mm)
max_deviation_mm                mean over episodes of each episode's largest distance of the tip from the segment (mm)
final_error_mm                  mean over episodes of the final distance of the tip from the goal (mm)
min_singular_distance           mean over episodes of each episode's smallest normalized singular distance
                                (:mod:`sph4_env.singular`; 0 = on a singular set)
median_min_singular_distance    the median over episodes of the same (the singular margin's headline figure)
episodes_inside_margin          fraction of episodes whose smallest distance is inside the reward's margin
                                (``RewardWeights.singular_margin``, 0.05 by default): those the singular penalty charges
inside_margin_fraction          mean over episodes of the fraction of their steps that end inside the margin
singular_penalty                mean over episodes of the singular penalty paid, ``-Σ reward_terms["singular"]``
                                (in return units: what keeping away from the singular sets would have earned)
limit_contacts                  mean over episodes of the number of steps that end with a limited joint (q2, q3, q4)
                                on one of its limits
max_joint_step                  the largest per-step joint change ``|q_j(k+1) - q_j(k)|`` over every joint, step and
                                episode, each joint in its paper unit (degrees for q1, q3; mm for q2, q4; q1 measured
                                the short way round). With the default speeds the env allows at most 4.5 deg / 10 mm.
max_joint_step_ratio            the same change over the joint's largest step (joint_speed * control_period), 0..1
episode_length                  mean number of steps per episode
mean_return                     mean over episodes of the undiscounted env reward
==============================  =================================================================================
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import IO

import gymnasium as gym
import numpy as np

from agents.support.progress import Progress
from sph4_env import ENV_ID
from sph4_env.arm import ArmSpec
from sph4_env.reward import REWARD_TERMS

__all__ = ["LIMIT_CONTACT_TOL", "METRICS", "EpisodeRecord", "action_mode_of", "agent_env_kwargs", "make_eval_env",
           "run_agents", "run_episode", "summarize"]

METRICS = ("success_rate", "mean_deviation_mm", "max_deviation_mm", "final_error_mm", "min_singular_distance",
           "median_min_singular_distance", "episodes_inside_margin", "inside_margin_fraction", "singular_penalty",
           "limit_contacts", "max_joint_step", "max_joint_step_ratio", "episode_length", "mean_return")
#: A limited joint within this distance (rad or mm) of a limit is "on" it (the env stops it exactly there).
LIMIT_CONTACT_TOL = 1e-9
#: Keys of a run config's ``env`` section that are not env constructor keywords.
_MAKE_KEYS = ("max_episode_steps",)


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
    inside_margin_fraction: float
    singular_penalty: float
    inside_margin: bool
    limit_contacts: int
    max_joint_step: float
    max_joint_step_ratio: float
    episode_return: float
    return_terms: dict = field(repr=False)  # {term: its sum over the episode} (sph4_env.reward.REWARD_TERMS)
    tip: np.ndarray = field(repr=False)  # (T+1, 3) mm, reset included
    deviation: np.ndarray = field(repr=False)  # (T,) mm, after each step
    singular_distance: np.ndarray = field(repr=False)  # (T,)
    line: np.ndarray = field(repr=False)  # (2, 3) mm: the segment's start and end
    #: Whether a tracker that can hand over (``paper_ik_learned``) ended the episode on its fallback; None for an
    #: agent that cannot.
    handed_over: bool | None = None

    #: The fields that are not columns of ``episodes.csv``: the per-step traces and the per-term sums.
    TRACES = ("tip", "deviation", "singular_distance", "line", "return_terms")


def make_eval_env(env_kwargs: Mapping | None = None, backend: str | None = None) -> gym.Env:
    """A single ``Sph4StraightPath-v0`` from a run's ``env`` config section (``max_episode_steps`` included;
    a ``None`` value takes the env's default)."""
    kwargs = dict(env_kwargs or {})
    if backend is not None:
        kwargs["backend"] = backend
    make = {k: kwargs.pop(k) for k in _MAKE_KEYS if k in kwargs}
    kwargs = {k: v for k, v in kwargs.items() if v is not None}
    if "joint_speeds" in kwargs:
        kwargs["joint_speeds"] = tuple(kwargs["joint_speeds"])
    return gym.make(ENV_ID, max_episode_steps=make.get("max_episode_steps", 200), **kwargs)


def run_episode(env: gym.Env, agent, task: Mapping, index: int = 0, seed: int | None = None) -> EpisodeRecord:
    """Run ``agent`` on the pinned ``task`` (paper units) until the env terminates or truncates."""
    obs, info = env.reset(seed=seed, options={"q_initial": task["q_initial"], "q_goal": task["q_goal"]})
    u = env.unwrapped
    agent.reset(env)
    arm: ArmSpec = u.arm
    limited = np.asarray(arm.limited_mask)
    lo, hi = arm.lower_array, arm.upper_array
    step_size = np.asarray(u.params.step_size)
    q_prev = u.joints
    tips, devs, sings = [np.asarray(info["ee_position_mm"], dtype=np.float64)], [], []
    contacts, max_step, max_ratio, ret = 0, 0.0, 0.0, 0.0
    terms = dict.fromkeys(REWARD_TERMS, 0.0)
    margin = u.params.reward_weights.singular_margin
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(agent.act(obs, env))
        q = u.joints
        dq = np.abs(arm.joint_difference(q, q_prev))  # q1 the short way round
        max_step = max(max_step, float(np.max(ArmSpec.to_paper_units(dq))))
        max_ratio = max(max_ratio, float(np.max(dq / step_size)))
        at_limit = limited & ((q - lo <= LIMIT_CONTACT_TOL) | (hi - q <= LIMIT_CONTACT_TOL))
        contacts += bool(at_limit.any())
        q_prev = q
        ret += float(reward)
        for term in terms:
            terms[term] += float(info["reward_terms"][term])
        tips.append(np.asarray(info["ee_position_mm"], dtype=np.float64))
        devs.append(float(info["deviation_mm"]))
        sings.append(float(info["singular_distance"]))
    tip = np.array(tips)
    end = np.asarray(u.task.end, dtype=np.float64)
    return EpisodeRecord(
        agent=agent.name, task=index, success=bool(info["is_success"]), length=len(devs),
        mean_deviation_mm=float(np.mean(devs)), max_deviation_mm=float(np.max(devs)),
        final_error_mm=float(np.linalg.norm(tip[-1] - end)), min_singular_distance=float(np.min(sings)),
        inside_margin_fraction=float(np.mean(np.array(sings) < margin)), singular_penalty=abs(terms["singular"]),  # the term is <= 0
        inside_margin=bool(np.min(sings) < margin),
        limit_contacts=int(contacts), max_joint_step=max_step, max_joint_step_ratio=max_ratio, episode_return=ret,
        return_terms=terms,
        tip=tip, deviation=np.array(devs), singular_distance=np.array(sings),
        line=np.stack([np.asarray(u.task.start, dtype=np.float64), end]),
        handed_over=getattr(agent, "handed_over_now", lambda: None)())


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
        "median_min_singular_distance": float(np.median([r.min_singular_distance for r in records])),
        "episodes_inside_margin": mean("inside_margin"),
        "inside_margin_fraction": mean("inside_margin_fraction"),
        "singular_penalty": mean("singular_penalty"),
        "limit_contacts": mean("limit_contacts"),
        "max_joint_step": float(max(r.max_joint_step for r in records)),
        "max_joint_step_ratio": float(max(r.max_joint_step_ratio for r in records)),
        "episode_length": mean("length"),
        "mean_return": mean("episode_return"),
        **_handover_rate(records),
    }


def _handover_rate(records: Sequence[EpisodeRecord]) -> dict[str, float]:
    """``{"handover_rate": share of the episodes ended on the fallback}`` for an agent that can hand over, else {}."""
    flags = [r.handed_over for r in records if r.handed_over is not None]
    return {"handover_rate": float(np.mean(flags))} if flags else {}


def run_agents(agents: Sequence, tasks: Sequence[Mapping], *, env_kwargs: Mapping | None = None,
               backend: str | None = None, seed: int = 2024, progress: bool | IO[str] = False,
               label: str = "evaluation") -> dict[str, dict]:
    """Run every agent on every task (task ``i`` reset with seed ``seed + i``).

    ``progress``: show the episodes run (:class:`~agents.support.progress.Progress`, titled ``label``) on stdout
    (``True``) or a stream.
    Returns ``{name: {"metrics": {...}, "episodes": [EpisodeRecord]}}``.
    """
    envs: dict[str, gym.Env] = {}  # one env per action mode (agent_env_kwargs)
    results: dict[str, dict] = {}
    stream = None if isinstance(progress, bool) else progress
    shown = Progress(label, len(agents) * len(tasks), "episodes", enabled=bool(progress), stream=stream)
    try:
        for agent in agents:
            mode = action_mode_of(agent)
            if mode not in envs:
                envs[mode] = make_eval_env(agent_env_kwargs(env_kwargs, agent), backend)
            episodes = []
            for i, task in enumerate(tasks):
                episodes.append(run_episode(envs[mode], agent, task, i, seed=seed + i))
                shown.update(1)
            results[agent.name] = {"metrics": summarize(episodes), "episodes": episodes}
    finally:
        shown.close()
        for env in envs.values():
            env.close()
    return results


def action_mode_of(agent) -> str:
    """The env's ``action_mode`` an agent acts in: a model's own (its config's ``env.action_mode``,
    :attr:`~agents.evaluation.agents.ModelAgent.action_mode`), ``"joints"`` for a tracker (joint-velocity actions)."""
    return getattr(agent, "action_mode", "joints")


def agent_env_kwargs(env_kwargs: Mapping | None, agent) -> dict:
    """``env_kwargs`` with the action mode ``agent`` acts in (:func:`action_mode_of`): every other setting (reward
    weights, tasks, backend) is shared, so a task-space model and the trackers beside it are scored alike."""
    return {**(env_kwargs or {}), "action_mode": action_mode_of(agent)}
