"""The intervals behind every [low, high] in the reports, against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from splatsearch.stats import format_ci, mean_ci95, rate_ci95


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
