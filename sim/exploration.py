"""Exploration policy for data collection: pursue a seeded sequence of targets (obstacles,
walking humans, ramps, every surface patch, the road, the goal) with smooth random steering
noise and a throttle that wanders over all of [0, 1], so the data holds every event at every
speed. A human is chased where they will be (their walking line and speed are known to the
collector), so the data holds approaches to moving people, not only to where they once were.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from offroad_types import Command, Observation, wrap_angle
from sim.layout import Layout

TARGET_KINDS = ("obstacle", "human", "ramp", "mud", "wet_leaves", "waterhole", "road", "goal")


def target_probabilities(target_weights: Mapping[str, float] | None) -> np.ndarray:
    """Probability of each of TARGET_KINDS from weights (1 for kinds not named); ValueError on bad weights."""
    target_weights = dict(target_weights or {})
    unknown = sorted(set(target_weights) - set(TARGET_KINDS))
    if unknown:
        raise ValueError(
            f"exploration.target_weights: unknown target kinds {unknown}; known: {list(TARGET_KINDS)}"
        )
    weights = np.array([float(target_weights.get(k, 1.0)) for k in TARGET_KINDS])
    if not (np.all(np.isfinite(weights)) and np.all(weights >= 0) and weights.sum() > 0):
        raise ValueError(
            f"exploration.target_weights must be finite, >= 0 and not all 0, got {target_weights}"
        )
    return weights / weights.sum()


class ExplorationPolicy:
    """Target-seeking with Ornstein-Uhlenbeck steering noise and a piecewise-smooth throttle.

    `target_weights` (kind -> weight, 1 for kinds not named) sets how often each kind of target
    is drawn; `clock` gives the sim time, so a chased human's position is known.
    """

    def __init__(
        self,
        layout: Layout,
        rng: np.random.Generator,
        dt: float,
        target_weights: Mapping[str, float] | None = None,
        clock: Callable[[], float] = lambda: 0.0,
    ):
        self.kind_p = target_probabilities(target_weights)
        self.layout, self.rng, self.dt, self.clock = layout, rng, dt, clock
        self.chased = None  # the HumanPath being chased, if the target is a person
        self.noise = 0.0
        self.throttle = float(rng.uniform(0.2, 1.0))
        self.throttle_target = self.throttle
        self.target = None
        self.noise_scale = float(rng.uniform(0.2, 0.7))
        self.slow_steps = 0
        # each episode favours one kind of target, so rare events get whole episodes
        self.favourite = self._draw_kind()

    def _draw_kind(self) -> str:
        return TARGET_KINDS[int(self.rng.choice(len(TARGET_KINDS), p=self.kind_p))]

    def _pick_target(self, x: float, y: float) -> tuple[float, float]:
        kind = self.favourite if self.rng.random() < 0.6 else self._draw_kind()
        L = self.layout
        options: list[tuple[float, float]]
        self.chased = None
        if kind == "human":
            now = self.clock()
            near = [h for h in L.humans if 3.0 < math.dist(h.position(now)[:2], (x, y)) < 25.0]
            if near:
                self.chased = near[int(self.rng.integers(len(near)))]
                return self._intercept(x, y, 1.0)
            options = []  # nobody in reach: the goal below
        elif kind == "obstacle":
            options = [(o.x, o.y) for o in L.obstacles]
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

    def _intercept(self, x: float, y: float, speed: float) -> tuple[float, float]:
        """Where the chased human will be when a car at `speed` gets there (looked ahead at most 3 s)."""
        now = self.clock()
        hx, hy, _ = self.chased.position(now)
        lead = min(3.0, math.hypot(hx - x, hy - y) / max(speed, 0.5))
        fx, fy, _ = self.chased.position(now + lead)
        return fx, fy

    def act(self, obs: Observation) -> Command:
        """Next command: steer toward the current target plus smooth noise; wandering throttle."""
        if self.chased is not None:
            self.target = self._intercept(obs.x, obs.y, obs.speed)
        if (
            self.target is None
            or math.hypot(self.target[0] - obs.x, self.target[1] - obs.y) < 1.5
            or self.rng.random() < 0.02
        ):
            self.target = self._pick_target(obs.x, obs.y)
        bearing = wrap_angle(math.atan2(self.target[1] - obs.y, self.target[0] - obs.x) - obs.yaw)
        self.noise += (
            -0.5 * self.noise * self.dt / 0.5 + self.noise_scale * math.sqrt(self.dt) * self.rng.normal()
        )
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
