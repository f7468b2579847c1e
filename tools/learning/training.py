"""tools.train's config as the planner's TrainSettings (shared with the study's train stage)."""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig, OmegaConf

from planner.learning.losses import LossWeights
from planner.learning.training import SplitSpec, TrainSettings
from planner.models.config import ModelConfig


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
        device=c["device"],
    )
