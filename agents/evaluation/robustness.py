"""Every agent on every plant of a named set, and the learned trackers' gap to the exact one on the analytic backend.

* :func:`evaluate_plants` runs the agents on the same tasks once per plant (:mod:`agents.evaluation.plants`: each
  plant's ``mujoco_options`` over the env's); :func:`plants_markdown` tabulates success, mean and largest deviation
  and steps per plant and agent, with each agent's mean deviation over the oracle's (``paper_ik_oracle``, the
  tracker that knows the plant) where the oracle ran; :func:`plot_robustness` draws the deviations against the
  plants, one line per agent.
* :func:`optimality_gap`: on the analytic backend ``paper_ik`` follows the line exactly at the speed limit, the
  optimum on deviation and pace; each learned model's gap to it in return, mean deviation and steps per episode.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from agents.evaluation.episodes import make_eval_env, run_agents
from agents.evaluation.plants import Plant
from agents.evaluation.report import has_report, save_png, write_report
from agents.evaluation.scores import score_results, write_scores
from agents.support.errors import ReportExistsError, UserError
from sph4_env.files import atomic_write_text, remove_held

__all__ = ["FULL_ORACLE", "ORACLE", "PLANT_METRICS", "PLANT_RESULT", "check_plant_envs", "evaluate_plants", "optimality_gap",
           "optimality_gap_markdown", "plant_env_kwargs", "plant_fingerprint", "plant_reports_in_the_way",
           "plants_markdown", "plot_robustness", "write_plants_report"]

#: The tracker the others are compared with on each plant.
ORACLE = "paper_ik_oracle"
#: The reference that knows everything (``agents.trackers.mpc``): its ratio is the second column, where it ran.
FULL_ORACLE = "paper_ik_mpc"
#: The metrics of the per-plant table.
PLANT_METRICS = ("success_rate", "mean_deviation_mm", "max_deviation_mm", "episode_length")
#: Written last into a plant's folder: its metrics and the fingerprint of what made them (``--resume`` keeps it).
PLANT_RESULT = "plant.json"


def plant_env_kwargs(env_kwargs: Mapping, plant: Plant) -> dict:
    """The env settings of ``plant``: ``env_kwargs`` on MuJoCo with the plant's options over its ``mujoco_options``
    (what the plant really is: a ``--mujoco-options`` or a model's config shows in every plant)."""
    return {**env_kwargs, "backend": "mujoco",
            "mujoco_options": {**(env_kwargs.get("mujoco_options") or {}), **plant.mujoco_options}}


def check_plant_envs(plants: Sequence[Plant], env_kwargs: Mapping) -> None:
    """Build every plant's env once: an option no model can be built with (a timestep the control period is not a
    multiple of, servos faster than the timestep allows) is a :class:`~agents.support.errors.UserError` naming the
    plant, before any episode runs."""
    for plant in plants:
        kwargs = plant_env_kwargs(env_kwargs, plant)
        try:
            make_eval_env(kwargs, "mujoco").close()
        except (TypeError, ValueError) as err:
            raise UserError(f"plant {plant.name!r} (mujoco_options {dict(kwargs['mujoco_options'])}): {err}") from None


def plant_reports_in_the_way(plants: Sequence[Plant], out: Path, *, force: bool, resume: bool = False) -> None:
    """Refuse (:class:`~agents.support.errors.ReportExistsError`) a plant report already in ``out/plants/<name>/``
    unless ``force`` or ``resume``; with ``force`` the old plant reports are removed first (none of them stays mixed
    with the new); with ``resume`` they stay, for :func:`evaluate_plants` to keep the finished ones."""
    if force:
        remove_held(out, ("plants",))
        return
    if resume:
        return
    there = [p.name for p in plants if has_report(out / "plants" / p.name)]
    if there:
        raise ReportExistsError(f"{out / 'plants'} already holds the reports of plant(s) {', '.join(there)}; pass "
                                "--resume to keep the finished ones and run the rest, --force to replace them, or "
                                "choose another --out")


def plant_fingerprint(agents: Sequence, tasks: Sequence[Mapping], env_kwargs: Mapping, seed: int) -> str:
    """A digest of what a plant's figures depend on besides the code: the agents (names, and each model file's
    bytes), the tasks, the plant's env settings and the seed. Two runs with the same fingerprint and the same package
    version give the same figures (the evaluation is deterministic), so ``--resume`` may keep a plant whose
    fingerprint matches."""
    digest = hashlib.sha256()
    for agent in agents:
        digest.update(agent.name.encode())
        path = getattr(agent, "path", None)  # ModelAgent: the zip and the statistics beside it
        for file in ([Path(path), Path(path).parent / "vecnormalize.pkl"] if path is not None else []):
            if file.is_file():
                digest.update(hashlib.sha256(file.read_bytes()).digest())
    digest.update(json.dumps({"tasks": list(tasks), "env": env_kwargs, "seed": seed}, sort_keys=True,
                             default=repr).encode())
    return digest.hexdigest()


def _finished_plant(folder: Path, fingerprint: str) -> dict | None:
    """The metrics a finished run left in ``folder`` (:data:`PLANT_RESULT`), or None if it did not finish there.
    A plant finished with another fingerprint is a :class:`~agents.support.errors.UserError` (resuming would mix
    runs)."""
    try:
        stored = json.loads((folder / PLANT_RESULT).read_text())
        kept, metrics = stored["fingerprint"], stored["metrics"]
    except (OSError, ValueError, KeyError, TypeError):  # not there, or cut short by the interrupt itself: (re)do it
        return None
    if kept != fingerprint:
        raise UserError(f"--resume: the plant report in {folder} was made with other agents, tasks, seed or options "
                        "than this command's; give the command that made it, or --force to redo every plant")
    return metrics


def evaluate_plants(agents: Sequence, tasks: Sequence[Mapping], plants: Sequence[Plant], *, env_kwargs: Mapping,
                    seed: int, out: Path, title: str, progress=False, resume: bool = False,
                    say=None, scores: bool = True) -> dict[str, dict[str, dict]]:
    """``{plant: {agent: metrics}}``: the agents on ``tasks`` on each plant (MuJoCo; :func:`plant_env_kwargs`), each
    plant's own report (:func:`~agents.evaluation.report.write_report`) in ``out/plants/<name>/``, its metrics and
    fingerprint (:func:`plant_fingerprint`) last in :data:`PLANT_RESULT`. ``scores``: each agent's normalized score
    on its plant too (:func:`~agents.evaluation.scores.score_results`: 0 = random, 100 = the best of
    :data:`~agents.evaluation.scores.MUJOCO_REFERENCES` on that plant), and the plant's ``scores.json``.

    ``resume``: a plant whose :data:`PLANT_RESULT` is there with this run's fingerprint is kept (its metrics read
    back, ``say`` told so), the others run; one made by another run is a :class:`~agents.support.errors.UserError`.
    """
    results = {}
    for plant in plants:
        kwargs = plant_env_kwargs(env_kwargs, plant)
        folder = out / "plants" / plant.name
        fingerprint = plant_fingerprint(agents, tasks, kwargs, seed)
        kept = _finished_plant(folder, fingerprint) if resume else None
        if kept is not None:
            results[plant.name] = kept
            if say is not None:
                say(f"plant {plant.name}: finished before, kept ({folder / PLANT_RESULT})")
            continue
        ran = run_agents(agents, tasks, env_kwargs=kwargs, backend="mujoco", seed=seed, progress=progress)
        references = score_results(ran, tasks, env_kwargs=kwargs, backend="mujoco", seed=seed) if scores else None
        write_report(ran, folder, title=f"{title}: plant {plant.name}",
                     note=f"{len(tasks)} tasks, MuJoCo, mujoco_options {dict(kwargs['mujoco_options'])}, seed {seed}.")
        if references is not None:
            write_scores(references, folder)
        # Round-tripped through JSON, as a resumed run reads it back: both give the same report.
        results[plant.name] = json.loads(json.dumps({name: res["metrics"] for name, res in ran.items()}))
        atomic_write_text(folder / PLANT_RESULT, json.dumps({"fingerprint": fingerprint,
                                                             "metrics": results[plant.name]}, indent=1))
    return results


def plants_markdown(results: Mapping[str, Mapping[str, Mapping]], plants: Sequence[Plant],
                    base_options: Mapping | None = None) -> str:
    """The per-plant table: a row per plant and agent (the oracle's ratio where it ran), and what each plant was:
    its options over ``base_options`` (the env settings' ``mujoco_options``), "(the design)" only where both are
    empty."""
    base = dict(base_options or {})
    options = {p.name: {**base, **p.mujoco_options} for p in plants}
    lines = ["## Every agent on every plant", "",
             (f"Deviation ratios: the agent's mean deviation over `{ORACLE}`'s on the same plant (the tracker that knows "
              f"the plant's sag) and over `{FULL_ORACLE}`'s (the reference that knows everything: sag, lag, delay; "
              "\"—\" where it did not run); handed over: the share of a tracker's episodes that ended on its fallback "
              "(`paper_ik_learned`: the adaptive loop, for a design outside its training or when its check fired); "
              "normalized score: 0 = random actions, 100 = the best classical reference on that plant (each plant's "
              "`scores.json`)."), "",
             ("| plant | agent | success | mean deviation (mm) | mean largest (mm) | steps | mean dev. / oracle's "
              "| mean dev. / full oracle's | handed over | normalized score |"),
             "|---|---|---|---|---|---|---|---|---|---|"]
    for plant, agents in results.items():
        oracle = agents.get(ORACLE, {}).get("mean_deviation_mm")
        full = agents.get(FULL_ORACLE, {}).get("mean_deviation_mm")
        for name, m in agents.items():
            ratio = f"{m['mean_deviation_mm'] / oracle:.2f}" if oracle else "—"
            full_ratio = f"{m['mean_deviation_mm'] / full:.2f}" if full else "—"
            lines.append(f"| {plant} | {name} | {m['success_rate']:.4f} | {m['mean_deviation_mm']:.3f} | "
                         f"{m['max_deviation_mm']:.3f} | {m['episode_length']:.1f} | {ratio} | {full_ratio} | "
                         + (f"{m['handover_rate']:.3f} |" if "handover_rate" in m else "— |")
                         + (f" {m['normalized_score']:.1f} |" if "normalized_score" in m else " — |"))
    lines += ["", "Plants (their mujoco_options" + (f", each over the env settings' {base}" if base else "") + "): "
              + "; ".join(f"`{name}` {opts or '(the design)'}" for name, opts in options.items()), ""]
    return "\n".join(lines)


def plot_robustness(results: Mapping[str, Mapping[str, Mapping]], path: str | os.PathLike, *, title: str) -> Path:
    """Mean and largest deviation against the plant, one line per agent (log scale), as a PNG; an agent not run
    on a plant leaves a gap there."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plants = list(results)
    agents = list(dict.fromkeys(name for per_plant in results.values() for name in per_plant))
    fig, axes = plt.subplots(1, 2, figsize=(max(9.0, 0.9 * len(plants) + 4.0), 4.2), sharex=True)
    for ax, metric, label in zip(axes, ("mean_deviation_mm", "max_deviation_mm"),
                                 ("mean deviation (mm)", "mean largest deviation (mm)")):
        for name in agents:
            values = [results[p][name][metric] if name in results[p] else float("nan") for p in plants]  # a gap
            ax.plot(range(len(plants)), values, marker="o", label=name, lw=2.0 if name == ORACLE else 1.4)
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.set_xticks(range(len(plants)), plants, rotation=35, ha="right")
        ax.grid(alpha=0.3, which="both")
    # one legend under both panels: inside either it hides the lines of some plants
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(agents), 4), fontsize=8, frameon=False)
    fig.suptitle(title)
    rows = -(-len(agents) // 4)
    fig.tight_layout(rect=(0.0, 0.04 + 0.045 * rows, 1.0, 1.0))
    return save_png(fig, path)


def write_plants_report(results: Mapping[str, Mapping[str, Mapping]], plants: Sequence[Plant], out: Path, *,
                        title: str, note: str, plot: bool, base_options: Mapping | None = None) -> dict[str, Path]:
    """``eval.md`` (the per-plant table; ``base_options``: as :func:`plants_markdown`'s), ``plants.json`` and
    (``plot``) ``robustness.png`` into ``out``."""
    files = {"markdown": out / "eval.md", "json": out / "plants.json"}
    atomic_write_text(files["markdown"], f"# {title}\n\n{note}\n\n" + plants_markdown(results, plants, base_options)
                      + "\nEach plant's own report: `plants/<name>/eval.md`.\n")
    atomic_write_text(files["json"], json.dumps(results, indent=1))
    if plot:
        files["plot"] = plot_robustness(results, out / "robustness.png", title=title)
    return files


def optimality_gap(metrics: Mapping[str, Mapping], models: Sequence[str], reference: str = "paper_ik") -> dict:
    """Each model's gap to ``reference``: ``return_gap`` (reference's mean return less the model's),
    ``mean_deviation_gap_mm`` (the model's less the reference's), ``steps_ratio`` (its steps per episode over the
    reference's)."""
    ref = metrics[reference]
    return {m: {"return_gap": ref["mean_return"] - metrics[m]["mean_return"],
                "mean_deviation_gap_mm": metrics[m]["mean_deviation_mm"] - ref["mean_deviation_mm"],
                "steps_ratio": metrics[m]["episode_length"] / ref["episode_length"]} for m in models}


def optimality_gap_markdown(gap: Mapping[str, Mapping], reference: str = "paper_ik") -> str:
    lines = ["", f"## Optimality gap to `{reference}`", "",
             (f"On the analytic backend `{reference}` follows the line exactly at the speed limit: the optimum on "
             "deviation and pace. Gap of each learned model (0 return gap, 0 mm and 1.00 are the optimum)."), "",
             "| model | return gap | mean deviation gap (mm) | steps ratio |", "|---|---|---|---|"]
    for name, g in gap.items():
        lines.append(f"| {name} | {g['return_gap']:.2f} | {g['mean_deviation_gap_mm']:.4f} | {g['steps_ratio']:.3f} |")
    return "\n".join(lines) + "\n"
