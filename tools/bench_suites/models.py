"""Benchmark suite `models`: ensemble inference as the planner calls it, and training throughput.

Rows (all measured in one process on this machine, `rounds` rounds each, the value being
the lowest round median): batched ensemble inference (5
members, one image, 64 candidates, H=20) and the plain loop over members and candidates
with the same weights, their ratio, the checkpoint size, and training samples/s of the
5-member ensemble at H=20 (model compute on a fixed batch; with `data_dir`, also end to
end through the DataLoader). The 1-minute load average is quoted with the inference rows:
the CPU is shared, and a busy neighbour slows every row.

`fast_path` rows (with `fast_path: {}` or settings of FAST_PATH): the planning fast path on the shipped
checkpoint and on models of its config at other horizons, per thread count and candidate
count: the plain full-sequence path (what `predict` ran before the fast path) against
`encode` + `predict_encoded`, `encode` alone, the decoder's matmul FLOP rate against a
large square matmul, scaled_dot_product_attention against the cached attention,
and (with `compile: true`, about 20 s of compiling per model) torch.compile of the decoder.
"""

from __future__ import annotations

import math
import os
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader, RandomSampler

from planner.learning.data import WindowDataset, WindowSpec
from planner.learning.losses import LossWeights
from planner.learning.shards import load_dataset
from planner.learning.training import compute_threads, make_optimizer, train_step
from planner.models.checkpoint import load_checkpoint, save_checkpoint
from planner.models.config import ModelConfig
from planner.models.ensemble import Ensemble
from planner.models.images import to_model_input
from planner.models.members import SelfAttention, layer_norm
from tools.bench_suites.flops import count_flops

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
    "fast_path": None,  # a mapping (even {}) adds the fast-path rows: FAST_PATH with its keys over them
}
FAST_PATH = {
    "checkpoint": "models/transformer_h10.pt",  # relative to the repository root
    "horizons": [10, 20],  # the checkpoint's own, or its config with fresh weights at another horizon
    "candidates": [32, 64, 192],
    "threads": [1, 2],
    "matmul_size": 1024,
    "compile": False,
}

ROOT = Path(__file__).resolve().parents[2]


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


