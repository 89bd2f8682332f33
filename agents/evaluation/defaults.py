"""The evaluation's names and defaults: which baselines there are, which run by default, the default suite's size
and seed, and the paper's cases.

They live apart from :mod:`~agents.evaluation.agents` and :mod:`~agents.evaluation.tasks` (which import what a
model and a task need: stable-baselines3, yaml, the planner) so that a command's parser (``sph4-evaluate``,
``sph4-render-episode``) offers them as choices and defaults on a core install, where ``--help`` must work without
the train extra. Those modules, and :mod:`agents.evaluation`, re-export them under the same names.
"""

from __future__ import annotations

from agents.trackers.factory import TRACKERS

__all__ = ["BASELINES", "DEFAULT_BASELINES", "DEFAULT_N_TASKS", "DEFAULT_SEED", "PAPER_CASES"]

#: The baselines an evaluation can run beside the models: the trackers (:data:`agents.trackers.TRACKERS`) and
#: ``random`` (uniformly random actions: the normalized score's 0, :mod:`agents.evaluation.scores`).
BASELINES = (*TRACKERS, "random")
#: The baselines an evaluation runs when none are named (``paper_ik_servo``, model-based, is asked for by name).
DEFAULT_BASELINES = ("geometric", "clik", "paper_ik")
#: The seed of the default suite's sampled tasks (:func:`agents.evaluation.tasks.default_tasks`).
DEFAULT_SEED = 2024
#: How many sampled tasks the default suite has besides the paper's two cases.
DEFAULT_N_TASKS = 50
#: The paper's printed cases, [q1 deg, q2 mm, q3 deg, q4 mm].
PAPER_CASES: tuple[dict, ...] = (
    {"q_initial": [100.0, 120.0, 110.0, 30.0], "q_goal": [10.0, 40.0, -15.0, 120.0]},
    {"q_initial": [300.0, 0.0, 80.0, 30.0], "q_goal": [47.0, 400.0, -75.0, 100.0]},
)
