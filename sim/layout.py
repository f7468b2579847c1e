"""Procedural world layout from a seed: start, goal, road network, surface patches, obstacles, humans, jumps.

Pure numpy, no PyBullet: the same seed and config give the same layout on any machine,
and the layout can be tested (and plotted) without a physics client.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from omegaconf import DictConfig


@dataclass(frozen=True)
class Road:
    """A trail: a polyline of (x, y) points and its width."""

    points: np.ndarray  # (K, 2)
    width: float


@dataclass(frozen=True)
class Patch:
    """A surface region (mud, wet leaves, waterhole): a blob with a wobbly radius."""

    surface: str
    x: float
    y: float
    radius: float
    wobble: tuple[float, ...]  # Fourier amplitudes of the rim, relative to radius
    phases: tuple[float, ...]

    def radius_at(self, angle: np.ndarray) -> np.ndarray:
        """Rim radius in the given directions (rad)."""
        r = np.ones_like(angle)
        for k, (a, ph) in enumerate(zip(self.wobble, self.phases), start=2):
            r = r + a * np.sin(k * angle + ph)
        return self.radius * r


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle. `event` is its event class; `shape` says how it is built."""

    event: str  # "tree" or "other_obstacle"
    shape: str  # trunk | rock | log | fence | crate
    x: float
    y: float
    yaw: float
    size: tuple[float, float, float]  # shape-specific dimensions (m), see sim/world.py
    colour_seed: int


@dataclass(frozen=True)
class HumanPath:
    """A person walking back and forth between two points at a constant speed."""

    start: tuple[float, float]
    end: tuple[float, float]
    speed: float
    phase: float  # position along the path at t = 0, in [0, 1)
    height: float
    colour_seed: int

    def position(self, t: float) -> tuple[float, float, float]:
        """(x, y, heading) at time t: a triangle wave along the segment."""
        (x0, y0), (x1, y1) = self.start, self.end
        length = math.hypot(x1 - x0, y1 - y0)
        s = (self.phase + t * self.speed / length) % 2.0
        forward = s < 1.0
        u = s if forward else 2.0 - s
        heading = math.atan2(y1 - y0, x1 - x0) + (0.0 if forward else math.pi)
        return x0 + u * (x1 - x0), y0 + u * (y1 - y0), heading


@dataclass(frozen=True)
class Ramp:
    """A jump: a mound with sloped sides (sim/meshes.py `mound`), oriented by yaw."""

    x: float
    y: float
    yaw: float
    length: float
    width: float
    height: float


@dataclass
class Layout:
    """Everything placed in a world, in local ENU metres."""

    size: float
    start: tuple[float, float, float]  # x, y, yaw
    goal: tuple[float, float]
    roads: list[Road]
    patches: list[Patch]
    obstacles: list[Obstacle] = field(default_factory=list)
    humans: list[HumanPath] = field(default_factory=list)
    ramps: list[Ramp] = field(default_factory=list)


