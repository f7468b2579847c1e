"""The planner interface every planner implements (pursuit bring-up, hybrid CMA-ES/NMPC), plus shared guards.

A planner sees only Observations and returns Commands, so the same object drives the sim
and the real car (docs/architecture.md: planner imports neither sim nor vehicle_link).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

from offroad_types import Command, GeoOrigin, Observation


class Planner(ABC):
    """plan(observation) -> (command, diagnostics); diagnostics are JSON-ready scalars for the run log."""

    trained_camera: dict | None = (
        None  # camera settings its learned model's images came from; None: no such model
    )

    @abstractmethod
    def plan(self, observation: Observation) -> tuple[Command, dict]:
        """Next command for this observation and what the planner wants logged about it."""

    def reset(self) -> None:  # noqa: B027 (a default: stateless planners need nothing)
        """Forget internal state before a new run (stateless planners need nothing)."""


@dataclass(frozen=True)
class ThrottleTaper:
    """`planner.taper`: where a planner's throttle tapers, the same for every planner.

    The run ends within `goal_tolerance_m` of the goal and the throttle tapers linearly inside
    `slow_radius_m` of it (0: no taper); it is full while the camera frame is younger than
    `image_slow_after_s`, tapers to zero at `image_stop_after_s` (`image_age_scale`).
    """

    goal_tolerance_m: float = 1.0
    slow_radius_m: float = 3.0
    image_slow_after_s: float = 0.5
    image_stop_after_s: float = 1.5


def image_age_scale(image_age: float, slow_after_s: float, stop_after_s: float) -> float:
    """Throttle factor for camera staleness: 1 while fresh, linear down to 0 at stop_after_s, 0 beyond."""
    if not math.isfinite(image_age) or image_age >= stop_after_s:
        return 0.0
    if image_age <= slow_after_s:
        return 1.0
    return (stop_after_s - image_age) / (stop_after_s - slow_after_s)


def camera_status(scale: float) -> str:
    """Planner status for an `image_age_scale` factor: driving, camera_stale or camera_lost."""
    if scale >= 1.0:
        return "driving"
    return "camera_stale" if scale > 0.0 else "camera_lost"


GoalPair = list[float] | tuple[float, float]  # a goal as the config gives it: [x, y] or [lat, lon]


def goal_arguments(
    goal: GoalPair | None, goal_latlon: GoalPair | None
) -> tuple[tuple[float, float] | None, tuple[float, float] | None]:
    """A planner's goal as (x, y) metres or (lat, lon) degrees, floats; refuses both at once."""
    if goal is not None and goal_latlon is not None:
        raise ValueError(
            "give the goal either in local metres (goal) or as latitude/longitude (goal_latlon), not both"
        )
    return _pair(goal), _pair(goal_latlon)


def _pair(value: GoalPair | None) -> tuple[float, float] | None:
    return None if value is None else (float(value[0]), float(value[1]))


def goal_in_local(
    observation: Observation, goal_xy: tuple[float, float] | None, goal_latlon: tuple[float, float] | None
) -> tuple[float, float] | None:
    """Goal in the observation's local ENU frame.

    Explicit x/y, else lat/lon via the observation's own fix, else the vehicle's goal.
    """
    if goal_xy is not None:
        return float(goal_xy[0]), float(goal_xy[1])
    if goal_latlon is not None:
        if observation.lat is None or observation.lon is None:
            return None
        dx, dy = GeoOrigin(observation.lat, observation.lon).to_local(
            float(goal_latlon[0]), float(goal_latlon[1])
        )
        return observation.x + dx, observation.y + dy
    return observation.goal_xy
