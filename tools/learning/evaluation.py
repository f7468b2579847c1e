"""Per-step evaluation of checkpoints on a collection (tools.evaluate_model, a study's evaluate_model stage).

Writes metrics.json, metrics.md and PNG figures into Hydra's output dir; see docs/models.md.
Warns when the data holds episodes or worlds a checkpoint trained on (split=all on its own data).
`calibrate=true` first fits each checkpoint's calibration (on its validation episodes in
`calibration_dir`, or all of a held-out collection) and writes the calibrated checkpoint;
a calibrated checkpoint is scored before and after its calibration (calibration.json/.md/.png).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from dataset_format import MANIFEST, manifest_path
from planner.learning.evaluation import compare_step0_f1, evaluate_checkpoint, fit_checkpoint_calibration
from planner.learning.plots import (
    calibration_table,
    markdown_table,
    plot_calibration,
    plot_confusions,
    plot_metrics,
    plot_reliability,
    plot_uncertainty,
)
from planner.models.checkpoint import read_checkpoint, save_checkpoint
from tools.learning.overlap import overlap_warning, read_manifest, training_overlap


def model_labels(paths: list[str], results: list[dict]) -> list[str]:
    """Short unique labels: '<kind> H<horizon>', where they clash with the file's parent dir and name
    appended, where those clash too (two runs' calibrate/ensemble.pt) its whole path, and a number
    for a file given twice: the labels key the results, so a clash would drop a model."""
    base = [f"{r['model']['kind']} H{r['model']['horizon']}" for r in results]
    labels = base
    for detail in (lambda p: f"{Path(p).parent.name}/{Path(p).stem}", str):
        if len(set(labels)) == len(labels):
            return labels
        labels = [b if base.count(b) == 1 else f"{b} ({detail(p)})" for b, p in zip(base, paths)]
    return [label if labels.count(label) == 1 else f"{label} #{i + 1}" for i, label in enumerate(labels)]


def check_data_dirs(cfg: DictConfig) -> None:
    """data_dir and ood_dir must be tools.collect outputs; ValueError naming the key otherwise (before any loading)."""
    for key in ("data_dir", "ood_dir"):
        path = cfg.get(key)
        if path is None:
            continue
        if not Path(path).is_dir():
            raise ValueError(f"{key}={path} does not exist or is not a directory")
        if not manifest_path(path).is_file():
            raise ValueError(f"{key}={path} has no {MANIFEST}; is it a tools.collect output?")


def command_line() -> str:
    """This run as a command (its overrides, with this directory's absolute prefix dropped): kept with a calibration."""
    here = str(Path.cwd().resolve()) + "/"
    overrides = [o.replace(here, "") for o in HydraConfig.get().overrides.task]
    return " ".join(["python -m tools.evaluate_model", *overrides])


def calibrate_checkpoints(cfg: DictConfig, paths: list[str], out_dir: Path) -> list[str]:
    """Fit and write each checkpoint's calibration (calibrate=true); return the calibrated checkpoints' paths."""
    key = "calibration_dir" if cfg.calibration_dir is not None else "data_dir"
    data = cfg.calibration_dir if cfg.calibration_dir is not None else cfg.data_dir
    if not Path(data).is_dir():
        raise ValueError(f"{key}={data} does not exist or is not a directory")
    if cfg.calibrated_checkpoint is not None and len(paths) != 1:
        raise ValueError(
            f"calibrated_checkpoint={cfg.calibrated_checkpoint} names one file, but {len(paths)} "
            "checkpoints were given; calibrate them one at a time"
        )
    written = []
    for path in paths:
        ensemble, saved, calibration = fit_checkpoint_calibration(
            path, data, cfg.calibration_split, key, cfg.batch_size, cfg.num_workers, cfg.seed, command_line()
        )
        target = (
            Path(cfg.calibrated_checkpoint)
            if cfg.calibrated_checkpoint is not None
            else out_dir / Path(path).name
        )
        save_checkpoint(target, ensemble, saved)
        warning = overlap_warning(
            path, key, data, training_overlap(saved, data, calibration.fitted_on["episodes"])
        )
        if warning:
            print(
                f"tools.evaluate_model: {warning} (the calibration was fitted on them)",
                file=sys.stderr,
                flush=True,
            )
        print(
            f"calibration of {path} fitted on {calibration.fitted_on['samples']} windows of "
            f"{calibration.fitted_on['data_dir']} ({cfg.calibration_split}); calibrated checkpoint written to {target}"
        )
        written.append(str(target))
    return written


def warn_training_overlap(path: str, run: dict, cfg: DictConfig) -> None:
    """Warn on stderr, and record in the run's metrics, when the data holds episodes or worlds the checkpoint saw."""
    saved = read_checkpoint(path)["info"]
    run["training_overlap"] = training_overlap(saved, cfg.data_dir, run["episodes"])
    warnings = [overlap_warning(path, "data_dir", cfg.data_dir, run["training_overlap"])]
    if cfg.ood_dir is not None:
        ood = read_manifest(cfg.ood_dir) or {}
        run["ood"]["training_overlap"] = training_overlap(
            saved, cfg.ood_dir, [int(i) for i in ood.get("world_seeds", {})]
        )
        warnings.append(overlap_warning(path, "ood_dir", cfg.ood_dir, run["ood"]["training_overlap"]))
    for warning in filter(None, warnings):
        print(f"tools.evaluate_model: {warning}", file=sys.stderr, flush=True)


def evaluate_models(cfg: DictConfig, paths: list[str], out_dir: Path) -> tuple[dict, str, list[Path]]:
    """Score every checkpoint on the same data; write metrics.json, .md and figures; return (results, table, figures).

    DataError, CheckpointError and ValueError (a bad data dir or checkpoint) reach the caller.
    """
    check_data_dirs(cfg)
    runs = [
        evaluate_checkpoint(
            p,
            cfg.data_dir,
            cfg.split,
            cfg.ood_dir,
            cfg.batch_size,
            cfg.num_workers,
            cfg.seed,
            episode_every=cfg.episode_every,
        )
        for p in paths
    ]
    for path, run in zip(paths, runs):
        warn_training_overlap(path, run, cfg)
    for run in runs[1:]:
        run["f1_step0_vs_first"] = compare_step0_f1(runs[0], run)
    results = dict(zip(model_labels(paths, runs), runs))
    (out_dir / "metrics.json").write_text(json.dumps({"models": results}, indent=2))
    table = markdown_table(results)
    uncalibrated = [label for label, res in results.items() if not res.get("calibration")]
    if uncalibrated:
        table += "\nNo calibration record (probabilities uncalibrated): " + ", ".join(uncalibrated) + "\n"
    (out_dir / "metrics.md").write_text(table)
    figures = [
        plot_metrics(results, out_dir / "metrics_vs_step.png"),
        plot_uncertainty(results, out_dir / "uncertainty_vs_step.png"),
        plot_reliability(results, out_dir / "reliability.png"),
    ]
    calibrated = {label: res["calibration"] for label, res in results.items() if res.get("calibration")}
    if calibrated:
        (out_dir / "calibration.json").write_text(json.dumps({"models": calibrated}, indent=2))
        (out_dir / "calibration.md").write_text(calibration_table(calibrated))
        figures.append(plot_calibration(calibrated, out_dir / "calibration.png"))
        table += "\n" + calibration_table(calibrated)
    for i, (label, res) in enumerate(results.items()):
        figures.append(plot_confusions(label, res, out_dir / f"confusion_{i}.png"))
    return results, table, figures
