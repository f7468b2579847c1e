"""tools.evaluate_model warns when it scores episodes or worlds the checkpoint trained on, and names a bad ood_dir."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from planner_fixtures import evaluate_model_tool, shared_dataset, trained_checkpoint

from planner.models.checkpoint import read_checkpoint
from tools.learning.evaluation import model_labels

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.timeout(300)
def test_split_all_on_the_training_data_warns_and_the_test_split_does_not(tmp_path):
    train = read_checkpoint(trained_checkpoint())["info"]["split"]["train"]
    everything = evaluate_model_tool(tmp_path / "all", "split=all", fresh=False)
    assert everything.returncode == 0, everything.stderr[-2000:]
    warning = [line for line in everything.stderr.splitlines() if "warning:" in line]
    assert len(warning) == 1 and f"data_dir={shared_dataset()}" in warning[0], everything.stderr
    assert f"{len(train)} of its 12 evaluated episodes" in warning[0] and "not held out" in warning[0]
    overlap = json.loads((tmp_path / "all" / "metrics.json").read_text())["models"]["transformer H4"][
        "training_overlap"
    ]
    assert overlap == {"episodes": len(train), "of_episodes": 12, "worlds": len(train), "of_worlds": 12}

    held_out = evaluate_model_tool(
        tmp_path / "test", "split=test", f"ood_dir={shared_dataset('ood')}", fresh=False
    )
    assert held_out.returncode == 0, held_out.stderr[-2000:]
    assert "warning:" not in held_out.stderr
    model = json.loads((tmp_path / "test" / "metrics.json").read_text())["models"]["transformer H4"]
    assert model["training_overlap"]["episodes"] == 0 and model["training_overlap"]["worlds"] == 0
    assert model["ood"]["training_overlap"] is None  # another collection seed and world: nothing in common


@pytest.mark.timeout(120)
def test_missing_ood_dir_is_named_as_ood_dir(tmp_path):
    proc = evaluate_model_tool(tmp_path / "run", f"ood_dir={tmp_path / 'missing'}")
    assert proc.returncode == 2
    assert (
        proc.stderr.strip()
        == f"tools.evaluate_model: error: ood_dir={tmp_path / 'missing'} does not exist or is not a directory"
    )


def test_models_of_the_same_kind_get_labels_that_tell_them_apart():
    transformer = {"model": {"kind": "transformer", "horizon": 10}}
    lstm = {"model": {"kind": "lstm", "horizon": 10}}
    assert model_labels(["a/x.pt", "b/y.pt"], [transformer, lstm]) == ["transformer H10", "lstm H10"]
    assert model_labels(["a/x.pt", "b/y.pt"], [transformer, transformer]) == [
        "transformer H10 (a/x)",
        "transformer H10 (b/y)",
    ]
    two_runs = ["runs/one/calibrate/ensemble.pt", "runs/two/calibrate/ensemble.pt"]
    assert model_labels(two_runs, [transformer, transformer]) == [f"transformer H10 ({p})" for p in two_runs]
    twice = model_labels(["m.pt", "m.pt", "n.pt"], [transformer, transformer, lstm])
    assert len(set(twice)) == 3 and twice[2] == "lstm H10"