def _lowest_medians_ms(fns: dict, repeats: int, rounds: int) -> dict[str, float]:
    """Lowest per-round median (ms) of each function, the rounds of all functions interleaved so
    that a neighbour's burst of load slows them alike."""
    best = {name: math.inf for name in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            best[name] = min(best[name], _median_ms(fn, repeats)[0])
    return best


def _loop_predict(
    members: list, ensemble: Ensemble, frames: list[np.ndarray], actions: torch.Tensor, speed: float
) -> list:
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
    actions = torch.from_numpy(
        rng.uniform([-1, 0], [1, 1], size=(cfg["candidates"], cfg["horizon"], 2)).astype(np.float32)
    )
    members = ensemble.unstack()
    batched, batched_all = _median_ms(
        lambda: ensemble.predict(frames[0], actions, earlier, speed=0.5), cfg["repeats"], rounds=cfg["rounds"]
    )
    looped, looped_all = _median_ms(
        lambda: _loop_predict(members, ensemble, frames, actions, 0.5),
        cfg["loop_repeats"],
        warmup=1,
        rounds=cfg["rounds"],
    )
    with tempfile.TemporaryDirectory() as tmp:
        size_mb = save_checkpoint(Path(tmp) / "e.pt", ensemble, {}).stat().st_size / 1e6
    load = os.getloadavg()[0]
    shape = (
        f"{cfg['members']} members, 1 image, {cfg['candidates']} candidates, H={cfg['horizon']}, "
        f"{_describe(model)}, load {load:.1f}"
    )
    return [
        {
            "name": f"{kind}/ensemble_inference_batched",
            "value": batched,
            "unit": "ms (median)",
            "all_rounds_median": batched_all,
            "setup": shape,
        },
        {
            "name": f"{kind}/ensemble_inference_loop",
            "value": looped,
            "unit": "ms (median)",
            "all_rounds_median": looped_all,
            "setup": shape,
        },
        {
            "name": f"{kind}/inference_speedup",
            "value": looped / batched,
            "unit": "x",
            "setup": "loop / batched",
        },
        {
            "name": f"{kind}/checkpoint_size",
            "value": size_mb,
            "unit": "MB",
            "setup": f"{cfg['members']} members",
        },
    ]


def _plain_predict(ensemble: Ensemble, image: np.ndarray, actions: torch.Tensor):
    """The full-sequence path on a camera image: resize, encoder, all K + H tokens per candidate."""
    return ensemble.predict_batch(to_model_input(image, ensemble.cfg.image_size)[None], actions)


def _sdpa_attention(
    attn: SelfAttention, x: torch.Tensor, past: tuple[torch.Tensor, torch.Tensor], mask: torch.Tensor
) -> torch.Tensor:
    """`attn.attend_cached` through F.scaled_dot_product_attention: the image keys/values copied to every candidate."""
    groups, n, length, dim = x.shape
    dh = dim // attn.heads
    q, k, v = (
        attn.qkv(x).view(groups, n, length, 3, attn.heads, dh).permute(3, 0, 1, 4, 2, 5)
    )  # (G, N, heads, L, dh) each
    shared = [t.unsqueeze(1).expand(groups, n, *t.shape[1:]) for t in (past[0] * math.sqrt(dh), past[1])]
    keys, values = torch.cat([shared[0], k], -2), torch.cat([shared[1], v], -2)
    full_mask = torch.cat([torch.zeros(length, past[0].shape[-2]), mask], -1)
    out = F.scaled_dot_product_attention(q, keys, values, attn_mask=full_mask)
    return attn.out(out.transpose(2, 3).reshape(groups, n, length, dim))


def _fast_path_ensembles(fp: dict, members: int) -> list[tuple[str, Ensemble]]:
    """The shipped checkpoint and, per other horizon, a model of its config with fresh (seeded) weights."""
    shipped, _ = load_checkpoint(ROOT / fp["checkpoint"])
    out = []
    for horizon in fp["horizons"]:
        if horizon == shipped.cfg.horizon:
            out.append((f"H{horizon} checkpoint", shipped))
        else:
            out.append(
                (
                    f"H{horizon} fresh weights",
                    Ensemble(replace(shipped.cfg, horizon=horizon), members, seed=0).eval(),
                )
            )
    return out


def fast_path_rows(cfg: dict) -> list[dict]:
    """Plain path vs encode + predict_encoded, encode alone, FLOP rate, SDPA and (optionally) torch.compile."""
    fp, repeats, rounds = cfg["fast_path"], cfg["repeats"], cfg["rounds"]
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, size=tuple(cfg["image_shape"]), dtype=np.uint8)
    rows = []
    for label, ens in _fast_path_ensembles(fp, cfg["members"]):
        h = ens.cfg.horizon
        actions = {
            n: torch.from_numpy(rng.uniform([-1, 0], [1, 1], size=(n, h, 2)).astype(np.float32))
            for n in fp["candidates"]
        }
        encoded = ens.encode(image)
        for threads in fp["threads"]:
            torch.set_num_threads(threads)
            setup = (
                f"{label}, {ens.size} members, {_describe(ens.cfg)}, {threads} thread(s), "
                f"load {os.getloadavg()[0]:.1f}"
            )
            # every lambda is timed within its iteration (B023: the loop variables are the ones meant)
            fns = {"encode": lambda: ens.encode(image)}  # noqa: B023
            for n, a in actions.items():
                fns[f"plain_predict/N{n}"] = lambda a=a: _plain_predict(ens, image, a)  # noqa: B023
                fns[f"encode_and_predict_encoded/N{n}"] = lambda a=a: ens.predict_encoded(  # noqa: B023
                    ens.encode(image),  # noqa: B023
                    a,
                )
                fns[f"predict_encoded/N{n}"] = lambda a=a: ens.predict_encoded(encoded, a)  # noqa: B023
            ms = _lowest_medians_ms(fns, repeats, rounds)
            prefix = f"fast_path/H{h}/threads{threads}"
            rows += [
                {"name": f"{prefix}/{name}", "value": value, "unit": "ms (median)", "setup": setup}
                for name, value in ms.items()
            ]
            rows += [
                {
                    "name": f"{prefix}/cache_speedup/N{n}",
                    "value": ms[f"plain_predict/N{n}"] / ms[f"encode_and_predict_encoded/N{n}"],
                    "unit": "x",
                    "setup": "plain_predict / (encode + predict_encoded)",
                }
                for n in actions
            ]
            rows += _flop_rate_rows(ens, encoded, actions, ms, fp, prefix, setup)
            rows.append(_sdpa_row(ens, encoded, actions, repeats, rounds, prefix, setup))
            if fp["compile"]:
                rows += _compile_rows(ens, encoded, actions, repeats, rounds, prefix, setup)
    torch.set_num_threads(cfg["threads"])
    return rows


