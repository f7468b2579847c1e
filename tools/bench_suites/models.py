"""Benchmark suite `models`: ensemble inference as the planner calls it, and training throughput.

Rows (all measured in one process on this machine, `rounds` rounds each, the value being
the lowest round median): batched ensemble inference (5
members, one image, 64 candidates, H=20) and the plain loop over members and candidates
with the same weights, their ratio, the checkpoint size, and training samples/s of the
5-member ensemble at H=20 (model compute on a fixed batch; with `data_dir`, also end to
end through the DataLoader). The 1-minute load average is quoted with the inference rows:
the CPU is shared, and a busy neighbour slows every row.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader, RandomSampler

from planner.models.checkpoint import save_checkpoint
from planner.models.ensemble import Ensemble
from planner.models.images import to_model_input
from planner.learning.losses import LossWeights
from planner.models.config import ModelConfig
from planner.learning.data import WindowDataset, WindowSpec
from planner.learning.shards import load_dataset
from planner.learning.training import compute_threads, train_step

DEFAULTS = {
    "kinds": ["transformer", "lstm"],
    "members": 5,
    "candidates": 64,
    "horizon": 20,
    "image_shape": [72, 128, 3],
    "repeats": 30,
    "loop_repeats": 2,
    "rounds": 3,
    "train_batch": 32,
    "train_steps": 10,
    "threads": 2,
    "data_dir": None,
    "e2e_samples": 1024,
    "e2e_workers": 1,
    "model": {},  # ModelConfig overrides, e.g. {num_layers: 1}
}


CONF_MODEL = Path(__file__).resolve().parents[2] / "conf" / "model"


def model_config(kind: str, cfg: dict) -> ModelConfig:
    """The model of conf/model/<kind>.yaml (what tools.train builds) with the suite's overrides."""
    base = OmegaConf.to_container(OmegaConf.load(CONF_MODEL / f"{kind}.yaml"))
    return ModelConfig.from_dict({**base, **cfg["model"], "horizon": cfg["horizon"]})


def _describe(model: ModelConfig) -> str:
    inputs = f"{model.frames} frame(s)" + (" + speed" if model.speed_input else "")
    depth = f", conv depth {model.conv_depth}" if model.conv_depth else ""
    return f"width {model.embed_dim}, {model.state_tokens} image token(s), {model.num_layers} layer(s), {inputs}{depth}"


def _median_ms(fn, repeats: int, warmup: int = 3, rounds: int = 1) -> tuple[float, float]:
    """(lowest per-round median, median over all calls) in ms.

    On a CPU shared with other jobs a round can be slowed many times over by a neighbour;
    the lowest round median is what the code costs, the overall median what it got.
    """
    for _ in range(warmup):
        fn()
    medians, times = [], []
    for _ in range(rounds):
        chunk = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            chunk.append(time.perf_counter() - start)
        medians.append(statistics.median(chunk))
        times += chunk
    return min(medians) * 1e3, statistics.median(times) * 1e3


def _loop_predict(members: list, ensemble: Ensemble, frames: list[np.ndarray], actions: torch.Tensor, speed: float) -> list:
    """The naive way: every member on every candidate separately, image(s) prepared each time."""
    out = []
    size = ensemble.cfg.image_size
    with torch.inference_mode():
        for member in members:
            for c in range(actions.shape[0]):
                x = ensemble.normalize(torch.cat([to_model_input(frame, size) for frame in frames])[None])
                out.append(member(x, actions[c : c + 1], torch.tensor([speed])))
    return out


def inference_rows(kind: str, cfg: dict) -> list[dict]:
    """Batched (all members and candidates in one call) vs looped inference, plus checkpoint size."""
    model = model_config(kind, cfg)
    ensemble = Ensemble(model, cfg["members"], seed=0).eval()
    rng = np.random.default_rng(0)
    frames = list(rng.integers(0, 256, size=(model.frames, *cfg["image_shape"]), dtype=np.uint8))
    earlier = frames[1] if model.frames == 2 else None
    actions = torch.from_numpy(rng.uniform([-1, 0], [1, 1], size=(cfg["candidates"], cfg["horizon"], 2)).astype(np.float32))
    members = ensemble.unstack()
    batched, batched_all = _median_ms(lambda: ensemble.predict(frames[0], actions, earlier, speed=0.5), cfg["repeats"],
                                      rounds=cfg["rounds"])
    looped, looped_all = _median_ms(
        lambda: _loop_predict(members, ensemble, frames, actions, 0.5), cfg["loop_repeats"], warmup=1, rounds=cfg["rounds"]
    )
    with tempfile.TemporaryDirectory() as tmp:
        size_mb = save_checkpoint(Path(tmp) / "e.pt", ensemble, {}).stat().st_size / 1e6
    load = os.getloadavg()[0]
    shape = (f"{cfg['members']} members, 1 image, {cfg['candidates']} candidates, H={cfg['horizon']}, "
             f"{_describe(model)}, load {load:.1f}")
    return [
        {"name": f"{kind}/ensemble_inference_batched", "value": batched, "unit": "ms (median)", "all_rounds_median": batched_all,
         "setup": shape},
        {"name": f"{kind}/ensemble_inference_loop", "value": looped, "unit": "ms (median)", "all_rounds_median": looped_all,
         "setup": shape},
        {"name": f"{kind}/inference_speedup", "value": looped / batched, "unit": "x", "setup": "loop / batched"},
        {"name": f"{kind}/checkpoint_size", "value": size_mb, "unit": "MB", "setup": f"{cfg['members']} members"},
    ]


