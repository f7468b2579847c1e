"""Train an ensemble on one or several dataset directories: split, normalise, fit, validate, checkpoint, resume.

Several data dirs (sim collections and recorded runs) are split each by its own episodes and
their windows pooled (optionally drawn with a per-dir weight); they must share one camera
geometry unless `resize_images`. `init` starts from another checkpoint's weights (fine-tuning).

Deterministic for a seed: member initialisation, bootstrap resamples, sample order,
strides, augmentation and dropout are all drawn from generators seeded by (seed, epoch),
so a resumed run ends with the same weights as an uninterrupted one. Under torchrun each
process takes its share of every batch (planner.learning.distributed) and rank 0 alone
validates and writes.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, RandomSampler, WeightedRandomSampler
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from offroad_types import EVENT_CLASSES
from planner.learning import distributed
from planner.learning.data import WindowDataset, WindowSpec
from planner.learning.distributed import RankBatches, Ranks
from planner.learning.losses import (
    HEADS,
    LossWeights,
    class_weights,
    ensemble_loss,
    per_sample_loss,
    positive_weight,
)
from planner.learning.metrics import classification_report
from planner.learning.shards import DataError, DatasetInfo, Episode, load_dataset
from planner.learning.splits import bootstrap_counts, split_episodes
from planner.learning.windows import make_window
from planner.models.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from planner.models.config import ModelConfig
from planner.models.device import local_device, resolve_device
from planner.models.ensemble import Ensemble, Normalization
from planner.models.inductor_cache import use_private_inductor_cache

log = logging.getLogger(__name__)

CHECKPOINT_NAME = "ensemble.pt"
BEST_NAME = "ensemble_best.pt"
STATE_NAME = "train_state.pt"


@dataclass(frozen=True)
class SplitSpec:
    """How episodes are split; stored in the checkpoint so evaluation uses the same test set."""

    by: str = "episode"
    val_fraction: float = 0.15
    test_fraction: float = 0.15
    seed: int = 0


@dataclass(frozen=True)
class TrainSettings:
    """Everything `train` needs; built from the Hydra config by `tools.train`."""

    data_dir: str | tuple[str, ...]  # one dataset dir, or several (pooled)
    model: ModelConfig
    ensemble_size: int = 5
    bootstrap: bool = True
    seed: int = 0
    epochs: int = 10
    batch_size: int = 32
    samples_per_epoch: int | None = None
    lr: float = 1e-3
    weight_decay: float = 1e-4
    grad_clip: float = 10.0
    strides: tuple[int, ...] = (1, 2, 3)
    label_rule: str = "stride_priority"  # how a stride's event is labelled (planner.learning.windows)
    split: SplitSpec = field(default_factory=SplitSpec)
    flip: bool = True
    jitter: float = 0.2
    class_weighting: str = "sqrt_inverse"
    loss: LossWeights = field(default_factory=LossWeights)
    num_workers: int = 1
    threads: int | None = None  # None: one per core not taken by a DataLoader worker
    progress: bool = True
    data_weights: tuple[float, ...] | None = None  # per data dir: a window's relative chance to be drawn
    init: str | None = None  # checkpoint to start from (fine-tuning)
    init_normalization: str = (
        "checkpoint"  # with init: keep the checkpoint's normalisation, or "data": this data's
    )
    resize_images: bool = (
        False  # allow data dirs of different image sizes (all are resized to model.image_size)
    )
    device: str = "auto"  # auto | cpu | cuda | cuda:N (planner.models.device); torchrun: a GPU per rank

    @property
    def data_dirs(self) -> tuple[str, ...]:
        """The data dirs as a tuple (a single string is one dir)."""
        return (self.data_dir,) if isinstance(self.data_dir, (str, Path)) else tuple(self.data_dir)


INIT_NORMALIZATIONS = ("checkpoint", "data")


@dataclass
class TrainResult:
    """Where training wrote its outputs and how it went."""

    checkpoint: Path
    best_checkpoint: Path
    tensorboard_dir: Path
    history: list[dict]
    resumed_from_epoch: int


def train(settings: TrainSettings, out_dir: str | Path) -> TrainResult:
    """Train (or resume) the ensemble described by `settings`, writing into `out_dir`."""
    out_dir = Path(out_dir)
    ranks = distributed.current()
    if settings.batch_size % ranks.world:
        raise ValueError(
            f"batch_size must be a multiple of the number of processes ({ranks.world}), "
            f"got {settings.batch_size}"
        )
    device = local_device(resolve_device(settings.device), ranks.local_rank)
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(compute_threads(settings.threads, settings.num_workers, ranks.local_world))
    cfg = settings.model
    dirs = settings.data_dirs
    infos = [load_dataset(d) for d in dirs]
    check_geometry(dirs, infos, settings.resize_images)
    weights = dir_weights(settings.data_weights, len(dirs))
    splits = [_split(settings, d, info) for d, info in zip(dirs, infos)]
    train_eps = [ep for info, split in zip(infos, splits) for ep in episodes_of(info, split["train"])]
    val_eps = [ep for info, split in zip(infos, splits) for ep in episodes_of(info, split["val"])]
    if not train_eps:
        raise DataError(f"{', '.join(map(str, dirs))}: the split leaves no training episodes")
    base_spec = WindowSpec(
        horizon=cfg.horizon,
        strides=settings.strides,
        image_size=cfg.image_size,
        frames=cfg.frames,
        frame_gap=cfg.frame_gap_steps,
        seed=settings.seed,
        label_rule=settings.label_rule,
    )
    train_ds = WindowDataset(
        train_eps, WindowSpec(**{**base_spec.__dict__, "flip": settings.flip, "jitter": settings.jitter})
    )
    val_ds = WindowDataset(val_eps, base_spec) if val_eps else None
    dir_of = np.repeat(
        np.arange(len(dirs)), [len(split["train"]) for split in splits]
    )  # training episode -> dir
    window_weights = None if len(set(weights)) == 1 else np.asarray(weights)[dir_of[train_ds.index[:, 0]]]

    ckpt_path, state_path = out_dir / CHECKPOINT_NAME, out_dir / STATE_NAME
    provenance = {**_provenance(settings, dirs, infos, splits, weights), "device": device.type}
    stats = window_statistics(train_ds)
    if ckpt_path.exists():
        ensemble, history, opt_state = _resume(ckpt_path, state_path, settings, provenance)
    elif settings.init:
        ensemble = initial_ensemble(settings, train_ds, stats)
        history, opt_state = [], None
    else:
        ensemble = Ensemble(
            cfg, settings.ensemble_size, settings.seed, compute_normalization(train_ds, stats)
        )
        history, opt_state = [], None
    ensemble.to(device)
    optimizer = make_optimizer(ensemble, settings.lr, settings.weight_decay)
    if opt_state is not None:
        optimizer.load_state_dict(opt_state)  # its state follows the parameters' device
    start_epoch = len(history)

    counts = torch.from_numpy(
        bootstrap_counts(len(train_eps), settings.ensemble_size, settings.seed, settings.bootstrap)
    )
    loss_args = {
        "event_weight": torch.from_numpy(class_weights(stats["event_counts"], settings.class_weighting)).to(
            device
        ),
        "collision_pos_weight": positive_weight(stats["collision_rate"]),
        "bumpy_pos_weight": positive_weight(stats["bumpy_rate"]),
        "weights": settings.loss,
    }
    if ranks.world > 1:
        dist.barrier()  # every rank has decided fresh start or resume before rank 0 writes again
    writer = SummaryWriter(str(out_dir / "tb")) if ranks.main else None
    best_path = out_dir / BEST_NAME
    try:
        for epoch in range(start_epoch, settings.epochs):
            _set_lr(optimizer, settings.lr * 0.5 * (1 + math.cos(math.pi * epoch / settings.epochs)))
            train_stats = _train_epoch(
                ensemble, optimizer, train_ds, counts, loss_args, settings, epoch, ranks, window_weights
            )
            record = {"epoch": epoch + 1, **{f"train/{k}": v for k, v in train_stats.items()}}
            history.append(record)
            if not ranks.main:
                continue
            val_stats = evaluate_loss(ensemble, val_ds, loss_args, settings) if val_ds else {}
            record.update({f"val/{k}": v for k, v in val_stats.items()})
            assert writer is not None  # the main rank writes, the others went on above
            for key, value in record.items():
                if key != "epoch":
                    writer.add_scalar(key, value, epoch + 1)
            writer.flush()
            log.info(
                "epoch %d/%d: %s",
                epoch + 1,
                settings.epochs,
                ", ".join(f"{k}={v:.4g}" for k, v in record.items() if k != "epoch"),
            )
            torch.save(
                {"epoch": epoch + 1, "optimizer": on_cpu(optimizer.state_dict())},
                state_path.with_suffix(".tmp"),
            )
            os.replace(state_path.with_suffix(".tmp"), state_path)
            save_checkpoint(ckpt_path, ensemble, {**provenance, "epoch": epoch + 1, "history": history})
            score = [h.get("val/total", h["train/total"]) for h in history]
            if score[-1] <= min(score):
                shutil.copyfile(ckpt_path, best_path)
    finally:
        if writer is not None:
            writer.close()
    return TrainResult(ckpt_path, best_path, out_dir / "tb", history, start_epoch)


def on_cpu(value: object) -> object:
    """`value` with every tensor in it (nested dicts, lists, tuples) moved to the CPU: files stay device-free."""
    if isinstance(value, torch.Tensor):
        return value.cpu()
    if isinstance(value, dict):
        return {k: on_cpu(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(on_cpu(v) for v in value)
    return value


def to_device(batch: dict, device: torch.device) -> dict:
    """A DataLoader batch with its tensors on `device` (a no-op on the CPU)."""
    return {
        k: v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v for k, v in batch.items()
    }


def compute_threads(threads: int | None, num_workers: int, processes: int = 1) -> int:
    """torch intra-op threads: as given, or this process's share of the cores (`processes` training
    processes on the machine) left after its DataLoader workers.

    More threads than free cores makes every op wait for a descheduled thread: on a busy
    2-core machine 2 threads trained 5x slower than 1.
    """
    return threads or max(1, (os.cpu_count() or 1) // processes - num_workers)


def _split(settings: TrainSettings, data_dir: str, info: DatasetInfo) -> dict:
    """One data dir's episode split (each dir is split by itself, so each contributes to train, val and test)."""
    spec = settings.split
    try:
        return split_episodes(info.episodes, spec.by, spec.val_fraction, spec.test_fraction, spec.seed)
    except DataError as exc:
        raise DataError(f"data_dir {data_dir}: {exc}") from exc


