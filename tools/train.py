"""`python -m tools.train data_dir=DIR model=transformer horizon=20 ensemble.size=5 epochs=E`.

Trains (or resumes) an ensemble of predictive models; see docs/models.md. `data_dir=[DIR1,DIR2]`
pools several datasets (sim and recorded), `init=FILE` fine-tunes a checkpoint. Under
`torchrun --nproc_per_node=N -m tools.train ...` the N processes train one model together.
"""

from __future__ import annotations

from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from planner.learning.distributed import process_group_from_env
from planner.learning.shards import DataError
from planner.learning.training import train
from planner.models.checkpoint import CheckpointError
from planner.models.device import resolve_device
from tools.common.cli import tool_main, user_errors
from tools.learning.training import settings_from_cfg


@tool_main("train")
def main(cfg: DictConfig) -> None:
    """Train (in every torchrun process), then print where the checkpoint and logs went (rank 0)."""
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    with user_errors(
        "tools.train", DataError, CheckpointError, ValueError, TypeError
    ):  # TypeError: an unknown key
        settings = settings_from_cfg(cfg)
        with process_group_from_env(resolve_device(settings.device)) as ranks:
            result = train(settings, out_dir)
    if not ranks.main:
        return
    if result.resumed_from_epoch:
        print(f"resumed from epoch {result.resumed_from_epoch}")
    last = result.history[-1] if result.history else {}
    print(
        f"trained {len(result.history)} epochs; last: "
        + ", ".join(f"{k}={v:.4g}" for k, v in last.items() if k != "epoch")
    )
    print(f"checkpoint written to {result.checkpoint} (best by validation loss: {result.best_checkpoint})")
    print(f"TensorBoard logs in {result.tensorboard_dir}")


if __name__ == "__main__":
    main()
