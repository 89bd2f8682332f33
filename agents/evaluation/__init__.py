"""Evaluation as a library: trained models vs the paper's geometric plan vs CLIK, on the same tasks.

    from agents.evaluation import evaluate

    result = evaluate(["runs/ppo-0/model.zip"], ["geometric", "clik"], out="eval-ppo-0")
    result["agents"]["model"]["success_rate"]

Modules, in data-flow order: :mod:`~agents.evaluation.tasks` (the default suite, task files),
:mod:`~agents.evaluation.agents` (the agents: models and the baseline trackers), :mod:`~agents.evaluation.episodes`
(the episode runner and the metrics), :mod:`~agents.evaluation.report` (tables, CSVs, plots),
:mod:`~agents.evaluation.runner` (:func:`evaluate`), and :mod:`~agents.evaluation.curves` (learning curves of
run folders); :mod:`~agents.evaluation.defaults` holds the names and defaults the command lines offer (the
baselines, the default suite). ``scripts/evaluate.py`` and ``scripts/plot_learning_curves.py`` are the command lines
over it.

The names below are loaded on first use (``from agents.evaluation import evaluate`` imports the runner then), so
that a command's parser can import :mod:`~agents.evaluation.defaults` on a core install (no stable-baselines3, no
yaml) and ``--help`` works there.
"""

from __future__ import annotations

from agents.support.identity import require_own_package

require_own_package()  # refuse to load under another distribution's 'agents' (agents.support.identity)

from agents.support.lazy import lazy_names

#: Where each name of :data:`__all__` is defined: loaded on first use (PEP 562), so that importing one light
#: submodule (:mod:`~agents.evaluation.defaults`, a command's parser) does not load stable-baselines3 or yaml.
_SOURCES = {
    **dict.fromkeys(("BASELINES", "DEFAULT_BASELINES", "DEFAULT_N_TASKS", "DEFAULT_SEED", "PAPER_CASES"),
                    "agents.evaluation.defaults"),
    **dict.fromkeys(("ModelAgent", "build_agents"), "agents.evaluation.agents"),
    **dict.fromkeys(("METRICS", "EpisodeRecord", "make_eval_env", "run_agents", "run_episode", "summarize"),
                    "agents.evaluation.episodes"),
    **dict.fromkeys(("plot_case", "record_video", "report_folder", "write_report"), "agents.evaluation.report"),
    "evaluate": "agents.evaluation.runner",
    **dict.fromkeys(("check_tasks", "default_tasks", "load_tasks"), "agents.evaluation.tasks"),
}
__all__ = ["BASELINES", "DEFAULT_BASELINES", "DEFAULT_N_TASKS", "DEFAULT_SEED", "METRICS", "PAPER_CASES", "EpisodeRecord",
           "ModelAgent", "build_agents", "check_tasks", "default_tasks", "evaluate", "load_tasks", "make_eval_env",
           "plot_case", "record_video", "report_folder", "run_agents", "run_episode", "summarize", "write_report"]


__getattr__, __dir__ = lazy_names(globals(), _SOURCES, __all__)
