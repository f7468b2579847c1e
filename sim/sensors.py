"""Onboard sensors of the simulated car: forward camera, IMU, GPS, heading, wheel speed.

Each sensor adds its own configurable noise from a generator seeded per episode, so noisy
readings are as reproducible as the physics.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
from omegaconf import DictConfig

from offroad_types import GeoOrigin
from sim.racecar import CarState


def vertical_half_fov(cfg: DictConfig) -> float:
    """Half the vertical field of view (rad) of a camera config, from its horizontal FOV and aspect."""
    return math.atan(math.tan(math.radians(cfg.fov_h_deg) / 2) / (cfg.width / cfg.height))


class Camera:
    """A forward camera on a small mast, tilted down, wide field of view, rendered by TinyRenderer."""

    def __init__(self, client, cfg: DictConfig):
        self.client, self.cfg = client, cfg
        fov_v = 2 * math.degrees(vertical_half_fov(cfg))
        self.projection = client.computeProjectionMatrixFOV(fov_v, cfg.width / cfg.height, 0.05, cfg.far_m)

    def render(self, state: CarState, light_direction, rng: np.random.Generator) -> np.ndarray:
        """RGB uint8 (H, W, 3) image from the car's current pose."""
        rot = np.array(self.client.getMatrixFromQuaternion(state.quaternion)).reshape(3, 3)
        forward, up = rot[:, 0], rot[:, 2]
        eye = state.position + self.cfg.forward_m * forward + self.cfg.height_m * up
        tilt = math.radians(self.cfg.tilt_down_deg)
        look = math.cos(tilt) * forward - math.sin(tilt) * up
        view = self.client.computeViewMatrix(eye.tolist(), (eye + look).tolist(), up.tolist())
        _, _, rgba, _, _ = self.client.getCameraImage(
            self.cfg.width, self.cfg.height, view, self.projection, renderer=p.ER_TINY_RENDERER,
            lightDirection=light_direction, shadow=0, flags=p.ER_NO_SEGMENTATION_MASK)
        image = np.asarray(rgba, dtype=np.uint8).reshape(self.cfg.height, self.cfg.width, 4)[:, :, :3]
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
