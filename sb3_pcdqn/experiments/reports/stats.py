"""The statistics over seeds behind a grid's reports (:mod:`.report`, :mod:`.scaling`, :mod:`.compare`).

Every function takes the seeds' values as a 1-D float array, one value per seed, and returns plain
floats. Nothing here reads or writes files; the resampling functions take their generator's seed
from the caller (each report has its own fixed seed), so that a report of the same runs is
byte-identical. The rules in words:

- *t interval* of a mean: ``mean +- t(0.975, n - 1) * sd / sqrt(n)`` (sample sd, ddof 1); its
  half-width is 0 for fewer than 2 values.
- *IQM* (interquartile mean): ``scipy.stats.trim_mean(x, 0.25)``, which drops ``floor(0.25 * n)``
  values from each end and averages the rest (the plain mean for fewer than 4 values).
- *Percentile bootstrap*: :data:`BOOTSTRAP_RESAMPLES` resamples of the values with replacement, from
  ``numpy.random.default_rng(seed)``; the CI is the 2.5th and 97.5th percentiles of the resampled
  statistic.
- *Median of trials to 90%*: the ordinary median with +infinity for a seed that never got there;
  an infinite median is NaN (no finite number of trials).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

__all__ = [
    "CI_LEVEL",
    "IQM_PROPORTION",
    "BOOTSTRAP_RESAMPLES",
    "t_half_width",
    "t_interval",
    "iqm",
    "iqm_bootstrap_ci",
    "bootstrap_diff_ci",
    "mann_whitney_p",
    "median_trials",
]

CI_LEVEL = 0.95
"""The confidence level of every interval of the reports."""
IQM_PROPORTION = 0.25
"""The share of values :func:`iqm` cuts from each end."""
BOOTSTRAP_RESAMPLES = 10_000
"""Resamples of a percentile bootstrap."""


def t_half_width(values: np.ndarray) -> float:
    """Half-width of the t-based 95% CI of the mean of ``values``: ``t(0.975, n-1) * sd / sqrt(n)``; 0 for n < 2."""
    n = len(values)
    if n < 2:
        return 0.0
    return float(stats.t.ppf(1 - (1 - CI_LEVEL) / 2, n - 1) * values.std(ddof=1) / math.sqrt(n))


def t_interval(values: np.ndarray) -> tuple[float, float]:
    """The t-based 95% CI of the mean of ``values`` (rates), clipped to [0, 1]."""
    mean, half = float(values.mean()), t_half_width(values)
    return max(0.0, mean - half), min(1.0, mean + half)


def iqm(values: np.ndarray) -> float:
    """The interquartile mean of ``values``: ``trim_mean(values, IQM_PROPORTION)``."""
    return float(stats.trim_mean(values, IQM_PROPORTION))


def iqm_bootstrap_ci(values: np.ndarray, *, seed: int, resamples: int = BOOTSTRAP_RESAMPLES) -> tuple[float, float]:
    """95% percentile-bootstrap CI of the IQM of ``values``, resampling them with replacement.

    ``resamples`` resamples of ``len(values)`` values each, drawn as one ``(resamples, n)`` index array
    from a fresh generator seeded with ``seed``.
    """
    rng = np.random.default_rng(seed)
    resampled = values[rng.integers(0, len(values), size=(resamples, len(values)))]
    iqms = stats.trim_mean(resampled, IQM_PROPORTION, axis=1)
    tail = 100 * (1 - CI_LEVEL) / 2
    low, high = np.percentile(iqms, [tail, 100 - tail])
    return float(low), float(high)


def bootstrap_diff_ci(values: np.ndarray, reference: np.ndarray, *, seed: int,
                      resamples: int = BOOTSTRAP_RESAMPLES) -> tuple[float, float]:
    """The 95% percentile-bootstrap CI of ``mean(values) - mean(reference)``, each resampled on its own.

    One generator seeded with ``seed`` draws the ``(resamples, len(values))`` indices of ``values``
    first, then those of ``reference``.
    """
    rng = np.random.default_rng(seed)
    a = values[rng.integers(0, len(values), size=(resamples, len(values)))].mean(axis=1)
    b = reference[rng.integers(0, len(reference), size=(resamples, len(reference)))].mean(axis=1)
    low, high = np.percentile(a - b, [2.5, 97.5])
    return float(low), float(high)


def mann_whitney_p(values: np.ndarray, reference: np.ndarray) -> float:
    """The two-sided Mann-Whitney U test's p-value of ``values`` against ``reference``; 1 when all are equal."""
    if np.ptp(np.concatenate([values, reference])) == 0:
        return 1.0  # every value equal: no evidence of a difference
    return float(stats.mannwhitneyu(values, reference, alternative="two-sided").pvalue)


def median_trials(reach: np.ndarray) -> float:
    """Median of the seeds' trials to 90% (+inf = never); NaN when the median is not finite."""
    median = float(np.median(reach))
    return median if math.isfinite(median) else math.nan
