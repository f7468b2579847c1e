"""Slowing down in time for the goal: the speed a car can still stop from before it, and the throttle that keeps to it.

Braking model: after a command the car keeps its speed for `reaction_s` (one control period, the
link and the ESC's slew), then decelerates at `decel_mps2` at zero throttle (an RC car's drag
brake; the sim racecar's `car.drag_brake_decel` is 4 m/s^2, so 2.5 leaves a margin for loose
ground and slopes). Stopping distance is `v * reaction_s + v^2 / (2 decel)`; the throttle is cut
before the speed passes what that distance allows, so the car comes to rest at the goal, not past it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class StoppingModel:
    """Reaction time and braking deceleration of the car at zero throttle."""

    decel_mps2: float = 2.5
    reaction_s: float = 0.4
    speed_band_mps: float = 0.3  # the throttle fades out over this much speed below the limit

    def __post_init__(self) -> None:
        if self.decel_mps2 <= 0 or self.reaction_s < 0 or self.speed_band_mps <= 0:
            raise ValueError(
                f"stopping model needs decel_mps2 > 0, reaction_s >= 0, speed_band_mps > 0; got {self}"
            )

    def stopping_distance(self, speed: float) -> float:
        """Metres the car covers from `speed` until it rests, throttle cut now."""
        v = max(0.0, speed)
        return v * self.reaction_s + v * v / (2.0 * self.decel_mps2)

    def speed_limit(self, distance: float) -> float:
        """The highest speed from which the car still stops within `distance` metres."""
        if distance <= 0:
            return 0.0
        a, t = self.decel_mps2, self.reaction_s
        return a * (-t + math.sqrt(t * t + 2.0 * distance / a))

    def throttle_scale(self, speed: float, distance: float) -> float:
        """1 well below the speed limit for this distance, fading to 0 at it (the car then brakes)."""
        margin = self.speed_limit(distance) - max(0.0, speed)
        return min(1.0, max(0.0, margin / self.speed_band_mps))


CAR_STOPPING = StoppingModel()
