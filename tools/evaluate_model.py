"""`python -m tools.evaluate_model checkpoint=FILE data_dir=DIR [ood_dir=DIR]`: per-step model evaluation.

Writes metrics.json, metrics.md and PNG figures into Hydra's output dir; see docs/models.md.
Warns when the data holds episodes or worlds a checkpoint trained on (split=all on its own data).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from planner.models.checkpoint import CheckpointError, read_checkpoint
from planner.learning.plots import markdown_table, plot_confusions, plot_metrics, plot_reliability, plot_uncertainty
from planner.learning.evaluation import compare_step0_f1, evaluate_checkpoint
from planner.learning.shards import DataError
from planner.learning.training import compute_threads
from tools.cli import fail, user_errors
from tools.overlap import overlap_warning, read_manifest, training_overlap


def model_labels(paths: list[str], results: list[dict]) -> list[str]:
    """Short unique labels: '<kind> H<horizon>', with the file's parent dir appended if they clash."""
    base = [f"{r['model']['kind']} H{r['model']['horizon']}" for r in results]
    return [b if base.count(b) == 1 else f"{b} ({Path(p).parent.name}/{Path(p).stem})" for b, p in zip(base, paths)]


def check_data_dirs(cfg: DictConfig) -> None:
    """data_dir and ood_dir must be tools.collect outputs; ValueError naming the key otherwise (before any loading)."""
    for key in ("data_dir", "ood_dir"):
        path = cfg.get(key)
        if path is None:
            continue
        if not Path(path).is_dir():
            raise ValueError(f"{key}={path} does not exist or is not a directory")
        if not (Path(path) / "manifest.json").is_file():
            raise ValueError(f"{key}={path} has no manifest.json; is it a tools.collect output?")


def warn_training_overlap(path: str, run: dict, cfg: DictConfig) -> None:
    """Warn on stderr, and record in the run's metrics, when the data holds episodes or worlds the checkpoint trained on."""
    saved = read_checkpoint(path)["info"]
    run["training_overlap"] = training_overlap(saved, cfg.data_dir, run["episodes"])
    warnings = [overlap_warning(path, "data_dir", cfg.data_dir, run["training_overlap"])]
    if cfg.ood_dir is not None:
        ood = read_manifest(cfg.ood_dir) or {}
        run["ood"]["training_overlap"] = training_overlap(saved, cfg.ood_dir, [int(i) for i in ood.get("world_seeds", {})])
        warnings.append(overlap_warning(path, "ood_dir", cfg.ood_dir, run["ood"]["training_overlap"]))
    for warning in filter(None, warnings):
        print(f"tools.evaluate_model: {warning}", file=sys.stderr, flush=True)


def evaluate_models(cfg: DictConfig, paths: list[str], out_dir: Path) -> tuple[dict, str, list[Path]]:
    """Score every checkpoint on the same data; write metrics.json, metrics.md and figures; return (results, table, figures).

    DataError, CheckpointError and ValueError (a bad data dir or checkpoint) reach the caller.
    """
    check_data_dirs(cfg)
    runs = [
        evaluate_checkpoint(p, cfg.data_dir, cfg.split, cfg.ood_dir, cfg.batch_size, cfg.num_workers, cfg.seed,
                            episode_every=cfg.episode_every)
        for p in paths
    ]
    for path, run in zip(paths, runs):
        warn_training_overlap(path, run, cfg)
    for run in runs[1:]:
        run["f1_step0_vs_first"] = compare_step0_f1(runs[0], run)
    results = dict(zip(model_labels(paths, runs), runs))
    (out_dir / "metrics.json").write_text(json.dumps({"models": results}, indent=2))
    table = markdown_table(results)
    (out_dir / "metrics.md").write_text(table)
    figures = [plot_metrics(results, out_dir / "metrics_vs_step.png"), plot_uncertainty(results, out_dir / "uncertainty_vs_step.png"),
               plot_reliability(results, out_dir / "reliability.png")]
    for i, (label, res) in enumerate(results.items()):
        figures.append(plot_confusions(label, res, out_dir / f"confusion_{i}.png"))
    return results, table, figures


@hydra.main(version_base=None, config_path="../conf", config_name="evaluate_model")
def main(cfg: DictConfig) -> None:
    """Evaluate every given checkpoint on the same data and write results."""
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    torch.set_num_threads(compute_threads(cfg.threads, cfg.num_workers))
    paths = [str(p) for p in cfg.checkpoints] + ([str(cfg.checkpoint)] if cfg.checkpoint else [])
    if not paths:
        fail("tools.evaluate_model", "give checkpoint=FILE or checkpoints=[FILE,...]")
    with user_errors("tools.evaluate_model", DataError, CheckpointError, ValueError):
        _, table, figures = evaluate_models(cfg, paths, out_dir)
    print(table)
    print(f"metrics written to {out_dir / 'metrics.json'} and {out_dir / 'metrics.md'}")
    print("figures: " + ", ".join(str(f) for f in figures))


if __name__ == "__main__":
    main()
