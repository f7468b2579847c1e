"""Post-hoc calibration: the fit lowers held-out ECE of an over-confident model, the record round-trips through
the checkpoint, old checkpoints load uncalibrated, the planner's quantiles, and the tool's bad inputs."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from planner_fixtures import evaluate_model_tool, shared_dataset, trained_checkpoint

from planner.learning.metrics import reliability, top_label_reliability
from planner.models.calibration import (
    QUANTILE_LEVELS,
    SUM_TERM,
    UNCERTAINTY_TERMS,
    Calibration,
    fit_calibration,
    quantile_table,
)
from planner.models.checkpoint import CheckpointError, load_checkpoint, read_checkpoint, save_checkpoint

torch.set_num_threads(1)


def overconfident(n: int, horizon: int = 3, members: int = 4, classes: int = 5, seed: int = 0):
    """Member logits 3x too sharp and shifted (as a positive-weighted loss leaves them), and labels drawn from the
    truth."""
    g = torch.Generator().manual_seed(seed)
    true_logit = torch.randn(n, horizon, generator=g) * 1.5 - 1.0
    member_noise = 0.3 * torch.randn(members, n, horizon, generator=g)
    collision = 3.0 * (true_logit + member_noise) + 1.5
    y = (torch.rand(n, horizon, generator=g) < torch.sigmoid(true_logit)).float()
    class_logits = torch.randn(n, horizon, classes, generator=g)
    events = torch.distributions.Categorical(logits=class_logits).sample()
    event_logits = 4.0 * (class_logits + 0.3 * torch.randn(members, n, horizon, classes, generator=g))
    raw = {"event_logits": event_logits, "collision_logit": collision, "bumpy_logit": collision.clone()}
    return raw, {"event": events, "collision": y, "bumpy": y.clone()}


def mean_probs(raw: dict, calibration: Calibration | None):
    """Ensemble-mean event and collision probabilities, through the maps when given."""
    out = calibration.apply(raw) if calibration is not None else raw
    return out["event_logits"].softmax(-1).mean(0), torch.sigmoid(out["collision_logit"]).mean(0)


@pytest.mark.slow
def test_fit_lowers_held_out_ece_of_an_overconfident_model():
    raw, targets = overconfident(4000)
    test_raw, test_targets = overconfident(4000, seed=1)
    calibration = fit_calibration(raw, targets)
    assert (calibration.event_temperature > 2).all() and (calibration.collision_scale < 0.6).all()
    for step in range(3):
        eces = []
        for maps in (None, calibration):
            events, collision = mean_probs(test_raw, maps)
            eces.append(
                (
                    reliability(collision[:, step], test_targets["collision"][:, step])["ece"],
                    top_label_reliability(events[:, step], test_targets["event"][:, step])["ece"],
                )
            )
        (coll_before, event_before), (coll_after, event_after) = eces
        assert coll_after < 0.03 < coll_before and event_after < 0.03 < event_before
    again = fit_calibration(raw, targets)
    assert torch.equal(again.collision_bias, calibration.collision_bias)  # deterministic


def test_unlabelled_steps_and_one_outcome_steps_stay_finite():
    raw, targets = overconfident(300)
    targets["collision"][:, 0] = float("nan")  # no label at step 0
    targets["bumpy"][:, 1] = 0.0  # never bumpy at step 1
    targets["event"][:, 2] = -1
    calibration = fit_calibration(raw, targets)
    assert calibration.collision_scale[0] == 1 and calibration.collision_bias[0] == 0
    assert calibration.event_temperature[2] == 1
    for name in ("collision_scale", "collision_bias", "bumpy_scale", "bumpy_bias", "event_temperature"):
        assert torch.isfinite(getattr(calibration, name)).all()


def test_quantile_table_has_every_term_per_step_and_level():
    rng = np.random.default_rng(0)
    unc = {term: rng.exponential(0.1, (500, 4)) for term in UNCERTAINTY_TERMS}
    table = quantile_table(unc)
    assert table["levels"] == list(QUANTILE_LEVELS)
    assert set(table) == {"levels", *UNCERTAINTY_TERMS, SUM_TERM}
    for term in (*UNCERTAINTY_TERMS, SUM_TERM):
        rows = np.asarray(table[term])
        assert rows.shape == (4, 4) and (np.diff(rows, axis=1) >= 0).all()
    both = unc["event_mi"] + unc["collision_mi"]
    assert table[SUM_TERM][2][1] == pytest.approx(np.quantile(both[:, 2], 0.9), abs=1e-6)


def calibrated_copy(tmp_path: Path, horizon: int = 4) -> tuple[Path, Calibration]:
    """The fixture checkpoint re-saved with a non-trivial calibration record."""
    ensemble, info = load_checkpoint(trained_checkpoint())
    g = torch.Generator().manual_seed(3)
    maps = Calibration(
        torch.rand(horizon, generator=g) + 1.5,
        torch.rand(horizon, generator=g) + 0.3,
        torch.randn(horizon, generator=g),
        torch.rand(horizon, generator=g) + 0.5,
        torch.randn(horizon, generator=g),
        quantiles={
            "calibrated": quantile_table({t: np.ones((5, horizon)) for t in UNCERTAINTY_TERMS}),
            "uncalibrated": quantile_table({t: np.zeros((5, horizon)) for t in UNCERTAINTY_TERMS}),
        },
        fitted_on={"data_dir": "data/x", "split": "val"},
    )
    ensemble.set_calibration(maps, apply=False)
    return save_checkpoint(tmp_path / "calibrated.pt", ensemble, info), maps


@pytest.mark.slow
def test_record_round_trips_and_predictions_apply_it_per_member(tmp_path):
    path, maps = calibrated_copy(tmp_path)
    plain, _ = load_checkpoint(path)
    assert not plain.calibrated and plain.calibration is not None
    assert plain.uncertainty_quantiles["event_mi"] == [[0.0] * 4] * 4
    ensemble, _ = load_checkpoint(path, calibrated=True)
    assert ensemble.calibrated and ensemble.calibration.fitted_on == {"data_dir": "data/x", "split": "val"}
    for name in ("event_temperature", "collision_scale", "collision_bias", "bumpy_scale", "bumpy_bias"):
        assert torch.equal(getattr(ensemble.calibration, name), getattr(maps, name))
    assert ensemble.uncertainty_quantiles["levels"] == list(QUANTILE_LEVELS)
    assert ensemble.uncertainty_quantiles["collision_mi"] == [[1.0] * 4] * 4
    original, _ = load_checkpoint(trained_checkpoint())
    assert all(
        torch.equal(a, b)
        for a, b in zip(ensemble.stacked_state().values(), original.stacked_state().values())
    )

    image = np.random.default_rng(0).integers(0, 256, (72, 128, 3), dtype=np.uint8)
    actions = torch.rand(6, 4, 2)
    calibrated = ensemble.predict(image, actions)
    encoded = ensemble.predict_encoded(ensemble.encode(image), actions)
    uncalibrated = plain.predict(image, actions)
    assert calibrated.collision.shape == uncalibrated.collision.shape == (3, 6, 4)
    assert torch.allclose(calibrated.collision, encoded.collision) and torch.allclose(
        calibrated.event_probs, encoded.event_probs
    )
    raw = plain(ensemble._model_input(image).unsqueeze(0), actions)
    member = torch.sigmoid(raw["collision_logit"] * maps.collision_scale + maps.collision_bias)
    assert torch.allclose(calibrated.collision, member, atol=1e-6)
    assert torch.allclose(
        calibrated.event_probs, (raw["event_logits"] / maps.event_temperature[:, None]).softmax(-1), atol=1e-6
    )
    assert not torch.allclose(calibrated.collision, uncalibrated.collision)
    assert torch.allclose(calibrated.disp_mean, uncalibrated.disp_mean)
    ensemble.calibrated = False
    assert torch.equal(ensemble.predict(image, actions).collision, uncalibrated.collision)


@pytest.mark.slow
def test_old_checkpoint_loads_uncalibrated_and_warns_once_when_asked():
    assert "calibration" not in read_checkpoint(trained_checkpoint())
    ensemble, _ = load_checkpoint(trained_checkpoint())
    assert ensemble.calibration is None and ensemble.uncertainty_quantiles is None and not ensemble.calibrated
    with pytest.raises(ValueError, match="no calibration record"):
        ensemble.calibrated = True
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(2):
            ensemble, _ = load_checkpoint(trained_checkpoint(), calibrated=True)
    assert len([w for w in caught if "no calibration record" in str(w.message)]) == 1
    assert not ensemble.calibrated


@pytest.mark.slow
def test_a_record_of_another_horizon_is_a_checkpoint_error(tmp_path):
    path, _ = calibrated_copy(tmp_path)
    payload = torch.load(path, weights_only=True)
    payload["calibration"]["collision_bias"] = torch.zeros(7)
    torch.save(payload, tmp_path / "bad.pt")
    with pytest.raises(
        CheckpointError, match=r"collision_bias has shape \(7,\), the model's horizon needs \(4,\)"
    ):
        load_checkpoint(tmp_path / "bad.pt")
    payload["calibration"]["collision_bias"] = torch.zeros(4)
    del payload["calibration"]["event_temperature"]
    torch.save(payload, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError, match="lacks.*event_temperature"):
        load_checkpoint(tmp_path / "bad.pt")


@pytest.mark.timeout(300)
@pytest.mark.slow
def test_tool_fits_on_the_validation_episodes_and_writes_the_calibrated_checkpoint(tmp_path):
    out = tmp_path / "out"
    proc = evaluate_model_tool(
        out, "calibrate=true", f"calibrated_checkpoint={tmp_path / 'cal.pt'}", fresh=False
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    val = read_checkpoint(trained_checkpoint())["info"]["split"]["val"]
    ensemble, _ = load_checkpoint(tmp_path / "cal.pt", calibrated=True)
    fit = ensemble.calibration.fitted_on
    assert fit["episodes"] == val and fit["split"] == "val" and fit["fingerprint"]["seed"] == 1
    assert not Path(fit["data_dir"]).is_absolute() and "calibrate=true" in fit["command"]
    assert set(ensemble.uncertainty_quantiles) == {"levels", *UNCERTAINTY_TERMS, SUM_TERM}
    report = json.loads((out / "calibration.json").read_text())["models"]["transformer H4"]
    for head in ("collision", "bumpy", "event"):
        assert (
            len(report["before"]["per_step"][f"{head}_ece"])
            == len(report["after"]["per_step"][f"{head}_ece"])
            == 4
        )
    assert (
        "ECE step 0" in (out / "calibration.md").read_text()
        and (out / "calibration.png").stat().st_size > 1000
    )
    assert (
        json.loads((out / "metrics.json").read_text())["models"]["transformer H4"]["calibration"]["fitted_on"]
        == fit
    )


@pytest.mark.timeout(300)
@pytest.mark.slow
def test_calibration_data_without_the_validation_episodes_is_one_line_naming_the_key(tmp_path):
    partial = tmp_path / "partial"
    shutil.copytree(shared_dataset(), partial)
    val = read_checkpoint(trained_checkpoint())["info"]["split"]["val"]
    for index in val:
        (partial / "shards" / f"episode_{index:06d}.h5").unlink()
    proc = evaluate_model_tool(tmp_path / "a", "calibrate=true", f"calibration_dir={partial}", fresh=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith(
        f"tools.evaluate_model: error: calibration_dir={partial} lacks {len(val)} of"
    )
    assert len(proc.stderr.strip().splitlines()) == 1
    other = evaluate_model_tool(  # through a real `python -m`
        tmp_path / "b", "calibrate=true", f"data_dir={shared_dataset('ood')}", "split=all"
    )
    assert (
        other.returncode == 2 and "error: data_dir=" in other.stderr and "validation episodes" in other.stderr
    )


@pytest.mark.slow
def test_the_fit_reads_some_parts_of_the_training_collection(tmp_path):
    """Only the validation episodes, each collected as its own part (tools.collect shards=K shard=i), are enough."""
    from planner.learning.evaluation import fit_checkpoint_calibration

    source = shared_dataset()
    manifest = json.loads((source / "manifest.json").read_text())
    val = read_checkpoint(trained_checkpoint())["info"]["split"]["val"]
    count = manifest["episodes"]
    for index in val:
        part = tmp_path / "parts" / f"part_{index}"
        (part / "shards").mkdir(parents=True)
        shutil.copy(source / "shards" / f"episode_{index:06d}.h5", part / "shards")
        (part / "manifest.json").write_text(
            json.dumps(
                {
                    **manifest,
                    "episodes": 1,
                    "part": {"index": index, "count": count, "dataset_episodes": count},
                }
            )
        )
    ensemble, _, calibration = fit_checkpoint_calibration(
        trained_checkpoint(), tmp_path / "parts", key="calibration_dir"
    )
    assert calibration.fitted_on["episodes"] == val and not ensemble.calibrated
    assert ensemble.uncertainty_quantiles["levels"] == list(QUANTILE_LEVELS)
    shutil.rmtree(tmp_path / "parts" / f"part_{val[0]}")
    with pytest.raises(
        ValueError, match=rf"calibration_dir=.* lacks 1 of the checkpoint's {len(val)} validation episodes"
    ):
        fit_checkpoint_calibration(trained_checkpoint(), tmp_path / "parts", key="calibration_dir")


def test_fitting_leaves_no_inductor_cache_in_tmp(tmp_path):
    """Building the L-BFGS optimizer makes torch create its inductor cache folder; a fit keeps it private and
    removes it at exit (in a process of its own: the test process already has a private cache)."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    fit = (
        "import torch; from planner.models.calibration import _minimise; "
        "x = torch.zeros(3, dtype=torch.float64, requires_grad=True); "
        "_minimise(lambda: ((x - 1) ** 2).sum(), [x], 20); assert float(x.sum()) > 2"
    )
    env = {k: v for k, v in os.environ.items() if k != "TORCHINDUCTOR_CACHE_DIR"}
    done = subprocess.run(
        [sys.executable, "-c", fit],
        env={**env, "TMPDIR": str(scratch)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-1500:]
    assert not list(scratch.iterdir())
