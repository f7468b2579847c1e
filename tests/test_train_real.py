"""Training on sim + recorded data: several data dirs, loss masking of missing labels, init= fine-tuning,
mixed camera geometries refused, evaluation of a recorded dir with missing events."""

import math
import os
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
import torch
from planner_fixtures import SMALL_MODEL, write_synthetic_dataset
from recorded_fixtures import write_recorded_dataset
from torch.utils.data import DataLoader

from offroad_types import EVENT_CLASSES
from planner.learning.data import WindowDataset, WindowSpec
from planner.learning.evaluation import evaluate_checkpoint
from planner.learning.losses import LossWeights, ensemble_loss, per_sample_loss
from planner.learning.shards import DataError, load_dataset
from planner.learning.training import TrainSettings, file_fingerprint, portable_path, train
from planner.models.checkpoint import CheckpointError, read_checkpoint
from planner.models.config import ModelConfig
from planner.models.ensemble import Ensemble

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]
MODEL = ModelConfig(horizon=4, **SMALL_MODEL)


def tiny(data_dir, **kw) -> TrainSettings:
    base = dict(
        data_dir=data_dir,
        model=MODEL,
        ensemble_size=2,
        epochs=1,
        batch_size=8,
        samples_per_epoch=32,
        num_workers=0,
        threads=1,
        progress=False,
    )
    return TrainSettings(**{**base, **kw})


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    root = tmp_path_factory.mktemp("real")
    sim = write_synthetic_dataset(root / "sim", episodes=6, frames=40, seed=2)
    recorded = write_recorded_dataset(root / "recorded", episodes=4, frames=40, seed=7)
    return sim, recorded


def loss_args():
    return {
        "event_weight": torch.ones(len(EVENT_CLASSES)),
        "collision_pos_weight": 2.0,
        "bumpy_pos_weight": 1.0,
        "weights": LossWeights(),
    }


def batch_of(data_dir, size=16):
    dataset = WindowDataset(
        list(load_dataset(data_dir).episodes), WindowSpec(horizon=4, image_size=MODEL.image_size)
    )
    return next(iter(DataLoader(dataset, batch_size=size)))


@pytest.mark.slow
def test_missing_labels_reach_the_windows_as_sentinels(dirs):
    _, recorded = dirs
    info = load_dataset(recorded)
    assert all(ep.source == "recorded" and (ep.event == -1).all() for ep in info.episodes)
    assert info.geometry() == {"height": 72, "width": 128, "fov_h_deg": 100.0}
    batch = batch_of(recorded)
    assert (batch["event"] == -1).all() and not batch["collision"].isnan().any()


def test_a_head_without_labels_gets_no_gradient_and_its_loss_is_zero(dirs):
    _, recorded = dirs
    batch = batch_of(recorded)
    ensemble = Ensemble(MODEL, 2, seed=0).train()
    raw = ensemble(batch["image"], batch["actions"], batch["speed"])
    terms = per_sample_loss(raw, batch, ensemble.disp_scale, **loss_args())
    loss, parts = ensemble_loss(terms, torch.ones(2, len(batch["event"])), LossWeights())
    assert parts["event"] == 0.0 and parts["collision"] > 0 and math.isfinite(parts["total"])
    loss.backward()
    head = dict(zip(ensemble.names, ensemble.weights))["decoder.head.weight"].grad  # (M, C + 6, D)
    c = len(EVENT_CLASSES)
    assert torch.count_nonzero(head[:, :c]) == 0  # event logits' rows
    assert torch.count_nonzero(head[:, c]) > 0  # collision logit's row


