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
Calibration (planner.models.calibration): `fit_checkpoint_calibration` fits the maps and the
uncertainty quantiles on the checkpoint's validation episodes (or a held-out collection), and a
checkpoint with a calibration record is scored both ways in one pass (ECE per step and head,
reliability before and after).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from dataset_format import manifest_path
from offroad_types import EVENT_CLASSES
from planner.learning.data import WindowDataset, WindowSpec
from planner.learning.metrics import (
    auroc,
    bootstrap_macro_f1,
    classification_report,
    confusion_matrix,
    group_confusions,
    grouped_bootstrap_ci,
    paired_f1_difference,
    per_class_f1,
    reliability,
    top_label_reliability,
)
from planner.learning.shards import (
    PARTS_AGREE_ON,
    DataError,
    DatasetInfo,
    Episode,
    load_dataset,
    merge_manifests,
    part_dirs,
)
from planner.learning.training import episodes_of, trained_data
from planner.models.calibration import Calibration, fit_calibration, quantile_table
from planner.models.checkpoint import check_camera, load_checkpoint
from planner.models.ensemble import Ensemble, Prediction

UNCERTAINTY_MEASURES = ("event_mi", "collision_mi", "bumpy_mi", "kl_paide", "bhattacharyya_paide")
CALIBRATED_HEADS = ("collision", "bumpy", "event")  # the heads the calibration maps change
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


def select_episodes(info: DatasetInfo, saved: dict, split: str) -> list[Episode]:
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


def window_dataset(
    ensemble: Ensemble, episodes: list, strides: tuple[int, ...], seed: int, label_rule: str
) -> WindowDataset:
    """The evaluation windows of `episodes`: no augmentation, each window's stride drawn from `seed`."""
    spec = WindowSpec(
        horizon=ensemble.cfg.horizon,
        strides=strides,
        image_size=ensemble.cfg.image_size,
        frames=ensemble.cfg.frames,
        frame_gap=ensemble.cfg.frame_gap_steps,
        seed=seed,
        label_rule=label_rule,
    )
    return WindowDataset(episodes, spec)


@torch.inference_mode()
def predict_split(
    ensemble: Ensemble,
    episodes: list,
    strides: tuple[int, ...],
    seed: int,
    batch_size: int = 64,
    num_workers: int = 0,
    label_rule: str = "stride_priority",
) -> Predictions:
    """Run the ensemble (calibrated or not, as it is set) over every window of `episodes`."""
    return predict_split_modes(
        ensemble, episodes, strides, seed, batch_size, num_workers, label_rule, (ensemble.calibrated,)
    )[0]


@torch.inference_mode()
def predict_split_modes(
    ensemble: Ensemble,
    episodes: list,
    strides: tuple[int, ...],
    seed: int,
    batch_size: int,
    num_workers: int,
    label_rule: str,
    modes: tuple[bool, ...],
) -> list[Predictions]:
    """One pass of the ensemble over every window of `episodes`, turned into Predictions once per mode
    (False: uncalibrated, True: through the calibration maps)."""
    parts: list[dict[str, list]] = [{} for _ in modes]
    for batch in DataLoader(
        window_dataset(ensemble, episodes, strides, seed, label_rule),
        batch_size=batch_size,
        num_workers=num_workers,
    ):
        raw = ensemble(batch["image"], batch["actions"], batch["speed"])
        common = {
            "event_true": batch["event"],
            "collision_true": batch["collision"],
            "bumpy_true": batch["bumpy"],
            "disp_true": batch["displacement"],
            "episode": torch.tensor([episodes[int(p)].index for p in batch["episode"]]),
            "stride": batch["stride"],
            "event_now": batch["event_now"],
            "world": torch.tensor([episodes[int(p)].world_seed for p in batch["episode"]]),
        }
        for mode, part in zip(modes, parts):
            pred = ensemble.to_prediction(raw, calibrated=mode)
            mean = pred.mean()
            values = {
                **common,
                "event_probs": mean["event_probs"],
                "collision_prob": mean["collision"],
                "bumpy_prob": mean["bumpy"],
                "disp_pred": mean["displacement"],
            }
            values.update({f"u:{k}": v for k, v in pred.uncertainty().items()})
            for k, v in values.items():
                part.setdefault(k, []).append(v.numpy())
    out = []
    for part in parts:
        arrays = {k: np.concatenate(v) for k, v in part.items()}
        unc = {k[2:]: arrays.pop(k) for k in list(arrays) if k.startswith("u:")}
        out.append(Predictions(uncertainty=unc, **arrays))
    return out


