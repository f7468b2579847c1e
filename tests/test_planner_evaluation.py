"""Evaluation: per-step metrics file and figures, several checkpoints, OOD separation, split checks."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from planner_fixtures import shared_dataset, trained_checkpoint, write_synthetic_dataset

from offroad_types import EVENT_CLASSES
from planner.learning.evaluation import (
    Predictions,
    compare_step0_f1,
    evaluate_checkpoint,
    ood_separation,
    step_metrics,
)
from planner.learning.shards import DataError
from planner.models.checkpoint import CheckpointError, load_checkpoint
from sim.config import load_group_config

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]


def fake_predictions(n=40, horizon=8, spread=0.0, seed=0) -> Predictions:
    rng = np.random.default_rng(seed)
    true = rng.integers(0, 9, (n, horizon))
    probs = np.full((n, horizon, 9), 0.01)
    np.put_along_axis(probs, true[..., None], 0.92, axis=-1)
    unc = {
        k: rng.uniform(0, 0.1, (n, horizon)) + spread
        for k in ("event_mi", "collision_mi", "bumpy_mi", "kl_paide", "bhattacharyya_paide")
    }
    coll = rng.integers(0, 2, (n, horizon)).astype(float)
    disp = rng.normal(size=(n, horizon, 2))
    return Predictions(
        true,
        probs,
        coll,
        coll * 0.8 + 0.1,
        coll,
        1 - coll,
        disp,
        disp + 0.1,
        unc,
        np.arange(n) // 5,
        stride=1 + np.arange(n) % 3,
        event_now=true[:, 0],
        world=np.arange(n) // 10,
    )


def test_step_metrics_on_known_predictions():
    m = step_metrics(fake_predictions())
    assert m["per_step"]["accuracy"] == [1.0] * 8 and m["per_step"]["macro_f1"] == [1.0] * 8
    assert m["per_step"]["collision_auroc"] == [1.0] * 8 and m["per_step"]["bumpy_auroc"] == [0.0] * 8
    assert np.allclose(m["per_step"]["displacement_error_m"], np.hypot(0.1, 0.1))
    for k in (1, 2, 3):
        assert m["per_step"][f"macro_f1_stride{k}"] == [1.0] * 8
    # the start label equals the step-0 label here, and is unrelated to the later ones
    assert m["per_step"]["persistence_macro_f1"][0] == 1.0
    assert [m["per_step"][f"persistence_macro_f1_stride{k}"][0] for k in (1, 2, 3)] == [1.0] * 3
    assert max(m["per_step"]["persistence_macro_f1"][1:]) < 0.5
    assert set(m["confusion"]) == {"0", "3", "6"}
    assert np.trace(np.asarray(m["confusion"]["3"])) == 40
    present = set(np.unique(fake_predictions().event_true[:, 0]))
    assert all((f == 1.0) == (EVENT_CLASSES.index(c) in present) for c, f in m["per_class_f1"]["0"].items())
    for u in m["uncertainty"].values():
        assert all(lo <= mu <= hi for lo, mu, hi in zip(u["low"], u["mean"], u["high"]))


def test_ood_separation_auroc():
    result = ood_separation(fake_predictions(spread=0.0), fake_predictions(spread=0.2, seed=1))
    assert all(v["auroc"] == 1.0 and v["ood_mean"] > v["in_mean"] for v in result.values())
    same = ood_separation(fake_predictions(seed=2), fake_predictions(seed=3))
    assert all(0.3 < v["auroc"] < 0.7 for v in same.values())


@pytest.mark.slow
def test_split_needs_the_training_data(tmp_path):
    other = write_synthetic_dataset(tmp_path, episodes=3, frames=30, seed=8)
    with pytest.raises(DataError, match="split=all"):
        evaluate_checkpoint(trained_checkpoint(), other, "test")
    result = evaluate_checkpoint(trained_checkpoint(), other, "all")
    assert result["episodes"] == [0, 1, 2]


@pytest.mark.slow
def test_every_kth_episode_of_the_training_split():
    _, info = load_checkpoint(trained_checkpoint())
    train = info["split"]["train"]
    result = evaluate_checkpoint(trained_checkpoint(), shared_dataset(), "train", episode_every=2)
    assert result["episodes"] == sorted(train)[::2] and len(result["episodes"]) < len(train)
    with pytest.raises(ValueError, match="episode_every"):
        evaluate_checkpoint(trained_checkpoint(), shared_dataset(), "train", episode_every=0)


@pytest.mark.slow
def test_models_are_compared_only_on_the_same_windows():
    every = evaluate_checkpoint(trained_checkpoint(), shared_dataset(), "all")
    again = evaluate_checkpoint(trained_checkpoint(), shared_dataset(), "all")
    assert compare_step0_f1(every, again) == {"difference": 0.0, "low": 0.0, "high": 0.0}
    assert (
        len(every["step0_confusion_by_world"]["worlds"])
        == len(set(every["step0_confusion_by_world"]["worlds"]))
        > 1
    )
    half = evaluate_checkpoint(trained_checkpoint(), shared_dataset(), "all", episode_every=2)
    assert compare_step0_f1(every, half) is None


@pytest.mark.slow
def test_refuses_data_of_another_camera(tmp_path):
    _, info = load_checkpoint(trained_checkpoint())
    assert info["camera"] == dict(load_group_config("sim", "default").sensors.camera)
    wide = dict(info["camera"], fov_h_deg=info["camera"]["fov_h_deg"] + 20)
    other = write_synthetic_dataset(tmp_path, episodes=2, frames=30, seed=8, camera=wide)
    with pytest.raises(CheckpointError, match="another camera.*fov_h_deg"):
        evaluate_checkpoint(trained_checkpoint(), other, "all")


@pytest.mark.slow
def test_cli_writes_metrics_figures_and_ood_for_several_models(tmp_path):
    ckpt = trained_checkpoint()
    lstm = trained_checkpoint("lstm")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "eval"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.evaluate_model",
            f"checkpoints=[{ckpt},{lstm}]",
            f"data_dir={shared_dataset()}",
            f"ood_dir={shared_dataset('ood')}",
            "threads=1",
            "num_workers=0",
            f"hydra.run.dir={out}",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert f"metrics written to {out / 'metrics.json'}" in proc.stdout
    metrics = json.loads((out / "metrics.json").read_text())["models"]
    assert set(metrics) == {"transformer H4", "lstm H4"}
    for res in metrics.values():
        assert all(len(v) == 4 for v in res["per_step"].values())
        assert set(res["confusion"]) == {"0", "3"}
        assert set(res["uncertainty"]) == {
            "event_mi",
            "collision_mi",
            "bumpy_mi",
            "kl_paide",
            "bhattacharyya_paide",
        }
        assert 0.0 <= res["ood"]["event_mi"]["auroc"] <= 1.0 and res["ood"]["samples"] > 0
        kl, bd = res["uncertainty"]["kl_paide"]["mean"], res["uncertainty"]["bhattacharyya_paide"]["mean"]
        assert all(b <= k for b, k in zip(bd, kl))
        assert set(res["collision_calibration"]) == {"0", "3"} and res["label_rule"] == "stride_priority"
        assert res["collision_calibration"]["0"]["ece"] == pytest.approx(res["per_step"]["collision_ece"][0])
    for name in (
        "metrics_vs_step.png",
        "uncertainty_vs_step.png",
        "reliability.png",
        "confusion_0.png",
        "confusion_1.png",
        "metrics.md",
    ):
        assert (out / name).stat().st_size > 1000 or name == "metrics.md"
    first, second = metrics["transformer H4"], metrics["lstm H4"]
    assert "f1_step0_vs_first" not in first
    for res in (first, second):
        ci = res["f1_step0_ci"]
        assert (
            ci["f1"] == pytest.approx(res["per_step"]["macro_f1"][0]) and ci["low"] <= ci["f1"] <= ci["high"]
        )
    paired = second["f1_step0_vs_first"]
    assert paired["difference"] == pytest.approx(
        second["per_step"]["macro_f1"][0] - first["per_step"]["macro_f1"][0]
    )
    assert paired["low"] <= paired["difference"] <= paired["high"]
    table = (out / "metrics.md").read_text()
    assert "transformer H4" in table and "F1 per class at step 0" in table
    assert f"{paired['difference']:+.3f} ({paired['low']:+.3f} to {paired['high']:+.3f})" in table
    tree_f1 = metrics["lstm H4"]["per_class_f1"]["0"]["tree"]
    assert [line for line in table.splitlines() if line.startswith("| lstm H4 | ")][-1].split(" | ")[
        1
    ] == f"{tree_f1:.2f}"
