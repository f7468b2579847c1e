"""AUROC, macro precision/recall/F1, confusion matrix and the episode-bootstrap CI."""

import itertools
import math

import numpy as np
import pytest

from planner.learning.metrics import (
    auroc,
    bootstrap_macro_f1,
    classification_report,
    confusion_matrix,
    group_confusions,
    grouped_bootstrap_ci,
    macro_f1_of_confusions,
    paired_f1_difference,
    per_class_f1,
    reliability,
)


def pairwise_auroc(scores, labels):
    """P(score of a positive > score of a negative), ties counting half, by enumerating pairs."""
    pos = [s for s, y in zip(scores, labels) if y]
    neg = [s for s, y in zip(scores, labels) if not y]
    wins = sum(1.0 if p > n else 0.5 if p == n else 0.0 for p, n in itertools.product(pos, neg))
    return wins / (len(pos) * len(neg))


def test_auroc_matches_pair_counting_with_ties():
    rng = np.random.default_rng(0)
    for _ in range(20):
        scores = rng.integers(0, 5, 40).astype(float)  # many ties
        labels = rng.integers(0, 2, 40)
        assert auroc(scores, labels) == pytest.approx(pairwise_auroc(scores, labels))


def test_auroc_extremes_and_undefined():
    assert auroc([0.1, 0.2, 0.8, 0.9], [0, 0, 1, 1]) == 1.0
    assert auroc([0.9, 0.8, 0.2, 0.1], [0, 0, 1, 1]) == 0.0
    assert math.isnan(auroc([0.1, 0.2], [1, 1]))


def test_classification_report_by_hand():
    true = np.array([0, 0, 1, 1, 2, 2])
    pred = np.array([0, 1, 1, 1, 2, 0])
    r = classification_report(true, pred, num_classes=9)
    # precision: c0 1/2, c1 2/3, c2 1/1; recall: c0 1/2, c1 2/2, c2 1/2; classes 3..8 absent and not predicted
    precision = [0.5, 2 / 3, 1.0]
    recall = [0.5, 1.0, 0.5]
    f1 = [2 * p * q / (p + q) for p, q in zip(precision, recall)]
    assert r["accuracy"] == pytest.approx(4 / 6)
    assert r["macro_precision"] == pytest.approx(np.mean(precision))
    assert r["macro_recall"] == pytest.approx(np.mean(recall))
    assert r["macro_f1"] == pytest.approx(np.mean(f1))
    by_class = per_class_f1(confusion_matrix(true, pred, 9))
    assert by_class[:3] == pytest.approx(f1) and not by_class[3:].any()


def test_confusion_matrix_rows_are_truth():
    cm = confusion_matrix([0, 0, 2], [1, 0, 2], 3)
    assert cm.tolist() == [[1, 1, 0], [0, 0, 0], [0, 0, 1]]


def test_grouped_bootstrap_ci_brackets_mean_and_narrows():
    rng = np.random.default_rng(1)
    small = rng.normal(1.0, 1.0, 100)
    large = rng.normal(1.0, 1.0, 10000)
    m1, lo1, hi1 = grouped_bootstrap_ci(small, np.arange(100) // 10)
    m2, lo2, hi2 = grouped_bootstrap_ci(large, np.arange(10000) // 10)
    assert lo1 <= m1 <= hi1 and lo2 <= m2 <= hi2
    assert hi2 - lo2 < hi1 - lo1
    assert lo2 < 1.0 < hi2


def _noisy_predictions(true: np.ndarray, error_rate: float, rng: np.random.Generator) -> np.ndarray:
    wrong = rng.random(true.size) < error_rate
    return np.where(wrong, rng.integers(0, 9, true.size), true)


def test_group_confusions_add_up_and_give_classification_reports_macro_f1():
    rng = np.random.default_rng(0)
    true = rng.integers(0, 7, 500)  # classes 7 and 8 never true ...
    pred = np.where(rng.random(500) < 0.7, true, rng.integers(0, 8, 500))  # ... and 8 never predicted
    groups = rng.integers(0, 20, 500) * 3
    ids, per_group = group_confusions(true, pred, groups, 9)
    assert list(ids) == sorted(set(groups)) and per_group.shape == (len(ids), 9, 9)
    assert np.array_equal(per_group.sum(0), confusion_matrix(true, pred, 9))
    assert np.array_equal(per_group[1], confusion_matrix(true[groups == ids[1]], pred[groups == ids[1]], 9))
    assert macro_f1_of_confusions(per_group.sum(0)) == pytest.approx(
        classification_report(true, pred, 9)["macro_f1"]
    )


def test_bootstrap_macro_f1_brackets_the_value_and_narrows_with_more_groups():
    rng = np.random.default_rng(1)
    widths = []
    for groups in (10, 200):
        true = rng.integers(0, 9, groups * 50)
        _, per_group = group_confusions(
            true, _noisy_predictions(true, 0.3, rng), np.arange(true.size) // 50, 9
        )
        f1, low, high = bootstrap_macro_f1(per_group)
        assert low < f1 < high
        widths.append(high - low)
    assert widths[1] < widths[0] / 3


def test_paired_difference_is_zero_for_one_model_and_sees_a_small_consistent_gain():
    rng = np.random.default_rng(2)
    true = rng.integers(0, 9, 40 * 60)
    groups = np.arange(true.size) // 60
    worse = _noisy_predictions(true, 0.35, rng)
    better = np.where(rng.random(true.size) < 0.06, true, worse)  # fixes ~4% of the samples, breaks none
    _, a = group_confusions(true, worse, groups, 9)
    _, b = group_confusions(true, better, groups, 9)
    assert paired_f1_difference(a, a) == (0.0, 0.0, 0.0)
    diff, low, high = paired_f1_difference(a, b)
    assert 0 < low < diff < high
    f1_a, low_a, high_a = bootstrap_macro_f1(a)
    f1_b, low_b, high_b = bootstrap_macro_f1(b)
    assert diff == pytest.approx(f1_b - f1_a)
    assert low_b < high_a  # each model's own interval overlaps the other's: only the paired one sees the gain
    with pytest.raises(ValueError, match="different groups"):
        paired_f1_difference(a, b[:-1])


def test_reliability_bins_and_expected_calibration_error_by_hand():
    prob = np.array([0.05, 0.05, 0.15, 0.95, 0.95, 0.95, 0.95])
    true = np.array([0, 1, 0, 1, 1, 1, 0])
    rel = reliability(prob, true, bins=10)
    assert rel["count"] == [2, 1, 4] and rel["frequency"] == pytest.approx([0.5, 0.0, 0.75])
    assert rel["ece"] == pytest.approx((2 * 0.45 + 1 * 0.15 + 4 * 0.2) / 7)
    calibrated = np.random.default_rng(0).uniform(size=200_000)
    outcome = np.random.default_rng(1).uniform(size=calibrated.size) < calibrated
    assert reliability(calibrated, outcome)["ece"] < 0.01
    assert reliability(np.clip(calibrated + 0.2, 0, 1), outcome)["ece"] > 0.15
