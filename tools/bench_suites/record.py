"""Recording benchmark: a sim-vehicle control tick (observe + command) with and without record=true's journal write,
the journal write alone, and the finalisation of the run into a shard (tools/recorder/recorder.py)."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from dataset_format import SHARD_DIR
from offroad_types import Command
from tools.recorder.recorder import Recorder, finalize_journal
from vehicle_link.sim import SimVehicle


def tick_times(ticks: int, recorder: Recorder | None) -> tuple[np.ndarray, np.ndarray]:
    """Seconds per tick, and per recorder.add (zeros without a recorder), over `ticks` ticks of a fresh sim drive."""
    vehicle = SimVehicle(sim_overrides={"max_episode_steps": ticks + 10})
    vehicle.start()
    command = Command(0.1, 0.5)
    total, adds = np.zeros(ticks), np.zeros(ticks)
    for i in range(ticks):
        started = time.perf_counter()
        obs = vehicle.observe()
        vehicle.command(command.steer, command.throttle)
        if recorder is not None:
            before = time.perf_counter()
            recorder.add(obs, command, 0.0)
            adds[i] = time.perf_counter() - before
        total[i] = time.perf_counter() - started
    vehicle.close()
    return total, adds


def run(cfg: DictConfig) -> list[dict]:
    ticks = int(cfg.get("ticks", 100))
    plain, _ = tick_times(ticks, None)
    with tempfile.TemporaryDirectory() as root:
        (Path(root) / SHARD_DIR).mkdir()
        camera = {"width": 128, "height": 72, "fov_h_deg": 100.0, "intrinsics": None}
        meta = {"vehicle": "sim", "camera": camera, "dt": 0.2, "started_at": "", "labels": {}}
        recorder = Recorder(Path(root), 0, meta)
        recorded, adds = tick_times(ticks, recorder)
        recorder.journal.close()
        started = time.perf_counter()
        finalize_journal(recorder.journal.path, "duration")
        finalize = time.perf_counter() - started
    ms = 1e3
    return [
        {
            "name": "sim tick (observe + command)",
            "value": float(np.median(plain)) * ms,
            "unit": "ms",
            "samples": ticks,
        },
        {
            "name": "sim tick + record",
            "value": float(np.median(recorded)) * ms,
            "unit": "ms",
            "samples": ticks,
        },
        {
            "name": "record per tick (journal write), median",
            "value": float(np.median(adds)) * ms,
            "unit": "ms",
            "samples": ticks,
        },
        {
            "name": "record per tick (journal write), p95",
            "value": float(np.percentile(adds, 95)) * ms,
            "unit": "ms",
            "samples": ticks,
        },
        {"name": f"finalise {ticks} frames into a shard", "value": finalize * ms, "unit": "ms"},
    ]
