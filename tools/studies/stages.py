"""The stages of a tools.study job: collect, train, evaluate_model, evaluate_drive, each by the tool's own code.

A collection and a training run go into a folder of the study's store named by a hash of their own
settings, so every job that needs the same data or model shares one, and a second job waits on a
file lock while the first makes it. A stage whose output exists complete is reused, not redone.
Each stage returns (what it produced, "ran" or "reused").
"""

from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import json
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from dataset_format import manifest_path, read_manifest
from sim.collection import collect, config_fingerprint
from sim.config import CONF_DIR, load_group_config
from tools.common.cli import check_folder

log = logging.getLogger(__name__)
CHECKPOINT = "ensemble.pt"  # tools.train's checkpoint of the last epoch


def tool_defaults(name: str) -> DictConfig:
    """conf/<name>.yaml without its defaults list and hydra section: the tool's values for keys a study leaves alone."""
    cfg = OmegaConf.load(CONF_DIR / f"{name}.yaml")
    for key in ("defaults", "hydra", "run_name"):
        if key in cfg:
            del cfg[key]  # not pop: that resolves the value, and run_name's interpolation has no root here
    return cfg


def short_hash(value) -> str:
    """12 hex digits of the SHA-256 of value's JSON."""
    return hashlib.sha256(json.dumps(value, sort_keys=True, default=str).encode()).hexdigest()[:12]


