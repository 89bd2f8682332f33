"""Evaluation as a library: trained models vs the paper's geometric plan vs CLIK, on the same tasks.

    from agents.evaluation import evaluate

    result = evaluate(["runs/ppo-0/model.zip"], ["geometric", "clik"], out="eval-ppo-0")
    result["agents"]["model"]["success_rate"]

Modules, in data-flow order: :mod:`~agents.evaluation.tasks` (the default suite, task files),
:mod:`~agents.evaluation.agents` (the agents: models and the baseline trackers), :mod:`~agents.evaluation.episodes`
(the episode runner and the metrics), :mod:`~agents.evaluation.report` (tables, CSVs, plots),
:mod:`~agents.evaluation.runner` (:func:`evaluate`), and :mod:`~agents.evaluation.curves` (learning curves of
run folders). ``scripts/evaluate.py`` and ``scripts/plot_learning_curves.py`` are the command lines over it.
"""

from agents.evaluation.agents import BASELINES, DEFAULT_BASELINES, ModelAgent, build_agents
from agents.evaluation.episodes import METRICS, EpisodeRecord, make_eval_env, run_agents, run_episode, summarize
from agents.evaluation.report import plot_case, record_video, report_folder, write_report
from agents.evaluation.runner import evaluate
from agents.evaluation.tasks import DEFAULT_N_TASKS, DEFAULT_SEED, PAPER_CASES, check_tasks, default_tasks, load_tasks

__all__ = ["BASELINES", "DEFAULT_BASELINES", "DEFAULT_N_TASKS", "DEFAULT_SEED", "METRICS", "PAPER_CASES", "EpisodeRecord",
           "ModelAgent", "build_agents", "check_tasks", "default_tasks", "evaluate", "load_tasks", "make_eval_env",
           "plot_case", "record_video", "report_folder", "run_agents", "run_episode", "summarize", "write_report"]