def dir_weights(data_weights: tuple[float, ...] | None, count: int) -> list[float]:
    """Per data dir sampling weight (all 1 by default); ValueError naming data_weights when they do not fit."""
    if data_weights is None:
        return [1.0] * count
    values = list(data_weights)
    if len(values) != count or any(not isinstance(w, (int, float)) or not w > 0 for w in values):
        raise ValueError(f"data_weights must be {count} positive numbers, one per data_dir, got {values}")
    return [float(w) for w in values]


def check_geometry(dirs: tuple[str, ...], infos: list[DatasetInfo], resize_images: bool) -> None:
    """Refuse data dirs of different fields of view (always) or image sizes (unless resize_images), naming each."""
    geometry = [info.geometry() for info in infos]
    listed = "; ".join(
        f"{d}: {g['width']}x{g['height']} px, fov_h_deg {g['fov_h_deg']}" for d, g in zip(dirs, geometry)
    )
    if len({g["fov_h_deg"] for g in geometry if g["fov_h_deg"] is not None}) > 1:
        raise DataError(
            f"data_dir mixes camera fields of view ({listed}); a model learns one camera's view, "
            "so train on data of one field of view (resize_images does not change it)"
        )
    if len({(g["height"], g["width"]) for g in geometry}) > 1 and not resize_images:
        raise DataError(
            f"data_dir mixes image sizes ({listed}); pass resize_images=true to resize every image "
            "to the model's image_size"
        )


