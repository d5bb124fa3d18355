"""Statistics behind the bench's verdicts: Wilson intervals, quantiles, comparisons."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.stats import empirical_cdf, json_safe, quantile, success_rates_differ, summary, wilson_interval


def _wilson_by_hand(k, n, z=1.959963984540054):
    # Wilson (1927), written out independently of the implementation
    p = k / n
    centre = (k + z * z / 2) / (n + z * z)
    half = z * math.sqrt(n) / (n + z * z) * math.sqrt(p * (1 - p) + z * z / (4 * n))
    return centre - half, centre + half


def test_wilson_interval_matches_hand_computation():
    # 9 of 10 trials within tolerance: p = 0.9, z = 1.96
    # centre = (9 + 1.9208) / 13.8415 = 0.78898, half = 0.19314
    lo, hi = wilson_interval(9, 10)
    assert lo == pytest.approx(0.59585, abs=1e-4)
    assert hi == pytest.approx(0.98212, abs=1e-4)
    for k, n in [(1, 3), (45, 50), (27, 30), (50, 100)]:
        assert wilson_interval(k, n) == pytest.approx(_wilson_by_hand(k, n), abs=1e-12)


def test_wilson_interval_at_100_percent_success_is_not_degenerate():
    # "0.5 deg in 100 % of cases" over 10 trials is still only >= 72 % at 95 %
    lo, hi = wilson_interval(10, 10)
    assert hi == 1.0
    assert lo == pytest.approx(0.7225, abs=1e-4)
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0
    assert hi == pytest.approx(0.2775, abs=1e-4)


def test_wilson_interval_without_trials_knows_nothing():
    assert wilson_interval(0, 0) == (0.0, 1.0)


@pytest.mark.parametrize("k,n", [(-1, 5), (6, 5), (0, -1)])
def test_wilson_interval_rejects_impossible_counts(k, n):
    with pytest.raises(ValueError):
        wilson_interval(k, n)


@given(n=st.integers(1, 5000), frac=st.floats(0, 1), conf=st.sampled_from([0.8, 0.9, 0.95, 0.99]))
def test_wilson_interval_contains_observed_rate_and_stays_in_unit_interval(n, frac, conf):
    k = int(round(frac * n))
    lo, hi = wilson_interval(k, n, conf)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


@given(n=st.integers(1, 500), frac=st.floats(0, 1))
def test_wilson_interval_narrows_with_more_trials_and_widens_with_confidence(n, frac):
    k = int(round(frac * n))
    lo1, hi1 = wilson_interval(k, n)
    lo4, hi4 = wilson_interval(4 * k, 4 * n)
    assert hi4 - lo4 < hi1 - lo1
    lo99, hi99 = wilson_interval(k, n, 0.99)
    assert lo99 <= lo1 and hi99 >= hi1


def test_success_rates_differ_only_when_intervals_do_not_overlap():
    assert success_rates_differ(20, 20, 5, 20)  # [0.84, 1] vs [0.11, 0.47]
    assert not success_rates_differ(9, 10, 8, 10)  # a 10 % gap over 10 trials is noise
    assert not success_rates_differ(5, 5, 0, 0)  # no trials: nothing is significant


@given(k1=st.integers(0, 60), n1=st.integers(0, 60), k2=st.integers(0, 60), n2=st.integers(0, 60))
@settings(max_examples=200)
def test_success_rate_comparison_is_symmetric(k1, n1, k2, n2):
    k1, k2 = min(k1, n1), min(k2, n2)
    assert success_rates_differ(k1, n1, k2, n2) == success_rates_differ(k2, n2, k1, n1)


def test_quantiles_use_numpy_linear_interpolation_and_ignore_nan():
    x = [1.0, 2.0, 3.0, 4.0, np.nan]
    assert quantile(x, 0.9) == pytest.approx(3.7)  # (n-1) q = 2.7 -> 3 + 0.7
    assert quantile(x, 0.5) == pytest.approx(2.5)
    assert math.isnan(quantile([], 0.9))
    s = summary(x, ("n", "mean", "median", "p90", "p95", "max"))
    assert s == pytest.approx({"n": 4, "mean": 2.5, "median": 2.5, "p90": 3.7, "p95": 3.85, "max": 4.0})
    assert math.isnan(summary([], ("median",))["median"])


def test_empirical_cdf_plateaus_at_fraction_that_happened():
    x, f = empirical_cdf([0.5, np.nan, 0.2, np.inf])
    assert list(x) == [0.2, 0.5]
    assert list(f) == [0.25, 0.5]


def test_json_safe_turns_nan_into_null_and_numpy_into_builtins():
    out = json_safe({"a": np.float64("nan"), "b": np.int64(3), "c": (np.bool_(True), 1.5), 4: np.array([1.0])})
    assert out == {"a": None, "b": 3, "c": [True, 1.5], "4": [1.0]}
    assert type(out["b"]) is int and type(out["c"][0]) is bool
