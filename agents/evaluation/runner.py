"""One evaluation: models and baselines on a task set, the report and plots written, the metrics returned."""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO

import numpy as np

from agents.evaluation.agents import DEFAULT_BASELINES, ModelAgent, build_agents, read_run_config
from agents.evaluation.episodes import agent_env_kwargs, make_eval_env, run_agents, run_episode
from agents.evaluation.frontier import (
    FRONTIER_SPEEDS,
    dominance_labels,
    frontier_agents,
    frontier_markdown,
    frontier_points,
    plot_frontier,
)
from agents.evaluation.margin import margin_markdown, plot_deviation_vs_margin, task_margin_bounds, write_margin_bounds
from agents.evaluation.plants import Plant
from agents.evaluation.report import (
    animate_episode,
    has_report,
    plot_case,
    report_folder,
    report_writer,
    write_report,
    writing_report,
)
from agents.evaluation.robustness import (
    check_plant_envs,
    evaluate_plants,
    optimality_gap,
    optimality_gap_markdown,
    plant_reports_in_the_way,
    write_plants_report,
)
from agents.evaluation.scores import score_results, write_scores
from agents.evaluation.tasks import (
    DEFAULT_N_TASKS,
    DEFAULT_SEED,
    PAPER_CASES,
    check_tasks,
    default_tasks,
    kinematic_settings,
    near_singular_tasks,
    trackable_tasks,
)
from agents.support.errors import Interrupted, ReportExistsError, UserError
from agents.support.shipped import models_dir, resolve_model
from agents.trackers import EnvTracker
from sph4_env.files import atomic_write_text

__all__ = ["evaluate"]


def _run_env(model: str | os.PathLike) -> dict | None:
    """The ``env`` section of the config beside a model, if any."""
    data = read_run_config(model)
    return None if data is None else dict(data.get("env") or {})