def _flop_rate_rows(
    ens: Ensemble, encoded, actions: dict, ms: dict, fp: dict, prefix: str, setup: str
) -> list[dict]:
    """The decoder's matmul FLOPs per call (counted by torch), its achieved rate, and a square matmul's rate."""
    size = fp["matmul_size"]
    a, b = torch.randn(size, size), torch.randn(size, size)
    square = _median_ms(lambda: torch.mm(a, b), 10)[0]
    peak = 2 * size**3 / (square / 1e3)
    rows = [
        {
            "name": f"{prefix}/matmul_{size}",
            "value": peak / 1e9,
            "unit": "GFLOP/s",
            "setup": f"{size}x{size} fp32 torch.mm, {setup}",
        }
    ]
    for n, a in actions.items():
        flops = count_flops(lambda: ens.predict_encoded(encoded, a))  # noqa: B023 (counted at once)
        rate = flops / (ms[f"predict_encoded/N{n}"] / 1e3)
        rows.append(
            {
                "name": f"{prefix}/predict_encoded_flop_rate/N{n}",
                "value": rate / 1e9,
                "unit": "GFLOP/s",
                "mflop_per_call": flops / 1e6,
                "setup": f"{flops / 1e6:.1f} MFLOP of matmuls per call, "
                f"{100 * rate / peak:.0f}% of the {size}^2 matmul rate",
            }
        )
    return rows