def test_the_mean_is_over_labelled_terms_only(dirs):
    sim, _ = dirs
    batch = batch_of(sim)
    ensemble = Ensemble(MODEL, 1, seed=0)
    raw = ensemble(batch["image"], batch["actions"], batch["speed"])
    weights = torch.ones(1, len(batch["event"]))
    full = per_sample_loss(raw, batch, ensemble.disp_scale, **loss_args())
    masked_batch = dict(batch, event=batch["event"].clone(), collision=batch["collision"].clone())
    masked_batch["event"][:, 1:] = -1  # only step 0 keeps its event label
    masked_batch["collision"][::2] = float("nan")  # every other sample has no collision label
    masked = per_sample_loss(raw, masked_batch, ensemble.disp_scale, **loss_args())
    _, parts = ensemble_loss(masked, weights, LossWeights())
    ce = torch.nn.functional.cross_entropy(
        raw["event_logits"][0, :, 0], batch["event"][:, 0], reduction="none"
    )
    assert parts["event"] == pytest.approx(float(ce.detach().mean()), rel=1e-5)
    assert parts["collision"] == pytest.approx(float(full["collision"][0, 1::2].detach().mean()), rel=1e-5)
    _, unmasked = ensemble_loss(full, weights, LossWeights())
    assert parts["displacement"] == pytest.approx(unmasked["displacement"], rel=1e-6)


def test_a_checkpoint_names_data_under_the_working_directory_by_a_relative_path(tmp_path, monkeypatch):
    (tmp_path / "data" / "synth").mkdir(parents=True)
    monkeypatch.chdir(tmp_path)
    assert portable_path(tmp_path / "data" / "synth") == "data/synth"
    assert portable_path("data/synth") == "data/synth"
    outside = tmp_path.parent / "elsewhere"
    assert portable_path(outside) == str(outside)  # outside the working directory: as given


@pytest.mark.slow
def test_sim_plus_recorded_trains_splits_per_dir_and_moves_the_collision_head(dirs, tmp_path):
    sim, recorded = dirs
    run = train(tiny((str(sim), str(recorded)), epochs=2, data_weights=(1.0, 3.0)), tmp_path / "run")
    info = read_checkpoint(run.checkpoint)["info"]
    entries = info["data_dirs"]
    assert [e["path"] for e in entries] == [str(sim.resolve()), str(recorded.resolve())]
    assert [e["weight"] for e in entries] == [1.0, 3.0]
    assert entries[1]["fingerprint"] == load_dataset(recorded).fingerprint()
    for entry, episodes in zip(entries, (6, 4)):
        split = entry["split"]
        assert all(split[side] for side in ("train", "val", "test"))
        assert sorted(split["train"] + split["val"] + split["test"]) == list(range(episodes))
    assert info["data_dir"] == entries[0]["path"] and info["split"] == entries[0]["split"]
    assert all(math.isfinite(v) for h in run.history for v in h.values())
    assert info["camera"]["fov_h_deg"] == 100.0
    again = train(tiny((str(sim), str(recorded)), epochs=2, data_weights=(1.0, 3.0)), tmp_path / "run")
    assert again.resumed_from_epoch == 2  # same data and weights: resumes
    with pytest.raises(CheckpointError, match="another data"):
        train(tiny((str(sim), str(recorded)), epochs=3), tmp_path / "run")  # other weights: refused


@pytest.mark.slow
def test_a_recorded_dir_alone_trains_only_the_labelled_heads(dirs, tmp_path):
    _, recorded = dirs
    run = train(tiny(str(recorded), epochs=1), tmp_path / "rec")
    last = run.history[-1]
    assert last["train/event"] == 0.0 and last["train/collision"] > 0 and last["val/event"] == 0.0
    assert "val/event_accuracy_step0" not in last  # no event label to score
    result = evaluate_checkpoint(run.checkpoint, recorded, "test")
    assert result["event_labelled"] == 0.0 and all(math.isnan(v) for v in result["per_step"]["macro_f1"])
    assert result["per_class_f1"] == {}  # no per-class F1 of 0.00 for classes nobody labelled
    assert all(math.isfinite(v) for v in result["per_step"]["displacement_error_m"])