def distance_to_polyline(points: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Distance from each point in xy (N, 2) to the polyline `points` (K, 2); for small N."""
    xy = np.atleast_2d(xy)[:, None, :]  # (N, 1, 2)
    a, ab = points[:-1], np.diff(points, axis=0)  # (S, 2)
    u = np.clip(np.sum((xy - a) * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(xy - (a + u[..., None] * ab), axis=2).min(axis=1)


def distance_to_roads(roads: list[Road], xy: np.ndarray) -> np.ndarray:
    """Distance from points to the nearest road edge (negative inside a road)."""
    return np.min([distance_to_polyline(r.points, xy) - r.width / 2 for r in roads], axis=0)


def generate_layout(cfg: DictConfig, seed: int) -> Layout:
    """Place start, goal, roads, patches, obstacles, humans and ramps for one world seed."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED]))
    half = cfg.size_m / 2
    start, goal = _start_and_goal(rng, half, cfg.goal_distance_m)
    roads = _roads(rng, half, start, goal, cfg.road)
    placer = _Placer(rng, half, np.array(start[:2]), np.array(goal), roads, cfg)
    patches = [
        placer.patch(surface, spec) for surface, spec in cfg.patches.items() for _ in range(spec.count)
    ]
    placer.avoid_patches = [p for p in patches if p.surface == "waterhole"]
    layout = Layout(cfg.size_m, start, goal, roads, [p for p in patches if p is not None])
    layout.ramps = [r for r in (placer.ramp(cfg.jumps) for _ in range(cfg.jumps.count)) if r]
    trees = [placer.tree(cfg.obstacles.tree) for _ in range(cfg.obstacles.tree.count)]
    others = [placer.other(cfg.obstacles.other_obstacle) for _ in range(cfg.obstacles.other_obstacle.count)]
    layout.obstacles = [o for o in trees + others if o is not None]
    humans = [placer.human(cfg.obstacles.human) for _ in range(cfg.obstacles.human.count)]
    layout.humans = [h for h in humans if h is not None]
    return layout


def _start_and_goal(rng: np.random.Generator, half: float, distance_range) -> tuple:
    margin = 6.0
    while True:
        sx, sy = rng.uniform(-half + margin, half - margin, size=2)
        heading = rng.uniform(-math.pi, math.pi)
        d = rng.uniform(*distance_range)
        gx, gy = sx + d * math.cos(heading), sy + d * math.sin(heading)
        if max(abs(gx), abs(gy)) < half - margin:
            yaw = heading + rng.uniform(-0.4, 0.4)
            return (float(sx), float(sy), float(yaw)), (float(gx), float(gy))


def _roads(rng: np.random.Generator, half: float, start, goal, cfg) -> list[Road]:
    a, b = np.array(start[:2]), np.array(goal)
    roads = [Road(_wiggly_line(rng, a, b, half), float(rng.uniform(*cfg.width_m)))]
    for _ in range(cfg.branches):
        main = roads[0].points
        origin = main[rng.integers(1, len(main) - 1)]
        end = rng.uniform(-half + 4, half - 4, size=2)
        roads.append(Road(_wiggly_line(rng, origin, end, half), float(rng.uniform(*cfg.width_m))))
    return roads


def _wiggly_line(rng: np.random.Generator, a: np.ndarray, b: np.ndarray, half: float) -> np.ndarray:
    n = 6
    u = np.linspace(0.0, 1.0, n)
    normal = np.array([-(b - a)[1], (b - a)[0]]) / max(np.linalg.norm(b - a), 1e-9)
    offsets = rng.uniform(-5.0, 5.0, size=n) * np.sin(np.pi * u)
    pts = a + u[:, None] * (b - a) + offsets[:, None] * normal
    # densify with a smooth (Catmull-Rom-like) interpolation so the trail curves gently
    t = np.linspace(0.0, n - 1, 8 * (n - 1) + 1)
    xs = np.interp(t, np.arange(n), pts[:, 0])
    ys = np.interp(t, np.arange(n), pts[:, 1])
    kernel = np.ones(5) / 5
    xs[2:-2] = np.convolve(xs, kernel, mode="valid")
    ys[2:-2] = np.convolve(ys, kernel, mode="valid")
    return np.clip(np.stack([xs, ys], axis=1), -half + 1, half - 1)


class _Placer:
    """Draws feature positions (mostly near the start-goal corridor) that respect clearances."""

    def __init__(self, rng, half, start, goal, roads, cfg):
        self.rng, self.half, self.start, self.goal, self.roads, self.cfg = rng, half, start, goal, roads, cfg
        self.taken: list[tuple[float, float, float]] = []  # x, y, radius of placed solids
        self.avoid_patches: list[Patch] = []

    def _point(self) -> np.ndarray:
        if self.rng.random() < self.cfg.corridor_fraction:
            u = self.rng.uniform(0.08, 1.05)
            axis = self.goal - self.start
            normal = np.array([-axis[1], axis[0]]) / np.linalg.norm(axis)
            p = self.start + u * axis + self.rng.uniform(-0.5, 0.5) * self.cfg.corridor_width_m * normal
        else:
            p = self.rng.uniform(-self.half + 2, self.half - 2, size=2)
        return np.clip(p, -self.half + 2, self.half - 2)

    def _free(self, p: np.ndarray, radius: float, road_clearance: float | None) -> bool:
        if np.linalg.norm(p - self.start) < self.cfg.start_clear_radius_m + radius:
            return False
        if road_clearance is not None and distance_to_roads(self.roads, p)[0] < road_clearance + radius:
            return False
        for w in self.avoid_patches:
            if np.hypot(*(p - (w.x, w.y))) < w.radius * 1.4 + radius:
                return False
        return all(np.hypot(p[0] - x, p[1] - y) > r + radius + 0.8 for x, y, r in self.taken)

    def _draw(self, radius: float, road_clearance: float | None, tries: int = 40) -> np.ndarray | None:
        for _ in range(tries):
            p = self._point()
            if self._free(p, radius, road_clearance):
                self.taken.append((float(p[0]), float(p[1]), radius))
                return p
        return None

    def patch(self, surface: str, spec) -> Patch | None:
        radius = float(self.rng.uniform(*spec.radius_m))
        road_clearance = 0.5 if surface == "waterhole" else None
        for _ in range(40):
            p = self._point()
            if np.linalg.norm(p - self.start) < self.cfg.start_clear_radius_m + radius:
                continue
            if road_clearance is not None and distance_to_roads(self.roads, p)[0] < radius + road_clearance:
                continue
            wobble = tuple(float(a) for a in self.rng.uniform(0.0, 0.12, size=3))
            phases = tuple(float(a) for a in self.rng.uniform(0, 2 * math.pi, size=3))
            return Patch(surface, float(p[0]), float(p[1]), radius, wobble, phases)
        return None

    def ramp(self, spec) -> Ramp | None:
        length = float(self.rng.uniform(*spec.length_m))
        p = self._draw(length / 2 + 0.3, road_clearance=None)
        if p is None:
            return None
        yaw = float(self.rng.uniform(-math.pi, math.pi))
        return Ramp(
            float(p[0]),
            float(p[1]),
            yaw,
            length,
            float(self.rng.uniform(*spec.width_m)),
            float(self.rng.uniform(*spec.height_m)),
        )

    def tree(self, spec) -> Obstacle | None:
        trunk = float(self.rng.uniform(*spec.trunk_radius_m))
        p = self._draw(trunk, road_clearance=0.6)
        if p is None:
            return None
        height = float(self.rng.uniform(*spec.height_m))
        canopy = float(self.rng.uniform(0.25, 0.4) * height)
        return Obstacle(
            "tree",
            "trunk",
            float(p[0]),
            float(p[1]),
            0.0,
            (trunk, height, canopy),
            int(self.rng.integers(2**31)),
        )

    def other(self, spec) -> Obstacle | None:
        kind = str(self.rng.choice(list(spec.kinds)))
        size = {
            "rock": (self.rng.uniform(0.3, 0.7), self.rng.uniform(0.3, 0.6), 0.0),
            "log": (self.rng.uniform(1.5, 3.0), self.rng.uniform(0.15, 0.25), 0.0),
            "fence": (self.rng.uniform(2.0, 4.0), self.rng.uniform(0.6, 1.0), 0.06),
            "crate": (self.rng.uniform(0.5, 0.9), self.rng.uniform(0.5, 0.9), self.rng.uniform(0.4, 0.8)),
        }[kind]
        footprint = max(size[0], size[1]) / 2 if kind != "rock" else size[0]
        p = self._draw(footprint, road_clearance=0.4)
        if p is None:
            return None
        return Obstacle(
            "other_obstacle",
            kind,
            float(p[0]),
            float(p[1]),
            float(self.rng.uniform(0, math.pi)),
            tuple(float(s) for s in size),
            int(self.rng.integers(2**31)),
        )

    def human(self, spec) -> HumanPath | None:
        """A walking line clear of every placed solid and of the start area (None if no draw fits)."""
        for _ in range(40):
            length = float(self.rng.uniform(*spec.path_length_m))
            centre = self._point()
            heading = self.rng.uniform(-math.pi, math.pi)
            d = 0.5 * length * np.array([math.cos(heading), math.sin(heading)])
            a = np.clip(centre - d, -self.half + 1, self.half - 1)
            b = np.clip(centre + d, -self.half + 1, self.half - 1)
            if self._walkable(np.stack([a, b]), spec):
                return HumanPath(
                    (float(a[0]), float(a[1])),
                    (float(b[0]), float(b[1])),
                    float(self.rng.uniform(*spec.speed_mps)),
                    float(self.rng.uniform(0, 2)),
                    float(self.rng.uniform(1.55, 1.9)),
                    int(self.rng.integers(2**31)),
                )
        return None

    def _walkable(self, line: np.ndarray, spec) -> bool:
        """A person on this segment never walks through a tree, rock or mound, nor near the car's start."""
        if distance_to_polyline(line, self.start)[0] < self.cfg.start_clear_radius_m + spec.start_clearance_m:
            return False
        if not self.taken:
            return True
        solids = np.array(self.taken)
        return bool(np.all(distance_to_polyline(line, solids[:, :2]) > solids[:, 2] + spec.clearance_m))