@torch.inference_mode()
def raw_outputs(
    ensemble: Ensemble,
    episodes: list,
    strides: tuple[int, ...],
    seed: int,
    batch_size: int,
    num_workers: int,
    label_rule: str,
) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    """Every member's raw outputs (M, N, H, ...) on the windows of `episodes`, and the targets (N, H)."""
    raws: dict[str, list] = {}
    targets: dict[str, list] = {}
    for batch in DataLoader(
        window_dataset(ensemble, episodes, strides, seed, label_rule),
        batch_size=batch_size,
        num_workers=num_workers,
    ):
        for k, v in ensemble(batch["image"], batch["actions"], batch["speed"]).items():
            raws.setdefault(k, []).append(v)
        for k in ("event", "collision", "bumpy"):
            targets.setdefault(k, []).append(batch[k])
    return ({k: torch.cat(v, dim=1) for k, v in raws.items()}, {k: torch.cat(v) for k, v in targets.items()})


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
        for name, value in head_eces(p, t).items():
            curves.setdefault(name, []).append(value)
        err = np.linalg.norm(p.disp_pred[:, t] - p.disp_true[:, t], axis=-1)
        curves.setdefault("displacement_error_m", []).append(float(err.mean()))
        far = np.linalg.norm(p.disp_true[:, t], axis=-1) >= MIN_BEARING_DISTANCE_M
        true_b = np.arctan2(p.disp_true[far, t, 1], p.disp_true[far, t, 0])
        pred_b = np.arctan2(p.disp_pred[far, t, 1], p.disp_pred[far, t, 0])
        diff = np.abs((pred_b - true_b + np.pi) % (2 * np.pi) - np.pi)
        curves.setdefault("bearing_error_deg", []).append(
            float(np.degrees(diff).mean()) if far.any() else float("nan")
        )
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
        str(t): confusion_matrix(
            p.event_true[events[:, t], t], pred_class[events[:, t], t], len(EVENT_CLASSES)
        ).tolist()
        for t in confusion_steps
        if t < horizon
    }
    class_f1 = {
        t: dict(zip(EVENT_CLASSES, per_class_f1(np.asarray(cm)).round(4).tolist()))
        for t, cm in confusion.items()
        if np.asarray(cm).sum() > 0
    }  # none without event labels
    ev = events[:, 0]
    worlds, by_world = group_confusions(
        p.event_true[ev, 0], pred_class[ev, 0], p.world[ev], len(EVENT_CLASSES)
    )
    f1, low, high = bootstrap_macro_f1(by_world) if ev.any() else (float("nan"),) * 3
    uncertainty = {}
    for name, values in p.uncertainty.items():
        cis = [grouped_bootstrap_ci(values[:, t], p.episode) for t in range(horizon)]
        uncertainty[name] = {key: [c[i] for c in cis] for i, key in enumerate(("mean", "low", "high"))}
    calibration = reliability_at(p, "collision", sorted({0, horizon - 1}))
    return {
        "per_step": curves,
        "event_labelled": float(events.mean()) if events.size else 0.0,
        "confusion": confusion,
        "collision_calibration": calibration,
        "per_class_f1": class_f1,
        "uncertainty": uncertainty,
        "f1_step0_ci": {"f1": f1, "low": low, "high": high},
        "step0_confusion_by_world": {
            "worlds": worlds.tolist(),
            "counts": by_world.reshape(len(worlds), len(EVENT_CLASSES) ** 2).tolist(),
        },
    }


def head_eces(p: Predictions, t: int) -> dict[str, float]:
    """Expected calibration error of the collision, bumpiness and event (top label) heads at step t, labelled
    steps only."""
    out = {}
    for head in CALIBRATED_HEADS:
        cal = head_reliability(p, head, t)
        out[f"{head}_ece"] = cal["ece"] if cal else float("nan")
    return out


def head_reliability(p: Predictions, head: str, t: int) -> dict | None:
    """Reliability bins of one head at step t (None when the step has no label of it)."""
    if head == "event":
        rows = p.event_true[:, t] >= 0
        return top_label_reliability(p.event_probs[rows, t], p.event_true[rows, t]) if rows.any() else None
    true, prob = getattr(p, f"{head}_true")[:, t], getattr(p, f"{head}_prob")[:, t]
    rows = ~np.isnan(true)
    return reliability(prob[rows], true[rows]) if rows.any() else None


def reliability_at(p: Predictions, head: str, steps: list[int]) -> dict:
    """{step: reliability bins} of one head at the given steps (steps without a label left out)."""
    return {str(t): cal for t in steps if (cal := head_reliability(p, head, t)) is not None}