@pytest.mark.slow
def test_evaluating_recorded_data_with_some_event_labels(dirs, tmp_path):
    sim, recorded = dirs
    run = train(tiny((str(sim), str(recorded))), tmp_path / "run")  # the sim's camera and mounting
    assert read_checkpoint(run.checkpoint)["info"]["camera"].get("tilt_down_deg") is not None
    part = write_recorded_dataset(tmp_path / "part", episodes=3, frames=40, seed=8, missing_events=False)
    with h5py.File(part / "shards" / "episode_000001.h5", "r+") as f:
        f["event"][10:] = -1
        f["collision"][:5] = 255
    result = evaluate_checkpoint(run.checkpoint, part, "all")
    assert 0.3 < result["event_labelled"] < 1.0
    assert all(0.0 <= v <= 1.0 for v in result["per_step"]["macro_f1"])
    assert sum(map(sum, result["confusion"]["0"])) < result["samples"]
    assert result["episodes"] == [0, 1, 2]


@pytest.mark.slow
def test_init_fine_tunes_from_a_checkpoint_and_records_it(dirs, tmp_path):
    sim, recorded = dirs
    base = train(tiny(str(sim)), tmp_path / "base").checkpoint
    still = train(tiny((str(sim), str(recorded)), init=str(base), lr=0.0), tmp_path / "still")
    a, b = read_checkpoint(base), read_checkpoint(still.checkpoint)
    assert all(
        torch.equal(a["weights"][n], b["weights"][n]) for n in a["weights"]
    )  # lr 0: the init's weights
    assert (
        b["normalization"]["image_mean"] == a["normalization"]["image_mean"]
    )  # the checkpoint's normalisation
    assert b["info"]["init"] == {
        "path": str(base.resolve()),
        "sha256": file_fingerprint(base),
        "normalization": "checkpoint",
    }
    tuned = read_checkpoint(
        train(tiny((str(sim), str(recorded)), init=str(base), lr=1e-3), tmp_path / "tuned").checkpoint
    )
    assert any(not torch.equal(a["weights"][n], tuned["weights"][n]) for n in a["weights"])
    fresh = read_checkpoint(
        train(tiny(str(recorded), init=str(base), init_normalization="data"), tmp_path / "norm").checkpoint
    )
    assert fresh["normalization"]["image_mean"] != a["normalization"]["image_mean"]
    with pytest.raises(CheckpointError, match=r"has 2 members, the config asks for ensemble.size=3"):
        train(tiny(str(sim), init=str(base), ensemble_size=3), tmp_path / "m3")
    with pytest.raises(CheckpointError, match=r"another config .*'horizon': \(4, 5\)"):
        train(tiny(str(sim), init=str(base), model=ModelConfig(horizon=5, **SMALL_MODEL)), tmp_path / "h5")


@pytest.mark.slow
def test_mixed_camera_geometry_is_refused_unless_resizing(dirs, tmp_path):
    sim, _ = dirs
    small = write_recorded_dataset(tmp_path / "small", episodes=3, frames=30, seed=3, image_shape=(60, 96, 3))
    with pytest.raises(DataError) as err:
        train(tiny((str(sim), str(small))), tmp_path / "a")
    message = str(err.value)
    assert f"{sim}: 128x72 px, fov_h_deg 100.0; {small}: 96x60 px, fov_h_deg 100.0" in message
    assert "resize_images=true" in message
    run = train(tiny((str(sim), str(small)), resize_images=True), tmp_path / "b")
    assert [e["geometry"]["width"] for e in read_checkpoint(run.checkpoint)["info"]["data_dirs"]] == [128, 96]
    wide = write_recorded_dataset(tmp_path / "wide", episodes=3, frames=30, seed=4, fov_h_deg=120.0)
    with pytest.raises(
        DataError, match=r"mixes camera fields of view .*fov_h_deg 120.0.*resize_images does not"
    ):
        train(tiny((str(sim), str(wide)), resize_images=True), tmp_path / "c")


@pytest.mark.slow
def test_cli_takes_a_list_of_data_dirs_and_refuses_mixed_geometry(dirs, tmp_path):
    sim, _ = dirs
    small = write_recorded_dataset(tmp_path / "small", episodes=3, frames=30, seed=3, image_shape=(60, 96, 3))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.train",
            f"data_dir=[{sim},{small}]",
            "data_weights=[1,2,3]",
            f"hydra.run.dir={tmp_path / 'out'}",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2 and proc.stderr.startswith("tools.train: error: data_dir mixes image sizes (")
    assert len(proc.stderr.strip().splitlines()) == 1
