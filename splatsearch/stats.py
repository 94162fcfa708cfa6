"""Summary statistics shared by every report: the mean and its 95% confidence interval."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


def mean_ci95(values) -> tuple[float, float]:
    """Mean of the finite values and the half-width of its normal-approximation 95% interval
    (nan when undefined: no values, or a single one)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], np.float64)
    if len(v) == 0:
        return math.nan, math.nan
    return float(v.mean()), float(1.96 * v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else math.nan


class PairedDifference(NamedTuple):
    """Mean of the per-pair differences a - b, its 95% interval (low, high) and the pairs used."""

    mean: float
    low: float
    high: float
    n: int


def paired_difference_ci95(a, b, seed: int = 0, n_resamples: int = 9999) -> PairedDifference:
    """Mean of ``a - b`` over pairs (the same episodes) with a paired-bootstrap 95% interval
    (``scipy.stats.bootstrap``, BCa, resampling pairs; deterministic for a fixed ``seed``).

    Degenerate cases: no pairs gives nan throughout; a single pair, the mean and a nan interval
    (undefined); all differences equal, the exact zero-width interval [d, d] (every resample agrees).
    """
    from scipy.stats import bootstrap

    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(f"a and b must be 1-D and of one length (pairs), got shapes {a.shape} and {b.shape}")
    d = a - b
    if len(d) == 0:
        return PairedDifference(math.nan, math.nan, math.nan, 0)
    mean = float(d.mean())
    if len(d) == 1:
        return PairedDifference(mean, math.nan, math.nan, 1)
    if np.all(d == d[0]):
        return PairedDifference(mean, mean, mean, len(d))
    ci = bootstrap((d,), np.mean, n_resamples=n_resamples, vectorized=True, confidence_level=0.95,
                   method="BCa", random_state=seed).confidence_interval
    return PairedDifference(mean, float(ci.low), float(ci.high), len(d))
