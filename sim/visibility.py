"""Where a point lies relative to the forward camera: in view, beside or behind it, or under it.

Used to bound what a model can learn from one image: an obstacle event whose obstacle is
outside the view at the window's start cannot be seen, only guessed.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
from omegaconf import DictConfig

from offroad_types import EVENT_CLASSES, OBSTACLE_CLASSES
from sim.layout import Layout
from sim.sensors import vertical_half_fov


@dataclass(frozen=True)
class CameraFootprint:
    """Horizontal half field of view and how far ahead of the car's origin the ground comes into view."""

    half_fov_rad: float
    forward_m: float
    ground_start_m: float

    @classmethod
    def from_config(cls, cam: DictConfig) -> CameraFootprint:
        """From `sim.sensors.camera` (width, height, fov_h_deg, height_m, forward_m, tilt_down_deg)."""
        half_h = math.radians(cam.fov_h_deg) / 2
        bottom_ray = math.radians(cam.tilt_down_deg) + vertical_half_fov(cam)
        ground = cam.forward_m + (cam.height_m / math.tan(bottom_ray) if bottom_ray < math.pi / 2 else 0.0)
        return cls(half_h, float(cam.forward_m), ground)

    def where(self, point: tuple[float, float], pose: tuple[float, float, float]) -> str:
        """'in_view', 'outside_fov' (beside or behind the camera) or 'under_view' (ahead, before the ground
        view starts)."""
        x, y, yaw = pose
        dx, dy = point[0] - x, point[1] - y
        ahead = math.cos(yaw) * dx + math.sin(yaw) * dy
        left = -math.sin(yaw) * dx + math.cos(yaw) * dy
        if ahead <= self.forward_m or abs(math.atan2(left, ahead - self.forward_m)) > self.half_fov_rad:
            return "outside_fov"
        return "under_view" if ahead < self.ground_start_m else "in_view"


def obstacle_points(layout: Layout, event: str, t: float) -> list[tuple[float, float]]:
    """Centres of the layout's obstacles of one event class at time t (humans walk)."""
    if event == "human":
        return [h.position(t)[:2] for h in layout.humans]
    return [(o.x, o.y) for o in layout.obstacles if o.event == event]


def nearest_point(points: list[tuple[float, float]], x: float, y: float) -> int:
    """Index of the point closest to (x, y)."""
    return min(range(len(points)), key=lambda i: math.hypot(points[i][0] - x, points[i][1] - y))


def step0_obstacle_places(
    layout: Layout,
    event: np.ndarray,
    pose: np.ndarray,
    dt: float,
    strides: list[int],
    footprint: CameraFootprint,
) -> dict[str, Counter]:
    """One episode: per obstacle class, where its obstacle was at the window start for every step-0 label of it.

    Step 0 of a window starting at row `start` with stride k is row start + k (planner.learning.windows);
    its obstacle is the nearest of the labelled class at that row.
    """
    counts = {name: Counter() for name in OBSTACLE_CLASSES}
    for start in range(len(event)):
        for stride in strides:
            target = start + stride
            name = EVENT_CLASSES[int(event[target])] if target < len(event) else None
            if name not in counts:
                continue
            index = nearest_point(obstacle_points(layout, name, target * dt), *map(float, pose[target, :2]))
            point = obstacle_points(layout, name, start * dt)[index]
            counts[name][footprint.where(point, tuple(float(v) for v in pose[start, :3]))] += 1
    return counts
