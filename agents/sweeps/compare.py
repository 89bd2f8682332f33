"""Configurations compared across sweeps (algorithms, say) on their final quality (the suite and
held-out tasks) and on the env steps and wall time each takes to reach it.

    from agents.sweeps.compare import compare_sweeps, write_comparison
    comparison = compare_sweeps(["sweeps/ppo_comparison", "sweeps/offpolicy_comparison"])
    write_comparison(comparison, "docs/comparison")      # comparison.json / .md / .png
    comparison["configs"][0]["metrics"]["suite/success_rate"]   # {"values", "iqm", "ci_low", "ci_high"}

Every finished trial of the sweeps is one run of its configuration, labelled by its variant's name (else the
configuration's label; the sweep folder's name is put in front when two sweeps use the same label). Each trial is
evaluated

* **along the run** on the suite (the paper's two cases and ``suite_tasks`` sampled with ``suite_seed``: by
  default the trials' own final evaluation) at every checkpoint its folder keeps and at its end, with the env
  steps (the imitation's, if any, and the algorithm's) and wall seconds of the run at each point
  (:func:`agents.evaluation.curves.run_points`; train the trials with ``train.keep_checkpoints`` high enough to
  keep them all);
* **at its end** on held-out tasks: ``held_out_tasks`` sampled with ``held_out_seed``, the trackable ones only
  (by default the held-out set of the documentation: 400 drawn with seed 99).

A trial's **time to final quality** is the env steps and wall seconds of its first point whose suite success is
at least the final model's less ``slack`` (default 0.02: one task of the 52); it is **still rising** when its
last interval gained more than ``slack`` (more steps would likely have helped). A run that never learns reaches
its own final quality at once, so configurations are also timed to common **levels** of suite success
(``reach_levels``): the first point at or above each. Per configuration each metric is summarised over seeds as a
sweep's report is (:mod:`agents.sweeps.stats`: IQM with its 95 % bootstrap interval), every later configuration
gets its probability of improvement over the first on each metric, and ``best`` names the configuration with the
best IQM per quality metric and, per level, the one every seed of which reached it in the fewest env steps and
in the least wall time: which one wins, and where.

Each evaluation is cached in the trial's folder (``comparison/<set>-<steps>/metrics.json``, written atomically
after its report), so an interrupted comparison resumes where it stopped and a second call evaluates nothing; a
trial trained further (``train.py --resume`` with more steps) gets its new points evaluated.
SECURITY: the trials' models and checkpoints are unpickled: only compare sweeps you trust.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from agents.evaluation.curves import SUITE_METRICS, run_points
from agents.support.errors import UserError
from agents.sweeps.report import LOWER_IS_BETTER
from agents.sweeps.spec import VARIANT, configuration_label, load_sweep
from agents.sweeps.stats import CONFIDENCE, iqm, iqm_ci, probability_of_improvement
from agents.sweeps.trials import read_json, read_trials
from sph4_env.files import atomic_write_text

__all__ = ["COMPARISON_FILES", "TIME_METRICS", "compare_sweeps", "first_reaching", "time_to_quality", "write_comparison"]

#: Metrics of a trial beside the suite's and the held-out tasks' (``suite/<metric>``, ``held_out/<metric>``).
#: The held-out evaluation's metrics beside the suite's: the return and its normalized score
#: (:mod:`agents.evaluation.scores`: 0 = random actions, 100 = the reference tracker on the same tasks).
HELD_OUT_EXTRA = ("mean_return", "normalized_score")
TIME_METRICS = ("steps_to_quality", "wall_s_to_quality", "env_steps", "train_wall_s")
_LOWER = LOWER_IS_BETTER | set(TIME_METRICS)
_NAMES = {"success_rate": "success", "mean_deviation_mm": "mean deviation mm", "max_deviation_mm": "largest deviation mm",
          "final_error_mm": "final error mm", "episode_length": "steps per episode"}


def first_reaching(points: Sequence[Mapping[str, float]], level: float) -> dict[str, float | None]:
    """``{"steps", "wall_s"}`` of the first of ``points`` whose ``success_rate`` is at least ``level`` (both
    ``None`` if none is)."""
    hit = next((p for p in points if p["success_rate"] >= level), None)
    return {"steps": None if hit is None else int(hit["steps"]), "wall_s": None if hit is None else float(hit["wall_s"])}


def time_to_quality(points: Sequence[Mapping[str, float]], slack: float = 0.02) -> dict[str, Any]:
    """The first of a run's ``points`` (dicts with ``steps``, ``wall_s``, ``success_rate``, in order of steps, the
    final model last) whose success is at least the last one's less ``slack``.

    Returns ``{"steps_to_quality", "wall_s_to_quality", "still_rising"}``; ``still_rising``: the last point's
    success exceeds the one before it by more than ``slack`` (false for a run of one point).
    """
    if not points:
        raise ValueError("time_to_quality needs at least one point (the final model)")
    if not 0.0 <= slack < 1.0:
        raise ValueError(f"slack {slack!r} must be in [0, 1)")
    final = points[-1]["success_rate"]
    first = next(p for p in points if p["success_rate"] >= final - slack)
    rising = len(points) > 1 and final - points[-2]["success_rate"] > slack
    return {"steps_to_quality": int(first["steps"]), "wall_s_to_quality": float(first["wall_s"]),
            "still_rising": bool(rising)}


def _evaluate_cached(model: Path, folder: Path, **evaluate_kwargs) -> dict[str, Any]:
    """``{"n_tasks", "metrics"}`` of ``model``'s evaluation (:func:`agents.evaluation.runner.evaluate`, its report
    into ``folder``), read back from ``folder/metrics.json`` when an earlier call finished it."""
    from agents.evaluation.runner import evaluate

    cached = read_json(folder / "metrics.json")
    if cached is not None:
        return cached
    result = evaluate([model], [], out=folder, force=True, plots=False, **evaluate_kwargs)
    cached = {"n_tasks": result["n_tasks"], "metrics": result["agents"]["model"]}
    atomic_write_text(folder / "metrics.json", json.dumps(cached, indent=1))
    return cached


def _own_label(configuration: Mapping) -> str:
    """A configuration's name in the comparison: its variant's name, or its keys and values."""
    return configuration[VARIANT] if set(configuration) == {VARIANT} else configuration_label(configuration)


def _unfinished(sweep: Path, done: Sequence) -> list[str]:
    """What of a grid sweep's configurations × seeds has no finished trial, one line per configuration (a search
    samples its configurations: only its finished ones are known)."""
    spec = load_sweep(sweep / "sweep.yaml")
    if spec.search:
        return []
    finished: dict[str, set[int]] = {}
    for state in done:
        finished.setdefault(_own_label(state.result.configuration), set()).add(state.result.seed)
    lines = []
    for configuration in spec.configurations():
        label = _own_label(configuration)
        missing = [seed for seed in spec.seeds if seed not in finished.get(label, set())]
        if len(missing) == len(spec.seeds):
            lines.append(f"{label}: no finished trial, left out of the comparison")
        elif missing:
            lines.append(f"{label}: seeds {missing} not finished, compared on {len(spec.seeds) - len(missing)} of "
                         f"{len(spec.seeds)}")
    return lines


def _trials(sweeps: Sequence[Path]) -> list[tuple[str, dict, Any]]:
    """``(label, configuration, TrialState)`` of every finished trial, sweeps in order, labels made unique.

    A sweep named twice is refused (its seeds would count twice); what a sweep has not finished is said in a
    warning per configuration.
    """
    seen: dict[Path, Path] = {}
    for sweep in sweeps:
        if sweep.resolve() in seen:
            raise UserError(f"sweep folder {sweep} is named twice (as {seen[sweep.resolve()]}): each sweep counts once")
        seen[sweep.resolve()] = sweep
    found = []
    for sweep in sweeps:
        if not (sweep / "sweep.yaml").is_file():
            raise UserError(f"{sweep} is not a sweep folder (it has no sweep.yaml)")
        done = [s for s in read_trials(sweep) if s.status == "done"]
        if not done:
            raise UserError(f"{sweep} has no finished trial: finish it first (sph4-sweep --resume {sweep})")
        for line in _unfinished(sweep, done):
            warnings.warn(f"{sweep} is not finished: {line} (sph4-sweep --resume {sweep} finishes it)",
                          stacklevel=3)
        for state in done:
            configuration = dict(state.result.configuration)
            own = _own_label(configuration)
            found.append((sweep.name, own, configuration, state))
    owners: dict[str, set[str]] = {}
    for sweep_name, own, _, _ in found:
        owners.setdefault(own, set()).add(sweep_name)
    return [(own if len(owners[own]) == 1 else f"{sweep_name}/{own}", configuration, state)
            for sweep_name, own, configuration, state in found]


def compare_sweeps(sweeps: Sequence[str | os.PathLike], *, suite_tasks: int = 50, suite_seed: int = 2024,
                   held_out_tasks: int = 400, held_out_seed: int = 99, slack: float = 0.02,
                   reach_levels: Sequence[float] = (0.5, 0.9), reps: int = 2000, seed: int = 0,
                   progress: Callable[[str], None] | None = print) -> dict:
    """Evaluate and summarise every finished trial of ``sweeps`` (see the module docstring).

    Args:
        sweeps: Sweep folders (``scripts/sweep.py``'s ``--out``); their configurations in order.
        suite_tasks, suite_seed: The suite along each run (plus the paper's two cases).
        held_out_tasks, held_out_seed: The held-out draw at the end (its trackable tasks are run).
        slack: Success below the final model's that still counts as its quality (:func:`time_to_quality`).
        reach_levels: Suite success levels each run is timed to (:func:`first_reaching`).
        reps, seed: The bootstrap's resamples and seed.
        progress: Called with one line per evaluation (``None``: quiet).

    Returns:
        A dict (a level's ``steps`` and ``wall_s`` are the IQM summaries over the seeds that reached it; levels
        are keys like ``"0.9"``)::

            {"sweeps", "suite", "held_out", "slack", "confidence",
             "trials": [{"label", "seed", "folder",
                         "points": [{"steps" (imitation's included), "algorithm_steps", "wall_s", <suite metrics>}],
                         "held_out": {metrics}, "held_out_n_tasks", <TIME_METRICS>, "still_rising",
                         "reach": {level: {"steps", "wall_s"}}}],
             "configs": [{"label", "seeds",
                          "metrics": {"suite/<m>" | "held_out/<m>" | <time metric>:
                                      {"values", "iqm", "ci_low", "ci_high", "improvement_over_first"?}},
                          "still_rising": [seeds],
                          "reach": {level: {"seeds_reaching", "steps"?, "wall_s"?}}}],
             "best": {metric: label}}

    Raises:
        UserError: a folder that is not a sweep folder or holds no finished trial.
    """
    sweeps = [Path(s) for s in sweeps]
    if not sweeps:
        raise UserError("name at least one sweep folder")
    if not 0.0 <= slack < 1.0:
        raise UserError(f"slack {slack!r} must be in [0, 1)")
    bad = [level for level in reach_levels if not 0.0 < level <= 1.0]
    if bad:
        raise UserError(f"reach level {bad[0]!r} must be in (0, 1]")
    say = progress or (lambda line: None)
    suite_tag, held_tag = f"suite{suite_tasks}-seed{suite_seed}", f"held-out{held_out_tasks}-seed{held_out_seed}"
    trials = []
    found = _trials(sweeps)
    for k, (label, configuration, state) in enumerate(found, 1):
        # Env steps count the imitation's (demonstrations, DAgger rollouts) before the algorithm's, as the
        # learning curves do: every env step the run consumed.
        summary = read_json(state.folder / "summary.json") or {}
        imitation = int((summary.get("imitation") or {}).get("imitation/env_steps", 0) or 0)
        points = []
        for steps, wall, model in run_points(state.folder):
            # the curve's points need the suite metrics only: no normalized score (its two reference runs)
            metrics = _evaluate_cached(model, state.folder / "comparison" / f"{suite_tag}-{steps:012d}",
                                       n_tasks=suite_tasks, seed=suite_seed, scores=False)["metrics"]
            points.append({"steps": steps + imitation, "algorithm_steps": steps, "wall_s": wall,
                           **{m: float(metrics[m]) for m in SUITE_METRICS}})
        final_model = state.folder / "model.zip"
        held_out = _evaluate_cached(final_model, state.folder / "comparison" / f"{held_tag}-{points[-1]['algorithm_steps']:012d}",
                                    n_tasks=held_out_tasks, seed=held_out_seed, trackable_only=True)
        entry = {"label": label, "seed": state.result.seed, "folder": str(state.folder), "points": points,
                 "held_out": {m: float(held_out["metrics"][m]) for m in (*SUITE_METRICS, *HELD_OUT_EXTRA)},
                 "held_out_n_tasks": held_out["n_tasks"],
                 "env_steps": points[-1]["steps"], "train_wall_s": points[-1]["wall_s"],
                 **time_to_quality(points, slack),
                 "reach": {f"{level:g}": first_reaching(points, level) for level in reach_levels}}
        trials.append(entry)
        say(f"[{k}/{len(found)}] {label}, seed {entry['seed']}: {len(points)} points, suite success "
            f"{points[-1]['success_rate']:.3f}, held-out {entry['held_out']['success_rate']:.3f}, final quality at "
            f"{entry['steps_to_quality']:,} steps / {entry['wall_s_to_quality']:.0f} s")
    configs = _summarize(trials, reps=reps, seed=seed)
    best = {}
    for name in configs[0]["metrics"] if configs else []:
        if name not in TIME_METRICS:  # a budget, or the time to its own quality: no contest
            pick = min if name.split("/")[-1] in _LOWER else max
            best[name] = pick(configs, key=lambda c: c["metrics"][name]["iqm"])["label"]
    for level in (f"{level:g}" for level in reach_levels):
        everyone = [c for c in configs if c["reach"][level]["seeds_reaching"] == len(c["seeds"])]
        for what in ("steps", "wall_s"):
            if everyone:
                best[f"reach {level}/{what}"] = min(everyone, key=lambda c: c["reach"][level][what]["iqm"])["label"]
    return {"sweeps": [str(s) for s in sweeps], "suite": {"n_tasks": suite_tasks, "seed": suite_seed},
            "held_out": {"n_tasks": held_out_tasks, "seed": held_out_seed, "trackable_only": True},
            "slack": slack, "confidence": CONFIDENCE, "trials": trials, "configs": configs, "best": best,
            "calls": {str(s): (read_json(s / "report.json") or {}).get("sweep", {}).get("calls", []) for s in sweeps}}


def _summarize(trials: Sequence[Mapping], *, reps: int, seed: int) -> list[dict]:
    groups: dict[str, list[Mapping]] = {}
    for trial in trials:
        groups.setdefault(trial["label"], []).append(trial)
    configs = []
    for label, members in groups.items():
        members = sorted(members, key=lambda t: t["seed"])
        values: dict[str, list[float]] = {}
        for t in members:
            for m in SUITE_METRICS:
                values.setdefault(f"suite/{m}", []).append(t["points"][-1][m])
            for m in (*SUITE_METRICS, *HELD_OUT_EXTRA):
                if m in t["held_out"]:  # a comparison.json of before the scores lacks them
                    values.setdefault(f"held_out/{m}", []).append(t["held_out"][m])
            for m in TIME_METRICS:
                values.setdefault(m, []).append(float(t[m]))
        metrics = {}
        for name, v in values.items():
            low, high = iqm_ci(v, reps=reps, seed=seed)
            metrics[name] = {"values": v, "iqm": iqm(v), "ci_low": low, "ci_high": high}
        reach = {}
        for level in members[0]["reach"]:
            hits = [t["reach"][level] for t in members if t["reach"][level]["steps"] is not None]
            reach[level] = {"seeds_reaching": len(hits)}
            for what in ("steps", "wall_s") if hits else ():
                v = [float(h[what]) for h in hits]
                low, high = iqm_ci(v, reps=reps, seed=seed)
                reach[level][what] = {"values": v, "iqm": iqm(v), "ci_low": low, "ci_high": high}
        configs.append({"label": label, "seeds": [t["seed"] for t in members], "metrics": metrics,
                        "still_rising": [t["seed"] for t in members if t["still_rising"]], "reach": reach})
    for entry in configs[1:]:
        for name, m in entry["metrics"].items():
            p, low, high = probability_of_improvement(m["values"], configs[0]["metrics"][name]["values"],
                                                      higher_is_better=name.split("/")[-1] not in _LOWER,
                                                      reps=reps, seed=seed)
            m["improvement_over_first"] = {"value": p, "ci_low": low, "ci_high": high}
    return configs


def _cell(m: Mapping, digits: int = 4) -> str:
    return f"{m['iqm']:.{digits}g} [{m['ci_low']:.{digits}g}, {m['ci_high']:.{digits}g}]"


def _count(m: Mapping) -> str:
    """An IQM cell of env steps or seconds: whole numbers with thousands separators."""
    return f"{m['iqm']:,.0f} [{m['ci_low']:,.0f}, {m['ci_high']:,.0f}]"


def _markdown(comparison: Mapping) -> str:
    suite, held = comparison["suite"], comparison["held_out"]
    n_held = sorted({t.get("held_out_n_tasks") for t in comparison["trials"]} - {None})
    lines = ["# Comparison", "",
             (f"Sweeps: {', '.join(f'`{s}`' for s in comparison['sweeps'])}. Every cell: the IQM over seeds "
             f"[{comparison['confidence']:.0%} bootstrap interval]. Suite: the paper's two cases + {suite['n_tasks']} "
             f"tasks, seed {suite['seed']}; held-out: the trackable tasks of {held['n_tasks']} drawn with seed "
             f"{held['seed']}{f' ({n_held[0]} tasks)' if len(n_held) == 1 else ''}. Time to final quality: the first "
             f"point (checkpoint or end) within {comparison['slack']:g} of the final suite success."), ""]
    for sweep, calls in comparison["calls"].items():
        for call in calls:
            lines.append(f"- `{sweep}`: {call['trials_completed']} trial(s) in {call['wall_seconds']:.0f} s, "
                         f"{call['max_concurrent'] or 'as many as the CPUs hold'} at once, "
                         f"{call['cpus_per_trial']:g} CPU(s) per trial" + (", interrupted" if call["interrupted"] else ""))
    configs = comparison["configs"]
    for where, title in (("suite", "The suite (the trials' final evaluation)"), ("held_out", "The held-out tasks")):
        lines += ["", f"## {title}", "",
                  "| configuration | seeds | " + " | ".join(_NAMES[m] for m in SUITE_METRICS) + " |",
                  "|---|---|" + "---|" * len(SUITE_METRICS)]
        for c in configs:
            lines.append(f"| {c['label']} | {len(c['seeds'])} | "
                         + " | ".join(_cell(c["metrics"][f"{where}/{m}"]) for m in SUITE_METRICS) + " |")
    lines += ["", "## Time to final quality", "",
              ("| configuration | env steps to final quality | wall s to final quality | env steps in all | "
              "training wall s | seeds still rising at the end |"), "|---|---|---|---|---|---|"]
    for c in configs:
        lines.append(f"| {c['label']} | " + " | ".join(_count(c["metrics"][m]) for m in TIME_METRICS)
                     + f" | {', '.join(map(str, c['still_rising'])) or 'none'} |")
    levels = list(configs[0]["reach"]) if configs else []
    if levels:
        lines += ["", "## Time to common levels of suite success", "",
                  "| configuration | " + " | ".join(f"success ≥ {lv}: seeds reaching | env steps | wall s"
                                                    for lv in levels) + " |",
                  "|---|" + "---|---|---|" * len(levels)]
        for c in configs:
            cells = []
            for lv in levels:
                r = c["reach"][lv]
                cells += [f"{r['seeds_reaching']} of {len(c['seeds'])}",
                          _count(r["steps"]) if "steps" in r else "—", _count(r["wall_s"]) if "wall_s" in r else "—"]
            lines.append(f"| {c['label']} | " + " | ".join(cells) + " |")
    if len(configs) > 1:
        lines += ["", f"## Probability of improvement over {configs[0]['label']} [95 % CI]", "",
                  ("| configuration | suite success | held-out success | suite mean deviation | held-out mean deviation "
                  "| held-out largest deviation |"), "|---|---|---|---|---|---|"]
        for c in configs[1:]:  # quality only (every metric's is in the JSON): a run's time to its own quality is no contest
            cells = []
            for name in ("suite/success_rate", "held_out/success_rate", "suite/mean_deviation_mm",
                         "held_out/mean_deviation_mm", "held_out/max_deviation_mm"):
                p = c["metrics"][name]["improvement_over_first"]
                cells.append(f"{p['value']:.2f} [{p['ci_low']:.2f}, {p['ci_high']:.2f}]")
            lines.append(f"| {c['label']} | " + " | ".join(cells) + " |")
    lines += ["", "## Which wins (best IQM per metric; per level, among configurations whose every seed reached it)",
              "", "| metric | best |", "|---|---|"]
    lines += [f"| {name} | {label} |" for name, label in comparison["best"].items()]
    lines += ["", "## Trials", "",
              ("| configuration | seed | env steps | training wall s | suite success | held-out success | held-out mean "
              "deviation mm | env steps to final quality | wall s to final quality | still rising |"),
              "|---|---|---|---|---|---|---|---|---|---|"]
    for t in comparison["trials"]:
        lines.append(f"| {t['label']} | {t['seed']} | {t['env_steps']:,} | {t['train_wall_s']:.0f} | "
                     f"{t['points'][-1]['success_rate']:.4f} | {t['held_out']['success_rate']:.4f} | "
                     f"{t['held_out']['mean_deviation_mm']:.3f} | {t['steps_to_quality']:,} | "
                     f"{t['wall_s_to_quality']:.0f} | {'yes' if t['still_rising'] else 'no'} |")
    return "\n".join(lines) + "\n"


def _plot(comparison: Mapping, path: Path, dpi: int = 110) -> Path:
    """Suite success and mean deviation against wall minutes and env steps (log axes): each seed a thin line, the
    IQM over seeds at the checkpoints they share a thick one (at the seeds' mean wall time and env steps)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from agents.evaluation.report import save_png

    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, config in enumerate(comparison["configs"]):
        color = colors[k % len(colors)]
        runs = [t for t in comparison["trials"] if t["label"] == config["label"]]
        shared = sorted(set.intersection(*({p["algorithm_steps"] for p in t["points"]} for t in runs)))
        for row, metric in enumerate(("success_rate", "mean_deviation_mm")):
            for col, x_of in enumerate((lambda p: p["wall_s"] / 60.0, lambda p: p["steps"])):
                ax = axes[row, col]
                for t in runs:
                    ax.plot([x_of(p) for p in t["points"]], [p[metric] for p in t["points"]], "-", lw=0.7,
                            alpha=0.45, color=color)
                at = [[next(p for p in t["points"] if p["algorithm_steps"] == s) for t in runs] for s in shared]
                ax.plot([float(np.mean([x_of(p) for p in ps])) for ps in at], [iqm([p[metric] for p in ps]) for ps in at],
                        "o-", lw=2.0, ms=4, color=color, label=f"{config['label']} (IQM of {len(runs)})")
    for row, ylabel in enumerate(("suite success rate", "suite mean deviation [mm]")):
        for col, xlabel in enumerate(("wall time of the run [min] (imitation included)", "env steps (imitation included)")):
            ax = axes[row, col]
            ax.set_xscale("log")
            if row == 1:
                ax.set_yscale("log")
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=8, loc="upper left")
    fig.suptitle("Time to quality: the suite along each run")
    fig.tight_layout()
    return save_png(fig, path, dpi)


#: What :func:`write_comparison` writes into its folder.
COMPARISON_FILES = ("comparison.json", "comparison.md", "comparison.png")


def write_comparison(comparison: Mapping, out: str | os.PathLike, *, plot: bool = True) -> dict[str, Path]:
    """Write ``comparison.json``, ``comparison.md`` and (``plot``) ``comparison.png`` into ``out``, each atomically."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {"json": out / "comparison.json", "markdown": out / "comparison.md"}
    atomic_write_text(files["json"], json.dumps(comparison, indent=1))
    atomic_write_text(files["markdown"], _markdown(comparison))
    if plot:
        files["plot"] = _plot(comparison, out / "comparison.png")
    return files