def evaluate(models: Sequence[str | os.PathLike] = (), baselines: Sequence[str] = DEFAULT_BASELINES, *,
             tasks: Sequence[Mapping] | None = None, backend: str | None = None, out: str | os.PathLike | None = None,
             force: bool = False, seed: int = DEFAULT_SEED, n_tasks: int = DEFAULT_N_TASKS,
             env_kwargs: Mapping | None = None, plots: bool = True, device: str = "cpu",
             title: str = "Evaluation", progress: bool | IO[str] = False, frontier: bool = False,
             frontier_speeds: Sequence[float] = FRONTIER_SPEEDS, animations: bool = False,
             trackable_only: bool = False, near_singular_only: bool = False, mujoco_options: Mapping | None = None,
             plants: Sequence[Plant] | None = None, margin_bounds: bool = False, resume: bool = False,
             scores: bool = True, return_bounds: int | None = None) -> dict:
    """Evaluate models and baselines, write the report; returns the ``--json`` object of ``scripts/evaluate.py``.

    Args:
        models: SB3 zips or shipped models' names (``"ppo_analytic"``; each loads the ``vecnormalize.pkl`` and
            ``config.yaml`` beside it; unpickled: trusted files only).
        baselines: Any of :data:`~agents.evaluation.agents.BASELINES`.
        tasks: Task dicts in paper units (:func:`~agents.evaluation.tasks.load_tasks`); default: the paper's
            two cases and ``n_tasks`` tasks sampled with ``seed``.
        backend: ``"analytic"`` or ``"mujoco"`` (default: the env settings').
        out: Report folder. An existing report there is replaced only with ``force``. Default: ``eval/``
            beside the first model (``./eval/<name>`` for a shipped model; else ``./eval``), or ``eval-2``,
            ``eval-3``, ... if that holds a report.
        force: Replace an existing report.
        seed: Seed of the default suite; episode ``i`` resets the env with ``seed + i``.
        env_kwargs: The env settings for every agent (a run config's ``env`` section); default: those of the
            first model's ``config.yaml``, so all agents run under the conditions the model was trained in.
        plots: Also write the PNG plots of the paper's first case.
        device: Torch device of the models.
        title: The report's heading.
        progress: Show the episodes run with rate and ETA, on stdout (``True``) or a stream.
        frontier: Also run the classical frontier (:mod:`agents.evaluation.frontier`: CLIK with both references
            at ``frontier_speeds`` mm/s, the paper's IK closed loop) on the same tasks, add its table and which
            settings dominate each model to ``eval.md``, and plot it (``frontier_mean.png``,
            ``frontier_largest.png``, with ``plots``).
        animations: Also write a GIF of each of the paper's cases per agent (``case<k>_<agent>.gif``) and list
            them in ``eval.md``.
        trackable_only: Keep only the tasks that can be followed along the whole segment
            (:func:`~agents.evaluation.tasks.trackable_tasks`).
        near_singular_only: Keep only the tasks whose line brings the exact tracker inside the singular margin
            (:func:`~agents.evaluation.tasks.near_singular_tasks`: the near-singular split), after
            ``trackable_only``.
        mujoco_options: Merged over the env settings' ``mujoco_options`` (e.g. ``{"servo_lag": 0.05,
            "plant_mass_scale": 1.5}``: a perturbed plant for every agent, models included). With it or ``plants``
            the env settings' ``plant_distribution`` (a model trained on drawn plants) is dropped: the named plants
            are run, not draws; without either it stays, and each episode runs on a plant drawn from it.
        plants: Named plants (:func:`~agents.evaluation.plants.load_plants`): every agent runs on every plant (MuJoCo),
            ``eval.md`` is the per-plant table (:mod:`agents.evaluation.robustness`), each plant's own report goes
            to ``plants/<name>/``, and ``robustness.png`` draws the deviations against the plants.
        margin_bounds: Also compute each task's path bound on the singular margin
            (:func:`~agents.evaluation.margin.task_margin_bounds`; the pointwise bound is always there).
        return_bounds: Also plan the first ``return_bounds`` tasks for ``paper_ik_optimal`` and on a finer grid
            (:func:`~agents.evaluation.return_bounds.task_return_bounds`; analytic backend; a few seconds per task):
            ``return_bounds.csv`` and a section of ``eval.md``.
        resume: With ``plants``: finish an interrupted run into ``out``, keeping each plant it finished with the
            same agents, tasks, seed and options (:func:`~agents.evaluation.robustness.plant_fingerprint`) and running
            the others; a plant made by another command is an error. Not with ``force``.
        scores: Each agent's normalized score (:mod:`agents.evaluation.scores`: 0 = random actions, 100 =
            ``paper_ik_optimal`` on the analytic backend, the best of ``paper_ik`` and ``paper_ik_servo`` on a MuJoCo
            plant, each run on the same tasks unless the evaluation ran it), a column of the table, and the scale in
            ``scores.json`` and a section of ``eval.md``. Off: neither reference is run.

    Returns:
        ``{"agents": {name: {metric: value}}, "n_tasks", "backend", "seed", "report": path of eval.md}``, with
        ``frontier`` also ``"frontier": [{"agent", "cartesian_speed", "success_rate", "mean_deviation_mm",
        "max_deviation_mm", "episode_length"}]`` (models first, then the classical points) and
        ``"dominated_by": {model: {"mean_deviation_mm": [labels], "max_deviation_mm": [labels]}}``; the result
        is deterministic for a given seed and task set. With ``plants``: ``{"plants": {plant: {agent: metrics}},
        "n_tasks", "backend", "seed", "report"}``. On the analytic backend with models, also ``"optimality_gap":
        {model: {"return_gap", "mean_deviation_gap_mm", "steps_ratio"}}`` against ``paper_ik``. With ``scores``
        (not ``plants``), ``"scores"``: the scale (:func:`~agents.evaluation.scores.score_references`), and every
        agent's metrics have ``"normalized_score"``.

    Raises:
        UserError: nothing to evaluate; :class:`~agents.support.errors.ReportExistsError`;
            :class:`~agents.support.errors.TaskFileError` for a task that cannot be run;
            :class:`~agents.support.errors.RunFolderError` for a missing model.
    """
    for name, value, low in (("seed", seed, 0), ("n_tasks", n_tasks, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise UserError(f"{name} = {value!r} must be an integer >= {low}")
    agents = build_agents(models, baselines, device)
    models = [resolve_model(m) for m in models]  # a shipped model's name -> its zip (build_agents checked them)
    if not agents and not frontier:
        raise UserError("nothing to evaluate: give --model and/or --agents")
    if env_kwargs is None and models:
        env_kwargs = _run_env(models[0])
        for m in models[1:]:
            other = _run_env(m)
            if other is not None and other != env_kwargs:
                warnings.warn(f"{m} was trained with other env settings than {models[0]}; evaluating all agents "
                              f"with those of {models[0]}", stacklevel=2)
    env_kwargs = dict(env_kwargs or {})
    if (plants is not None or mujoco_options) and env_kwargs.get("plant_distribution") is not None:
        # a model trained on drawn plants is evaluated on the plants named here, not on draws
        env_kwargs["plant_distribution"] = None
    if mujoco_options:
        env_kwargs["mujoco_options"] = {**(env_kwargs.get("mujoco_options") or {}), **mujoco_options}
    if tasks is None:
        tasks = default_tasks(seed, n_tasks, env_kwargs)
    else:
        check_tasks(list(tasks), env_kwargs)
    if trackable_only:
        tasks = trackable_tasks(list(tasks), env_kwargs)
    if near_singular_only:
        tasks = near_singular_tasks(list(tasks), env_kwargs)
        if not tasks:
            raise UserError("no task of the set brings paper_ik inside the singular margin (--near-singular-only)")
    selection = {(False, False): "", (True, False): " (trackable only)", (False, True): " (near-singular only)",
                 (True, True): " (trackable, near-singular only)"}[bool(trackable_only), bool(near_singular_only)]
    if plants is not None:
        if (backend or env_kwargs.get("backend") or "analytic") != "mujoco" and backend is not None:
            raise UserError(f"plants run on MuJoCo: drop --backend {backend} (or give --backend mujoco)")
        backend, env_kwargs = "mujoco", {**env_kwargs, "backend": "mujoco"}
    try:  # bad env settings (a mujoco option, a backend) are the user's one-line mistake, before any episode
        make_eval_env(env_kwargs, backend).close()
    except (TypeError, ValueError) as err:
        raise UserError(f"env settings {env_kwargs} (backend {backend}): {err}") from None
    if plants is not None:
        check_plant_envs(plants, env_kwargs)  # every plant's model builds, before any episode
    default_out = Path(models[0]).parent / "eval" if models else Path("eval")
    if models and Path(models[0]).resolve().is_relative_to(models_dir().resolve()):
        default_out = Path("eval") / Path(models[0]).stem  # never into the shipped models' folder (or site-packages)
    if resume and plants is None:
        raise UserError("--resume finishes an interrupted --plants run: give --plants (a plain evaluation is redone by "
                        "the same command)")
    if resume and force:
        raise UserError("--resume keeps the plants a run finished, --force removes them: give one of them")
    if resume:  # a --plants run's folder only: a finished report of another kind is not resumed over
        target = Path(out) if out is not None else default_out
        if has_report(target) and report_writer(target) is None and not (target / "plants.json").is_file():
            raise ReportExistsError(f"--resume: {target} holds a finished report that is not a --plants run's; "
                                    "choose another --out (or --force, without --resume, to replace it)")
    out = report_folder(out, default_out, force=force or resume)  # resume: a plants report there is rewritten
    if plants is not None:
        plant_reports_in_the_way(plants, out, force=force, resume=resume)
    try:
        with writing_report(out):
            return _evaluate_into(out, agents, models, tasks, env_kwargs=env_kwargs, backend=backend, seed=seed,
                                  plots=plots, title=title, progress=progress, frontier=frontier,
                                  frontier_speeds=frontier_speeds, animations=animations, plants=plants,
                                  margin_bounds=margin_bounds, mujoco_options=mujoco_options, selection=selection,
                                  resume=resume, scores=scores, return_bounds=return_bounds)
    except KeyboardInterrupt:
        if plants is not None:
            raise Interrupted(f"the report in {out} is unfinished: the same command with --resume finishes it, "
                              "keeping the plants it finished") from None
        raise Interrupted(f"the report in {out} is unfinished (an evaluation is deterministic: the same command "
                          "redoes it, without --force)") from None


def _evaluate_into(out: Path, agents: Sequence, models: Sequence[str], tasks: Sequence[Mapping], *,
                   env_kwargs: dict, backend: str | None, seed: int, plots: bool, title: str,
                   progress: bool | IO[str], frontier: bool, frontier_speeds: Sequence[float], animations: bool,
                   plants: Sequence[Plant] | None, margin_bounds: bool, mujoco_options: Mapping | None,
                   selection: str, resume: bool = False, scores: bool = True,
                   return_bounds: int | None = None) -> dict:
    """:func:`evaluate`'s work once its inputs are checked and ``out`` is chosen: every file of the report."""
    if plants is not None:
        stream = progress if hasattr(progress, "write") else sys.stderr if progress else None
        per_plant = evaluate_plants(agents, tasks, plants, env_kwargs=env_kwargs, seed=seed, out=out, title=title,
                                    progress=progress, resume=resume,
                                    say=None if stream is None else lambda line: print(line, file=stream, flush=True),
                                    scores=scores)
        note = (f"{len(tasks)} tasks{selection}, MuJoCo, {len(plants)} plants, "
                f"seed {seed}; agents: {', '.join(a.name for a in agents)}.")
        files = write_plants_report(per_plant, plants, out, title=title, note=note, plot=plots,
                                    base_options=env_kwargs.get("mujoco_options"))
        return {"plants": per_plant, "n_tasks": len(tasks), "backend": "mujoco", "seed": seed,
                "report": str(files["markdown"])}
    results = run_agents(agents, tasks, env_kwargs=env_kwargs, backend=backend, seed=seed, progress=progress)
    backend_name = backend or env_kwargs.get("backend") or "analytic"
    references = (score_results(results, tasks, env_kwargs=env_kwargs, backend=backend, seed=seed, progress=progress)
                  if scores else None)
    note = (f"{len(tasks)} tasks{selection}, backend {backend_name}"
            f"{f', mujoco_options {dict(mujoco_options)}' if mujoco_options else ''}"
            f"{', a plant drawn per episode (plant_distribution)' if env_kwargs.get('plant_distribution') else ''}"
            f", seed {seed}; "
            f"agents: {', '.join(results)}.")
    files = write_report(results, out, title=title, note=note)
    if references is not None:
        write_scores(references, out)
    _margin_section(results, tasks, out, env_kwargs=env_kwargs, plots=plots, title=title, path_bounds=margin_bounds)
    if return_bounds:
        if backend_name != "analytic":
            raise UserError("--return-bounds plans on the analytic model: evaluate on the analytic backend")
        _return_section(results, tasks[:return_bounds], out, env_kwargs=env_kwargs, progress=progress)
    if plots:
        _paper_case_plots(agents, results, tasks, out, env_kwargs=env_kwargs, backend=backend, seed=seed)
    summary = {"agents": {name: res["metrics"] for name, res in results.items()}, "n_tasks": len(tasks),
               "backend": backend_name, "seed": seed, "report": str(files["markdown"])}
    if references is not None:
        summary["scores"] = references
    model_names = [a.name for a in agents if isinstance(a, ModelAgent)]
    if backend_name == "analytic" and model_names:  # the exact tracker is the optimum here: each model's gap to it
        metrics = dict(summary["agents"])
        if "paper_ik" not in metrics:
            metrics.update({n: r["metrics"] for n, r in run_agents([EnvTracker("paper_ik")], tasks, env_kwargs=env_kwargs,
                                                                    backend=backend, seed=seed).items()})
        summary["optimality_gap"] = optimality_gap(metrics, model_names)
        atomic_write_text(files["markdown"], files["markdown"].read_text()
                          + optimality_gap_markdown(summary["optimality_gap"]))
    if animations:
        _paper_case_animations(agents, out, env_kwargs=env_kwargs, backend=backend, seed=seed)
    if frontier:
        summary.update(_frontier(agents, results, tasks, out, env_kwargs=env_kwargs, backend=backend, seed=seed,
                                 speeds=frontier_speeds, plots=plots, progress=progress, backend_name=backend_name))
    return summary


def _margin_section(results: Mapping[str, dict], tasks: Sequence[Mapping], out: Path, *, env_kwargs: Mapping,
                    plots: bool, title: str, path_bounds: bool) -> None:
    """The singular-margin section of eval.md, margin_bounds.csv and (``plots``) deviation_margin.png."""
    metrics = {name: res["metrics"] for name, res in results.items()}
    bounds = task_margin_bounds(tasks, env_kwargs, path=path_bounds)
    env = make_eval_env(kinematic_settings(env_kwargs))
    margin = env.unwrapped.params.reward_weights.singular_margin
    env.close()
    write_margin_bounds(bounds, out / "margin_bounds.csv")
    report = out / "eval.md"
    atomic_write_text(report, report.read_text() + margin_markdown(metrics, bounds, margin))
    if plots:
        plot_deviation_vs_margin(metrics, out / "deviation_margin.png", margin=margin,
                                 title=f"{title}: deviation against singular margin, {len(tasks)} tasks")


def _return_section(results: Mapping[str, dict], tasks: Sequence[Mapping], out: Path, *, env_kwargs: Mapping,
                    progress: bool | IO[str]) -> None:
    """The return-bound section of eval.md and return_bounds.csv, for ``tasks`` (the suite's first ones)."""
    from agents.evaluation.return_bounds import return_bounds_markdown, task_return_bounds, write_return_bounds

    stream = progress if hasattr(progress, "write") else sys.stderr if progress else None
    rows = task_return_bounds(tasks, env_kwargs, progress=stream)
    returns = {name: [e.episode_return for e in res["episodes"][:len(tasks)]] for name, res in results.items()}
    write_return_bounds(rows, out / "return_bounds.csv", returns)
    report = out / "eval.md"
    atomic_write_text(report, report.read_text() + return_bounds_markdown(rows, returns))


def _frontier(agents: Sequence, results: Mapping[str, dict], tasks: Sequence[Mapping], out: Path, *,
              env_kwargs: Mapping, backend: str | None, seed: int, speeds: Sequence[float], plots: bool,
              progress: bool | IO[str], backend_name: str) -> dict:
    """Run the classical frontier beside the evaluated agents; append its section to eval.md, plot it."""

    classical = frontier_agents(speeds, backend=backend_name)
    todo = [a for a in classical if a.name not in results]
    ran = run_agents(todo, tasks, env_kwargs=env_kwargs, backend=backend, seed=seed, progress=progress) if todo else {}
    metrics = {name: res["metrics"] for name, res in {**results, **ran}.items()}
    models = [a for a in agents if isinstance(a, ModelAgent)]
    points = frontier_points(metrics, [*models, *classical])
    model_names = [a.name for a in models]
    env = make_eval_env(env_kwargs, backend)
    control_period = env.unwrapped.control_period
    env.close()
    report = out / "eval.md"
    atomic_write_text(report, report.read_text() + "\n" + frontier_markdown(points, model_names,
                                                                            control_period=control_period))
    if plots:
        plot_frontier(points, out, control_period=control_period, models=model_names,
                      title=f"speed–accuracy frontier, {len(tasks)} tasks, backend {backend_name}")
    return {"frontier": points, "dominated_by": dominance_labels(points, model_names)}


def _paper_case_animations(agents: Sequence, out: Path, *, env_kwargs: Mapping, backend: str | None,
                           seed: int) -> list[Path]:
    """A GIF per paper case and agent, listed in a section of eval.md."""
    lines, written = ["", "## The paper's cases, animated", ""], []
    links: dict[int, list[str]] = {k: [] for k in range(len(PAPER_CASES))}
    for agent in agents:  # each in the env of its own action mode
        env = make_eval_env({**agent_env_kwargs(env_kwargs, agent), "render_mode": "rgb_array"}, backend)
        try:
            for k, case in enumerate(PAPER_CASES):
                name = f"case{k}_{agent.name.replace('/', '_')}.gif"
                written.append(animate_episode(env, agent, case, out / name, seed=seed))
                links[k].append(f"[{agent.name}]({name})")
        finally:
            env.close()
    for k, case in enumerate(PAPER_CASES):
        lines.append(f"- case {k} ({case['q_initial']} -> {case['q_goal']}): " + ", ".join(links[k]))
    report = out / "eval.md"
    atomic_write_text(report, report.read_text() + "\n".join(lines) + "\n")
    return written


def _paper_case_plots(agents: Sequence, results: Mapping[str, dict], tasks: Sequence[Mapping], out: Path, *,
                      env_kwargs: Mapping, backend: str | None, seed: int) -> list[Path]:
    """Plots of the paper's first case (taken from ``results`` when it is in the task set, else run now)."""
    case = PAPER_CASES[0]
    index = next((i for i, t in enumerate(tasks) if t == case), None)
    if index is not None:
        records = {name: res["episodes"][index] for name, res in results.items()}
    else:
        records = {}
        for agent in agents:  # each in the env of its own action mode
            env = make_eval_env(agent_env_kwargs(env_kwargs, agent), backend)
            try:
                records[agent.name] = run_episode(env, agent, case, 0, seed=seed)
            finally:
                env.close()
    env = make_eval_env(env_kwargs, backend)
    control_period = env.unwrapped.control_period
    env.close()
    return plot_case(records, out, control_period=control_period,
                     title=f"paper case {case['q_initial']} -> {case['q_goal']}")