def train_compute_row(kind: str, cfg: dict) -> dict:
    """Training samples/s of the ensemble on a fixed synthetic batch (model compute only)."""
    model = model_config(kind, cfg)
    ensemble = Ensemble(model, cfg["members"], seed=0).train()
    optimizer = torch.optim.AdamW(ensemble.parameters(), lr=1e-3)
    b, h = cfg["train_batch"], cfg["horizon"]
    g = torch.Generator().manual_seed(0)
    batch = {
        "image": torch.rand(b, 3 * model.frames, *model.image_size, generator=g),
        "actions": torch.rand(b, h, 2, generator=g),
        "speed": torch.rand(b, generator=g),
        "event": torch.randint(0, model.num_classes, (b, h), generator=g),
        "collision": torch.randint(0, 2, (b, h), generator=g).float(),
        "bumpy": torch.randint(0, 2, (b, h), generator=g).float(),
        "displacement": torch.randn(b, h, 2, generator=g),
    }
    loss_args = {"event_weight": torch.ones(model.num_classes), "collision_pos_weight": 1.0, "bumpy_pos_weight": 1.0,
                 "weights": LossWeights()}
    weights = torch.ones(cfg["members"], b)
    ms, _ = _median_ms(lambda: train_step(ensemble, optimizer, batch, weights, loss_args, 10.0), cfg["train_steps"],
                       warmup=2, rounds=cfg["rounds"])
    return {"name": f"{kind}/train_throughput_compute", "value": b / (ms / 1e3), "unit": "samples/s",
            "setup": f"{cfg['members']} members, H={h}, {_describe(model)}, batch {b}, forward+backward+AdamW"}


def train_e2e_row(kind: str, cfg: dict) -> dict:
    """Training samples/s with data loading: HDF5 reads, resize, augmentation in a DataLoader worker, steps.

    Setup (indexing, normalisation statistics) is outside the timer; the first batch is a warm-up.
    """
    model = model_config(kind, cfg)
    info = load_dataset(cfg["data_dir"])
    spec = WindowSpec(model.horizon, image_size=model.image_size, frames=model.frames, frame_gap=model.frame_gap_steps,
                      flip=True, jitter=0.2)
    dataset = WindowDataset(list(info.episodes), spec)
    sampler = RandomSampler(dataset, num_samples=cfg["e2e_samples"], generator=torch.Generator().manual_seed(0))
    loader = DataLoader(dataset, batch_size=cfg["train_batch"], sampler=sampler, num_workers=cfg["e2e_workers"])
    ensemble = Ensemble(model, cfg["members"], seed=0).train()
    optimizer = torch.optim.AdamW(ensemble.parameters(), lr=1e-3)
    loss_args = {"event_weight": torch.ones(model.num_classes), "collision_pos_weight": 1.0, "bumpy_pos_weight": 1.0,
                 "weights": LossWeights()}
    torch.set_num_threads(compute_threads(None, cfg["e2e_workers"]))
    samples, start = 0, None
    for batch in loader:
        train_step(ensemble, optimizer, batch, torch.ones(cfg["members"], len(batch["event"])), loss_args, 10.0)
        if start is None:
            start = time.perf_counter()
        else:
            samples += len(batch["event"])
    seconds = time.perf_counter() - start
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg["threads"])
    return {"name": f"{kind}/train_throughput_end_to_end", "value": samples / seconds, "unit": "samples/s",
            "setup": f"{cfg['members']} members, H={model.horizon}, {_describe(model)}, {cfg['e2e_workers']} worker(s), "
                     f"{threads} thread(s), "
                     f"{samples} samples of {cfg['data_dir']}"}


def run(cfg: DictConfig | dict | None = None) -> list[dict]:
    """Run the suite; every key of DEFAULTS can be overridden by `cfg` (an empty cfg is fine)."""
    given = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg or {})
    settings = {**DEFAULTS, **given}
    torch.set_num_threads(settings["threads"])
    rows: list[dict] = []
    for kind in settings["kinds"]:
        rows += inference_rows(kind, settings)
        rows.append(train_compute_row(kind, settings))
        if settings["data_dir"]:
            rows.append(train_e2e_row(kind, settings))
    return rows
