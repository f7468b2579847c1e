"""AUROC, macro precision/recall/F1, confusion matrix and the episode-bootstrap CI."""

import itertools
import math

import numpy as np
import pytest

from planner.metrics import auroc, classification_report, confusion_matrix, grouped_bootstrap_ci, per_class_f1


def pairwise_auroc(scores, labels):
    """P(score of a positive > score of a negative), ties counting half, by enumerating pairs."""
    pos = [s for s, l in zip(scores, labels) if l]
    neg = [s for s, l in zip(scores, labels) if not l]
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
