"""The geometry of the camera a drive records (width, height, horizontal FOV, intrinsics), from the vehicle config.

The sim vehicle's comes from the sim config it renders with; a MAVLink/SITL vehicle's from
`image_width` / `image_height` (what its frames are resized to), `camera_fov_h_deg` and
`camera_calibration` (an OpenCV calibration file). Recorded shards carry it as their `camera`
attribute (docs/dataset.md, "Recorded runs").
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

INTRINSIC_KEYS = ("fx", "fy", "cx", "cy")


def camera_geometry(vehicle_cfg: DictConfig) -> dict:
    """{"width", "height", "fov_h_deg", "intrinsics"} of the configured vehicle's camera; ValueError naming the key."""
    if "sim_overrides" in vehicle_cfg:
        from sim.config import load_group_config

        camera = load_group_config("sim", "default", vehicle_cfg.sim_overrides).sensors.camera
        intrinsics = camera.get("intrinsics")
        return _geometry(int(camera.width), int(camera.height), float(camera.fov_h_deg),
                         None if intrinsics is None else OmegaConf.to_container(intrinsics, resolve=True))
    width, height = int(vehicle_cfg.image_width), int(vehicle_cfg.image_height)
    fov = vehicle_cfg.get("camera_fov_h_deg")
    if fov is not None and not (isinstance(fov, (int, float)) and 0 < float(fov) < 180):
        raise ValueError(f"vehicle.camera_fov_h_deg must be null or a number of degrees in (0, 180), got {fov!r}")
    intrinsics = None
    if vehicle_cfg.get("camera_calibration"):
        intrinsics = read_calibration(str(vehicle_cfg.camera_calibration), width, height)
        if fov is None:
            fov = math.degrees(2.0 * math.atan(width / (2.0 * intrinsics["fx"])))
    return _geometry(width, height, None if fov is None else float(fov), intrinsics)


def _geometry(width: int, height: int, fov: float | None, intrinsics: dict | None) -> dict:
    return {"width": width, "height": height, "fov_h_deg": None if fov is None else round(fov, 4), "intrinsics": intrinsics}


def read_calibration(path: str, width: int, height: int) -> dict:
    """{fx, fy, cx, cy, dist} at width x height from an OpenCV calibration file; ValueError naming the key.

    Accepted: OpenCV FileStorage YAML/JSON (`camera_matrix`, `distortion_coefficients`, optional
    `image_width` / `image_height`), or plain JSON `{fx, fy, cx, cy, dist, width, height}`. Intrinsics
    of another image size are scaled to the recorded frames' (they are resized to it).
    """
    file = Path(path).expanduser()
    key = f"vehicle.camera_calibration={path}"
    if not file.is_file():
        raise ValueError(f"{key}: no such file")
    try:
        calib = _plain_json(file) or _opencv_storage(file)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{key}: not an OpenCV calibration (camera_matrix, distortion_coefficients): {exc}") from None
    values = [calib[k] for k in INTRINSIC_KEYS]
    if not all(math.isfinite(v) and v > 0 for v in values):
        raise ValueError(f"{key}: fx, fy, cx, cy must be positive, got {values}")
    sx = width / calib["width"] if calib.get("width") else 1.0
    sy = height / calib["height"] if calib.get("height") else 1.0
    return {"fx": calib["fx"] * sx, "fy": calib["fy"] * sy, "cx": calib["cx"] * sx, "cy": calib["cy"] * sy,
            "dist": [float(d) for d in calib.get("dist", [])]}


def _plain_json(file: Path) -> dict | None:
    if file.suffix.lower() != ".json":
        return None
    data = json.loads(file.read_text())
    if not all(k in data for k in INTRINSIC_KEYS):
        return None  # an OpenCV FileStorage JSON: camera_matrix etc.
    return {**{k: float(data[k]) for k in INTRINSIC_KEYS}, "dist": list(data.get("dist", [])),
            "width": data.get("width"), "height": data.get("height")}


def _opencv_storage(file: Path) -> dict:
    import cv2

    storage = cv2.FileStorage(str(file), cv2.FILE_STORAGE_READ)
    try:
        if not storage.isOpened():
            raise ValueError("OpenCV cannot open it")
        matrix = storage.getNode("camera_matrix").mat()
        if matrix is None or matrix.shape != (3, 3):
            raise ValueError("no 3x3 camera_matrix")
        dist = storage.getNode("distortion_coefficients").mat()
        size = {k: storage.getNode(k).real() for k in ("image_width", "image_height")}
    finally:
        storage.release()
    return {"fx": float(matrix[0, 0]), "fy": float(matrix[1, 1]), "cx": float(matrix[0, 2]), "cy": float(matrix[1, 2]),
            "dist": [] if dist is None else np.asarray(dist, dtype=float).ravel().tolist(),
            "width": size["image_width"] or None, "height": size["image_height"] or None}
