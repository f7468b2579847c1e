"""Per-step evaluation of an ensemble checkpoint on a dataset split, and the OOD check.

For every prediction step (0-based: step 0 is the first future step) it reports event
accuracy and macro precision/recall/F1 over the 9 classes, collision and bumpiness
AUROC, displacement error (m) and bearing error (deg), confusion matrices and per-class F1
at chosen steps, and the mean epistemic uncertainty with a 95% episode-bootstrap CI. It
also reports macro F1 per stride (1, 2, 3 frames per step: the car's speed) and, as a
reference (also per stride), the macro F1 of label persistence: predicting at every step
the label the car has at the window's start, which no camera sees (it is under the car) but
which bounds what the label's own dynamics allow without looking ahead. Step-0 macro F1
carries a 95% CI that resamples whole worlds (episodes of one world are alike), and two
models scored on the same windows are compared by a paired CI of their difference.
Steps without a label (recorded data: event -1, collision/bumpy NaN; docs/dataset.md "Missing
labels") are left out of that head's metrics; a metric with no labelled step at all is NaN, and
`event_labelled` says what share of the scored steps had an event label.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from offroad_types import EVENT_CLASSES
from planner.models.checkpoint import check_camera, load_checkpoint
from planner.learning.data import WindowDataset, WindowSpec
from planner.models.ensemble import Ensemble
from planner.learning.metrics import (
    auroc, bootstrap_macro_f1, classification_report, confusion_matrix, group_confusions, grouped_bootstrap_ci,
    paired_f1_difference, per_class_f1, reliability,
)
from planner.learning.shards import DataError, load_dataset
from planner.learning.training import episodes_of, trained_data

UNCERTAINTY_MEASURES = ("event_mi", "collision_mi", "bumpy_mi", "kl_paide", "bhattacharyya_paide")
MIN_BEARING_DISTANCE_M = 0.1  # below this the true bearing is noise and is left out


@dataclass
class Predictions:
    """Everything evaluation needs from one pass of the ensemble over a split (N samples, H steps)."""

    event_true: np.ndarray  # (N, H)
    event_probs: np.ndarray  # (N, H, C) ensemble mean
    collision_true: np.ndarray
    collision_prob: np.ndarray
    bumpy_true: np.ndarray
    bumpy_prob: np.ndarray
    disp_true: np.ndarray  # (N, H, 2)
    disp_pred: np.ndarray
    uncertainty: dict[str, np.ndarray]  # measure -> (N, H)
    episode: np.ndarray  # (N,) episode index
    stride: np.ndarray  # (N,) frames per step of each window
    event_now: np.ndarray  # (N,) label at the window's start row
    world: np.ndarray  # (N,) world seed of each window's episode: the unit the F1 intervals resample


def select_episodes(info, saved: dict, split: str) -> list:
    """Episodes of `split`; train/val/test need the data the checkpoint was trained on."""
    if split == "all":
        return list(info.episodes)
    if split not in ("train", "val", "test"):
        raise ValueError(f"split must be train, val, test or all, got {split!r}")
    entry = next((e for e in trained_data(saved) if e.get("fingerprint") == info.fingerprint()), None)
    if entry is None:
        raise DataError(
            f"{info.root} is not data this checkpoint was trained on, so its {split} split is unknown; "
            "pass split=all to evaluate on every episode of it"
        )
    episodes = episodes_of(info, entry["split"][split])
    if not episodes:
        raise DataError(f"the {split} split of {info.root} is empty")
    return episodes


def checkpoint_label_rule(saved: dict) -> str:
    """The stride label rule a checkpoint was trained with (checkpoints from before the rule existed: last_frame)."""
    return str(saved.get("label_rule", "last_frame"))


@torch.inference_mode()
def predict_split(ensemble: Ensemble, episodes: list, strides: tuple[int, ...], seed: int, batch_size: int = 64,
                  num_workers: int = 0, label_rule: str = "stride_priority") -> Predictions:
    """Run the ensemble over every window of `episodes` (no augmentation, fixed strides per seed)."""
    spec = WindowSpec(horizon=ensemble.cfg.horizon, strides=strides, image_size=ensemble.cfg.image_size,
                      frames=ensemble.cfg.frames, frame_gap=ensemble.cfg.frame_gap_steps, seed=seed,
                      label_rule=label_rule)
    dataset = WindowDataset(episodes, spec)
    parts: dict[str, list] = {}
    for batch in DataLoader(dataset, batch_size=batch_size, num_workers=num_workers):
        pred = ensemble.predict_batch(batch["image"], batch["actions"], batch["speed"])
        mean = pred.mean()
        values = {
            "event_true": batch["event"], "event_probs": mean["event_probs"],
            "collision_true": batch["collision"], "collision_prob": mean["collision"],
            "bumpy_true": batch["bumpy"], "bumpy_prob": mean["bumpy"],
            "disp_true": batch["displacement"], "disp_pred": mean["displacement"],
            "episode": torch.tensor([episodes[int(p)].index for p in batch["episode"]]),
            "stride": batch["stride"], "event_now": batch["event_now"],
            "world": torch.tensor([episodes[int(p)].world_seed for p in batch["episode"]]),
        }
        values.update({f"u:{k}": v for k, v in pred.uncertainty().items()})
        for k, v in values.items():
            parts.setdefault(k, []).append(v.numpy())
    arrays = {k: np.concatenate(v) for k, v in parts.items()}
    unc = {k[2:]: arrays.pop(k) for k in list(arrays) if k.startswith("u:")}
    return Predictions(uncertainty=unc, **arrays)


def step_metrics(p: Predictions, confusion_steps: tuple[int, ...] = (0, 3, 6)) -> dict:
    """Per-step metric curves, confusion matrices and uncertainty curves with 95% CIs."""
    horizon = p.event_true.shape[1]
    pred_class = p.event_probs.argmax(-1)
    events = p.event_true >= 0  # (N, H) steps with an event label
    coll, bump = ~np.isnan(p.collision_true), ~np.isnan(p.bumpy_true)
    curves: dict[str, list[float]] = {}
    for t in range(horizon):
        ev = events[:, t]
        report = classification_report(p.event_true[ev, t], pred_class[ev, t], len(EVENT_CLASSES))
        for k, v in report.items():
            curves.setdefault(k, []).append(v)
        c, b = coll[:, t], bump[:, t]
        curves.setdefault("collision_auroc", []).append(auroc(p.collision_prob[c, t], p.collision_true[c, t]))
        curves.setdefault("bumpy_auroc", []).append(auroc(p.bumpy_prob[b, t], p.bumpy_true[b, t]))
        curves.setdefault("collision_ece", []).append(
            reliability(p.collision_prob[c, t], p.collision_true[c, t])["ece"] if c.any() else float("nan"))
        err = np.linalg.norm(p.disp_pred[:, t] - p.disp_true[:, t], axis=-1)
        curves.setdefault("displacement_error_m", []).append(float(err.mean()))
        far = np.linalg.norm(p.disp_true[:, t], axis=-1) >= MIN_BEARING_DISTANCE_M
        true_b = np.arctan2(p.disp_true[far, t, 1], p.disp_true[far, t, 0])
        pred_b = np.arctan2(p.disp_pred[far, t, 1], p.disp_pred[far, t, 0])
        diff = np.abs((pred_b - true_b + np.pi) % (2 * np.pi) - np.pi)
        curves.setdefault("bearing_error_deg", []).append(float(np.degrees(diff).mean()) if far.any() else float("nan"))
        now = ev & (p.event_now >= 0)
        for k in np.unique(p.stride):
            rows = ev & (p.stride == k)
            report = classification_report(p.event_true[rows, t], pred_class[rows, t], len(EVENT_CLASSES))
            curves.setdefault(f"macro_f1_stride{k}", []).append(report["macro_f1"])
            rows = now & (p.stride == k)
            persistence = classification_report(p.event_true[rows, t], p.event_now[rows], len(EVENT_CLASSES))
            curves.setdefault(f"persistence_macro_f1_stride{k}", []).append(persistence["macro_f1"])
        persistence = classification_report(p.event_true[now, t], p.event_now[now], len(EVENT_CLASSES))
        curves.setdefault("persistence_macro_f1", []).append(persistence["macro_f1"])
    confusion = {
        str(t): confusion_matrix(p.event_true[events[:, t], t], pred_class[events[:, t], t], len(EVENT_CLASSES)).tolist()
        for t in confusion_steps
        if t < horizon
    }
    class_f1 = {t: dict(zip(EVENT_CLASSES, per_class_f1(np.asarray(cm)).round(4).tolist()))
                for t, cm in confusion.items() if np.asarray(cm).sum() > 0}  # none without event labels
    ev = events[:, 0]
    worlds, by_world = group_confusions(p.event_true[ev, 0], pred_class[ev, 0], p.world[ev], len(EVENT_CLASSES))
    f1, low, high = bootstrap_macro_f1(by_world) if ev.any() else (float("nan"),) * 3
    uncertainty = {}
    for name, values in p.uncertainty.items():
        cis = [grouped_bootstrap_ci(values[:, t], p.episode) for t in range(horizon)]
        uncertainty[name] = {key: [c[i] for c in cis] for i, key in enumerate(("mean", "low", "high"))}
    calibration = {str(t): reliability(p.collision_prob[coll[:, t], t], p.collision_true[coll[:, t], t])
                   for t in sorted({0, horizon - 1})}
    return {"per_step": curves, "event_labelled": float(events.mean()) if events.size else 0.0,
            "confusion": confusion, "collision_calibration": calibration, "per_class_f1": class_f1, "uncertainty": uncertainty,
            "f1_step0_ci": {"f1": f1, "low": low, "high": high},
            "step0_confusion_by_world": {"worlds": worlds.tolist(), "counts": by_world.reshape(len(worlds), len(EVENT_CLASSES) ** 2).tolist()}}


def compare_step0_f1(reference: dict, other: dict) -> dict | None:
    """Step-0 macro F1 of `other` minus `reference` (two `evaluate_checkpoint` results) with a paired
    95% CI that resamples worlds; None when they were not scored on the same windows.
    """
    a, b = reference.get("step0_confusion_by_world"), other.get("step0_confusion_by_world")
    same_windows = reference["samples"] == other["samples"] and reference["episodes"] == other["episodes"]
    if a is None or b is None or a["worlds"] != b["worlds"] or not same_windows:
        return None
    shape = (len(a["worlds"]), len(EVENT_CLASSES), len(EVENT_CLASSES))
    diff, low, high = paired_f1_difference(np.reshape(a["counts"], shape), np.reshape(b["counts"], shape))
    return {"difference": diff, "low": low, "high": high}


def ood_separation(in_dist: Predictions, ood: Predictions) -> dict:
    """Mean uncertainty (over steps) on both sets and the AUROC of telling OOD samples apart by it."""
    out = {}
    for name in UNCERTAINTY_MEASURES:
        a = in_dist.uncertainty[name].mean(1)
        b = ood.uncertainty[name].mean(1)
        labels = np.r_[np.zeros(a.size), np.ones(b.size)]
        out[name] = {"in_mean": float(a.mean()), "ood_mean": float(b.mean()), "auroc": auroc(np.r_[a, b], labels)}
    return out


def evaluate_checkpoint(checkpoint: str | Path, data_dir: str | Path, split: str = "test", ood_dir: str | Path | None = None,
                        batch_size: int = 64, num_workers: int = 0, seed: int = 0, episode_every: int = 1) -> dict:
    """Metrics of one checkpoint on `split` of `data_dir` (and the OOD check when `ood_dir` is given).

    `seed` draws each window's stride; the same seed gives every model the same samples.
    `episode_every=k` scores every k-th episode of the split (a subset of a large train split).
    """
    if int(episode_every) < 1:
        raise ValueError(f"episode_every must be a positive integer, got {episode_every}")
    ensemble, saved = load_checkpoint(checkpoint)
    info = load_dataset(data_dir)
    check_camera(saved.get("camera"), info.camera(), f"the data of {data_dir}")
    strides = tuple(saved.get("strides", (1, 2, 3)))
    label_rule = checkpoint_label_rule(saved)
    episodes = select_episodes(info, saved, split)[::int(episode_every)]
    preds = predict_split(ensemble, episodes, strides, seed, batch_size, num_workers, label_rule)
    result = {
        "checkpoint": str(checkpoint),
        "model": ensemble.cfg.to_dict(),
        "ensemble_size": ensemble.size,
        "trained_epochs": saved.get("epoch"),
        "label_rule": label_rule,
        "data_dir": str(data_dir),
        "split": split,
        "samples": int(preds.event_true.shape[0]),
        "episodes": sorted({int(e) for e in preds.episode}),
        **step_metrics(preds),
    }
    if ood_dir is not None:
        ood_info = load_dataset(ood_dir)
        check_camera(saved.get("camera"), ood_info.camera(), f"the data of {ood_dir}")
        ood_preds = predict_split(ensemble, list(ood_info.episodes), strides, seed, batch_size, num_workers, label_rule)
        result["ood"] = {"data_dir": str(ood_dir), "samples": int(ood_preds.event_true.shape[0]),
                         **ood_separation(preds, ood_preds)}
    return result
