"""`python -m tools.train data_dir=DIR model=transformer horizon=20 ensemble.size=5 epochs=E`.

Trains (or resumes) an ensemble of predictive models; see docs/models.md. `data_dir=[DIR1,DIR2]`
pools several datasets (sim and recorded), `init=FILE` fine-tunes a checkpoint. Under
`torchrun --nproc_per_node=N -m tools.train ...` the N processes train one model together.
"""

from __future__ import annotations

from pathlib import Path

import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from planner.learning.distributed import process_group_from_env
from planner.learning.losses import LossWeights
from planner.learning.shards import DataError
from planner.learning.training import SplitSpec, TrainSettings, train
from planner.models.checkpoint import CheckpointError
from planner.models.config import ModelConfig
from tools.cli import user_errors


def settings_from_cfg(cfg: DictConfig) -> TrainSettings:
    """Map the Hydra config onto TrainSettings."""
    c = OmegaConf.to_container(cfg, resolve=True)
    data_dir = c["data_dir"]
    if not (
        isinstance(data_dir, str)
        or isinstance(data_dir, list)
        and data_dir
        and all(isinstance(d, str) for d in data_dir)
    ):
        raise ValueError(f"data_dir must be a dir or a non-empty list of dirs, got {data_dir!r}")
    weights = c["data_weights"]
    return TrainSettings(
        data_dir=data_dir if isinstance(data_dir, str) else tuple(data_dir),
        model=ModelConfig.from_dict({**c["model"], "horizon": c["horizon"]}),
        ensemble_size=c["ensemble"]["size"],
        bootstrap=c["ensemble"]["bootstrap"],
        seed=c["seed"],
        epochs=c["epochs"],
        batch_size=c["batch_size"],
        samples_per_epoch=c["samples_per_epoch"],
        lr=c["optim"]["lr"],
        weight_decay=c["optim"]["weight_decay"],
        grad_clip=c["optim"]["grad_clip"],
        strides=tuple(c["strides"]),
        label_rule=c["label_rule"],
        split=SplitSpec(**c["split"]),
        flip=c["augment"]["flip"],
        jitter=c["augment"]["jitter"],
        class_weighting=c["class_weighting"],
        loss=LossWeights(**c["loss"]),
        num_workers=c["num_workers"],
        threads=c["threads"],
        progress=c["progress"],
        data_weights=None if weights is None else tuple(np.atleast_1d(weights).tolist()),
        init=c["init"],
        init_normalization=c["init_normalization"],
        resize_images=c["resize_images"],
    )


@hydra.main(version_base=None, config_path="../conf", config_name="train")
def main(cfg: DictConfig) -> None:
    """Train (in every torchrun process), then print where the checkpoint and logs went (rank 0)."""
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    with user_errors(
        "tools.train", DataError, CheckpointError, ValueError, TypeError
    ):  # TypeError: an unknown key
        with process_group_from_env() as ranks:
            result = train(settings_from_cfg(cfg), out_dir)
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
