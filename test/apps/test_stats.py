"""Bootstrap intervals, the paired sign-flip test and Holm's correction of the experiment (apps.stats)."""
import itertools

import numpy as np
import pytest
from scipy.stats import wilcoxon

from kmdkl_racing.apps.stats import PERMUTATIONS, Bootstrap, SignFlip, holm, interval, median_interval, paired

B = Bootstrap(confidence=0.95, resamples=2000, seed=0)


def test_the_interval_of_a_rate_has_the_binomial_width():
    rng = np.random.default_rng(1)
    hits = (rng.random(60) < 0.5).astype(float)
    cell = interval(hits, bootstrap=B)
    assert cell["value"] == pytest.approx(hits.mean()) and cell["n"] == 60
    half = 1.96 * np.sqrt(hits.mean() * (1 - hits.mean()) / 60)
    assert (cell["high"] - cell["low"]) / 2 == pytest.approx(half, rel=0.15)
    assert cell["low"] < cell["value"] < cell["high"]


def test_intervals_are_seeded_and_skip_missing_values():
    values = [1.0, 2.0, float("nan"), 4.0, 3.0]
    assert interval(values, bootstrap=B) == interval(values, bootstrap=B)
    assert interval(values, bootstrap=B)["n"] == 4 and interval(values, bootstrap=B)["value"] == pytest.approx(2.5)
    empty = interval([float("nan")], bootstrap=B)
    assert empty["n"] == 0 and np.isnan(empty["value"])
    assert interval([0.0] * 30, bootstrap=B) == {"value": 0.0, "low": 0.0, "high": 0.0, "n": 30}


def test_a_pooled_ratio_weights_units_by_their_counts():
    # per-log squared-error sums and window counts: the pooled MSE is sum / sum
    sums, counts = np.array([1.0, 9.0, 0.0]), np.array([1.0, 3.0, 0.0])
    cell = interval(sums, counts, bootstrap=B)
    assert cell["value"] == pytest.approx(10.0 / 4.0)
    assert cell["low"] >= 1.0 - 1e-12 and cell["high"] <= 3.0 + 1e-12


def test_resampling_keeps_each_stratum_within_itself():
    strata = ["passive"] * 3 + ["aggressive"] * 5
    index = Bootstrap(resamples=50, seed=3).indices(strata)
    assert index.shape == (50, 8)
    assert np.all(index[:, :3] < 3) and np.all(index[:, 3:] >= 3)
    # a stratified resample of two constant strata never moves the mean
    values = [0.0] * 3 + [1.0] * 5
    cell = interval(values, strata=strata, bootstrap=B)
    assert cell["low"] == cell["high"] == pytest.approx(5.0 / 8.0)


def _exact_p(num_a, num_b, den_a, den_b):
    """Two-sided p of the difference of ratios of sums over all 2^n swaps (brute force)."""
    arrays = [np.asarray(v, dtype=float) for v in (num_a, num_b, den_a, den_b)]
    observed = arrays[0].sum() / arrays[2].sum() - arrays[1].sum() / arrays[3].sum()
    reached = 0
    for swaps in itertools.product((False, True), repeat=len(arrays[0])):
        s = np.array(swaps)
        na, nb = np.where(s, arrays[1], arrays[0]), np.where(s, arrays[0], arrays[1])
        da, db = np.where(s, arrays[3], arrays[2]), np.where(s, arrays[2], arrays[3])
        reached += abs(na.sum() / da.sum() - nb.sum() / db.sum()) >= abs(observed) - 1e-12
    return reached / 2.0 ** len(arrays[0])


def test_the_sign_flip_p_agrees_with_the_full_enumeration():
    # 7 units of pooled squared errors over window counts: 128 swap patterns, enumerated by brute force
    num_a, num_b = [3.0, 1.0, 4.0, 1.5, 5.0, 0.9, 2.6], [2.0, 1.2, 2.5, 1.0, 3.0, 1.1, 2.0]
    den_a, den_b = [10.0, 4.0, 12.0, 6.0, 15.0, 3.0, 9.0], [10.0, 5.0, 12.0, 6.0, 14.0, 3.0, 9.0]
    exact = _exact_p(num_a, num_b, den_a, den_b)
    assert 0.01 < exact < 0.5  # neither end: the comparison below is not trivial
    estimate = SignFlip(permutations=PERMUTATIONS, seed=5).p_value(num_a, num_b, den_a, den_b)
    assert estimate == pytest.approx(exact, abs=4 * np.sqrt(exact * (1 - exact) / PERMUTATIONS) + 1e-4)
    assert paired(num_a, num_b, den_a, den_b, bootstrap=B)["p"] == SignFlip().p_value(num_a, num_b, den_a, den_b)