def file_fingerprint(path: str | Path) -> str:
    """sha256 of a file's bytes (first 16 hex digits): names a checkpoint whatever its path."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def portable_path(path: str | Path) -> str:
    """`path` relative to the working directory when it lies under it, else as given: a checkpoint names its data
    the way the README's commands do, not by one machine's absolute path (the fingerprint identifies the data)."""
    resolved, here = Path(path).resolve(), Path.cwd().resolve()
    return str(resolved.relative_to(here)) if resolved.is_relative_to(here) else str(path)


def trained_data(saved: dict) -> list[dict]:
    """A checkpoint's data dirs as [{path, fingerprint, split, weight}] (also for checkpoints of one dir before
    `data_dirs` was recorded)."""
    if "data_dirs" in saved:
        return list(saved["data_dirs"])
    return [
        {
            "path": saved.get("data_dir"),
            "fingerprint": saved.get("data"),
            "split": saved.get("split"),
            "weight": 1.0,
        }
    ]


def _provenance(
    settings: TrainSettings,
    dirs: tuple[str, ...],
    infos: list[DatasetInfo],
    splits: list[dict],
    weights: list[float],
) -> dict:
    """What a checkpoint records about its data and training, checked again on resume.

    `data_dirs` lists every dir; `data_dir`, `data` and `split` are the first dir's (what readers of one dir use).
    """
    entries = [
        {
            "path": portable_path(d),
            "fingerprint": info.fingerprint(),
            "geometry": info.geometry(),
            "split": split,
            "weight": weight,
        }
        for d, info, split, weight in zip(dirs, infos, splits, weights)
    ]
    init = None
    if settings.init:
        init = {
            "path": portable_path(settings.init),
            "sha256": file_fingerprint(settings.init),
            "normalization": settings.init_normalization,
        }
    return {
        "data_dir": entries[0]["path"],
        "data": entries[0]["fingerprint"],
        "data_dirs": entries,
        "camera": infos[0].camera(),
        "split_spec": dict(settings.split.__dict__),
        "split": entries[0]["split"],
        "strides": list(settings.strides),
        "label_rule": settings.label_rule,
        "seed": settings.seed,
        "bootstrap": settings.bootstrap,
        "epochs": settings.epochs,
        "init": init,
    }


def _same_run_keys(info: dict) -> dict:
    """The parts of a checkpoint's info that must match for a resume: each dir's data, split and weight, and
    the rest."""
    data = [
        {k: entry.get(k, 1.0 if k == "weight" else None) for k in ("fingerprint", "split", "weight")}
        for entry in trained_data(info)
    ]
    return {"data": data, **{k: info.get(k) for k in ("strides", "label_rule", "seed", "bootstrap", "init")}}


def initial_ensemble(settings: TrainSettings, dataset: WindowDataset, stats: dict) -> Ensemble:
    """The ensemble of `settings.init` to fine-tune: same model config, ensemble size and horizon, or
    CheckpointError."""
    if settings.init_normalization not in INIT_NORMALIZATIONS:
        raise ValueError(
            f"init_normalization must be one of {list(INIT_NORMALIZATIONS)}, got {settings.init_normalization!r}"
        )
    if settings.init is None:
        raise CheckpointError("no init checkpoint to fine-tune from (settings.init is None)")
    if not Path(settings.init).is_file():
        raise CheckpointError(f"init={settings.init} does not exist or is not a file")
    loaded, _ = load_checkpoint(settings.init, expect_config=settings.model)
    if loaded.size != settings.ensemble_size:
        raise CheckpointError(
            f"init={settings.init} has {loaded.size} members, the config asks for "
            f"ensemble.size={settings.ensemble_size}"
        )
    if settings.init_normalization == "checkpoint":
        return loaded
    ensemble = Ensemble(
        settings.model, settings.ensemble_size, settings.seed, compute_normalization(dataset, stats)
    )
    ensemble.load_stacked_state(loaded.stacked_state())
    return ensemble


def _resume(
    ckpt_path: Path, state_path: Path, settings: TrainSettings, provenance: dict
) -> tuple[Ensemble, list, dict]:
    """Load the last checkpoint and optimizer state; refuse if they belong to another run."""
    ensemble, saved = load_checkpoint(ckpt_path, expect_config=settings.model)
    if ensemble.size != settings.ensemble_size:
        raise CheckpointError(
            f"{ckpt_path} has {ensemble.size} members, the config asks for {settings.ensemble_size}"
        )
    ours, theirs = _same_run_keys(provenance), _same_run_keys(saved)
    for key, value in ours.items():
        if theirs[key] != value:
            raise CheckpointError(
                f"{ckpt_path} was trained with another {key} ({theirs[key]!r:.200} vs {value!r:.200}); "
                "use a new output dir (hydra.run.dir=...) to start a fresh run"
            )
    if not state_path.exists():
        raise CheckpointError(
            f"{ckpt_path} exists but {state_path} (optimizer state) is missing; cannot resume"
        )
    state = torch.load(state_path, map_location="cpu", weights_only=True)
    if state.get("epoch") != saved.get("epoch"):
        raise CheckpointError(
            f"{state_path} is from epoch {state.get('epoch')}, {ckpt_path} from {saved.get('epoch')} "
            "(interrupted while saving); delete the run dir to start again"
        )
    return ensemble, list(saved.get("history", [])), state["optimizer"]


def window_statistics(dataset: WindowDataset, max_windows: int = 4000) -> dict:
    """Label statistics over evenly spaced windows at every stride they allow.

    Returns per-step displacement RMS (H, 2) in metres, collision and bumpy step rates,
    and event-class counts over the window targets (what the loss actually sees).
    """
    spec = dataset.spec
    picks = np.linspace(0, len(dataset) - 1, min(max_windows, len(dataset))).astype(int)
    windows = []
    for i in picks:
        pos, start, count = (int(v) for v in dataset.index[i])
        for k in spec.strides[:count]:
            windows.append(
                make_window(dataset.episodes[pos], start, k, spec.horizon, spec.strides[-1], spec.label_rule)
            )
    disp = np.stack([w["displacement"] for w in windows])
    events = np.concatenate([w["event"] for w in windows])
    return {
        "disp_rms": np.sqrt(np.mean(disp**2, axis=0)),
        "collision_rate": _labelled_rate([w["collision"] for w in windows]),
        "bumpy_rate": _labelled_rate([w["bumpy"] for w in windows]),
        "event_counts": np.bincount(events[events >= 0], minlength=len(EVENT_CLASSES)),
    }


def _labelled_rate(targets: list[np.ndarray]) -> float:
    """Mean over windows of each window's positive rate among its labelled steps (NaN = no label); 0 if none."""
    rates = [t[~np.isnan(t)].mean() for t in targets if not np.isnan(t).all()]
    return float(np.mean(rates)) if rates else 0.0


