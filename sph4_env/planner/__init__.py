"""The paper's geometric straight-path generator: the expert plan of every task.

:func:`plan` / :func:`plan_batch` compute the joints of ``n_div + 1`` points of the segment from
``FK(q_initial)`` to ``FK(q_goal)`` with the paper's closed-form geometry (eq. 21–34, re-planning included);
:func:`plan_report` says what a plan does to a real arm. :mod:`sph4_env.planner.straight_path` documents the
equations and what was reconstructed from the OCR'd paper. Command line: ``python -m sph4_env.planner``.
"""

from .straight_path import MAX_N_DIV, BatchPlan, Plan, plan, plan_batch, plan_report

__all__ = ["MAX_N_DIV", "BatchPlan", "Plan", "plan", "plan_batch", "plan_report"]
