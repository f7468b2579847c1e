"""Checkpoint: one file, weights_only loadable, validated with clear errors, a few MB for 5 members."""

import numpy as np
import pytest
import torch

from offroad_types import EVENT_CLASSES
from planner.models.checkpoint import (
    CheckpointError,
    camera_differences,
    check_camera,
    load_checkpoint,
    save_checkpoint,
)
from planner.models.config import ModelConfig
from planner.models.ensemble import Ensemble, Normalization

torch.set_num_threads(2)


def make(horizon=6, size=3):
    norm = Normalization(
        (0.4, 0.5, 0.3), (0.2, 0.25, 0.2), torch.linspace(0.1, 2.0, horizon * 2).view(horizon, 2)
    )
    return Ensemble(ModelConfig(horizon=horizon, image_size=(24, 40)), size=size, seed=4, normalization=norm)


def test_roundtrip_keeps_predictions_and_normalisation(tmp_path):
    ens = make().eval()
    path = save_checkpoint(tmp_path / "e.pt", ens, {"epoch": 3})
    payload = torch.load(path, weights_only=True)
    assert payload["classes"] == list(EVENT_CLASSES) and payload["ensemble_size"] == 3
    loaded, info = load_checkpoint(path, expect_config=ens.cfg)
    assert info == {"epoch": 3}
    image = np.random.default_rng(0).integers(0, 256, (72, 128, 3), dtype=np.uint8)
    actions = torch.rand(5, 6, 2)
    a, b = ens.predict(image, actions), loaded.predict(image, actions)
    assert torch.equal(a.event_probs, b.event_probs) and torch.equal(a.disp_var, b.disp_var)
    assert torch.equal(loaded.disp_scale, ens.disp_scale)


def test_clear_errors(tmp_path):
    ens = make()
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="cannot be read safely"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"hello": 1}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="is not an offroad-ensemble checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")
    path = save_checkpoint(tmp_path / "e.pt", ens, {})
    with pytest.raises(CheckpointError, match="another config.*horizon"):
        load_checkpoint(path, expect_config=ModelConfig(horizon=7, image_size=(24, 40)))
    payload = torch.load(path, weights_only=True)
    torch.save({**payload, "classes": list(reversed(EVENT_CLASSES))}, tmp_path / "classes.pt")
    with pytest.raises(CheckpointError, match="trained for classes"):
        load_checkpoint(tmp_path / "classes.pt")
    weights = dict(payload["weights"])
    name = next(iter(weights))
    weights[name] = weights[name][..., :1]
    torch.save({**payload, "weights": weights}, tmp_path / "shape.pt")
    with pytest.raises(CheckpointError, match="weight shapes differ"):
        load_checkpoint(tmp_path / "shape.pt")
    torch.save(
        {**payload, "weights": {k: v for k, v in payload["weights"].items() if k != name}},
        tmp_path / "names.pt",
    )
    with pytest.raises(CheckpointError, match="weight names differ"):
        load_checkpoint(tmp_path / "names.pt")
    bad_norm = {**payload["normalization"], "disp_scale": torch.ones(3, 2)}
    torch.save({**payload, "normalization": bad_norm}, tmp_path / "norm.pt")
    with pytest.raises(CheckpointError, match="disp_scale"):
        load_checkpoint(tmp_path / "norm.pt")


@pytest.mark.parametrize("kind", ["transformer", "lstm"])
def test_default_five_member_checkpoint_is_a_few_mb(tmp_path, kind):
    ens = Ensemble(ModelConfig(kind=kind, horizon=20), size=5)
    size = save_checkpoint(tmp_path / "e.pt", ens, {}).stat().st_size
    assert size < 4e6


def test_camera_record_is_compared_by_geometry():
    trained = {
        "width": 128,
        "height": 72,
        "fov_h_deg": 100.0,
        "height_m": 0.3,
        "forward_m": 0.3,
        "tilt_down_deg": 12.0,
        "far_m": 35.0,
        "noise_std": 2.0,
    }
    assert camera_differences(trained, dict(trained, noise_std=5.0, far_m=20.0)) == {}  # not geometry
    assert (
        camera_differences(None, trained) == {} and camera_differences(trained, None) == {}
    )  # unknown: unchecked
    assert camera_differences(trained, dict(trained, fov_h_deg=120)) == {"fov_h_deg": (100.0, 120)}
    unmounted = {k: v for k, v in trained.items() if k not in ("height_m", "forward_m", "tilt_down_deg")}
    assert (
        camera_differences(trained, unmounted) == {}
    )  # a recorded run's camera names no mounting: unchecked
    assert camera_differences(trained, dict(unmounted, width=320)) == {"width": (128, 320)}
    with pytest.raises(
        CheckpointError, match=r"another camera than the robot.*sensors.camera.tilt_down_deg=12.0"
    ):
        check_camera(trained, dict(trained, tilt_down_deg=20.0), "the robot")
