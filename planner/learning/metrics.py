"""Classification and ranking metrics used by evaluation: AUROC, macro P/R/F1, confusion, CIs.

Implemented here (a few lines each) so the project needs no scikit-learn.
"""

from __future__ import annotations

import numpy as np


def auroc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve by the rank-sum (Mann-Whitney U) formula, ties counted half.

    Returns NaN when only one class is present (the AUROC is undefined then).
    """
    scores = np.asarray(scores, dtype=np.float64).ravel()
    labels = np.asarray(labels).astype(bool).ravel()
    n_pos = int(labels.sum())
    n_neg = labels.size - n_pos
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    ranks = np.empty(scores.size, dtype=np.float64)
    sorted_scores = scores[order]
    # average rank over each run of tied scores (1-based ranks)
    starts = np.r_[0, np.flatnonzero(np.diff(sorted_scores)) + 1]
    ends = np.r_[starts[1:], scores.size]
    avg = (starts + ends + 1) / 2.0
    ranks[order] = np.repeat(avg, ends - starts)
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def reliability(prob: np.ndarray, true: np.ndarray, bins: int = 10) -> dict:
    """Reliability of a binary head: per equal-width probability bin the mean prediction, the observed
    frequency and the count, and the expected calibration error (count-weighted mean |gap|)."""
    prob, true = np.asarray(prob, float).ravel(), np.asarray(true, float).ravel()
    which = np.minimum((prob * bins).astype(int), bins - 1)
    count = np.bincount(which, minlength=bins)
    filled = count > 0
    mean_prob = np.bincount(which, prob, bins)[filled] / count[filled]
    frequency = np.bincount(which, true, bins)[filled] / count[filled]
    ece = float(np.sum(count[filled] * np.abs(mean_prob - frequency)) / max(len(prob), 1))
    return {
        "mean_prob": mean_prob.tolist(),
        "frequency": frequency.tolist(),
        "count": count[filled].tolist(),
        "ece": ece,
    }


def top_label_reliability(probs: np.ndarray, true: np.ndarray, bins: int = 10) -> dict:
    """Reliability of a categorical head's top label: its predicted probability (the confidence) against
    whether it was the true class, as `reliability` bins them (confidence ECE)."""
    probs, true = np.asarray(probs, float), np.asarray(true).astype(int)
    return reliability(probs.max(-1), probs.argmax(-1) == true, bins)


def confusion_matrix(true: np.ndarray, pred: np.ndarray, num_classes: int) -> np.ndarray:
    """Counts (num_classes, num_classes): rows are the true class, columns the predicted one."""
    idx = np.asarray(true, dtype=np.int64) * num_classes + np.asarray(pred, dtype=np.int64)
    return np.bincount(idx.ravel(), minlength=num_classes * num_classes).reshape(num_classes, num_classes)


def per_class_f1(cm: np.ndarray) -> np.ndarray:
    """F1 of each class from a confusion matrix (rows true), or from a (..., C, C) stack of them;
    0 where a class is neither present nor predicted."""
    cm = np.asarray(cm, dtype=np.float64)
    support = cm.sum(-1) + cm.sum(-2)
    tp = np.diagonal(cm, axis1=-2, axis2=-1)
    return np.divide(2 * tp, support, out=np.zeros_like(tp), where=support > 0)


def classification_report(true: np.ndarray, pred: np.ndarray, num_classes: int) -> dict:
    """Accuracy and macro precision/recall/F1 over the classes present in `true` or `pred`.

    A class neither present nor predicted carries no information and is left out of the
    macro average (as scikit-learn does by default); one predicted but absent scores 0.
    """
    cm = confusion_matrix(true, pred, num_classes).astype(np.float64)
    tp = np.diag(cm)
    support = cm.sum(1)
    predicted = cm.sum(0)
    used = (support + predicted) > 0
    precision = np.divide(tp, predicted, out=np.zeros_like(tp), where=predicted > 0)
    recall = np.divide(tp, support, out=np.zeros_like(tp), where=support > 0)
    f1 = per_class_f1(cm)
    total = cm.sum()
    return {
        "accuracy": float(tp.sum() / total) if total else float("nan"),
        "macro_precision": float(precision[used].mean()) if used.any() else float("nan"),
        "macro_recall": float(recall[used].mean()) if used.any() else float("nan"),
        "macro_f1": float(f1[used].mean()) if used.any() else float("nan"),
    }


def grouped_bootstrap_ci(
    values: np.ndarray, groups: np.ndarray, reps: int = 1000, level: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """Mean of `values` with a percentile bootstrap CI that resamples whole groups (episodes).

    Frames of one episode are correlated, so resampling episodes rather than frames keeps
    the interval honest. Returns (mean, low, high).
    """
    values = np.asarray(values, dtype=np.float64).ravel()
    _, inverse = np.unique(np.asarray(groups).ravel(), return_inverse=True)
    sums = np.bincount(inverse, weights=values)
    counts = np.bincount(inverse).astype(np.float64)
    pick = _group_resample_counts(sums.size, reps, seed)
    low, high = _interval(pick @ sums / (pick @ counts), level)
    return float(values.mean()), low, high


def group_confusions(
    true: np.ndarray, pred: np.ndarray, groups: np.ndarray, num_classes: int
) -> tuple[np.ndarray, np.ndarray]:
    """Sorted group ids (G,) and one confusion matrix per group (G, C, C): what a grouped bootstrap resamples."""
    ids, inverse = np.unique(np.asarray(groups).ravel(), return_inverse=True)
    cell = np.asarray(true, dtype=np.int64).ravel() * num_classes + np.asarray(pred, dtype=np.int64).ravel()
    counts = np.bincount(inverse * num_classes**2 + cell, minlength=ids.size * num_classes**2)
    return ids, counts.reshape(ids.size, num_classes, num_classes)


def macro_f1_of_confusions(cm: np.ndarray) -> np.ndarray:
    """Macro F1 of each confusion matrix in a (..., C, C) stack, by `classification_report`'s rule."""
    cm = np.asarray(cm, dtype=np.float64)
    used = (cm.sum(-1) + cm.sum(-2)) > 0
    return per_class_f1(cm).sum(-1) / np.maximum(used.sum(-1), 1)


