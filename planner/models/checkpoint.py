"""One-file ensemble checkpoint: all members' weights, model config, class list, normalisation, and an
optional post-hoc calibration record (planner.models.calibration).

Saved as plain tensors, numbers and strings so `torch.load(weights_only=True)` reads it;
loading validates every part and raises CheckpointError with a readable message. A checkpoint
without a calibration record loads as before (uncalibrated).
"""

from __future__ import annotations

import math
import os
import warnings
import zipfile
from collections.abc import Mapping
from pathlib import Path

import torch

from offroad_types import EVENT_CLASSES
from planner.models.calibration import Calibration, CalibrationError
from planner.models.config import ModelConfig
from planner.models.ensemble import Ensemble, Normalization

FORMAT = "offroad-ensemble"
VERSION = 1
# the camera settings that change what the image shows; a model only fits images taken the same way
CAMERA_GEOMETRY = ("width", "height", "fov_h_deg", "height_m", "forward_m", "tilt_down_deg")


class CheckpointError(ValueError):
    """A checkpoint that is missing, unreadable, or does not match what the caller expects."""


_WARNED_UNCALIBRATED: set[str] = set()  # paths already warned about (once per process)


def save_checkpoint(path: str | Path, ensemble: Ensemble, info: dict) -> Path:
    """Write the ensemble, its calibration record (if it has one) and `info` (training/data provenance)
    atomically to `path`."""
    path = Path(path)
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "model_config": ensemble.cfg.to_dict(),
        "ensemble_size": ensemble.size,
        "classes": list(EVENT_CLASSES),
        "normalization": ensemble.normalization().to_dict(ensemble.cfg.horizon),
        "weights": {name: t.cpu().clone() for name, t in ensemble.stacked_state().items()},  # device-free
        "info": info,
    }
    if ensemble.calibration is not None:
        payload["calibration"] = ensemble.calibration.to_dict()
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def read_checkpoint(path: str | Path) -> dict:
    """Load the raw checkpoint dict with weights_only=True and check its format and classes."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    if path.stat().st_size == 0:
        raise CheckpointError(
            f"checkpoint {path} cannot be read safely: it is empty (0 bytes); was it copied or written completely?"
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt or foreign files
        if not zipfile.is_zipfile(path):
            raise CheckpointError(
                f"checkpoint {path} cannot be read safely: it is not a file torch.save wrote "
                "(no zip archive inside); give a tools.train ensemble.pt"
            ) from exc
        raise CheckpointError(
            f"checkpoint {path} cannot be read safely: {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not an {FORMAT} checkpoint")
    if payload.get("version") != VERSION:
        raise CheckpointError(
            f"{path} has checkpoint version {payload.get('version')}, this code reads {VERSION}"
        )
    missing = [
        k
        for k in ("model_config", "ensemble_size", "classes", "normalization", "weights", "info")
        if k not in payload
    ]
    if missing:
        raise CheckpointError(f"{path} lacks {missing}")
    if list(payload["classes"]) != list(EVENT_CLASSES):
        raise CheckpointError(
            f"{path} was trained for classes {payload['classes']}, this code uses {list(EVENT_CLASSES)}"
        )
    return payload


def load_checkpoint(
    path: str | Path, expect_config: ModelConfig | None = None, calibrated: bool = False
) -> tuple[Ensemble, dict]:
    """Rebuild the ensemble from `path`; with `expect_config`, refuse a checkpoint of another config.

    The checkpoint's calibration record (if any) is attached as `ensemble.calibration` (with its
    uncertainty quantiles); `calibrated=True` makes predictions apply it. A checkpoint without one
    then warns once and predicts uncalibrated. Returns (ensemble in eval mode, info dict).
    """
    payload = read_checkpoint(path)
    try:
        cfg = ModelConfig.from_dict(payload["model_config"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: invalid model config: {exc}") from exc
    if expect_config is not None and cfg != expect_config:
        diff = {
            k: (v, expect_config.to_dict()[k])
            for k, v in cfg.to_dict().items()
            if expect_config.to_dict()[k] != v
        }
        raise CheckpointError(f"{path} holds a model of another config (checkpoint vs requested: {diff})")
    norm = payload["normalization"]
    scale = norm.get("disp_scale")
    if not isinstance(scale, torch.Tensor) or tuple(scale.shape) != (cfg.horizon, 2):
        raise CheckpointError(f"{path}: normalization.disp_scale must be a ({cfg.horizon}, 2) tensor")
    if len(norm.get("image_mean", ())) != 3 or len(norm.get("image_std", ())) != 3:
        raise CheckpointError(f"{path}: normalization needs 3 image_mean and 3 image_std values")
    ensemble = Ensemble(
        cfg,
        int(payload["ensemble_size"]),
        normalization=Normalization(tuple(norm["image_mean"]), tuple(norm["image_std"]), scale),
    )
    expected = {n: tuple(t.shape) for n, t in ensemble.stacked_state().items()}
    got = {n: tuple(t.shape) for n, t in payload["weights"].items()}
    if expected.keys() != got.keys():
        raise CheckpointError(
            f"{path}: weight names differ from the model config (missing {sorted(expected.keys() - got.keys())[:5]}, "
            f"unexpected {sorted(got.keys() - expected.keys())[:5]})"
        )
    bad = [n for n in expected if expected[n] != got[n]]
    if bad:
        raise CheckpointError(
            f"{path}: weight shapes differ from the model config, e.g. {bad[0]}: {got[bad[0]]} vs {expected[bad[0]]}"
        )
    ensemble.load_stacked_state(payload["weights"])
    ensemble.set_calibration(read_calibration(path, payload, cfg.horizon), apply=calibrated)
    if calibrated and ensemble.calibration is None and str(path) not in _WARNED_UNCALIBRATED:
        _WARNED_UNCALIBRATED.add(str(path))
        warnings.warn(
            f"{path} has no calibration record: its probabilities are uncalibrated "
            "(fit one: python -m tools.evaluate_model checkpoint=... calibrate=true)",
            stacklevel=2,
        )
    return ensemble.eval(), payload["info"]


def read_calibration(path: str | Path, payload: dict, horizon: int) -> Calibration | None:
    """The checkpoint's calibration record (None for one without); CheckpointError when it does not fit the model."""
    record = payload.get("calibration")
    if record is None:
        return None
    try:
        return Calibration.from_dict(record, horizon)
    except CalibrationError as exc:
        raise CheckpointError(f"{path}: {exc}") from exc


def camera_differences(trained: Mapping | None, camera: Mapping | None) -> dict[str, tuple]:
    """Geometry settings where `camera` differs from the camera a checkpoint was trained with: {key: (trained, given)}.

    Only settings both sides know are compared: a record that is unknown (a checkpoint trained before
    the record was kept) or a setting one side lacks (a real camera's recorded run names no mounting)
    is not checked.
    """
    if not trained or not camera:
        return {}
    return {
        key: (trained[key], camera[key])
        for key in CAMERA_GEOMETRY
        if trained.get(key) is not None
        and camera.get(key) is not None
        and not math.isclose(float(trained[key]), float(camera[key]), abs_tol=1e-9)
    }


def check_camera(trained: Mapping | None, camera: Mapping | None, source: str) -> None:
    """Refuse images from `source` whose camera is not the `trained` one (a checkpoint's info["camera"])."""
    diff = camera_differences(trained, camera)
    if diff:
        hint = " ".join(f"sensors.camera.{k}={v[0]}" for k, v in diff.items())
        raise CheckpointError(
            f"the checkpoint was trained on images of another camera than {source} "
            f"(trained vs given: {diff}); use the same camera ({hint})"
        )
