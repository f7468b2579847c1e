"""SITL's clock on the physics side: what each incoming frame_count means and how far physics moves.

From ArduPilot libraries/SITL/examples/JSON/readme.md and SIM_JSON.cpp: frame_count increments
once per frame SITL sends; SITL re-sends the same frame (same count) when no reply came within a
second; the count restarts when SITL restarts (the physics should then reset); frame_rate is the
step SITL wants (SIM_RATE_HZ, 1200 by default) and may change while running. SITL advances its
own time by the difference of the timestamps it receives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Advance:
    """The bridge's answer to one frame: what kind it was, physics steps to take, timestamp to report."""

    kind: str  # "step" (a new frame), "duplicate" (re-sent: answer again, do not step) or "restart"
    n_steps: int
    timestamp: float  # s of SITL time after this frame
    missed: int  # frames skipped before this one (lost datagrams)
    rate_changed: bool


class Lockstep:
    """Tracks frame counts and a frame clock; physics follows it in whole steps of physics_dt."""

    def __init__(self, physics_dt: float):
        self.physics_dt = physics_dt
        self.reset()

    def reset(self) -> None:
        """Back to time 0 with no frame seen (start, or after SITL restarted)."""
        self.last_count: int | None = None
        self.rate: int | None = None
        self._base_time = 0.0
        self._frames_at_rate = 0
        self._steps = 0
        self.timestamp = 0.0

    def advance(self, frame_count: int, frame_rate: int) -> Advance:
        """Classify a frame and move the frame clock by 1 / frame_rate unless it is a duplicate."""
        if self.last_count is not None and frame_count == self.last_count:
            return Advance("duplicate", 0, self.timestamp, 0, False)
        kind, missed = "step", 0
        if self.last_count is not None and frame_count < self.last_count:
            self.reset()
            kind = "restart"
        elif self.last_count is not None:
            missed = frame_count - self.last_count - 1
        rate_changed = self.rate is not None and frame_rate != self.rate
        if self.rate != frame_rate:
            self._base_time, self._frames_at_rate, self.rate = self.timestamp, 0, frame_rate
        self._frames_at_rate += 1
        self.timestamp = self._base_time + self._frames_at_rate / frame_rate
        target = math.floor(self.timestamp / self.physics_dt + 0.5)
        n_steps, self._steps = target - self._steps, target
        self.last_count = frame_count
        return Advance(kind, n_steps, self.timestamp, missed, rate_changed)
