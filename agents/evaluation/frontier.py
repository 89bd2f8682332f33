"""The speed–accuracy frontier of the classical trackers, and where each model sits against it.

CLIK (damped least squares) trades speed for accuracy through its cruise speed: :func:`frontier_agents` runs
it with both references (``clock``: the trapezoidal profile in time; ``projection``: the desired point is the
tip's projection, the speed follows from the distance left) at every speed of :data:`FRONTIER_SPEEDS`, and the
paper's IK closed loop (``paper_ik``, which has no speed setting: as fast as the joint speeds allow) with its
singularity-aware form (``paper_ik_safe``). Every
point is one tracker's suite metrics: success, mean deviation, mean of the episodes' largest deviation,
episode length. A model is *dominated* on an accuracy metric by a classical point that succeeds at least as
often, finishes episodes at least as fast and deviates at most as much, better in one of them
(:func:`dominators`). :func:`plot_frontier` draws episode time against mean and against largest deviation.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from agents.evaluation.report import save_png
from agents.trackers import EnvTracker

__all__ = ["CLIK_REFERENCES", "FRONTIER_METRICS", "FRONTIER_SPEEDS", "dominance_labels", "dominators", "frontier_agents",
           "frontier_markdown", "frontier_points", "plot_frontier"]

#: Cruise speeds of CLIK on the frontier, mm/s.
FRONTIER_SPEEDS = (50.0, 100.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0)
#: CLIK's two references (see :class:`agents.trackers.clik.ClikConfig`).
CLIK_REFERENCES = ("clock", "projection")
#: The metrics of a frontier point (besides ``agent`` and ``cartesian_speed``).
FRONTIER_METRICS = ("success_rate", "mean_deviation_mm", "max_deviation_mm", "episode_length")


def frontier_agents(speeds: Sequence[float] = FRONTIER_SPEEDS, *, backend: str = "analytic") -> list:
    """CLIK at every cruise speed (mm/s) with both references (named ``clik-<reference>-<speed>``), and the paper's
    IK closed loop and its singularity-aware form (``paper_ik_safe``: the same exactness and pace, another margin);
    on MuJoCo also its servo-steered, gravity-compensated form (``paper_ik_servo``, the one model-based point: on
    the analytic backend it would repeat ``paper_ik``)."""
    agents = [EnvTracker("clik", name=f"clik-{reference}-{speed:g}", reference=reference, cartesian_speed=float(speed))
              for reference in CLIK_REFERENCES for speed in speeds]
    loops = ["paper_ik", "paper_ik_safe"] + (["paper_ik_servo"] if backend == "mujoco" else [])
    return [*agents, *(EnvTracker(name) for name in loops)]


def frontier_points(metrics: Mapping[str, Mapping[str, float]], agents: Sequence) -> list[dict]:
    """The ``"frontier"`` rows of the report: ``{"agent", "cartesian_speed", *FRONTIER_METRICS}`` per agent.

    ``metrics``: ``{name: {metric: value}}`` of the agents (:func:`agents.evaluation.episodes.summarize`);
    ``agents``: the agent objects, in order (a CLIK agent's family is ``clik-<reference>`` and its speed its
    cruise speed; other agents have ``cartesian_speed`` None).
    """
    rows = []
    for agent in agents:
        config = agent.options if isinstance(agent, EnvTracker) and agent.tracker_name == "clik" else {}
        family = f"clik-{config['reference']}" if "reference" in config else agent.name
        rows.append({"agent": family, "cartesian_speed": config.get("cartesian_speed"),
                     **{m: float(metrics[agent.name][m]) for m in FRONTIER_METRICS}})
    return rows


def dominators(point: Mapping, classical: Sequence[Mapping], metric: str) -> list[Mapping]:
    """The classical points that dominate ``point`` on ``metric`` (``"mean_deviation_mm"`` or
    ``"max_deviation_mm"``): success at least as high, episodes at least as short, ``metric`` at most as large,
    and strictly better in one of the three."""
    out = []
    for c in classical:
        no_worse = (c["success_rate"] >= point["success_rate"] and c["episode_length"] <= point["episode_length"]
                    and c[metric] <= point[metric])
        better = (c["success_rate"] > point["success_rate"] or c["episode_length"] < point["episode_length"]
                  or c[metric] < point[metric])
        if no_worse and better:
            out.append(c)
    return out


def _label(point: Mapping) -> str:
    speed = point["cartesian_speed"]
    return point["agent"] if speed is None else f"{point['agent']} {speed:g} mm/s"


def dominance_labels(points: Sequence[Mapping], models: Sequence[str]) -> dict[str, dict[str, list[str]]]:
    """``{model: {"mean_deviation_mm": [labels], "max_deviation_mm": [labels]}}``: the classical points (every
    point not a model's) that dominate each model, e.g. ``"clik-projection 100 mm/s"`` or ``"paper_ik"``."""
    classical = [p for p in points if p["agent"] not in models]
    return {p["agent"]: {metric: [_label(c) for c in dominators(p, classical, metric)]
                         for metric in ("mean_deviation_mm", "max_deviation_mm")}
            for p in points if p["agent"] in models}


def frontier_markdown(points: Sequence[Mapping], models: Sequence[str], *, control_period: float) -> str:
    """The frontier table and, per model, the classical settings that dominate it (a markdown section)."""
    lines = ["## Speed–accuracy frontier", "",
             "| agent | cruise speed mm/s | success | mean deviation mm | mean largest deviation mm | steps | time s |",
             "|---|---|---|---|---|---|---|"]
    for p in points:
        speed = "—" if p["cartesian_speed"] is None else f"{p['cartesian_speed']:g}"
        lines.append(f"| {p['agent']} | {speed} | {p['success_rate']:.3f} | {p['mean_deviation_mm']:.3f} | "
                     f"{p['max_deviation_mm']:.3f} | {p['episode_length']:.1f} | "
                     f"{p['episode_length'] * control_period:.2f} |")
    lines.append("")
    for model, beaten in dominance_labels(points, models).items():
        for metric, what in (("mean_deviation_mm", "mean deviation"), ("max_deviation_mm", "largest deviation")):
            lines.append(f"- {model}, on time and {what}: dominated by {', '.join(beaten[metric]) or 'none'}.")
    return "\n".join(lines) + "\n"


def plot_frontier(points: Sequence[Mapping], out: str | os.PathLike, *, control_period: float, models: Sequence[str],
                  title: str = "", dpi: int = 110) -> list[Path]:
    """``frontier_mean.png`` and ``frontier_largest.png`` in ``out``: episode time (s) against the mean and the
    largest deviation (mm, log scale), CLIK's references as lines through their speeds, the closed loop and
    the models as markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    written = []
    for metric, ylabel, name in (("mean_deviation_mm", "mean deviation from the segment [mm]", "frontier_mean.png"),
                                 ("max_deviation_mm", "mean of the episodes' largest deviation [mm]",
                                  "frontier_largest.png")):
        fig, ax = plt.subplots(figsize=(7.5, 5))
        for family in dict.fromkeys(p["agent"] for p in points):
            group = [p for p in points if p["agent"] == family]
            x = [p["episode_length"] * control_period for p in group]
            y = [max(p[metric], 1e-6) for p in group]  # log axis: an exact tracker's 0 drawn at 1e-6 mm
            if group[0]["cartesian_speed"] is not None:
                ax.plot(x, y, "o-", lw=1.4, ms=4, label=family)
                for p, xi, yi in zip(group, x, y):
                    ax.annotate(f"{p['cartesian_speed']:g}", (xi, yi), fontsize=7, xytext=(3, 3),
                                textcoords="offset points")
            else:
                ax.plot(x, y, "*" if family in models else "D", ms=12 if family in models else 8, ls="none",
                        label=family)
        ax.set_yscale("log")
        ax.set_xlabel("mean episode time [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(title or "speed–accuracy frontier (CLIK labels: cruise speed, mm/s)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        fig.tight_layout()
        written.append(save_png(fig, out / name, dpi))
    return written
