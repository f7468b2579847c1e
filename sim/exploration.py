"""Exploration policy for data collection: pursue a seeded sequence of targets (obstacles,
ramps, every surface patch, the road, the goal) with smooth random steering noise and a
throttle that wanders over all of [0, 1], so the data holds every event at every speed.
"""

from __future__ import annotations

import math

import numpy as np

from offroad_types import Command, Observation, wrap_angle
from sim.layout import Layout

TARGET_KINDS = ("obstacle", "human", "ramp", "mud", "wet_leaves", "waterhole", "road", "goal")


class ExplorationPolicy:
    """Target-seeking with Ornstein-Uhlenbeck steering noise and a piecewise-smooth throttle."""

    def __init__(self, layout: Layout, rng: np.random.Generator, dt: float):
        self.layout, self.rng, self.dt = layout, rng, dt
        self.noise = 0.0
        self.throttle = float(rng.uniform(0.2, 1.0))
        self.throttle_target = self.throttle
        self.target = None
        self.noise_scale = float(rng.uniform(0.2, 0.7))
        self.slow_steps = 0
        # each episode favours one kind of target, so rare events get whole episodes
        self.favourite = TARGET_KINDS[int(rng.integers(len(TARGET_KINDS)))]

    def _pick_target(self, x: float, y: float) -> tuple[float, float]:
        kind = self.favourite if self.rng.random() < 0.6 else TARGET_KINDS[int(self.rng.integers(len(TARGET_KINDS)))]
        L = self.layout
        options: list[tuple[float, float]]
        if kind == "obstacle":
            options = [(o.x, o.y) for o in L.obstacles]
        elif kind == "human":
            options = [((h.start[0] + h.end[0]) / 2, (h.start[1] + h.end[1]) / 2) for h in L.humans]
        elif kind == "ramp":
            options = [(r.x, r.y) for r in L.ramps]
        elif kind == "road":
            options = [tuple(p) for road in L.roads for p in road.points[::4]]
        elif kind == "goal":
            options = [L.goal]
        else:
            options = [(p.x, p.y) for p in L.patches if p.surface == kind]
        options = [o for o in options if 3.0 < math.hypot(o[0] - x, o[1] - y) < 25.0] or [L.goal]
        return options[int(self.rng.integers(len(options)))]

    def act(self, obs: Observation) -> Command:
        """Next command: steer toward the current target plus smooth noise; wandering throttle."""
        if self.target is None or math.hypot(self.target[0] - obs.x, self.target[1] - obs.y) < 1.5 \
                or self.rng.random() < 0.02:
            self.target = self._pick_target(obs.x, obs.y)
        bearing = wrap_angle(math.atan2(self.target[1] - obs.y, self.target[0] - obs.x) - obs.yaw)
        self.noise += -0.5 * self.noise * self.dt / 0.5 + self.noise_scale * math.sqrt(self.dt) * self.rng.normal()
        steer = float(np.clip(1.5 * bearing + self.noise, -1.0, 1.0))
        self.slow_steps = self.slow_steps + 1 if obs.speed < 0.15 else 0
        if self.slow_steps >= 6:  # stuck (mud, water, a mound's flank) or idling: push on elsewhere
            self.throttle_target, self.throttle = 1.0, 1.0
            self.target = self._pick_target(obs.x, obs.y)
            self.slow_steps = 0
        elif self.rng.random() < 0.1:
            self.throttle_target = float(self.rng.uniform(0.0, 1.0) ** 0.7)
        self.throttle += 0.3 * (self.throttle_target - self.throttle)
        return Command.clamped(steer, self.throttle)
