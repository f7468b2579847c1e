"""Plain types shared by sim, vehicle_link and planner: event classes, commands, observations, geodesy.

This is the one module every package may import (docs/architecture.md, the dependency direction).
It holds data and tiny pure functions only; no simulator, no link, no model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# Fixed order of the 9 event classes; index = class id everywhere.
EVENT_CLASSES: tuple[str, ...] = (
    "tree",
    "other_obstacle",
    "human",
    "waterhole",
    "mud",
    "jump",
    "grass",
    "road",
    "wet_leaves",
)
EVENT_INDEX: dict[str, int] = {name: i for i, name in enumerate(EVENT_CLASSES)}
OBSTACLE_CLASSES: tuple[str, ...] = EVENT_CLASSES[:3]  # the classes a car can collide with

EARTH_RADIUS_M = 6_378_137.0  # WGS-84 equatorial radius


@dataclass(frozen=True)
class Command:
    """A drive command: steer in [-1, 1] (positive = left), throttle in [-1, 1].

    A positive throttle drives forward. A negative one brakes while the car rolls forward and
    reverses once it stands, as an RC car's ESC in forward/brake/reverse mode does (ArduPilot Rover
    passes below-trim throttle to it the same way); 0 is neutral (the ESC's drag brake).
    """

    steer: float
    throttle: float

    @staticmethod
    def clamped(steer: float, throttle: float) -> Command:
        """Clamp to the valid ranges; raise ValueError on NaN or inf (never sent)."""
        if not (math.isfinite(steer) and math.isfinite(throttle)):
            raise ValueError(f"non-finite command steer={steer!r} throttle={throttle!r}")
        return Command(min(1.0, max(-1.0, float(steer))), min(1.0, max(-1.0, float(throttle))))

    def is_valid(self) -> bool:
        """True when both fields are finite and inside their ranges."""
        return (
            math.isfinite(self.steer)
            and math.isfinite(self.throttle)
            and -1.0 <= self.steer <= 1.0
            and -1.0 <= self.throttle <= 1.0
        )


NEUTRAL = Command(0.0, 0.0)


@dataclass
class Observation:
    """What a vehicle (sim or real) reports each control step, in local ENU and SI units.

    `x, y` are local ENU metres from the origin (derived from GPS on the real car),
    `yaw` is heading from east counter-clockwise (rad). `goal_xy` is the goal in the same
    frame, or None when the vehicle knows no goal.
    """

    image: np.ndarray  # uint8 HxWx3 RGB
    timestamp: float  # s
    x: float
    y: float
    yaw: float
    speed: float  # m/s, forward
    accel: np.ndarray  # body-frame specific force, m/s^2, shape (3,)
    gyro: np.ndarray  # body-frame angular rate, rad/s, shape (3,)
    pitch: float = 0.0  # rad, nose up positive
    lat: float | None = None
    lon: float | None = None
    goal_xy: tuple[float, float] | None = None
    image_age: float = 0.0  # s since the camera frame was captured
    extras: dict = field(default_factory=dict)

    def state_vector(self) -> np.ndarray:
        """Compact float32 state the planner uses besides the image."""
        gx, gy = self.goal_xy if self.goal_xy is not None else (self.x, self.y)
        return np.array(
            [self.x, self.y, self.yaw, self.speed, self.pitch, gx - self.x, gy - self.y],
            dtype=np.float32,
        )


@dataclass(frozen=True)
class GeoOrigin:
    """Latitude/longitude/altitude of the local ENU origin (equirectangular, fine for < 10 km)."""

    lat: float = 47.397742  # ArduPilot SITL default home (CMAC-like) is fine for tests
    lon: float = 8.545594
    alt: float = 488.0

    def to_latlon(self, x: float, y: float) -> tuple[float, float]:
        """Local ENU metres -> (lat, lon) degrees."""
        lat = self.lat + math.degrees(y / EARTH_RADIUS_M)
        lon = self.lon + math.degrees(x / (EARTH_RADIUS_M * math.cos(math.radians(self.lat))))
        return lat, lon

    def to_local(self, lat: float, lon: float) -> tuple[float, float]:
        """(lat, lon) degrees -> local ENU metres (x east, y north)."""
        y = math.radians(lat - self.lat) * EARTH_RADIUS_M
        x = math.radians(lon - self.lon) * EARTH_RADIUS_M * math.cos(math.radians(self.lat))
        return x, y


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
