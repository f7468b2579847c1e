"""Per-step labels: event class, collision, bumpiness.

The event rule, in priority order (documented in the README):
  1. an obstacle class (tree, other_obstacle, human) when the car touches that obstacle, or
     is within that class's `near_distance_m` of it (one number, or one per class: a person
     gets a wider berth than a rock) with the obstacle's closest point ahead of the car
     (bearing from the car's centre within `near_bearing_deg` of its heading: something
     the forward camera saw coming, not one beside or behind the car); nearest wins;
  2. else `jump` when the car touched a ramp during the step, or had no wheel on the ground
     for at least `airborne_fraction` of the step's physics steps;
  3. else the surface under the car's centre (road, grass, mud, wet_leaves, waterhole).
Collision is contact of any part of the car with an obstacle (never the ground or a ramp).
Bumpiness is the RMS of the world-vertical acceleration over the step; `bumpy` flags it
above `bumpy_threshold`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offroad_types import EVENT_INDEX, OBSTACLE_CLASSES


@dataclass(frozen=True)
class StepLabels:
    """Labels of one control step (row t: what happened up to time t)."""

    event: int
    collision: bool
    bumpiness: float
    bumpy: bool


def near_distances(setting: float | dict) -> dict[str, float]:
    """Per obstacle class near distance (m) from `labels.near_distance_m`: a number or a per-class map."""
    if isinstance(setting, (int, float)) and not isinstance(setting, bool):
        distances = {name: float(setting) for name in OBSTACLE_CLASSES}
    elif hasattr(setting, "keys"):
        unknown = sorted(set(setting) - set(OBSTACLE_CLASSES))
        missing = [name for name in OBSTACLE_CLASSES if name not in setting]
        if unknown or missing:
            raise ValueError(
                f"labels.near_distance_m: per-class map needs exactly {list(OBSTACLE_CLASSES)}"
                f" (unknown {unknown}, missing {missing})"
            )
        distances = {name: float(setting[name]) for name in OBSTACLE_CLASSES}
    else:
        raise ValueError(f"labels.near_distance_m must be a number or a per-class map, got {setting!r}")
    bad = {name: d for name, d in distances.items() if not (math.isfinite(d) and d >= 0)}
    if bad:
        raise ValueError(f"labels.near_distance_m must be finite and >= 0, got {bad}")
    return distances


def event_label(
    nearest: tuple[str, float] | None,
    touched_ramp: bool,
    airborne_share: float,
    airborne_fraction: float,
    surface: int,
) -> int:
    """Apply the event rule above; `nearest` is (obstacle class, distance m) of an obstacle within its near
    distance, or None."""
    if nearest is not None:
        return EVENT_INDEX[nearest[0]]
    if touched_ramp or airborne_share >= airborne_fraction:
        return EVENT_INDEX["jump"]
    return surface


def bumpiness(vertical_accel: np.ndarray) -> float:
    """RMS vertical acceleration (m/s^2) over a step's physics samples."""
    return float(np.sqrt(np.mean(np.square(vertical_accel)))) if len(vertical_accel) else 0.0


def is_ahead(point: tuple[float, float, float], pose: tuple[float, float, float], max_bearing: float) -> bool:
    """True when `point` lies within `max_bearing` rad of the heading of `pose` = (x, y, yaw)."""
    bearing = math.atan2(point[1] - pose[1], point[0] - pose[0]) - pose[2]
    return abs(math.atan2(math.sin(bearing), math.cos(bearing))) <= max_bearing


def nearest_obstacle(
    client,
    car: int,
    obstacle_event: dict[int, str],
    candidates: list[int],
    reach: float | dict[str, float],
    ahead_of: tuple[float, float, float] | None = None,
    max_bearing: float = math.pi,
) -> tuple[str, float] | None:
    """Closest obstacle (class, distance) among candidates within `reach` m of any car part.

    `reach` is one distance or one per obstacle class. With `ahead_of` = the car's (x, y, yaw),
    only closest points within `max_bearing` rad of its heading count.
    """
    best: tuple[str, float] | None = None
    for body in candidates:
        limit = reach[obstacle_event[body]] if isinstance(reach, dict) else reach
        points = client.getClosestPoints(car, body, limit)
        if ahead_of is not None:
            points = [pt for pt in points if is_ahead(pt[6], ahead_of, max_bearing)]
        if points:
            d = max(0.0, min(pt[8] for pt in points))
            if best is None or d < best[1]:
                best = (obstacle_event[body], d)
    return best