def calibration_metrics(p: Predictions) -> dict:
    """What calibration changes, per step: ECE and AUROC of the binary heads, event ECE, accuracy and macro F1,
    and the reliability bins of every head at the first and last step."""
    horizon = p.event_true.shape[1]
    per_step: dict[str, list[float]] = {}
    pred_class = p.event_probs.argmax(-1)
    for t in range(horizon):
        for name, value in head_eces(p, t).items():
            per_step.setdefault(name, []).append(value)
        for head in ("collision", "bumpy"):
            true, prob = getattr(p, f"{head}_true")[:, t], getattr(p, f"{head}_prob")[:, t]
            rows = ~np.isnan(true)
            per_step.setdefault(f"{head}_auroc", []).append(auroc(prob[rows], true[rows]))
        ev = p.event_true[:, t] >= 0
        report = classification_report(p.event_true[ev, t], pred_class[ev, t], len(EVENT_CLASSES))
        per_step.setdefault("accuracy", []).append(report["accuracy"])
        per_step.setdefault("macro_f1", []).append(report["macro_f1"])
    steps = sorted({0, horizon - 1})
    return {
        "per_step": per_step,
        "reliability": {head: reliability_at(p, head, steps) for head in CALIBRATED_HEADS},
    }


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
        out[name] = {
            "in_mean": float(a.mean()),
            "ood_mean": float(b.mean()),
            "auroc": auroc(np.r_[a, b], labels),
        }
    return out


def load_collection(root: str | Path) -> DatasetInfo:
    """A dataset dir, or some parts of one collection (tools.collect shards=K shard=i for a few i): the
    episodes of the parts present, which must agree on their collection settings."""
    root = Path(root)
    parts = part_dirs(root) if root.is_dir() else []
    if not parts or manifest_path(root).exists():
        return load_dataset(root)
    loaded = [load_dataset(path) for _, path in parts]
    first = loaded[0]
    for info in loaded[1:]:
        for key in PARTS_AGREE_ON:
            if info.manifest.get(key) != first.manifest.get(key):
                raise DataError(
                    f"{info.root} differs from {first.root} in {key}: the parts come from different collections"
                )
        if info.manifest.get("part", {}).get("count") != first.manifest.get("part", {}).get("count"):
            raise DataError(
                f"{info.root} is a part of a collection in another number of parts than {first.root}"
            )
    episodes = sorted((ep for info in loaded for ep in info.episodes), key=lambda ep: ep.index)
    return DatasetInfo(
        root=root,
        manifest=merge_manifests([info.manifest for info in loaded]),
        episodes=tuple(episodes),
        image_shape=first.image_shape,
    )


def same_collection(fingerprint: dict, info: DatasetInfo) -> bool:
    """Whether `info` holds episodes of the collection `fingerprint` (a checkpoint's data record) names:
    the same seed, world and image shape, and no episode index it lacks."""
    return all(fingerprint.get(k) == info.fingerprint()[k] for k in ("seed", "world", "image_shape")) and {
        ep.index for ep in info.episodes
    } <= set(fingerprint.get("episodes", ()))


def calibration_episodes(info: DatasetInfo, saved: dict, split: str, key: str) -> list:
    """The episodes a calibration is fitted on: the checkpoint's validation episodes (`split=val`, all of them
    must be in the data), or every episode of a held-out collection (`split=all`). ValueError naming `key`."""
    if split == "all":
        return list(info.episodes)
    if split != "val":
        raise ValueError(f"calibration_split must be val or all, got {split!r}")
    entry = next(
        (
            e
            for e in trained_data(saved)
            if e.get("fingerprint") and e.get("split") and same_collection(e["fingerprint"], info)
        ),
        None,
    )
    if entry is None:
        raise ValueError(
            f"{key}={info.root} lacks the checkpoint's validation episodes: it is not (part of) the "
            "collection the checkpoint was trained on; collect them (docs/models.md, Calibration) or "
            "give a held-out collection with calibration_split=all"
        )
    wanted = list(entry["split"]["val"])
    have = {ep.index for ep in info.episodes}
    missing = [i for i in wanted if i not in have]
    if missing or not wanted:
        fp = entry["fingerprint"]
        raise ValueError(
            f"{key}={info.root} lacks {len(missing)} of the checkpoint's {len(wanted)} validation "
            f"episodes (e.g. {missing[:4]}); collect them with python -m tools.collect -m out_dir={info.root} "
            f"episodes={len(fp['episodes'])} seed={fp['seed']} world={fp['world']} "
            f"shards={len(fp['episodes'])} shard={','.join(map(str, missing[:3]))},..."
        )
    return episodes_of(info, wanted)


def portable_path(path: str | Path) -> str:
    """`path` relative to the working directory when it lies inside it (never an absolute machine path),
    else its last component."""
    path = Path(path)
    absolute = path.resolve()
    try:
        return absolute.relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return path.as_posix() if not path.is_absolute() else absolute.name


