"""Benchmark suite `planning`: one hybrid planner tick and its stages, on real sim observations.

A pursuit drive on world `world_seed` records `ticks` observations; the hybrid planner (built
from conf/planner/hybrid.yaml, as tools.drive builds it, with no deadline so every tick runs in
full) plans on each in order, at horizon 10 (the shipped model) and 20 (an untrained ensemble of
the shipped weights with the position table extended). Rows: median and p95 of the whole
tick and of each stage (MHE, image encoding, steering optimisation, NMPC), the share of the tick
spent in ensemble calls, and the ensemble calls' achieved FLOP rate against a large matrix
product in the same process. Ticks before the MHE window is full are not counted. One more row per
horizon and population times the CMA-ES search alone on a cost that costs nothing: the optimizer's
own overhead in the steering stage.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from hydra import compose
from hydra.utils import instantiate
from omegaconf import DictConfig

from planner.control.optimizers import CMAES
from planner.models.checkpoint import load_checkpoint, save_checkpoint
from planner.models.ensemble import Ensemble
from planner.planners.pursuit import PursuitPlanner
from tools.bench_suites.flops import count_flops
from vehicle_link.sim import SimVehicle

ROOT = Path(__file__).resolve().parents[2]
DEFAULTS = {
    "world_seed": 0,
    "ticks": 60,
    "warmup_ticks": 12,
    "horizons": [10, 20],
    "populations": [32, 64],
    "threads": 1,
    "checkpoint": "models/transformer_h10.pt",
}
STAGES = ("time_estimator_s", "time_encode_s", "time_steering_s", "time_nmpc_s", "time_total_s")


def sim_observations(world_seed: int, ticks: int) -> list:
    """Observations of a pursuit drive on the sim (the car moves, so every tick sees a new image)."""
    vehicle = SimVehicle(world_seed=world_seed)
    pursuit = PursuitPlanner(throttle=0.5)
    observations = []
    try:
        vehicle.start()
        for _ in range(ticks):
            observation = vehicle.observe()
            observations.append(observation)
            command, _ = pursuit.plan(observation)
            vehicle.command(command.steer, command.throttle)
    finally:
        vehicle.close()
    return observations


def _dynamics_file() -> str:
    """The shipped fitted dynamics, or null (the paper's parameters) where none is shipped."""
    path = ROOT / "models" / "dynamics.yaml"
    return str(path) if path.is_file() else "null"


def _checkpoint_for(horizon: int, shipped: Path, folder: Path) -> Path:
    """The shipped checkpoint at its own horizon; else its weights with the position table cut or
    extended (later steps reuse the last position), so the predictions, and the solvers' work on
    them, stay those of a trained model while the compute is that of the other horizon."""
    ensemble, info = load_checkpoint(shipped)
    if ensemble.cfg.horizon == horizon:
        return shipped
    longer = Ensemble(
        type(ensemble.cfg).from_dict({**ensemble.cfg.to_dict(), "horizon": horizon}), ensemble.size
    )
    state = ensemble.stacked_state()
    position = state["decoder.core.position"]  # (M, K + H, D)
    rows = ensemble.cfg.state_tokens + horizon
    last = position[:, -1:].expand(-1, max(rows - position.shape[1], 0), -1)
    state["decoder.core.position"] = torch.cat([position, last], dim=1)[:, :rows]
    scale = ensemble.disp_scale
    longer.load_stacked_state(state)
    longer.disp_scale.copy_(torch.cat([scale, scale[-1:].expand(max(horizon - len(scale), 0), -1)])[:horizon])
    path = folder / f"shipped_as_h{horizon}.pt"
    save_checkpoint(path, longer, info)
    return path


def matmul_gflops(size: int, repeats: int = 20) -> float:
    """Achieved GFLOP/s of a square fp32 matrix product: this process's practical peak."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    torch.mm(a, b)
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b)
        seconds.append(time.perf_counter() - start)
    return 2 * size**3 / float(np.median(seconds)) / 1e9


def flops_per_sequence(planner, observation, sequences: int = 64) -> float:
    """Matmul FLOPs of the planner's ensemble per scored action sequence (the decoder is linear in them)."""
    encoded = planner.ensemble.encode(observation.image)
    actions = torch.zeros(sequences, planner.horizon, 2)
    return count_flops(lambda: planner.ensemble.predict_encoded(encoded, actions)) / sequences


class _CountingEnsemble:
    """Times every `predict_encoded` of the planner's ensemble and counts the sequences it scored."""

    def __init__(self, ensemble) -> None:
        self.real = ensemble.predict_encoded
        self.seconds, self.sequences = 0.0, 0
        ensemble.predict_encoded = self

    def __call__(self, encoded, actions):
        start = time.perf_counter()
        out = self.real(encoded, actions)
        self.seconds += time.perf_counter() - start
        self.sequences += int(actions.shape[0])
        return out


def search_overhead_row(horizon: int, population: int, repeats: int = 200) -> dict:
    """Median and p95 of one CMA-ES `optimize` (3 generations) on a free cost: cma's own time per tick."""
    optimizer = CMAES(population=population, iterations=3)
    x0 = np.zeros(horizon)
    seconds = []
    for i in range(repeats + 10):
        start = time.perf_counter()
        result = optimizer.optimize(lambda pop: np.square(pop - 0.3).sum(-1), x0)
        if i >= 10:  # the first calls build the strategy template
            seconds.append(time.perf_counter() - start)
        x0 = np.r_[result.best[1:], result.best[-1:]]
    return {
        "name": f"H{horizon}, CMA-ES population {population} x 3: search alone (free cost)",
        "median_ms": 1000.0 * float(np.median(seconds)),
        "p95_ms": 1000.0 * float(np.percentile(seconds, 95)),
        "ticks": repeats,
    }


def tick_rows(horizon: int, population: int, checkpoint: Path, observations: list, cfg: dict) -> list[dict]:
    """Rows for the hybrid planner at this horizon and CMA-ES population."""
    # tools.bench is a Hydra app on the same conf/ folder: compose tools.drive's config within it
    node = compose(
        "drive",
        [
            f"checkpoint={checkpoint}",
            "planner=hybrid",
            "deadline_s=null",
            f"planner.dynamics={_dynamics_file()}",
            f"planner.optimizer.population={population}",
            f"planner.threads={cfg['threads']}",
        ],
    ).planner
    planner = instantiate(node)
    flop_source = planner.ensemble.predict_encoded
    counter = _CountingEnsemble(planner.ensemble)
    times: dict[str, list[float]] = {stage: [] for stage in STAGES}
    ensemble_share, sequences = [], []
    for i, observation in enumerate(observations):
        counter.seconds, counter.sequences = 0.0, 0
        _, diagnostics = planner.plan(observation)
        if i < cfg["warmup_ticks"] or diagnostics.get("status") != "driving":
            continue
        for stage in STAGES:
            times[stage].append(1000.0 * diagnostics[stage])
        ensemble_share.append(counter.seconds / diagnostics["time_total_s"])
        sequences.append(counter.sequences)
    label = f"H{horizon}, CMA-ES population {population} x {planner.optimizer.iterations}"
    rows = [
        {
            "name": f"{label}: {stage.removeprefix('time_').removesuffix('_s')}",
            "median_ms": float(np.median(v)),
            "p95_ms": float(np.percentile(v, 95)),
            "ticks": len(v),
        }
        for stage, v in times.items()
        if v
    ]
    seconds_per_call = float(
        np.median([s * t / 1000.0 for s, t in zip(ensemble_share, times["time_total_s"])])
    )
    planner.ensemble.predict_encoded = flop_source
    flops = flops_per_sequence(planner, observations[-1]) * float(np.median(sequences))
    rows.append(
        {
            "name": f"{label}: share of the tick in ensemble calls",
            "value": float(np.median(ensemble_share)),
            "unit": "ratio",
            "sequences_per_tick": float(np.median(sequences)),
        }
    )
    rows.append(
        {
            "name": f"{label}: ensemble calls' FLOP rate",
            "value": flops / seconds_per_call / 1e9,
            "unit": "GFLOP/s",
        }
    )
    return rows


def run(cfg: DictConfig) -> list[dict]:
    """All rows of the suite (see module doc)."""
    cfg = {**DEFAULTS, **dict(cfg)}
    torch.set_num_threads(int(cfg["threads"]))
    observations = sim_observations(int(cfg["world_seed"]), int(cfg["ticks"]))
    rows = [
        {
            "name": "large matmul (1024 x 1024 fp32), same process",
            "value": matmul_gflops(1024),
            "unit": "GFLOP/s",
            "threads": int(cfg["threads"]),
            "load": os.getloadavg()[0],
        }
    ]
    with tempfile.TemporaryDirectory() as folder:
        for horizon in cfg["horizons"]:
            checkpoint = _checkpoint_for(int(horizon), ROOT / cfg["checkpoint"], Path(folder))
            for population in cfg["populations"]:
                rows += tick_rows(int(horizon), int(population), checkpoint, observations, cfg)
                rows.append(search_overhead_row(int(horizon), int(population)))
    return rows