def compute_normalization(dataset: WindowDataset, stats: dict, max_images: int = 256) -> Normalization:
    """Image channel mean/std from evenly spaced unaugmented frames; displacement scale = per-step RMS (floor 5 cm)."""
    spec = dataset.spec
    plain = WindowDataset(
        dataset.episodes,
        WindowSpec(spec.horizon, spec.strides, spec.image_size, seed=spec.seed, label_rule=spec.label_rule),
    )
    picks = np.linspace(0, len(plain) - 1, min(max_images, len(plain))).astype(int)
    images = torch.stack(
        [plain[int(i)]["image"] for i in picks]
    )  # current frames only: stats are per colour channel
    mean = images.mean((0, 2, 3))
    std = images.std((0, 2, 3)).clamp_min(0.02)
    scale = torch.from_numpy(stats["disp_rms"].clip(min=0.05).astype(np.float32))
    return Normalization(tuple(mean.tolist()), tuple(std.tolist()), scale)


def make_optimizer(ensemble: Ensemble, lr: float, weight_decay: float = 0.0) -> torch.optim.AdamW:
    """AdamW over the ensemble's weights, with torch's inductor cache kept out of /tmp."""
    use_private_inductor_cache()
    return torch.optim.AdamW(ensemble.parameters(), lr=lr, weight_decay=weight_decay)


