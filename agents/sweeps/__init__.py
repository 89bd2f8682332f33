"""Sweeps over configurations and seeds on Ray Tune, with the field's statistics.

    from agents.sweeps import load_sweep, run_sweep
    report = run_sweep("configs/sweeps/recipes_analytic.yaml", "sweeps/recipes_analytic")
    report["configs"][0]["metrics"]["success_rate"]          # {"values", "iqm", "ci_low", "ci_high"}

Modules, in data-flow order: :mod:`~agents.sweeps.spec` (the sweep file, checked before any trial),
:mod:`~agents.sweeps.trials` (one trial: a training run in its own folder, idempotent),
:mod:`~agents.sweeps.runner` (the Ray Tune experiments, Ctrl-C and resume), :mod:`~agents.sweeps.stats` (IQM,
bootstrap intervals, probability of improvement) and :mod:`~agents.sweeps.report` (report.json / .md / .png);
:mod:`~agents.sweeps.compare` puts the configurations of several finished sweeps side by side (the suite along
each run, held-out tasks, time to final quality: ``scripts/compare_algorithms.py``).
``scripts/sweep.py`` is the command line over it. Ray is imported only when a sweep runs (the ``sweep`` extra).
"""

from agents.support.identity import require_own_package

require_own_package()  # refuse to load under another distribution's 'agents' (agents.support.identity)

from agents.sweeps.report import TrialResult, summarize, write_report
from agents.sweeps.runner import SweepInterrupted, SweepTrialsFailed, init_ray, run_sweep
from agents.sweeps.spec import SweepError, SweepSpec, configuration_label, load_sweep, parse_sweep
from agents.sweeps.stats import iqm, iqm_ci, probability_of_improvement
from agents.sweeps.trials import read_trials, trial_folder, trial_state

__all__ = ["SweepError", "SweepInterrupted", "SweepSpec", "SweepTrialsFailed", "TrialResult", "configuration_label",
           "init_ray", "iqm", "iqm_ci", "load_sweep", "parse_sweep", "probability_of_improvement", "read_trials", "run_sweep",
           "summarize", "trial_folder", "trial_state", "write_report"]
