"""The `models` bench suite runs with small settings and reports the rows the issue asks for."""

import math

import torch
from omegaconf import OmegaConf

from tools.bench_suites import models
from planner_fixtures import shared_dataset

torch.set_num_threads(1)


def test_models_suite_rows():
    cfg = OmegaConf.create({"kinds": ["transformer", "lstm"], "members": 2, "candidates": 4, "horizon": 5,
                            "repeats": 2, "loop_repeats": 1, "rounds": 2, "train_batch": 4, "train_steps": 1, "threads": 1,
                            "data_dir": str(shared_dataset()), "e2e_samples": 16})
    rows = models.run(cfg)
    names = [r["name"] for r in rows]
    for kind in ("transformer", "lstm"):
        for suffix in ("ensemble_inference_batched", "ensemble_inference_loop", "inference_speedup", "checkpoint_size",
                       "train_throughput_compute", "train_throughput_end_to_end"):
            assert f"{kind}/{suffix}" in names
    assert all({"name", "value", "unit"} <= set(r) and math.isfinite(r["value"]) and r["value"] > 0 for r in rows)
    speed = {r["name"]: r["value"] for r in rows}
    assert speed["transformer/inference_speedup"] == speed["transformer/ensemble_inference_loop"] / speed[
        "transformer/ensemble_inference_batched"]



def test_models_suite_runs_a_two_frame_speed_model():
    cfg = OmegaConf.create({"kinds": ["transformer"], "members": 2, "candidates": 4, "horizon": 5, "repeats": 2,
                            "loop_repeats": 1, "rounds": 1, "train_batch": 4, "train_steps": 1, "threads": 1,
                            "data_dir": str(shared_dataset()), "e2e_samples": 16,
                            "model": {"frames": 2, "speed_input": True}})
    rows = {r["name"]: r for r in models.run(cfg)}
    assert "2 frame(s) + speed" in rows["transformer/ensemble_inference_batched"]["setup"]
    assert rows["transformer/train_throughput_end_to_end"]["value"] > 0