def _set_lr(optimizer: torch.optim.Optimizer, lr: float) -> None:
    for group in optimizer.param_groups:
        group["lr"] = lr


def _loader(
    dataset: WindowDataset,
    settings: TrainSettings,
    generator: torch.Generator | None,
    ranks: Ranks = Ranks(),
    window_weights: np.ndarray | None = None,
) -> DataLoader:
    """In order (validation), or shuffled by `generator` with each batch cut to this rank's share (training);
    with `window_weights`, windows are drawn with replacement in proportion to them."""
    if generator is None:
        return DataLoader(dataset, batch_size=settings.batch_size, num_workers=settings.num_workers)
    sampler: RandomSampler | WeightedRandomSampler
    if window_weights is None:
        sampler = RandomSampler(dataset, num_samples=settings.samples_per_epoch, generator=generator)
    else:
        sampler = WeightedRandomSampler(
            window_weights.tolist(), settings.samples_per_epoch or len(dataset), generator=generator
        )
    return DataLoader(
        dataset,
        batch_sampler=RankBatches(sampler, settings.batch_size, ranks),
        num_workers=settings.num_workers,
    )


def clip_per_member(ensemble: Ensemble, max_norm: float) -> None:
    """Clip each member's gradient to `max_norm` separately (members stay independent)."""
    grads = [p.grad for p in ensemble.parameters() if p.grad is not None]
    sq = sum(g.pow(2).flatten(1).sum(1) for g in grads)
    assert isinstance(sq, torch.Tensor)  # called after backward: the members' parameters have gradients
    scale = (max_norm / (sq.sqrt() + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.view(-1, *([1] * (g.ndim - 1))))


def train_step(
    ensemble: Ensemble,
    optimizer: torch.optim.Optimizer,
    batch: dict,
    sample_weights: torch.Tensor,
    loss_args: dict,
    grad_clip: float,
    ranks: Ranks = Ranks(),
) -> dict[str, float]:
    """One optimisation step of all members on a shared batch (this rank's share of it); returns the mean loss terms."""
    batch, sample_weights = to_device(batch, ensemble.device), sample_weights.to(ensemble.device)
    raw = ensemble(batch["image"], batch["actions"], batch["speed"])
    terms = per_sample_loss(raw, batch, ensemble.disp_scale, **loss_args)
    if ranks.world == 1:
        loss, parts = ensemble_loss(terms, sample_weights, loss_args["weights"])
    else:
        loss, member_terms = distributed.global_ensemble_loss(terms, sample_weights, loss_args["weights"])
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if ranks.world > 1:
        parts = distributed.sum_gradients(list(ensemble.parameters()), member_terms)
    if grad_clip > 0:
        clip_per_member(ensemble, grad_clip)
    optimizer.step()
    return parts


def _train_epoch(
    ensemble: Ensemble,
    optimizer: torch.optim.Optimizer,
    dataset: WindowDataset,
    counts: torch.Tensor,
    loss_args: dict,
    settings: TrainSettings,
    epoch: int,
    ranks: Ranks,
    window_weights: np.ndarray | None = None,
) -> dict[str, float]:
    """One pass over the training windows (or `samples_per_epoch` of them), this rank's share of each batch."""
    ensemble.train()
    torch.manual_seed(settings.seed * 7919 + epoch)  # dropout
    dataset.epoch = epoch
    generator = torch.Generator().manual_seed(settings.seed * 104729 + epoch)
    sums: dict[str, float] = {}
    batches = 0
    bar = tqdm(
        _loader(dataset, settings, generator, ranks, window_weights),
        desc=f"epoch {epoch + 1}/{settings.epochs}",
        disable=not settings.progress or not ranks.main,
        leave=False,
    )
    for batch in bar:
        parts = train_step(
            ensemble, optimizer, batch, counts[:, batch["episode"]], loss_args, settings.grad_clip, ranks
        )
        for k, v in parts.items():
            sums[k] = sums.get(k, 0.0) + v
        batches += 1
        bar.set_postfix(loss=f"{parts['total']:.3f}")
    return {k: v / max(batches, 1) for k, v in sums.items()}


@torch.no_grad()
def evaluate_loss(
    ensemble: Ensemble, dataset: WindowDataset, loss_args: dict, settings: TrainSettings
) -> dict[str, float]:
    """Validation: mean loss terms over members and labelled steps (no bootstrap weights) and step-0 event metrics
    (over the windows whose step 0 has an event label; left out when none has)."""
    ensemble.eval()
    sums = {k: 0.0 for k in HEADS}
    labelled = {k: 0.0 for k in HEADS}
    true, pred = [], []
    for batch in _loader(dataset, settings, None):
        batch = to_device(batch, ensemble.device)
        raw = ensemble(batch["image"], batch["actions"], batch["speed"])
        terms = per_sample_loss(raw, batch, ensemble.disp_scale, **loss_args)
        for k in HEADS:
            sums[k] += float(terms[k].mean(0).sum())
            labelled[k] += float(terms["labelled"][k].sum())
        known = batch["event"][:, 0] >= 0
        true.append(batch["event"][known, 0].cpu())
        pred.append(raw["event_logits"].softmax(-1).mean(0)[known, 0].argmax(-1).cpu())
    means = {k: sums[k] / labelled[k] if labelled[k] else 0.0 for k in HEADS}
    stats = {"total": sum(getattr(loss_args["weights"], k) * means[k] for k in HEADS), **means}
    true_all = torch.cat(true).numpy()
    if len(true_all):
        report = classification_report(true_all, torch.cat(pred).numpy(), len(EVENT_CLASSES))
        stats.update({"event_accuracy_step0": report["accuracy"], "event_macro_f1_step0": report["macro_f1"]})
    return stats


def episodes_of(info: DatasetInfo, indices: list[int]) -> list[Episode]:
    """The episodes of `info` with the given indices, in that order."""
    by_index = {ep.index: ep for ep in info.episodes}
    return [by_index[i] for i in indices]