def labelled_means(pred: Prediction, targets: dict[str, torch.Tensor]) -> Predictions:
    """The classification heads' ensemble means beside their targets, as Predictions (no displacement or
    uncertainty): what the ECE functions read."""
    mean, none = pred.mean(), np.zeros(0)
    return Predictions(
        targets["event"].numpy(),
        mean["event_probs"].numpy(),
        targets["collision"].numpy(),
        mean["collision"].numpy(),
        targets["bumpy"].numpy(),
        mean["bumpy"].numpy(),
        none,
        none,
        {},
        none,
        none,
        none,
        none,
    )


def fit_checkpoint_calibration(
    checkpoint: str | Path,
    data_dir: str | Path,
    split: str = "val",
    key: str = "data_dir",
    batch_size: int = 64,
    num_workers: int = 0,
    seed: int = 0,
    command: str | None = None,
) -> tuple[Ensemble, dict, Calibration]:
    """Fit the calibration of `checkpoint` on its validation episodes in `data_dir` (or all of a held-out one) and
    the in-distribution uncertainty quantiles there, with and without the maps.

    Returns (the ensemble with the calibration attached, not applied; the checkpoint's info; the calibration).
    """
    ensemble, saved = load_checkpoint(checkpoint)
    info = load_collection(data_dir)
    check_camera(saved.get("camera"), info.camera(), f"the data of {data_dir}")
    strides, label_rule = tuple(saved.get("strides", (1, 2, 3))), checkpoint_label_rule(saved)
    episodes = calibration_episodes(info, saved, split, key)
    raw, targets = raw_outputs(ensemble, episodes, strides, seed, batch_size, num_workers, label_rule)
    maps = fit_calibration(raw, targets)
    identity = Calibration.identity(ensemble.cfg.horizon)
    quantiles, fit_ece = {}, {}
    for mode, calibration in (("uncalibrated", identity), ("calibrated", maps)):
        pred = ensemble.to_prediction(calibration.apply(raw), calibrated=False)
        quantiles[mode] = quantile_table({k: v.numpy() for k, v in pred.uncertainty().items()})
        p = labelled_means(pred, targets)
        fit_ece[mode] = {
            head: [round(head_eces(p, t)[f"{head}_ece"], 5) for t in range(ensemble.cfg.horizon)]
            for head in CALIBRATED_HEADS
        }
    fingerprint = info.fingerprint()
    fitted_on = {
        "data_dir": portable_path(data_dir),
        "fingerprint": {
            **fingerprint,
            "collection": info.manifest.get("fingerprint"),
            "code_version": info.manifest.get("code_version"),
        },
        "split": split,
        "episodes": [ep.index for ep in episodes],
        "worlds": len({ep.world_seed for ep in episodes}),
        "samples": int(targets["event"].shape[0]),
        "strides": list(strides),
        "stride_seed": int(seed),
        "label_rule": label_rule,
        "checkpoint": portable_path(checkpoint),
        "command": command,
        "ece_on_fit_data": fit_ece,
    }
    calibration = replace(maps, quantiles=quantiles, fitted_on=fitted_on)
    ensemble.set_calibration(calibration, apply=False)
    return ensemble, saved, calibration


def evaluate_checkpoint(
    checkpoint: str | Path,
    data_dir: str | Path,
    split: str = "test",
    ood_dir: str | Path | None = None,
    batch_size: int = 64,
    num_workers: int = 0,
    seed: int = 0,
    episode_every: int = 1,
) -> dict:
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
    episodes = select_episodes(info, saved, split)[:: int(episode_every)]
    modes = (False, True) if ensemble.calibration is not None else (False,)
    preds, *calibrated = predict_split_modes(
        ensemble, episodes, strides, seed, batch_size, num_workers, label_rule, modes
    )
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
        "calibration": None,
    }
    if calibrated and ensemble.calibration is not None:  # the calibrated mode runs only with a record
        result["calibration"] = {
            "fitted_on": ensemble.calibration.fitted_on,
            "before": calibration_metrics(preds),
            "after": calibration_metrics(calibrated[0]),
        }
    if ood_dir is not None:
        ood_info = load_dataset(ood_dir)
        check_camera(saved.get("camera"), ood_info.camera(), f"the data of {ood_dir}")
        ood_preds = predict_split(
            ensemble, list(ood_info.episodes), strides, seed, batch_size, num_workers, label_rule
        )
        result["ood"] = {
            "data_dir": str(ood_dir),
            "samples": int(ood_preds.event_true.shape[0]),
            **ood_separation(preds, ood_preds),
        }
    return result
