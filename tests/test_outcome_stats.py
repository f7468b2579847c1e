"""tools.studies.outcome_stats against known values: Wilson intervals by hand, McNemar against scipy's binomtest,
the paired bootstrap seeded and dropping NaN pairs, and runs paired by (world, seed)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from tools.studies.outcome_stats import (
    mcnemar_exact,
    pair_runs,
    paired_bootstrap,
    seed_spread,
    wilson_interval,
)


def test_wilson_interval_matches_hand_computed_values():
    # 8 of 10, z = 1.96: centre (0.8 + 0.19208) / 1.38416, half 1.96 * sqrt(0.016 + 0.009604) / 1.38416
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4902, abs=1e-4)
    assert high == pytest.approx(0.9433, abs=1e-4)
    low, high = wilson_interval(0, 20)
    assert low == 0.0 and high == pytest.approx(0.1611, abs=1e-4)  # stays in [0, 1], unlike p +- z se
    low, high = wilson_interval(20, 20)
    assert high == 1.0 and low == pytest.approx(0.8389, abs=1e-4)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(11, 10)


def test_wilson_interval_narrows_with_z():
    assert wilson_interval(5, 10, z=1.0)[0] > wilson_interval(5, 10, z=1.96)[0]


def test_mcnemar_counts_and_exact_p_match_binomtest():
    a = [True] * 5 + [True] * 7 + [False] * 2 + [False] * 6
    b = [True] * 5 + [False] * 7 + [True] * 2 + [False] * 6
    out = mcnemar_exact(a, b)
    assert (out["both"], out["only_a"], out["only_b"], out["neither"]) == (5, 7, 2, 6)
    assert out["p_value"] == pytest.approx(stats.binomtest(7, 9, 0.5).pvalue)
    assert out["p_value"] == pytest.approx(0.1796875)  # 2 * (C(9,0)+C(9,1)+C(9,2)) / 2**9
    assert mcnemar_exact(b, a)["p_value"] == pytest.approx(out["p_value"])


def test_mcnemar_without_discordant_pairs_is_one_and_lengths_must_match():
    assert mcnemar_exact([True, False], [True, False])["p_value"] == 1.0
    with pytest.raises(ValueError):
        mcnemar_exact([True], [True, False])


def test_paired_bootstrap_is_seeded_drops_nan_pairs_and_covers_the_mean():
    rng = np.random.default_rng(1)
    b = rng.normal(0.0, 1.0, 60)
    a = b + 0.5 + rng.normal(0.0, 0.2, 60)
    a[3] = math.nan
    b[7] = math.nan
    out = paired_bootstrap(a, b, n_resamples=4000, seed=3)
    keep = ~(np.isnan(a) | np.isnan(b))
    assert out["n"] == 58
    assert out["mean_difference"] == pytest.approx(float(np.mean(a[keep] - b[keep])))
    assert out["low"] < out["mean_difference"] < out["high"]
    se = float(np.std(a[keep] - b[keep], ddof=1) / math.sqrt(58))
    assert out["high"] - out["low"] == pytest.approx(2 * 1.96 * se, rel=0.15)
    assert paired_bootstrap(a, b, n_resamples=4000, seed=3) == out
    assert paired_bootstrap(a, b, n_resamples=4000, seed=4) != out


def test_paired_bootstrap_constant_difference_and_empty():
    out = paired_bootstrap([3.0, 4.0, 5.0], [1.0, 2.0, 3.0], n_resamples=100)
    assert out == {"mean_difference": 2.0, "low": 2.0, "high": 2.0, "n": 3}
    empty = paired_bootstrap([math.nan], [1.0])
    assert empty["n"] == 0 and math.isnan(empty["mean_difference"])


def test_pair_runs_keeps_shared_keys_sorted():
    a = {("w2", 0): "a20", ("w1", 1): "a11", ("w1", 0): "a10"}
    b = {("w1", 0): "b10", ("w2", 0): "b20", ("w3", 0): "b30"}
    assert pair_runs(a, b) == [(("w1", 0), "a10", "b10"), (("w2", 0), "a20", "b20")]


def test_seed_spread():
    out = seed_spread({0: 0.8, 1: 0.9})
    assert out["n"] == 2 and out["min"] == 0.8 and out["max"] == 0.9
    assert out["std"] == pytest.approx(float(np.std([0.8, 0.9], ddof=1)))
    assert math.isnan(seed_spread({0: 0.5})["std"])
