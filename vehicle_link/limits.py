"""Command gate at the vehicle boundary: refuse non-finite commands, clamp ranges, cap the forward throttle,
count both."""

from __future__ import annotations

import math
import threading

from offroad_types import Command


class CommandGate:
    """Turns raw (steer, throttle) into a valid Command or None, counting refused and clamped inputs."""

    def __init__(self, throttle_cap: float = 1.0) -> None:
        if not 0.0 <= throttle_cap <= 1.0:
            raise ValueError(f"throttle_cap must be in [0, 1], got {throttle_cap}")
        self.throttle_cap = float(throttle_cap)
        self.refused = 0
        self.clamped = 0
        self._lock = threading.Lock()

    def check(self, steer: float, throttle: float) -> Command | None:
        """Valid, capped Command for the inputs, or None (refused) when either is NaN/inf or not a number."""
        try:
            steer_f, throttle_f = float(steer), float(throttle)
        except (TypeError, ValueError):
            steer_f = throttle_f = math.nan
        if not (math.isfinite(steer_f) and math.isfinite(throttle_f)):
            with self._lock:
                self.refused += 1
            return None
        cmd = Command.clamped(steer_f, throttle_f)
        if cmd.steer != steer_f or cmd.throttle != throttle_f:
            with self._lock:
                self.clamped += 1
        return Command(
            cmd.steer, min(cmd.throttle, self.throttle_cap)
        )  # the cap limits driving, never braking