def bootstrap_macro_f1(
    confusions: np.ndarray, reps: int = 1000, level: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """Macro F1 of per-group confusions (G, C, C) with a percentile CI that resamples whole groups.

    Returns (F1 on all groups, low, high).
    """
    pick = _group_resample_counts(confusions.shape[0], reps, seed)
    low, high = _interval(macro_f1_of_confusions(np.tensordot(pick, confusions, axes=1)), level)
    return float(macro_f1_of_confusions(confusions.sum(0))), low, high


def paired_f1_difference(
    a: np.ndarray, b: np.ndarray, reps: int = 1000, level: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """Macro F1 of b minus that of a on the same groups, with a paired grouped-bootstrap CI."""
    if a.shape != b.shape:
        raise ValueError(f"the two models were scored on different groups ({a.shape[0]} vs {b.shape[0]})")
    pick = _group_resample_counts(a.shape[0], reps, seed)
    boot = macro_f1_of_confusions(np.tensordot(pick, b, axes=1)) - macro_f1_of_confusions(
        np.tensordot(pick, a, axes=1)
    )
    low, high = _interval(boot, level)
    return float(macro_f1_of_confusions(b.sum(0)) - macro_f1_of_confusions(a.sum(0))), low, high


def _group_resample_counts(groups: int, reps: int, seed: int) -> np.ndarray:
    """(reps, groups) how often each group is drawn in each bootstrap resample."""
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, groups, size=(reps, groups))
    return np.stack([np.bincount(row, minlength=groups) for row in pick]).astype(np.float64)


def _interval(boot: np.ndarray, level: float) -> tuple[float, float]:
    """Percentile interval of bootstrap values."""
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(boot, [tail, 1.0 - tail])
    return float(low), float(high)
