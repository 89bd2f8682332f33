"""Statistics of a sweep's seeds: the interquartile mean, its bootstrap confidence interval, the probability of
improvement (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice").

Why not ``rliable``: it installs beside this project's pins (1.2.0, with ``arch`` 7.2.0) but does not import
under pandas 3 (``arch`` fails with ``TypeError: deprecate_kwarg() missing 1 required positional argument``;
it imports with pandas < 3). The same estimators are a few lines on ``scipy.stats.bootstrap``, which every
install here has. A sweep's runs are one score per seed per configuration — a single "task" — so rliable's
stratified bootstrap (resampling runs within each task) is the ordinary bootstrap over seeds used here.

* :func:`iqm`: the mean of the middle 50 % of the values (``scipy.stats.trim_mean(x, 0.25)``, rliable's
  ``aggregate_iqm`` for one task).
* :func:`iqm_ci`: the percentile bootstrap 95 % interval of the IQM over seeds.
* :func:`probability_of_improvement`: ``P(X > Y) + ½ P(X = Y)`` for a run X of one configuration against a run
  Y of another (the Mann–Whitney statistic over n·m pairs), with its bootstrap interval (both sides resampled).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import stats

__all__ = ["CONFIDENCE", "iqm", "iqm_ci", "probability_of_improvement"]

#: The confidence level of the intervals.
CONFIDENCE = 0.95


def iqm(values: Sequence[float]) -> float:
    """The interquartile mean of ``values`` (the mean after trimming 25 % at each end; with fewer than 4 values the
    trimming removes whole values only where 25 % of them is at least one)."""
    x = _finite(values, "iqm")
    return float(stats.trim_mean(x, 0.25))


def iqm_ci(values: Sequence[float], *, reps: int = 2000, seed: int = 0) -> tuple[float, float]:
    """The percentile bootstrap ``CONFIDENCE`` interval of :func:`iqm` over ``values`` (one per seed).

    One value gives the degenerate interval ``(v, v)``; equal values too."""
    x = _finite(values, "iqm_ci")
    if len(x) < 2 or np.all(x == x[0]):
        return float(x[0]), float(x[0])
    res = stats.bootstrap((x,), lambda s, axis=-1: stats.trim_mean(s, 0.25, axis=axis), n_resamples=reps,
                          confidence_level=CONFIDENCE, method="percentile", random_state=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def probability_of_improvement(x: Sequence[float], y: Sequence[float], *, higher_is_better: bool = True,
                               reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """``(P(X better than Y), ci_low, ci_high)`` for runs ``x`` of one configuration and ``y`` of another.

    ``P = mean over all pairs of [x_i better than y_j] + ½ [x_i = y_j]``; the interval resamples ``x`` and ``y``
    independently (percentile bootstrap, ``CONFIDENCE``). With one run on a side there is no spread to resample:
    the interval is the point, as :func:`iqm_ci`'s for one value."""
    a, b = _finite(x, "probability_of_improvement"), _finite(y, "probability_of_improvement")
    sign = 1.0 if higher_is_better else -1.0

    def poi(u: np.ndarray, v: np.ndarray, axis: int = -1) -> np.ndarray:
        d = sign * (np.expand_dims(u, -1) - np.expand_dims(v, -2))  # (..., n, m)
        return ((d > 0).mean(axis=(-2, -1)) + 0.5 * (d == 0).mean(axis=(-2, -1)))

    point = float(poi(a, b))
    if len(a) < 2 or len(b) < 2:
        return point, point, point
    res = stats.bootstrap((a, b), poi, n_resamples=reps, confidence_level=CONFIDENCE, method="percentile",
                          paired=False, vectorized=True, random_state=np.random.default_rng(seed))
    return point, float(res.confidence_interval.low), float(res.confidence_interval.high)


def _finite(values: Sequence[float], what: str) -> np.ndarray:
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size == 0 or not np.isfinite(x).all():
        raise ValueError(f"{what} needs one or more finite values, got {list(np.asarray(values).ravel())!r}")
    return x