@contextmanager
def locked(folder: Path) -> Iterator[None]:
    """Hold an exclusive lock on `<folder>.lock` (jobs of one sweep wait for the job making the folder)."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    with open(folder.with_name(folder.name + ".lock"), "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def collect_config(cfg: DictConfig, world: str | None, episodes: int, seed: int) -> DictConfig:
    """tools.collect's config for the study: its world and sim, conf/collect.yaml under the study's collect keys."""
    plain = tool_defaults("collect")
    plain = OmegaConf.merge(
        plain,
        cfg.collect,
        {
            "episodes": episodes,
            "seed": seed,
            "overwrite": False,
            "progress": bool(cfg.progress),
            "preview": False,
        },
    )
    world_cfg = cfg.world if world is None else load_group_config("world", world)
    return OmegaConf.merge(plain, {"world": world_cfg, "sim": cfg.sim, "out_dir": None})


def collect_stage(
    cfg: DictConfig, store: Path, world: str | None, episodes: int, seed: int
) -> tuple[Path, str]:
    """The dataset folder for these collection settings, collected (or resumed) unless complete."""
    settings = collect_config(cfg, world, episodes, seed)
    folder = store / "data" / f"{settings.world.name}_e{episodes}_s{seed}_{config_fingerprint(settings)[:12]}"
    settings.out_dir = str(check_folder("store", folder))
    with locked(folder):
        if manifest_path(folder).is_file():
            done = read_manifest(folder)
            if done.get("complete") and done.get("episodes_requested") == episodes:
                log.info("collect: reusing the complete collection %s (%d samples)", folder, done["samples"])
                return folder, "reused"
        log.info(
            "collect: %d episodes of world=%s seed=%d into %s", episodes, settings.world.name, seed, folder
        )
        done = collect(settings)
    log.info(
        "collect: %d samples in %d episodes, %.1f frames/s",
        done["samples"],
        done["episodes"],
        done["frames_per_second"],
    )
    return folder, "ran"


def train_config(cfg: DictConfig, data_dir: Path) -> DictConfig:
    """tools.train's config for the study: conf/train.yaml under the study's model, horizon, seed, strides, train."""
    return OmegaConf.merge(
        tool_defaults("train"),
        cfg.train,
        {
            "data_dir": str(data_dir),
            "model": cfg.model,
            "horizon": cfg.horizon,
            "seed": cfg.seed,
            "strides": list(cfg.strides),
            "progress": bool(cfg.progress),
        },
    )


def train_stage(cfg: DictConfig, store: Path, data_dir: Path) -> tuple[tuple[Path, list[dict]], str]:
    """(checkpoint, history) of the run for these training settings, trained (or resumed) unless finished."""
    from planner.learning.training import train
    from planner.models.checkpoint import read_checkpoint
    from tools.learning.training import settings_from_cfg

    settings = settings_from_cfg(train_config(cfg, data_dir))
    keyed = {
        k: v
        for k, v in dataclasses.asdict(settings).items()
        if k not in ("num_workers", "threads", "progress")
    }
    m = settings.model
    folder = (
        store
        / "train"
        / f"{m.kind}_h{m.horizon}_m{settings.ensemble_size}_s{settings.seed}_{short_hash(keyed)}"
    )
    checkpoint = folder / CHECKPOINT
    with locked(folder):
        if checkpoint.is_file():
            info = read_checkpoint(checkpoint)["info"]
            if info.get("epoch", 0) >= settings.epochs:
                log.info("train: reusing the finished run %s (%d epochs)", folder, info["epoch"])
                return (checkpoint, info.get("history", [])), "reused"
        log.info(
            "train: %s H%d, %d members, %d epochs into %s",
            m.kind,
            m.horizon,
            settings.ensemble_size,
            settings.epochs,
            folder,
        )
        result = train(settings, folder)
    return (result.checkpoint, result.history), "ran"


def evaluate_model_stage(
    cfg: DictConfig, checkpoint: Path, data_dir: Path, ood_dir: Path | None, out_dir: Path
) -> tuple[dict, str]:
    """tools.evaluate_model's result for the checkpoint (its metrics.json's one model) into out_dir."""
    from planner.learning.training import compute_threads
    from tools.learning.evaluation import evaluate_models

    path = out_dir / "metrics.json"
    if path.is_file():
        done = next(iter(json.loads(path.read_text())["models"].values()))
        if (done["checkpoint"], done["data_dir"], (done.get("ood") or {}).get("data_dir")) != (
            str(checkpoint),
            str(data_dir),
            None if ood_dir is None else str(ood_dir),
        ):
            raise ValueError(
                f"{out_dir} holds an evaluation of another checkpoint or data; use a new hydra.sweep.dir"
            )
        log.info("evaluate_model: reusing %s", path)
        return done, "reused"
    settings = OmegaConf.merge(
        tool_defaults("evaluate_model"),
        cfg.evaluate_model,
        {
            "checkpoint": str(checkpoint),
            "data_dir": str(data_dir),
            "ood_dir": None if ood_dir is None else str(ood_dir),
        },
    )
    torch.set_num_threads(compute_threads(settings.threads, settings.num_workers))
    out_dir.mkdir(parents=True, exist_ok=True)
    results, table, _ = evaluate_models(settings, [str(checkpoint)], out_dir)
    log.info("evaluate_model:\n%s", table)
    return next(iter(results.values())), "ran"


def drive_config(cfg: DictConfig, checkpoint: str | None) -> DictConfig:
    """tools.evaluate_drive's config: conf/evaluate_drive.yaml under the study's vehicle, planner and drive keys.

    Every planner with a model drives `checkpoint` (None: its own config's model, the LSTM for
    badgr and the shipped transformer for the others), and takes its seed from planner_seed.
    """
    defaults = tool_defaults("evaluate_drive")
    planner = OmegaConf.to_container(cfg.planner, resolve=False)
    if "checkpoint" in planner and checkpoint is not None:
        planner["checkpoint"] = "${checkpoint}"
    if "seed" in planner:
        planner["seed"] = int(cfg.planner_seed)
    return OmegaConf.merge(
        defaults,
        cfg.drive,
        {
            "vehicle": OmegaConf.to_container(cfg.vehicle, resolve=False),
            "planner": planner,
            "checkpoint": defaults.checkpoint if checkpoint is None else checkpoint,
            "goal": cfg.goal,
            "goal_latlon": cfg.goal_latlon,
            "deadline_s": cfg.deadline_s,
            "progress": bool(cfg.progress),
        },
    )


def evaluate_drive_stage(cfg: DictConfig, checkpoint: str, out_dir: Path) -> tuple[dict, str]:
    """tools.evaluate_drive's closed_loop.json for the study's planner into out_dir (finished worlds are kept)."""
    from tools.driving.evaluation import (
        check_settings,
        drive_worlds,
        driving_settings,
        score_worlds,
        world_seeds,
    )
    from tools.driving.loop import check_inputs

    settings = drive_config(cfg, checkpoint)
    if int(settings.worlds) < 1:
        raise ValueError(f"drive.worlds must be at least 1, got {settings.worlds}")
    if settings.vehicle._target_ != "vehicle_link.sim.SimVehicle":
        raise ValueError("evaluate_drive drives world seeds and needs vehicle=sim")
    out_dir.mkdir(parents=True, exist_ok=True)
    check_inputs(settings)
    check_settings(out_dir, driving_settings(settings))
    path = out_dir / "closed_loop.json"
    if path.is_file():
        done = json.loads(path.read_text())
        if sorted(done["worlds"]) == sorted(str(s) for s in world_seeds(settings)):
            log.info("evaluate_drive: reusing %s", path)
            return done, "reused"
    log.info(
        "evaluate_drive: %s on %d %s worlds from %d",
        settings.planner._target_,
        settings.worlds,
        settings.vehicle.world,
        settings.first_world,
    )
    drive_worlds(settings, out_dir)
    result, table, _ = score_worlds(settings, out_dir)
    log.info("evaluate_drive:\n%s", table)
    return result, "ran"
