"""`python -m tools.evaluate_model checkpoint=FILE data_dir=DIR [ood_dir=DIR] [calibrate=true]`: per-step scores.

Writes metrics.json, metrics.md and PNG figures into Hydra's output dir; see docs/models.md.
Warns when the data holds episodes or worlds a checkpoint trained on (split=all on its own data).
`calibrate=true` first fits each checkpoint's calibration (on its validation episodes in
`calibration_dir`, or all of a held-out collection) and writes the calibrated checkpoint;
a calibrated checkpoint is scored before and after its calibration (calibration.json/.md/.png).
"""

from __future__ import annotations

from pathlib import Path

import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from planner.learning.shards import DataError
from planner.learning.training import compute_threads
from planner.models.checkpoint import CheckpointError
from tools.common.cli import fail, tool_main, user_errors
from tools.learning.evaluation import calibrate_checkpoints, evaluate_models


@tool_main("evaluate_model")
def main(cfg: DictConfig) -> None:
    """Evaluate every given checkpoint on the same data and write results."""
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    torch.set_num_threads(compute_threads(cfg.threads, cfg.num_workers))
    paths = [str(p) for p in cfg.checkpoints] + ([str(cfg.checkpoint)] if cfg.checkpoint else [])
    if not paths:
        fail("tools.evaluate_model", "give checkpoint=FILE or checkpoints=[FILE,...]")
    with user_errors("tools.evaluate_model", DataError, CheckpointError, ValueError):
        if cfg.calibrate:
            paths = calibrate_checkpoints(cfg, paths, out_dir)
        _, table, figures = evaluate_models(cfg, paths, out_dir)
    print(table)
    print(f"metrics written to {out_dir / 'metrics.json'} and {out_dir / 'metrics.md'}")
    print("figures: " + ", ".join(str(f) for f in figures))


if __name__ == "__main__":
    main()
