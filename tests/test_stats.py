"""The intervals behind every [low, high] in the reports, against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from splatsearch.stats import cluster_mean_ci95, format_ci, mcnemar_exact_p, mean_ci95, rate_ci95


def test_wilson_interval_by_hand():
    # 3 of 10: centre (0.3 + 1.96^2/20) / (1 + 1.96^2/10) = 0.355507, half 1.96 sqrt(0.021 + 0.0096037) / 1.38415
    # = 0.247715
    assert rate_ci95([1] * 3 + [0] * 7) == pytest.approx((0.3, 0.10779, 0.60322), abs=1e-5)
    # 1 of 10: the normal approximation gives 0.1 +- 0.196, below 0; Wilson [0.01788, 0.40415]
    assert rate_ci95([0] * 9 + [1]) == pytest.approx((0.1, 0.01788, 0.40415), abs=1e-5)
    assert rate_ci95([0] * 10) == pytest.approx((0.0, 0.0, 3.8415 / 13.8415), abs=1e-5)  # high = z^2 / (n + z^2)
    assert rate_ci95([1.0, 1.0]) == pytest.approx((1.0, 2 / (2 + 1.959964 ** 2), 1.0), abs=1e-6)
    assert all(math.isnan(x) for x in rate_ci95([]))
    with pytest.raises(ValueError, match="mean_ci95"):
        rate_ci95([0.5, 1.0])


def test_bootstrap_interval_of_a_mean():
    values = np.tile(np.arange(10.0), 40)  # mean 4.5, s = 2.876: normal theory 4.5 +- 1.96 s / 20 = +- 0.282
    mean, low, high = mean_ci95(values)
    assert mean == 4.5 and low == pytest.approx(4.5 - 0.282, abs=0.02) and high == pytest.approx(4.5 + 0.282, abs=0.02)
    assert mean_ci95(values) == (mean, low, high)  # seeded: the same report twice
    assert mean_ci95([0.0, 1.0]) == (0.5, 0.0, 1.0)  # resampled means are 0, 0.5 or 1
    assert mean_ci95([0.25] * 5) == (0.25, 0.25, 0.25)
    m, lo, hi = mean_ci95([2.0, None, math.nan, math.inf])
    assert m == 2.0 and math.isnan(lo) and math.isnan(hi)


def test_format():
    assert format_ci(0.28, (0.175, 0.4171)) == "0.280 [0.175, 0.417]"


def test_cluster_interval_by_hand():
    """5 homes of 1 or 2 episodes: the cluster bootstrap's 5^5 equally likely resamples of homes
    (enumerated here) give its exact distribution; the percentile interval is its 2.5% and 97.5% points."""
    import itertools

    values = [1, 0, 1, 1, 0, 0, 1, 1]
    homes = ["a", "b", "b", "c", "d", "d", "e", "e"]  # successes / episodes: a 1/1, b 1/2, c 1/1, d 0/2, e 2/2
    sums, counts = {"a": 1, "b": 1, "c": 1, "d": 0, "e": 2}, {"a": 1, "b": 2, "c": 1, "d": 2, "e": 2}
    exact = np.sort([sum(sums[h] for h in draw) / sum(counts[h] for h in draw)
                     for draw in itertools.product("abcde", repeat=5)])

    def quantile(p):  # the inverse of the exact distribution function
        return exact[math.ceil(p * len(exact)) - 1]

    mean, low, high = cluster_mean_ci95(values, homes, method="percentile")
    assert mean == 0.625  # 5 successes in 8 episodes (the mean of home means would be 0.7)
    assert (quantile(0.025), quantile(0.975)) == (0.25, 1.0)
    assert (low, high) == (pytest.approx(0.25, abs=0.02), 1.0)  # neighbouring support points: 2/9 and 2/7


def _cluster_bca_by_hand(values, homes, n_resamples=200_000, seed=1):
    """Efron's BCa for the mean over items under resampling of whole homes, written out: the bootstrap
    distribution of sum S / sum n over drawn homes, the bias z0 from the share of resamples below the
    estimate, the acceleration from the leave-one-home-out jackknife, and the adjusted percentiles."""
    from scipy.stats import norm

    v, h = np.asarray(values, float), np.asarray(homes)
    labels = sorted(set(h.tolist()))
    sums = np.array([v[h == k].sum() for k in labels])
    counts = np.array([(h == k).sum() for k in labels], float)
    theta = sums.sum() / counts.sum()
    draws = np.random.default_rng(seed).integers(0, len(labels), (n_resamples, len(labels)))
    boot = sums[draws].sum(axis=1) / counts[draws].sum(axis=1)
    z0 = norm.ppf(np.mean(boot < theta))
    jack = np.array([(sums.sum() - sums[i]) / (counts.sum() - counts[i]) for i in range(len(labels))])
    d = jack.mean() - jack
    a = (d ** 3).sum() / (6 * ((d ** 2).sum()) ** 1.5)
    ends = []
    for alpha in (0.025, 0.975):
        z = norm.ppf(alpha)
        ends.append(np.quantile(boot, norm.cdf(z0 + (z0 + z) / (1 - a * (z0 + z)))))
    return theta, *ends


def test_cluster_bca_with_several_episodes_per_home_matches_an_independent_implementation():
    """12 homes of 1-4 episodes with SPL-like values, skewed (a few high): the clustered BCa interval every
    table uses agrees with one written out here to within the bootstrap's own noise; resampling episodes
    instead of homes, or the mean of home means, would not."""
    rng = np.random.default_rng(5)
    sizes = [1, 2, 4, 3, 1, 2, 4, 1, 3, 2, 4, 1]
    homes = [h for h, n in enumerate(sizes) for _ in range(n)]
    level = rng.beta(0.6, 2.0, len(sizes))  # each home's own level: its episodes are correlated
    values = [float(np.clip(level[h] + rng.normal(0, 0.05), 0, 1)) for h in homes]
    mean, low, high = cluster_mean_ci95(values, homes)
    ref_mean, ref_low, ref_high = _cluster_bca_by_hand(values, homes)
    assert mean == pytest.approx(ref_mean, abs=1e-12)
    assert (low, high) == (pytest.approx(ref_low, abs=0.006), pytest.approx(ref_high, abs=0.006))
    _, e_low, e_high = mean_ci95(values)  # episodes as if independent: narrower, off by more than that
    assert abs(e_low - ref_low) > 0.02 or abs(e_high - ref_high) > 0.02


def test_cluster_interval_of_one_episode_per_home_is_the_episode_bootstrap():
    values = [1, 0, 1, 1, 0, 1, 0, 1, 1, 1, 0, 0, 1, 1, 1]
    assert cluster_mean_ci95(values, list(range(len(values)))) == pytest.approx(mean_ci95(values), abs=1e-12)


def test_clustering_widens_the_interval_of_correlated_episodes():
    """Each home's two episodes agree (the same layout decides both): resampling episodes counts 40
    independent outcomes where there are 20, and its interval is too narrow."""
    per_home = [1, 0, 1, 1, 0, 1, 1, 0, 1, 0, 1, 1, 0, 0, 1, 1, 1, 0, 1, 1]
    values = [v for v in per_home for _ in range(2)]
    homes = [h for h in range(20) for _ in range(2)]
    _, lo_e, hi_e = mean_ci95(values)
    mean, lo_c, hi_c = cluster_mean_ci95(values, homes)
    assert mean == pytest.approx(0.65)
    assert hi_c - lo_c > 1.3 * (hi_e - lo_e)  # about sqrt(2) wider
    assert cluster_mean_ci95(values, homes) == (mean, lo_c, hi_c)  # seeded
    assert (lo_c, hi_c) == pytest.approx(mean_ci95(per_home)[1:], abs=1e-12)  # = 20 independent homes


def test_cluster_interval_degenerate_cases():
    assert cluster_mean_ci95([1.0, 0.0, 1.0], ["a", "a", "a"])[0] == pytest.approx(2 / 3)
    assert all(math.isnan(x) for x in cluster_mean_ci95([1.0, 0.0, 1.0], ["a", "a", "a"])[1:])  # one home
    assert cluster_mean_ci95([1.0, 0.0, 1.0, 0.0], ["a", "a", "b", "b"]) == (0.5, 0.5, 0.5)  # equal homes
    assert all(math.isnan(x) for x in cluster_mean_ci95([], []))
    with pytest.raises(ValueError, match="one length"):
        cluster_mean_ci95([1.0, 0.0], ["a"])


def test_mcnemar_exact_against_scipy_binomtest():
    from scipy.stats import binomtest

    for wins in range(0, 13):
        for losses in range(0, 13):
            expected = binomtest(wins, wins + losses, 0.5).pvalue if wins + losses else 1.0
            assert mcnemar_exact_p(wins, losses) == pytest.approx(expected, rel=1e-12)
    assert mcnemar_exact_p(6, 1) == pytest.approx(0.125)  # the old bench's splatsearch - no_nvsm: 6 wins, 1 loss
    with pytest.raises(ValueError):
        mcnemar_exact_p(-1, 2)


def test_format_ci_of_an_undefined_interval():
    assert format_ci(0.75, (math.nan, math.nan)) == "0.750 [-]"
