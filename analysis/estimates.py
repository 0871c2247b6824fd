"""Confidence intervals of a mean and of a proportion: the two estimates every table and figure
prints, in one small module so that figures and power need not import the tests."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy import stats as sps


def mean_ci(values: Sequence[float], level: float = 0.95) -> tuple[float, float]:
    """t-based confidence interval of the mean (NaN for fewer than 2 values)."""
    x = np.asarray([v for v in values if v is not None and np.isfinite(v)], float)
    if len(x) < 2:
        return (math.nan, math.nan)
    m, se = x.mean(), x.std(ddof=1) / math.sqrt(len(x))
    h = sps.t.ppf(0.5 + level / 2, len(x) - 1) * se
    return (float(m - h), float(m + h))


def wilson_ci(successes: float, total: float, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (statsmodels proportion_confint)."""
    from statsmodels.stats.proportion import proportion_confint

    if total <= 0:
        return (math.nan, math.nan)
    lo, hi = proportion_confint(successes, total, alpha=1 - level, method="wilson")
    return (float(lo), float(hi))
