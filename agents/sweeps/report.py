"""A sweep's report: per configuration and metric the per-seed values, their IQM and its 95 % bootstrap interval,
and each configuration's probability of improvement over the first on success rate (:mod:`agents.sweeps.stats`).

:func:`summarize` turns finished trials into the ``report.json`` object; :func:`write_report` writes
``report.json``, ``report.md`` and ``report.png`` (one panel per metric: IQM and interval per configuration, the
seeds as grey dots) into the sweep folder, each atomically.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.sweeps.spec import configuration_label
from agents.sweeps.stats import CONFIDENCE, iqm, iqm_ci, probability_of_improvement
from sph4_env.files import atomic_write_text

__all__ = ["LOWER_IS_BETTER", "REPORT_METRICS", "TrialResult", "summarize", "write_report"]

#: The metrics of the report: the final evaluation's (the model's row) and the trial's wall time.
REPORT_METRICS = ("success_rate", "mean_deviation_mm", "max_deviation_mm", "final_error_mm", "episode_length",
                  "mean_return", "min_singular_distance", "median_min_singular_distance", "episodes_inside_margin",
                  "inside_margin_fraction", "singular_penalty", "normalized_score", "wall_seconds")
#: Metrics where less is better (the others: more).
LOWER_IS_BETTER = frozenset({"mean_deviation_mm", "max_deviation_mm", "final_error_mm", "episode_length",
                             "episodes_inside_margin", "inside_margin_fraction", "singular_penalty", "wall_seconds"})


@dataclass(frozen=True)
class TrialResult:
    """One finished trial: its configuration (``{config key: value}``), seed and final metrics (:data:`REPORT_METRICS`)."""

    configuration: dict[str, Any]
    seed: int
    metrics: dict[str, float] = field(default_factory=dict)


def summarize(trials: Sequence[TrialResult], *, trials_completed_now: int, statistics: str = "scipy.stats.bootstrap",
              reps: int = 2000, seed: int = 0) -> dict:
    """The ``report.json`` object: ``{"configs": [{"overrides", "label", "seeds", "metrics": {name: {"values",
    "iqm", "ci_low", "ci_high"}}, "probability_of_improvement"?}], "trials_completed_now", "confidence",
    "statistics"}``.

    Configurations keep the order of their first trial; a metric some trial lacks is left out of its
    configuration. ``probability_of_improvement`` (configurations after the first): ``{"metric": "success_rate",
    "over": label of the first, "value", "ci_low", "ci_high"}``; and every metric of those configurations has
    ``"improvement_over_first": {"value", "ci_low", "ci_high"}``, the same on that metric (lower is better for
    :data:`LOWER_IS_BETTER`).
    """
    groups: dict[str, list[TrialResult]] = {}
    for trial in trials:
        groups.setdefault(json.dumps(trial.configuration, sort_keys=True, default=str), []).append(trial)
    configs = []
    for members in groups.values():
        members = sorted(members, key=lambda t: t.seed)
        entry: dict[str, Any] = {"overrides": dict(members[0].configuration),
                                 "label": configuration_label(members[0].configuration),
                                 "seeds": [t.seed for t in members], "metrics": {}}
        for name in REPORT_METRICS:
            if all(name in t.metrics for t in members):
                values = [float(t.metrics[name]) for t in members]
                low, high = iqm_ci(values, reps=reps, seed=seed)
                entry["metrics"][name] = {"values": values, "iqm": iqm(values), "ci_low": low, "ci_high": high}
        configs.append(entry)
    first = configs[0] if configs else None
    for entry in configs[1:]:
        for name, m in entry["metrics"].items():
            if name in first["metrics"]:
                p, low, high = probability_of_improvement(m["values"], first["metrics"][name]["values"],
                                                          higher_is_better=name not in LOWER_IS_BETTER, reps=reps,
                                                          seed=seed)
                m["improvement_over_first"] = {"value": p, "ci_low": low, "ci_high": high}
        if "improvement_over_first" in entry["metrics"].get("success_rate", {}):
            entry["probability_of_improvement"] = {"metric": "success_rate", "over": first["label"],
                                                   **entry["metrics"]["success_rate"]["improvement_over_first"]}
    return {"configs": configs, "trials_completed_now": int(trials_completed_now), "confidence": CONFIDENCE,
            "statistics": statistics}


def _markdown(report: Mapping, title: str) -> str:
    lines = [f"# {title}", "",
             (f"IQM (interquartile mean) over seeds with its {report['confidence']:.0%} bootstrap interval "
              f"({report['statistics']}); trials completed in this call: {report['trials_completed_now']}."), ""]
    for call in report.get("sweep", {}).get("calls", []):  # (run_sweep adds the sweep's history)
        at_once = call["max_concurrent"] or "as many as the CPUs hold"
        lines.append(f"- call at {call['started']}: {call['trials_completed']} trial(s) finished in "
                     f"{call['wall_seconds']:.0f} s of Tune experiments, {at_once} at once, {call['cpus_per_trial']:g} "
                     f"CPU(s) per trial, Ray {call['address']}" + (", interrupted" if call["interrupted"] else ""))
    if report.get("sweep", {}).get("calls"):
        lines.append("")
    for entry in report["configs"]:
        later = entry is not report["configs"][0]
        head = "| metric | per seed | IQM | 95 % CI |" + (" P(better than the first) [95 % CI] |" if later else "")
        lines += [f"## {entry['label']}", "", f"seeds: {', '.join(map(str, entry['seeds']))}", "", head,
                  "|---|---|---|---|" + ("---|" if later else "")]
        for name, m in entry["metrics"].items():
            values = ", ".join(f"{v:.4g}" for v in m["values"])
            row = f"| {name} | {values} | {m['iqm']:.4g} | [{m['ci_low']:.4g}, {m['ci_high']:.4g}] |"
            poi_m = m.get("improvement_over_first")
            if later:
                row += f" {poi_m['value']:.2f} [{poi_m['ci_low']:.2f}, {poi_m['ci_high']:.2f}] |" if poi_m else " — |"
            lines.append(row)
        poi = entry.get("probability_of_improvement")
        if poi:
            lines += ["", (f"Probability of improvement over {poi['over']} on {poi['metric']}: {poi['value']:.3f} "
                           f"[{poi['ci_low']:.3f}, {poi['ci_high']:.3f}].")]
        lines.append("")
    return "\n".join(lines)


def _plot(report: Mapping, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from agents.evaluation.report import save_png

    names = [n for n in REPORT_METRICS if any(n in e["metrics"] for e in report["configs"])]
    labels = [e["label"] for e in report["configs"]]
    cols = min(3, max(len(names), 1))
    rows = -(-max(len(names), 1) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, (0.9 + 0.35 * len(labels)) * rows + 0.6),
                             squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= len(names):
            ax.set_visible(False)
            continue
        name = names[k]
        for i, entry in enumerate(report["configs"]):
            m = entry["metrics"].get(name)
            if m is None:
                continue
            ax.errorbar([m["iqm"]], [i], xerr=[[m["iqm"] - m["ci_low"]], [m["ci_high"] - m["iqm"]]], fmt="o",
                        color="C0", capsize=3)
            ax.plot(m["values"], [i] * len(m["values"]), ".", color="0.5", ms=4)
        ax.set_title(name + (" (lower better)" if name in LOWER_IS_BETTER else ""), fontsize=9)
        ax.set_ylim(len(labels) - 0.5, -0.5)  # the first configuration on top
        ax.set_yticks(range(len(labels)))
        ax.set_yticklabels(labels if k % cols == 0 else [""] * len(labels), fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_png(fig, path, 110)


def write_report(report: Mapping, out: str | os.PathLike, *, title: str = "Sweep", plot: bool = True) -> dict[str, Path]:
    """``report.json``, ``report.md`` and (with ``plot``) ``report.png`` in ``out``; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {"json": out / "report.json", "markdown": out / "report.md"}
    atomic_write_text(files["json"], json.dumps(report, indent=2) + "\n")
    atomic_write_text(files["markdown"], _markdown(report, title))
    if plot:
        files["plot"] = _plot(report, out / "report.png", title)
    return files
