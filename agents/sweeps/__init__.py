"""Sweeps over configurations and seeds (issue 16, in progress): the sweep file (:mod:`agents.sweeps.spec`), the
statistics of its seeds (:mod:`agents.sweeps.stats`) and the report (:mod:`agents.sweeps.report`). The Ray Tune
runner (``scripts/sweep.py``, resume, the ``sweep`` extra) is not written yet."""

from agents.sweeps.report import TrialResult, summarize, write_report
from agents.sweeps.spec import SweepError, SweepSpec, configuration_label, load_sweep, parse_sweep
from agents.sweeps.stats import iqm, iqm_ci, probability_of_improvement

__all__ = ["SweepError", "SweepSpec", "TrialResult", "configuration_label", "iqm", "iqm_ci", "load_sweep",
           "parse_sweep", "probability_of_improvement", "summarize", "write_report"]
