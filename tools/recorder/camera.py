"""The geometry of the camera a drive records (width, height, horizontal FOV, intrinsics), from the vehicle config.

The sim vehicle's comes from the sim config it renders with; a MAVLink/SITL vehicle's from
`image_width` / `image_height` (what its frames are resized to), `camera_fov_h_deg` and
`camera_calibration` (an OpenCV calibration file, read as the sim reads its own). Recorded shards
carry it as their `camera` attribute (docs/dataset.md, "Recorded runs").
"""

from __future__ import annotations

from omegaconf import DictConfig

from sim.calibration import KEY as CALIBRATION_KEY
from sim.calibration import Intrinsics, load_calibration


def camera_geometry(vehicle_cfg: DictConfig) -> dict:
    """{"width", "height", "fov_h_deg", "intrinsics"} of the configured vehicle's camera; ValueError naming the key."""
    if "sim_overrides" in vehicle_cfg:
        from sim.config import load_group_config
        from sim.sensors import camera_record

        return camera_record(load_group_config("sim", "default", vehicle_cfg.sim_overrides).sensors.camera)
    width, height = int(vehicle_cfg.image_width), int(vehicle_cfg.image_height)
    fov = vehicle_cfg.get("camera_fov_h_deg")
    if fov is not None and not (isinstance(fov, (int, float)) and 0 < float(fov) < 180):
        raise ValueError(
            f"vehicle.camera_fov_h_deg must be null or a number of degrees in (0, 180), got {fov!r}"
        )
    if not vehicle_cfg.get("camera_calibration"):
        return {
            "width": width,
            "height": height,
            "fov_h_deg": None if fov is None else float(fov),
            "intrinsics": None,
        }
    intrinsics = read_calibration(str(vehicle_cfg.camera_calibration), width, height)
    return {
        "width": width,
        "height": height,
        "fov_h_deg": float(fov) if fov is not None else intrinsics.fov_h_deg,
        "intrinsics": intrinsics.record(),
    }


def read_calibration(path: str, width: int, height: int) -> Intrinsics:
    """The calibration file's intrinsics scaled to the recorded width x height (the frames are resized to it).

    The file is read by sim/calibration.py (OpenCV FileStorage YAML or JSON, ROS camera_info YAML:
    `image_width`, `image_height`, `camera_matrix`, `distortion_coefficients`); pixel centres stay at
    integers under the scaling. ValueError naming `vehicle.camera_calibration`.
    """
    try:
        calib = load_calibration(path)
    except ValueError as exc:
        raise ValueError(str(exc).replace(CALIBRATION_KEY, "vehicle.camera_calibration", 1)) from None
    sx, sy = width / calib.width, height / calib.height
    return Intrinsics(
        width,
        height,
        calib.fx * sx,
        calib.fy * sy,
        (calib.cx + 0.5) * sx - 0.5,
        (calib.cy + 0.5) * sy - 0.5,
        calib.dist,
    )
