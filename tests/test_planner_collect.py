"""End to end on real simulator data: a tiny `tools.collect` run, then train and evaluate on it."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from planner_fixtures import SMALL_MODEL

from planner.learning.evaluation import evaluate_checkpoint
from planner.learning.training import TrainSettings, train
from planner.models.config import ModelConfig

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
torch.set_num_threads(1)


def test_tiny_real_collection_trains_and_evaluates(tmp_path):
    data = tmp_path / "data"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.collect",
            f"out_dir={data}",
            "episodes=3",
            "workers=1",
            "seed=0",
            "progress=false",
            f"hydra.run.dir={tmp_path / 'collect'}",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    settings = TrainSettings(
        data_dir=str(data),
        model=ModelConfig(horizon=5, **SMALL_MODEL),
        ensemble_size=2,
        epochs=1,
        batch_size=8,
        samples_per_epoch=32,
        num_workers=0,
        threads=1,
        progress=False,
    )
    run = train(settings, tmp_path / "run")
    result = evaluate_checkpoint(run.checkpoint, data, "test")
    assert result["samples"] > 0 and len(result["per_step"]["macro_f1"]) == 5
