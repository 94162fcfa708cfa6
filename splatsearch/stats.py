"""Summary statistics shared by every report: the mean and its 95% confidence interval."""

from __future__ import annotations

import math

import numpy as np


def mean_ci95(values) -> tuple[float, float]:
    """Mean of the finite values and the half-width of its normal-approximation 95% interval
    (nan when undefined: no values, or a single one)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], np.float64)
    if len(v) == 0:
        return math.nan, math.nan
    return float(v.mean()), float(1.96 * v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else math.nan
