"""`python -m tools.evaluate_model checkpoint=FILE data_dir=DIR [ood_dir=DIR]`: per-step model evaluation.

Writes metrics.json, metrics.md and PNG figures into Hydra's output dir; see docs/models.md.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from planner.models.checkpoint import CheckpointError
from planner.learning.plots import markdown_table, plot_confusions, plot_metrics, plot_uncertainty
from planner.learning.evaluation import compare_step0_f1, evaluate_checkpoint
from planner.learning.shards import DataError
from planner.learning.training import compute_threads


def model_labels(paths: list[str], results: list[dict]) -> list[str]:
    """Short unique labels: '<kind> H<horizon>', with the file's parent dir appended if they clash."""
    base = [f"{r['model']['kind']} H{r['model']['horizon']}" for r in results]
    return [b if base.count(b) == 1 else f"{b} ({Path(p).parent.name}/{Path(p).stem})" for b, p in zip(base, paths)]


@hydra.main(version_base=None, config_path="../conf", config_name="evaluate_model")
def main(cfg: DictConfig) -> None:
    """Evaluate every given checkpoint on the same data and write results."""
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    torch.set_num_threads(compute_threads(cfg.threads, cfg.num_workers))
    paths = [str(p) for p in cfg.checkpoints] + ([str(cfg.checkpoint)] if cfg.checkpoint else [])
    if not paths:
        print("tools.evaluate_model: error: give checkpoint=FILE or checkpoints=[FILE,...]", file=sys.stderr)
        sys.exit(2)
    try:
        runs = [
            evaluate_checkpoint(p, cfg.data_dir, cfg.split, cfg.ood_dir, cfg.batch_size, cfg.num_workers, cfg.seed,
                                episode_every=cfg.episode_every)
            for p in paths
        ]
    except (DataError, CheckpointError, ValueError) as exc:
        print(f"tools.evaluate_model: error: {exc}", file=sys.stderr)
        sys.exit(2)
    for run in runs[1:]:
        run["f1_step0_vs_first"] = compare_step0_f1(runs[0], run)
    results = dict(zip(model_labels(paths, runs), runs))
    (out_dir / "metrics.json").write_text(json.dumps({"models": results}, indent=2))
    table = markdown_table(results)
    (out_dir / "metrics.md").write_text(table)
    figures = [plot_metrics(results, out_dir / "metrics_vs_step.png"), plot_uncertainty(results, out_dir / "uncertainty_vs_step.png")]
    for i, (label, res) in enumerate(results.items()):
        figures.append(plot_confusions(label, res, out_dir / f"confusion_{i}.png"))
    print(table)
    print(f"metrics written to {out_dir / 'metrics.json'} and {out_dir / 'metrics.md'}")
    print("figures: " + ", ".join(str(f) for f in figures))


if __name__ == "__main__":
    main()
