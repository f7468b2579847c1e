"""`planner=pursuit`: pure pursuit straight to the goal at a fixed throttle (bring-up and baseline)."""

from __future__ import annotations

import math
from collections.abc import Mapping

from config_settings import settings_of
from offroad_types import NEUTRAL, Command, Observation, wrap_angle
from planner.control.stopping import CAR_STOPPING, StoppingModel
from planner.planners.base import (
    Planner,
    ThrottleTaper,
    camera_status,
    goal_arguments,
    goal_in_local,
    image_age_scale,
)


class PursuitPlanner(Planner):
    """Steers along the pure-pursuit arc to the goal; fixed throttle, cut in time to stop at the goal.

    The throttle tapers inside `taper.slow_radius_m` and is cut whenever the speed is more than the car
    can stop from before the goal (`brake_decel_mps2`, `reaction_s`: planner/control/stopping.py).
    A car stalled below `stall_speed_mps` (mud, a slope) gets `stall_boost_per_s` more throttle per
    second, up to full, given back at the same rate once it moves.

    With `require_camera`, stale or missing frames slow the car down and stop it
    (`taper.image_slow_after_s` .. `taper.image_stop_after_s`), the same guard a learned planner needs.
    """

    def __init__(
        self,
        goal: list[float] | tuple[float, float] | None = None,
        goal_latlon: list[float] | tuple[float, float] | None = None,
        throttle: float = 0.3,
        wheelbase_m: float = 0.33,
        max_steer_rad: float = 0.55,
        lookahead_m: float = 3.0,
        taper: ThrottleTaper | Mapping | None = None,
        brake_decel_mps2: float = CAR_STOPPING.decel_mps2,
        reaction_s: float = CAR_STOPPING.reaction_s,
        stall_speed_mps: float = 0.2,
        stall_boost_per_s: float = 0.1,
        require_camera: bool = False,
    ) -> None:
        taper = settings_of(ThrottleTaper, taper, "planner.taper")
        self.goal, self.goal_latlon = goal_arguments(goal, goal_latlon)
        self.throttle = float(throttle)
        self.wheelbase_m, self.max_steer_rad = float(wheelbase_m), float(max_steer_rad)
        self.lookahead_m = float(lookahead_m)
        self.goal_tolerance_m, self.slow_radius_m = float(taper.goal_tolerance_m), float(taper.slow_radius_m)
        self.stopping = StoppingModel(float(brake_decel_mps2), float(reaction_s))
        self.stall_speed_mps, self.stall_boost_per_s = float(stall_speed_mps), float(stall_boost_per_s)
        self.require_camera = bool(require_camera)
        self.image_slow_after_s, self.image_stop_after_s = (
            float(taper.image_slow_after_s),
            float(taper.image_stop_after_s),
        )
        self.reset()

    def reset(self) -> None:
        """Forget the stall boost."""
        self._boost: float = 0.0
        self._last_t: float | None = None  # the previous observation's timestamp

    def _stall_boost(self, observation: Observation, wanted: float) -> float:
        """Extra throttle for a car that does not move under the throttle it gets (grows while stalled)."""
        dt = 0.0 if self._last_t is None else max(0.0, observation.timestamp - self._last_t)
        self._last_t = observation.timestamp
        stalled = wanted > 0 and observation.speed < self.stall_speed_mps
        step = self.stall_boost_per_s * dt
        self._boost = min(1.0 - wanted, self._boost + step) if stalled else max(0.0, self._boost - step)
        return self._boost

    def plan(self, observation: Observation) -> tuple[Command, dict]:
        """Pure-pursuit steering toward the goal; fixed throttle tapered near the goal and on stale frames,
        boosted when stalled."""
        goal = goal_in_local(observation, self.goal, self.goal_latlon)
        if goal is None:
            return NEUTRAL, {"status": "no_goal"}
        dx, dy = goal[0] - observation.x, goal[1] - observation.y
        distance = math.hypot(dx, dy)
        alpha = wrap_angle(math.atan2(dy, dx) - observation.yaw)
        lookahead = max(min(self.lookahead_m, distance), 1e-3)
        delta = math.atan2(2.0 * self.wheelbase_m * math.sin(alpha), lookahead)
        steer = max(-1.0, min(1.0, delta / self.max_steer_rad))
        camera_scale = (
            image_age_scale(observation.image_age, self.image_slow_after_s, self.image_stop_after_s)
            if self.require_camera
            else 1.0
        )
        status = camera_status(camera_scale)
        taper = min(1.0, distance / self.slow_radius_m) if self.slow_radius_m > 0 else 1.0
        throttle = self.throttle * taper * camera_scale if distance > self.goal_tolerance_m else 0.0
        throttle = (throttle + self._stall_boost(observation, throttle)) * self.stopping.throttle_scale(
            observation.speed, distance
        )
        if distance <= self.goal_tolerance_m:
            steer, throttle, status = 0.0, 0.0, "at_goal"
        diagnostics = {
            "status": status,
            "goal_x": goal[0],
            "goal_y": goal[1],
            "distance_to_goal": distance,
            "heading_error": alpha,
            "speed_limit": self.stopping.speed_limit(distance),
            "stall_boost": self._boost,
            "camera_scale": camera_scale,
        }
        return Command(steer, max(0.0, min(1.0, throttle))), diagnostics