def _sdpa_row(
    ens: Ensemble, encoded, actions: dict, repeats: int, rounds: int, prefix: str, setup: str
) -> dict:
    """First-layer cached attention at the middle candidate count: `attend_cached` (kept) vs PyTorch's SDPA."""
    n = sorted(actions)[len(actions) // 2]
    core, k = ens.stacked.decoder.core, ens.cfg.state_tokens
    block = core.blocks[0]
    x = layer_norm(
        ens.stacked.decoder.action_embed(actions[n].expand(ens.size, -1, -1, -1))
        + core.position[:, k:].unsqueeze(1),
        block.norm1.eps,
    )
    past, mask = encoded.prepared[:2], core.mask[k:, k:]
    with torch.inference_mode():
        diff = (
            (_sdpa_attention(block.attn, x, past, mask) - block.attn.attend_cached(x, past, mask))
            .abs()
            .max()
            .item()
        )
        ms = _lowest_medians_ms(
            {
                "cached": lambda: block.attn.attend_cached(x, past, mask),
                "sdpa": lambda: _sdpa_attention(block.attn, x, past, mask),
            },
            repeats,
            rounds,
        )
    return {
        "name": f"{prefix}/attention_sdpa_vs_cached/N{n}",
        "value": ms["sdpa"] / ms["cached"],
        "unit": "x (time ratio)",
        "setup": f"layer 1 attention: SDPA {ms['sdpa']:.3f} ms, attend_cached {ms['cached']:.3f} ms, "
        f"max diff {diff:.1e}; {setup}",
    }


def _compile_rows(
    ens: Ensemble, encoded, actions: dict, repeats: int, rounds: int, prefix: str, setup: str
) -> list[dict]:
    """torch.compile (inductor, dynamic shapes) of the stacked decoder's `decode`, in a fresh cache removed after."""
    from torch._inductor.utils import fresh_cache

    decoder = ens.stacked.decoder
    inputs = {n: a.expand(ens.size, -1, -1, -1) for n, a in actions.items()}
    rows = []
    with fresh_cache(), torch.inference_mode():
        compiled = torch.compile(decoder.decode, dynamic=True)
        start = time.perf_counter()
        first = next(iter(inputs))
        compiled(encoded.prepared, inputs[first])
        rows.append(
            {
                "name": f"{prefix}/compile_time",
                "value": time.perf_counter() - start,
                "unit": "s",
                "setup": f"torch.compile(dynamic=True), first call at N={first}, fresh cache; {setup}",
            }
        )
        for n, a in inputs.items():
            eager, fast = decoder.decode(encoded.prepared, a), compiled(encoded.prepared, a)
            diff = max((eager[key] - fast[key]).abs().max().item() for key in eager)
            ms = _lowest_medians_ms(
                {
                    "eager": lambda a=a: decoder.decode(encoded.prepared, a),
                    "compiled": lambda a=a: compiled(encoded.prepared, a),
                },
                repeats,
                rounds,
            )
            rows.append(
                {
                    "name": f"{prefix}/compiled_decode_speedup/N{n}",
                    "value": ms["eager"] / ms["compiled"],
                    "unit": "x",
                    "setup": f"eager {ms['eager']:.3f} ms, compiled {ms['compiled']:.3f} ms, max diff {diff:.1e}",
                }
            )
    return rows


def train_compute_row(kind: str, cfg: dict) -> dict:
    """Training samples/s of the ensemble on a fixed synthetic batch (model compute only)."""
    model = model_config(kind, cfg)
    ensemble = Ensemble(model, cfg["members"], seed=0).train()
    optimizer = make_optimizer(ensemble, lr=1e-3)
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
    loss_args = {
        "event_weight": torch.ones(model.num_classes),
        "collision_pos_weight": 1.0,
        "bumpy_pos_weight": 1.0,
        "weights": LossWeights(),
    }
    weights = torch.ones(cfg["members"], b)
    ms, _ = _median_ms(
        lambda: train_step(ensemble, optimizer, batch, weights, loss_args, 10.0),
        cfg["train_steps"],
        warmup=2,
        rounds=cfg["rounds"],
    )
    return {
        "name": f"{kind}/train_throughput_compute",
        "value": b / (ms / 1e3),
        "unit": "samples/s",
        "setup": f"{cfg['members']} members, H={h}, {_describe(model)}, batch {b}, forward+backward+AdamW",
    }


def train_e2e_row(kind: str, cfg: dict) -> dict:
    """Training samples/s with data loading: HDF5 reads, resize, augmentation in a DataLoader worker, steps.

    Setup (indexing, normalisation statistics) is outside the timer; the first batch is a warm-up.
    """
    model = model_config(kind, cfg)
    info = load_dataset(cfg["data_dir"])
    spec = WindowSpec(
        model.horizon,
        image_size=model.image_size,
        frames=model.frames,
        frame_gap=model.frame_gap_steps,
        flip=True,
        jitter=0.2,
    )
    dataset = WindowDataset(list(info.episodes), spec)
    sampler = RandomSampler(
        dataset, num_samples=cfg["e2e_samples"], generator=torch.Generator().manual_seed(0)
    )
    loader = DataLoader(
        dataset, batch_size=cfg["train_batch"], sampler=sampler, num_workers=cfg["e2e_workers"]
    )
    ensemble = Ensemble(model, cfg["members"], seed=0).train()
    optimizer = make_optimizer(ensemble, lr=1e-3)
    loss_args = {
        "event_weight": torch.ones(model.num_classes),
        "collision_pos_weight": 1.0,
        "bumpy_pos_weight": 1.0,
        "weights": LossWeights(),
    }
    torch.set_num_threads(compute_threads(None, cfg["e2e_workers"]))
    samples, start = 0, None
    for batch in loader:
        train_step(
            ensemble, optimizer, batch, torch.ones(cfg["members"], len(batch["event"])), loss_args, 10.0
        )
        if start is None:
            start = time.perf_counter()
        else:
            samples += len(batch["event"])
    seconds = time.perf_counter() - start
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg["threads"])
    return {
        "name": f"{kind}/train_throughput_end_to_end",
        "value": samples / seconds,
        "unit": "samples/s",
        "setup": f"{cfg['members']} members, H={model.horizon}, {_describe(model)}, {cfg['e2e_workers']} worker(s), "
        f"{threads} thread(s), "
        f"{samples} samples of {cfg['data_dir']}",
    }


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
    if settings["fast_path"] is not None:
        rows += fast_path_rows({**settings, "fast_path": {**FAST_PATH, **settings["fast_path"]}})
    return rows
