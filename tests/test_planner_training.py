"""Training: learns the synthetic task, deterministic, resumes exactly, refuses wrong data/configs, CLI."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from planner_fixtures import SMALL_MODEL, shared_dataset, trained_checkpoint, write_synthetic_dataset
from programs import run_tool

from planner.learning.evaluation import evaluate_checkpoint
from planner.learning.shards import DataError
from planner.learning.training import TrainSettings, train
from planner.models.checkpoint import CheckpointError, load_checkpoint, read_checkpoint
from planner.models.config import ModelConfig

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]


def tiny(data_dir, **kw) -> TrainSettings:
    base = dict(
        data_dir=str(data_dir),
        model=ModelConfig(horizon=4, **SMALL_MODEL),
        ensemble_size=2,
        epochs=2,
        batch_size=8,
        samples_per_epoch=32,
        num_workers=0,
        threads=1,
        progress=False,
    )
    return TrainSettings(**{**base, **kw})


def run_subprocess(*args, cwd):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize("motion", [False, True], ids=["one_frame", "two_frames_and_speed"])
@pytest.mark.slow
def test_trained_ensemble_learns_events_collisions_and_motion(motion):
    result = evaluate_checkpoint(trained_checkpoint(motion=motion), shared_dataset(), "test")
    steps = result["per_step"]
    counts = np.asarray(result["confusion"]["0"]).sum(1)
    majority = counts.max() / counts.sum()
    assert steps["accuracy"][0] > majority + 0.1
    assert steps["macro_f1"][0] > 0.4
    assert min(steps["collision_auroc"]) > 0.9
    assert steps["bumpy_auroc"][0] > 0.8
    assert steps["displacement_error_m"][0] < 0.2  # the car moves ~0.4 m per frame here
    assert steps["displacement_error_m"] == sorted(steps["displacement_error_m"])


@pytest.mark.slow
def test_deterministic_and_resume_matches_uninterrupted(tmp_path):
    data = shared_dataset()
    straight = train(tiny(data, epochs=2), tmp_path / "a")
    again = train(tiny(data, epochs=2), tmp_path / "b")
    first = train(tiny(data, epochs=1), tmp_path / "c")
    resumed = train(tiny(data, epochs=2), tmp_path / "c")
    assert first.resumed_from_epoch == 0 and resumed.resumed_from_epoch == 1
    weights = [read_checkpoint(r.checkpoint)["weights"] for r in (straight, again, resumed)]
    for name, value in weights[0].items():
        assert torch.equal(value, weights[1][name]), name
        assert torch.equal(value, weights[2][name]), name
    assert [h["train/total"] for h in resumed.history] == [h["train/total"] for h in straight.history]
    assert (tmp_path / "a" / "tb").is_dir() and any((tmp_path / "a" / "tb").iterdir())
    assert (tmp_path / "a" / "ensemble_best.pt").is_file()


@pytest.mark.slow
def test_checkpoint_holds_split_bootstrap_and_normalisation(tmp_path):
    run = train(tiny(shared_dataset(), epochs=1), tmp_path)
    ensemble, info = load_checkpoint(run.checkpoint)
    assert ensemble.size == 2 and info["epoch"] == 1
    test, trainset = set(info["split"]["test"]), set(info["split"]["train"])
    assert test and trainset and not test & trainset
    assert ensemble.disp_scale.shape == (4, 2) and (ensemble.disp_scale[1:] >= ensemble.disp_scale[:-1]).all()


@pytest.mark.slow
def test_refuses_other_config_other_data_and_empty_data(tmp_path):
    data = shared_dataset()
    train(tiny(data, epochs=1), tmp_path / "run")
    with pytest.raises(CheckpointError, match="another config"):
        train(tiny(data, model=ModelConfig(horizon=4, embed_dim=16, **SMALL_MODEL)), tmp_path / "run")
    with pytest.raises(CheckpointError, match="members"):
        train(tiny(data, ensemble_size=3), tmp_path / "run")
    other = write_synthetic_dataset(tmp_path / "other", episodes=6, frames=40, seed=5)
    with pytest.raises(CheckpointError, match="another data"):
        train(tiny(other), tmp_path / "run")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="no manifest"):
        train(tiny(tmp_path / "empty"), tmp_path / "run2")


@pytest.mark.parametrize("kind", ["transformer", "lstm"])
@pytest.mark.parametrize("horizon", [10, 20, 40])
@pytest.mark.slow
def test_every_horizon_trains(tmp_path, kind, horizon):
    settings = tiny(
        shared_dataset(),
        model=ModelConfig(kind=kind, horizon=horizon, **SMALL_MODEL),
        epochs=1,
        samples_per_epoch=8,
    )
    run = train(settings, tmp_path)
    assert np.isfinite(run.history[-1]["train/total"])
    assert load_checkpoint(run.checkpoint)[0].cfg.horizon == horizon


@pytest.mark.slow
def test_cli_trains_resumes_and_refuses(tmp_path):
    data = shared_dataset()
    args = [
        "tools.train",
        f"data_dir={data}",
        "model=lstm",
        "horizon=5",
        "ensemble.size=2",
        "batch_size=8",
        "samples_per_epoch=16",
        "model.image_size=[24,40]",
        "threads=1",
        "num_workers=2",
        f"hydra.run.dir={tmp_path / 'run'}",
    ]
    first = run_subprocess(*args, "epochs=1", cwd=tmp_path)  # DataLoader workers: a process of its own
    assert first.returncode == 0, first.stderr
    assert f"checkpoint written to {tmp_path / 'run' / 'ensemble.pt'}" in first.stdout
    assert "epoch 1/1" in first.stderr  # the tqdm bar
    second = run_subprocess(*args, "epochs=2", cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    assert "resumed from epoch 1" in second.stdout
    log = (tmp_path / "run" / "train.log").read_text()
    assert "epoch 1/1: train/total=" in log and "epoch 2/2: train/total=" in log and "val/total=" in log
    assert load_checkpoint(tmp_path / "run" / "ensemble.pt")[1]["epoch"] == 2
    clash = run_tool(*args, "epochs=3", "model.embed_dim=16", cwd=tmp_path)
    assert clash.returncode == 2 and "another config" in clash.stderr
    (tmp_path / "empty").mkdir()
    empty = run_subprocess(  # one refusal through a real `python -m`
        "tools.train", f"data_dir={tmp_path / 'empty'}", f"hydra.run.dir={tmp_path / 'x'}", cwd=tmp_path
    )
    assert empty.returncode == 2 and "no manifest.json" in empty.stderr