def test_equal_entries_give_p_one_and_a_clear_difference_a_small_p():
    same = paired([1.0, 0.0, 1.0], [1.0, 0.0, 1.0], bootstrap=B)
    assert same["difference"] == 0.0 and same["p"] == 1.0
    counts = np.array([30.0, 12.0, 50.0, 8.0])
    equal = paired([3.0, 1.0, 4.0, 1.0], [3.0, 1.0, 4.0, 1.0], counts, counts, bootstrap=B)
    assert equal["p"] == 1.0 and equal["low"] == equal["high"] == 0.0
    rng = np.random.default_rng(2)
    base = rng.normal(0.0, 1.0, 40)  # large race-to-race spread, the same for both entries
    a, b = base + 0.3 + rng.normal(0, 0.05, 40), base
    result = paired(a, b, bootstrap=B)
    assert result["difference"] == pytest.approx(np.mean(a - b)) and result["n"] == 40
    assert 0.2 < result["low"] < result["high"] < 0.4
    assert result["p"] == pytest.approx(1.0 / (1 + PERMUTATIONS))  # no swap pattern reaches it
    unpaired_a, unpaired_b = interval(a, bootstrap=B), interval(b, bootstrap=B)
    assert unpaired_a["low"] < unpaired_b["high"]  # the separate intervals overlap


def test_no_difference_gives_an_interval_around_zero_and_a_large_p():
    rng = np.random.default_rng(4)
    a, b = rng.normal(0, 1, 30), rng.normal(0, 1, 30)
    result = paired(a, b, bootstrap=B)
    assert result["low"] < 0.0 < result["high"] and result["p"] > 0.05
    assert paired(a, b, bootstrap=B) == result  # seeded
    assert np.isnan(paired([float("nan")], [1.0], bootstrap=B)["p"])  # NaN without pairs


def test_the_test_is_on_the_intervals_statistic_where_per_unit_ratios_disagree():
    # per log: window counts and squared-error sums. A is a little worse on the many short logs and
    # much better on the few long ones, where most windows are: the pooled MSE (ratio of sums) of
    # A is lower, the per-log ratios mostly favour B.
    short, long = 30, 10
    den = np.array([2.0] * short + [200.0] * long)
    num_b = np.array([0.2] * short + [40.0] * long)
    num_a = np.array([0.3] * short + [20.0] * long) * np.linspace(0.95, 1.05, short + long)
    result = paired(num_a, num_b, den, den, bootstrap=B)
    assert result["high"] < 0.0  # the interval says A is lower
    assert result["p"] < 0.05  # and so does the test of the same difference
    per_unit = num_a / den - num_b / den
    old = wilcoxon(per_unit).pvalue  # the former test, on the per-unit ratios
    assert np.median(per_unit) > 0.0 and old > 0.05  # it leaned the other way and showed nothing


def test_holm_on_a_known_vector():
    # sorted 0.01, 0.02, 0.03, 0.04, 0.20 of m = 5: 5*0.01, 4*0.02, 3*0.03 (raised to 0.09: monotone), ...
    adjusted = holm([0.04, 0.01, 0.20, 0.03, 0.02])
    assert adjusted == pytest.approx([0.09, 0.05, 0.20, 0.09, 0.08])
    assert holm([0.5, 0.6]) == pytest.approx([1.0, 1.0])  # capped at 1
    with_gap = holm([0.01, float("nan"), 0.02])  # no pairs: not counted in m
    assert with_gap[0] == pytest.approx(0.02) and np.isnan(with_gap[1]) and with_gap[2] == pytest.approx(0.02)
    assert holm([]) == []


def test_holm_can_reach_alpha_in_the_largest_family_at_the_smallest_p():
    smallest = 1.0 / (1 + PERMUTATIONS)
    assert holm([smallest] * 55)[0] < 0.05  # one open-loop table's 11 x 5 comparisons


def test_pairs_missing_on_either_side_are_left_out():
    result = paired([1.0, float("nan"), 3.0], [0.0, 1.0, float("nan")], bootstrap=B)
    assert result["n"] == 1 and result["difference"] == 1.0


def test_the_median_interval_pools_the_units_values():
    groups = [np.array([1.0, 2.0, 3.0]), np.array([]), np.array([10.0])]
    cell = median_interval(groups, strata=["a", "b", "a"], bootstrap=B)
    assert cell["value"] == 2.5 and cell["n"] == 2
    assert cell["low"] <= cell["value"] <= cell["high"]
