"""Summary statistics shared by every report: a rate or a mean with its 95% confidence interval, and
the paired difference of two agents over the same episodes.

Rates (success over episodes) get the Wilson score interval, which stays inside [0, 1] and keeps its
coverage for few episodes, where the normal approximation p +- 1.96 sqrt(p (1 - p) / n) reaches below
0. Means of other per-item values (SPL, PSNR, ...) and paired differences get scipy's BCa bootstrap
interval (seeded, so a report is reproducible). All return (estimate, low, high); nan where undefined.

Items that come in clusters (navigation episodes of one home: the same layout, the same objects) are not
independent, and an interval that resamples items is too narrow. :func:`cluster_mean_ci95` resamples the
clusters instead, keeping each one's items together. :func:`mcnemar_exact_p` tests a paired difference of
two success rates from its discordant pairs alone.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import stats

Z95 = 1.959963984540054  #: the 97.5% quantile of the standard normal
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0


def rate_ci95(values) -> tuple[float, float, float]:
    """Share of successes among 0/1 values and its Wilson score interval (Wilson 1927):
    (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), z = 1.96. nan for no values."""
    v = _finite(values)
    if not np.isin(v, (0.0, 1.0)).all():
        raise ValueError(f"rate_ci95 takes 0/1 outcomes, got {sorted(set(v.tolist()) - {0.0, 1.0})[:5]}; "
                         "use mean_ci95 for other values")
    n = len(v)
    if n == 0:
        return math.nan, math.nan, math.nan
    p, z2 = float(v.mean()), Z95 ** 2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return p, max(0.0, centre - half), min(1.0, centre + half)


def mean_ci95(values) -> tuple[float, float, float]:
    """Mean of the finite values and its 95% BCa bootstrap interval (:func:`bootstrap_mean_ci95`)."""
    return bootstrap_mean_ci95(_finite(values))


class PairedDifference(NamedTuple):
    """Mean of the per-pair differences a - b, its 95% interval (low, high) and the pairs used."""

    mean: float
    low: float
    high: float
    n: int


def paired_difference_ci95(a, b, seed: int = BOOTSTRAP_SEED, n_resamples: int = BOOTSTRAP_RESAMPLES,
                           clusters=None, method: str = "BCa") -> PairedDifference:
    """Mean of ``a - b`` over pairs (the same episodes) with a paired-bootstrap 95% interval: the
    bootstrap of the differences, so pairs are resampled together (:func:`bootstrap_mean_ci95`); with
    ``clusters`` (one label per pair, e.g. its home), whole clusters of pairs (:func:`cluster_mean_ci95`).
    ``method``: BCa or percentile."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(f"a and b must be 1-D and of one length (pairs), got shapes {a.shape} and {b.shape}")
    if clusters is None:
        clusters = np.arange(len(a))  # one pair per cluster: the plain paired bootstrap
    return PairedDifference(*cluster_mean_ci95(a - b, clusters, seed, n_resamples, method), len(a))


def cluster_mean_ci95(values, clusters, seed: int = BOOTSTRAP_SEED, n_resamples: int = BOOTSTRAP_RESAMPLES,
                      method: str = "BCa") -> tuple[float, float, float]:
    """Mean over items of ``values`` and its 95% cluster-bootstrap interval: the H clusters (``clusters``,
    one label per item) are drawn H times with replacement, each bringing all its items, and the mean of
    each resample is the items' mean, sum_c S_c / sum_c n_c over the drawn clusters (S_c the sum and n_c
    the count of cluster c's items). ``scipy.stats.bootstrap`` over the cluster indices (``method`` BCa or
    percentile, seeded). With one item per cluster it is :func:`bootstrap_mean_ci95`. One cluster: the
    mean and a nan interval (nothing to resample); every cluster mean equal: the zero-width interval."""
    v = np.asarray(values, np.float64)
    labels = np.asarray(clusters)
    if v.ndim != 1 or labels.shape != v.shape:
        raise ValueError(f"values and clusters must be 1-D and of one length, got {v.shape} and {labels.shape}")
    if len(v) == 0:
        return math.nan, math.nan, math.nan
    _, index = np.unique(labels, return_inverse=True)
    sums, counts = np.bincount(index, weights=v), np.bincount(index).astype(np.float64)
    mean = float(sums.sum() / counts.sum())
    if len(sums) == 1:
        return mean, math.nan, math.nan
    if np.allclose(sums / counts, sums[0] / counts[0], rtol=0, atol=1e-15):
        return mean, mean, mean

    def statistic(idx, axis=-1):
        idx = np.asarray(idx, np.intp)
        return sums[idx].sum(axis=axis) / counts[idx].sum(axis=axis)

    ci = stats.bootstrap((np.arange(len(sums)),), statistic, n_resamples=n_resamples, vectorized=True,
                         method=method, rng=np.random.default_rng(seed)).confidence_interval
    return mean, float(ci.low), float(ci.high)


def mcnemar_exact_p(wins: int, losses: int) -> float:
    """Exact (binomial) McNemar test of a paired difference in success: under "no difference" each of the
    n = wins + losses discordant pairs is a win with probability 1/2, and the two-sided p-value is
    min(1, 2 * sum_{k <= min(wins, losses)} C(n, k) / 2^n); 1 for no discordant pair."""
    if wins < 0 or losses < 0:
        raise ValueError(f"wins and losses are counts, got {wins} and {losses}")
    n = wins + losses
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(wins, losses) + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def bootstrap_mean_ci95(v: np.ndarray, seed: int = BOOTSTRAP_SEED, n_resamples: int = BOOTSTRAP_RESAMPLES
                        ) -> tuple[float, float, float]:
    """Mean of ``v`` (1-D) and its 95% BCa bootstrap interval (Efron 1987; ``scipy.stats.bootstrap``,
    deterministic for a fixed ``seed``). Degenerate cases: no values, nan throughout; one value, the mean
    and a nan interval; all values equal, the exact zero-width interval (every resample agrees)."""
    if len(v) == 0:
        return math.nan, math.nan, math.nan
    mean = float(v.mean())
    if len(v) == 1:
        return mean, math.nan, math.nan
    if np.all(v == v[0]):
        return mean, mean, mean
    ci = stats.bootstrap((v,), np.mean, n_resamples=n_resamples, vectorized=True, method="BCa",
                         rng=np.random.default_rng(seed)).confidence_interval
    return mean, float(ci.low), float(ci.high)


def format_ci(value: float, interval) -> str:
    """``0.280 [0.175, 0.417]``: an estimate and its 95% interval (low, high); ``[-]`` where the interval is
    undefined (nan: one item, or one cluster)."""
    low, high = interval
    return f"{value:.3f} [-]" if math.isnan(low) else f"{value:.3f} [{low:.3f}, {high:.3f}]"


def _finite(values) -> np.ndarray:
    return np.asarray([x for x in values if x is not None and np.isfinite(x)], np.float64)
