"""The `models` and `planning` bench suites run with small settings and report the rows they promise."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from planner_fixtures import shared_dataset

from tools.bench_suites import models

torch.set_num_threads(1)


@pytest.mark.slow
def test_models_suite_rows():
    cfg = OmegaConf.create(
        {
            "kinds": ["transformer", "lstm"],
            "members": 2,
            "candidates": 4,
            "horizon": 5,
            "repeats": 2,
            "loop_repeats": 1,
            "rounds": 2,
            "train_batch": 4,
            "train_steps": 1,
            "threads": 1,
            "data_dir": str(shared_dataset()),
            "e2e_samples": 16,
        }
    )
    rows = models.run(cfg)
    names = [r["name"] for r in rows]
    for kind in ("transformer", "lstm"):
        for suffix in (
            "ensemble_inference_batched",
            "ensemble_inference_loop",
            "inference_speedup",
            "checkpoint_size",
            "train_throughput_compute",
            "train_throughput_end_to_end",
        ):
            assert f"{kind}/{suffix}" in names
    assert all(
        {"name", "value", "unit"} <= set(r) and math.isfinite(r["value"]) and r["value"] > 0 for r in rows
    )
    speed = {r["name"]: r["value"] for r in rows}
    assert (
        speed["transformer/inference_speedup"]
        == speed["transformer/ensemble_inference_loop"] / speed["transformer/ensemble_inference_batched"]
    )


@pytest.mark.slow
def test_models_suite_runs_a_two_frame_speed_model():
    cfg = OmegaConf.create(
        {
            "kinds": ["transformer"],
            "members": 2,
            "candidates": 4,
            "horizon": 5,
            "repeats": 2,
            "loop_repeats": 1,
            "rounds": 1,
            "train_batch": 4,
            "train_steps": 1,
            "threads": 1,
            "data_dir": str(shared_dataset()),
            "e2e_samples": 16,
            "model": {"frames": 2, "speed_input": True},
        }
    )
    rows = {r["name"]: r for r in models.run(cfg)}
    assert "2 frame(s) + speed" in rows["transformer/ensemble_inference_batched"]["setup"]
    assert rows["transformer/train_throughput_end_to_end"]["value"] > 0


@pytest.mark.slow
def test_planning_suite_times_every_stage_of_a_hybrid_tick(tmp_path):
    """tools.bench suites=[planning] on a short drive: stage rows per horizon, ensemble share, FLOP rates."""
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.bench",
            "suites=[planning]",
            "repeats=1",
            "planning.ticks=16",
            "planning.warmup_ticks=12",
            "planning.horizons=[10,20]",
            "planning.populations=[32]",
            f"hydra.run.dir={tmp_path}",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = {r["name"]: r for r in json.loads((tmp_path / "bench.json").read_text())["suites"]["planning"]}
    for horizon in (10, 20):
        label = f"H{horizon}, CMA-ES population 32 x 3"
        for stage in ("estimator", "encode", "steering", "nmpc", "total"):
            row = rows[f"{label}: {stage}"]
            assert row["ticks"] == 4 and 0 < row["median_ms"] <= row["p95_ms"]
        assert 0 < rows[f"{label}: share of the tick in ensemble calls"]["value"] < 1
        assert rows[f"{label}: ensemble calls' FLOP rate"]["value"] > 0
        search = rows[f"{label}: search alone (free cost)"]
        assert 0 < search["median_ms"] <= search["p95_ms"] and search["ticks"] == 200
    assert rows["large matmul (1024 x 1024 fp32), same process"]["value"] > 0
