"""Onboard sensors of the simulated car: forward camera, IMU, GPS, heading, wheel speed.

The camera is a pinhole of a given FOV, or the camera model of an OpenCV calibration file
(sim/calibration.py); an episode's domain randomisation (sim/randomization.py) changes its light
and image pipeline.

Each sensor adds its own configurable noise from a generator seeded per episode, so noisy
readings are as reproducible as the physics.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
from omegaconf import DictConfig

from offroad_types import GeoOrigin
from sim.calibration import Intrinsics, LensDistortion, lens_for, load_calibration, opengl_projection
from sim.racecar import CarState
from sim.randomization import EpisodeLook


def vertical_half_fov(cfg: DictConfig) -> float:
    """Half the vertical field of view (rad) of a camera config, from its horizontal FOV and aspect."""
    return math.atan(math.tan(math.radians(cfg.fov_h_deg) / 2) / (cfg.width / cfg.height))


def camera_intrinsics(cfg: DictConfig) -> Intrinsics | None:
    """The calibration a camera config names (`calibration: FILE`), None for the FOV camera; ValueError when bad."""
    path = cfg.get("calibration")
    return None if path is None or str(path) == "" else load_calibration(path)


def camera_record(cfg: DictConfig) -> dict:
    """The dataset's `camera` record: the rendered width, height and horizontal FOV, and the intrinsics or None."""
    intr = camera_intrinsics(cfg)
    if intr is None:
        return {
            "width": int(cfg.width),
            "height": int(cfg.height),
            "fov_h_deg": float(cfg.fov_h_deg),
            "intrinsics": None,
        }
    return {
        "width": intr.width,
        "height": intr.height,
        "fov_h_deg": round(intr.fov_h_deg, 4),
        "intrinsics": intr.record(),
    }


class Camera:
    """A forward camera on a small mast, tilted down, rendered by TinyRenderer.

    Without `calibration` a pinhole of `width` x `height` and `fov_h_deg`; with one, the calibration's
    size, intrinsics and lens distortion (sim/calibration.py). `look` is an episode's domain
    randomisation (sim/randomization.py); None renders as configured.
    """

    def __init__(self, client, cfg: DictConfig, look: EpisodeLook | None = None):
        self.client, self.cfg, self.look = client, cfg, look
        self.intrinsics = camera_intrinsics(cfg)
        self.lens: LensDistortion | None = None
        if self.intrinsics is None:
            self.width, self.height = int(cfg.width), int(cfg.height)
            self.canvas = (self.width, self.height)
            fov_v = 2 * math.degrees(vertical_half_fov(cfg))
            self.projection = client.computeProjectionMatrixFOV(
                fov_v, cfg.width / cfg.height, 0.05, cfg.far_m
            )
            return
        intr = self.intrinsics
        self.width, self.height = intr.width, intr.height
        cx, cy, self.canvas = intr.cx, intr.cy, (intr.width, intr.height)
        if any(intr.dist):
            self.lens = lens_for(intr)
            cx, cy, self.canvas = self.lens.canvas_cx, self.lens.canvas_cy, self.lens.canvas
        self.projection = opengl_projection(intr.fx, intr.fy, cx, cy, *self.canvas, 0.05, cfg.far_m)

    def view_matrix(self, state: CarState) -> list[float]:
        """PyBullet's (column-major) view matrix of the camera at the car's pose."""
        rot = np.array(self.client.getMatrixFromQuaternion(state.quaternion)).reshape(3, 3)
        forward, up = rot[:, 0], rot[:, 2]
        eye = state.position + self.cfg.forward_m * forward + self.cfg.height_m * up
        tilt = math.radians(self.cfg.tilt_down_deg)
        look = math.cos(tilt) * forward - math.sin(tilt) * up
        return self.client.computeViewMatrix(eye.tolist(), (eye + look).tolist(), up.tolist())

    def render(self, state: CarState, light_direction, rng: np.random.Generator) -> np.ndarray:
        """RGB uint8 (H, W, 3) image from the car's current pose."""
        light: dict = {}
        if self.look is not None:
            light_direction, light = self.look.light(light_direction)
        width, height = self.canvas
        _, _, rgba, _, _ = self.client.getCameraImage(
            width,
            height,
            self.view_matrix(state),
            self.projection,
            renderer=p.ER_TINY_RENDERER,
            lightDirection=light_direction,
            shadow=0,
            flags=p.ER_NO_SEGMENTATION_MASK,
            **light,
        )
        image = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]
        if self.lens is not None:
            image = self.lens.apply(np.ascontiguousarray(image))
        if self.look is not None:
            return self.look.process(image, self.cfg.noise_std, rng)
        if self.cfg.noise_std > 0:
            noisy = image + rng.normal(0.0, self.cfg.noise_std, image.shape)
            image = np.clip(noisy, 0, 255).astype(np.uint8)
        return np.ascontiguousarray(image)


class Gps:
    """Latitude/longitude with Gaussian position noise, updated at its own rate (held between fixes)."""

    def __init__(self, cfg: DictConfig):
        self.origin = GeoOrigin(cfg.origin.lat, cfg.origin.lon, cfg.origin.alt)
        self.noise = cfg.noise_std_m
        self.period = 1.0 / cfg.rate_hz
        self.last_fix_time = -math.inf
        self.fix = (self.origin.lat, self.origin.lon)

    def read(self, t: float, x: float, y: float, rng: np.random.Generator) -> tuple[float, float]:
        """(lat, lon) in degrees; a new noisy fix when the GPS period has elapsed."""
        if t - self.last_fix_time >= self.period - 1e-9:
            nx, ny = rng.normal(0.0, self.noise, 2)
            self.fix = self.origin.to_latlon(x + nx, y + ny)
            self.last_fix_time = t
        return self.fix


def imu_reading(state: CarState, cfg: DictConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Noisy body-frame (accelerometer specific force, gyro)."""
    accel = state.accel + rng.normal(0.0, cfg.accel_noise_std, 3)
    gyro = state.gyro + rng.normal(0.0, cfg.gyro_noise_std, 3)
    return accel.astype(np.float32), gyro.astype(np.float32)
