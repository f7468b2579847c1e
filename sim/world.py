"""Build a layout and its terrain into a PyBullet client; move the humans; answer "what is here".

The collision heightfield carries the fine roughness and is invisible; a coarser textured
mesh is what the camera sees (TinyRenderer's cost grows with triangles, physics' doesn't).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pybullet as p
from omegaconf import DictConfig

from sim import meshes
from sim.appearance import ground_texture, pick_colour, world_look
from sim.config import scratch_dir
from sim.layout import HumanPath, Layout, Obstacle, Ramp
from sim.terrain import Terrain

_texture_files: dict[str, Path] = {}


@dataclass
class WorldBodies:
    """PyBullet ids of what was built, grouped by the role they play in labels and physics."""

    terrain: int
    obstacle_event: dict[int, str] = field(default_factory=dict)  # body id -> event class
    ramps: set[int] = field(default_factory=set)
    humans: list[tuple[int, int, HumanPath]] = field(default_factory=list)  # (body, head, path)

    @property
    def ground(self) -> set[int]:
        """Bodies the car may touch without it counting as a collision."""
        return {self.terrain} | self.ramps


@dataclass(frozen=True)
class WalkerReaction:
    """When a person sees the car coming (within `distance_m`, closing at `closing_mps`, inside their view) or
    standing in their way (within `clear_m`), they wait."""

    enabled: bool = True
    distance_m: float = 3.0
    closing_mps: float = 0.2
    view_deg: float = 180.0

    clear_m: float = 1.5

    def waits(
        self,
        person: tuple[float, float, float],
        car_xy: tuple[float, float],
        car_velocity: tuple[float, float],
        waiting: bool,
    ) -> bool:
        """Whether the person at (x, y, heading) stops (or keeps waiting) for the car at car_xy moving at
        car_velocity; a waiting person walks on once the car no longer approaches and is `clear_m` away."""
        dx, dy = car_xy[0] - person[0], car_xy[1] - person[1]
        distance = math.hypot(dx, dy)
        if distance < 1e-6:
            return True
        closing = -(car_velocity[0] * dx + car_velocity[1] * dy) / distance
        if waiting:
            return distance < self.clear_m or (closing >= self.closing_mps and distance <= self.distance_m)
        bearing = abs(math.remainder(math.atan2(dy, dx) - person[2], 2 * math.pi))
        coming = (
            closing >= self.closing_mps or distance < self.clear_m
        )  # nor does anyone walk into a standing car
        return distance <= self.distance_m and coming and math.degrees(bearing) <= self.view_deg / 2


class World:
    """A built world in one PyBullet client: bodies, light, and queries used by labels and physics."""

    def __init__(self, client: p, layout: Layout, terrain: Terrain, cfg: DictConfig, seed: int):
        self.client, self.layout, self.terrain, self.cfg = client, layout, terrain, cfg
        self.look = world_look(cfg.appearance, seed)  # drawn per world from the lists a config gives
        self.palette = self.look.palette
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0xC0102]))
        self.light_direction = _light_direction(rng, cfg.appearance.light_elevation_deg)
        self.bodies = WorldBodies(self._build_terrain(rng, seed))
        self._build_water()
        for ramp in layout.ramps:
            self.bodies.ramps.add(self._build_ramp(ramp))
        for obstacle in layout.obstacles:
            self.bodies.obstacle_event[self._build_obstacle(obstacle)] = obstacle.event
        for path in layout.humans:
            body, head = self._build_human(path)
            self.bodies.obstacle_event[body] = "human"
            self.bodies.humans.append((body, head, path))
        # obstacle positions for the per-step "what is near the car" query; humans' rows move
        self._obstacle_ids = np.array(list(self.bodies.obstacle_event), dtype=np.int64)
        self._obstacle_xy = np.array(
            [[o.x, o.y] for o in layout.obstacles] + [[0.0, 0.0]] * len(layout.humans), dtype=np.float64
        ).reshape(-1, 2)
        reaction = cfg.get("walker_reaction") or {}
        self.reaction = WalkerReaction(**reaction) if reaction.get("enabled") else None
        self._walked = np.zeros(len(layout.humans))  # each person's own walking clock (stops while they wait)
        self._waiting = np.zeros(len(layout.humans), dtype=bool)
        self._human_t = 0.0
        self.update_humans(0.0)

    # ---- queries -------------------------------------------------------------------------
    def surface_at(self, x: float, y: float) -> int:
        """Surface class id under a point."""
        return self.terrain.surface_at(x, y)

    def obstacles_near(self, x: float, y: float, radius: float) -> list[int]:
        """Ids of obstacles whose centre is within radius (+2 m, their longest half-extent) of a point."""
        d2 = np.sum((self._obstacle_xy - (x, y)) ** 2, axis=1)
        return self._obstacle_ids[d2 < (radius + 2.0) ** 2].tolist()

    def update_humans(
        self,
        t: float,
        car_xy: tuple[float, float] | None = None,
        car_velocity: tuple[float, float] | None = None,
    ) -> None:
        """Place every walking person where their path puts them at time t.

        With `walker_reaction` enabled and the car's position and velocity given, a person who sees
        the car coming waits (their own walking clock stops) until it no longer approaches them.
        """
        first_human = len(self.layout.obstacles)
        dt, self._human_t = max(0.0, t - self._human_t), t
        if t == 0.0:  # a new episode in the same world
            self._walked[:], self._waiting[:] = 0.0, False
        for i, (body, head, path) in enumerate(self.bodies.humans):
            if self.reaction is None or car_xy is None or car_velocity is None:
                self._walked[i] = t
            else:
                self._waiting[i] = self.reaction.waits(
                    path.position(self._walked[i]), car_xy, car_velocity, bool(self._waiting[i])
                )
                self._walked[i] += 0.0 if self._waiting[i] else dt
            x, y, heading = path.position(self._walked[i])
            self._obstacle_xy[first_human + i] = (x, y)
            z = self.terrain.height_at(x, y)
            orn = self.client.getQuaternionFromEuler([0, 0, heading])
            self.client.resetBasePositionAndOrientation(body, [x, y, z], orn)
            self.client.resetBasePositionAndOrientation(head, [x, y, z + path.height - 0.12], orn)

    def human_velocity(self, body: int) -> tuple[float, float]:
        """Walking velocity (m/s, ENU) of the person whose body id this is, (0, 0) while waiting or not a person."""
        for i, (person, _, path) in enumerate(self.bodies.humans):
            if person == body:
                if self._waiting[i]:
                    return 0.0, 0.0
                _, _, heading = path.position(self._walked[i])
                return path.speed * math.cos(heading), path.speed * math.sin(heading)
        return 0.0, 0.0

    # ---- building ------------------------------------------------------------------------
    def _body(self, collision: int, visual: int, pos, yaw: float = 0.0) -> int:
        orn = self.client.getQuaternionFromEuler([0, 0, yaw])
        return self.client.createMultiBody(0, collision, visual, basePosition=pos, baseOrientation=orn)

    def _build_slab(self, ob: Obstacle, rng: np.random.Generator, z: float) -> int:
        """A flat rock (ood worlds): a blob squashed to 0.35 of its radius, 60% of its height above the ground,
        solid as the hull of what is drawn (so what the camera sees is what the car hits)."""
        v, f = meshes.blob(ob.size[0], rng, bumpiness=0.2, squash=0.35)
        v *= min(1.0, ob.size[0] / float(np.hypot(v[:, 0], v[:, 1]).max()))  # within the labelled footprint
        return self._solid_hull(ob, (v, f), pick_colour(self.palette, "rock", rng), z)

    def _solid_hull(self, ob: Obstacle, mesh: tuple[np.ndarray, np.ndarray], colour, z: float) -> int:
        """A rock drawn as `mesh` and solid as its convex hull, 0.4 of its height sunk (as deep as a boulder)."""
        v, f = mesh
        collision = self.client.createCollisionShape(p.GEOM_MESH, vertices=v.tolist())
        low, high = float(v[:, 2].min()), float(v[:, 2].max())
        return self._body(
            collision, self._mesh((v, f), colour), [ob.x, ob.y, z - low - 0.4 * (high - low)], ob.yaw
        )

    def _mesh(self, mesh: tuple[np.ndarray, np.ndarray], colour) -> int:
        return self.client.createVisualShape(
            p.GEOM_MESH, rgbaColor=[*colour, 1.0], **meshes.flat_shaded(*mesh)
        )

    def _build_terrain(self, rng: np.random.Generator, seed: int) -> int:
        t = self.terrain
        n = t.heights.shape[0]
        lo, hi = float(t.heights.min()), float(t.heights.max())
        collision = self.client.createCollisionShape(
            p.GEOM_HEIGHTFIELD,
            meshScale=[t.cell, t.cell, 1.0],
            heightfieldData=t.heights.ravel().tolist(),
            numHeightfieldRows=n,
            numHeightfieldColumns=n,
        )
        # a tiny invisible visual: without one PyBullet converts the whole heightfield into a
        # render mesh (~0.15 s per world); the coarser textured mesh below is what is drawn
        hidden = self.client.createVisualShape(p.GEOM_BOX, halfExtents=[0.01] * 3, rgbaColor=[0, 0, 0, 0])
        body = self.client.createMultiBody(0, collision, hidden, basePosition=[0, 0, (lo + hi) / 2])
        self.client.changeDynamics(body, -1, lateralFriction=1.0)
        step = max(1, int(round(self.cfg.visual_resolution_m / t.cell)))
        visual = self.client.createVisualShape(
            p.GEOM_MESH, rgbaColor=[1, 1, 1, 1], **meshes.grid_mesh(t.smooth_heights[::step, ::step], t.size)
        )
        mesh_body = self.client.createMultiBody(0, -1, visual)
        self.client.changeVisualShape(mesh_body, -1, textureUniqueId=self._texture(rng, seed))
        return body

    def _texture(self, rng: np.random.Generator, seed: int) -> int:
        upsample = max(1, int(round(self.cfg.texture_px_per_m * self.terrain.surface_cell)))
        key = hashlib.sha1(
            self.terrain.surfaces.tobytes() + f"{self.palette}|{seed}|{upsample}".encode()
        ).hexdigest()
        if key not in _texture_files:  # generating costs ~70 ms: once per world and process
            image = ground_texture(self.terrain.surfaces, self.palette, rng, upsample)
            path = scratch_dir() / f"texture_{key[:16]}.png"
            cv2.imwrite(str(path), cv2.cvtColor(np.flipud(image), cv2.COLOR_RGB2BGR))
            _texture_files[key] = path
        return self.client.loadTexture(str(_texture_files[key]))

    def _build_water(self) -> None:
        for patch in self.layout.patches:
            if patch.surface != "waterhole":
                continue
            rim = [
                self.terrain.height_at(
                    patch.x + patch.radius * math.cos(a), patch.y + patch.radius * math.sin(a)
                )
                for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)
            ]
            level = min(rim) - 0.04
            colour = pick_colour(
                self.palette, "waterhole", np.random.default_rng(int(patch.x * 1000) & 0xFFFF)
            )
            visual = self.client.createVisualShape(
                p.GEOM_MESH,
                rgbaColor=[*colour, 1.0],
                **meshes.flat_shaded(*meshes.prism(14, patch.radius * 0.95, 0.005)),
            )
            self._body(-1, visual, [patch.x, patch.y, level])

    def _build_ramp(self, ramp: Ramp) -> int:
        v, f = meshes.mound(ramp.length, ramp.width, ramp.height)
        collision = self.client.createCollisionShape(p.GEOM_MESH, vertices=v.tolist())
        colour = pick_colour(self.palette, "ramp", np.random.default_rng(int(abs(ramp.x) * 1000)))
        c, s = math.cos(ramp.yaw), math.sin(ramp.yaw)
        corners = [
            (ramp.x + c * dx - s * dy, ramp.y + s * dx + c * dy)
            for dx in (-ramp.length / 2, ramp.length / 2)
            for dy in (-ramp.width / 2, ramp.width / 2)
        ]
        z = min(self.terrain.height_at(x, y) for x, y in corners) - 0.01
        body = self._body(collision, self._mesh((v, f), colour), [ramp.x, ramp.y, z], ramp.yaw)
        self.client.changeDynamics(body, -1, lateralFriction=1.0)
        return body

    def _build_obstacle(self, ob: Obstacle) -> int:
        rng = np.random.default_rng(ob.colour_seed)
        z = self.terrain.height_at(ob.x, ob.y)
        shape = self.look
        if ob.shape == "trunk":
            radius, height, canopy = ob.size
            collision = self.client.createCollisionShape(
                p.GEOM_CYLINDER, radius=radius, height=height, collisionFramePosition=[0, 0, height / 2]
            )
            body = self._body(
                collision,
                self._mesh(meshes.prism(6, radius, height), pick_colour(self.palette, "trunk", rng)),
                [ob.x, ob.y, z - 0.05],
            )
            leaves = pick_colour(self.palette, "canopy", rng)
            if shape.tree_shape == "conifer":
                crown, crown_z = meshes.cone(7, canopy * 0.8, height * 0.75), z + height * 0.3
            elif shape.tree_shape in ("columnar", "broad"):
                crown, crown_z = _crown(shape.tree_shape, radius, height, canopy, rng), z
            else:
                crown, crown_z = (
                    meshes.blob(canopy, rng, bumpiness=0.15, squash=0.8),
                    z + height - canopy * 0.5,
                )
            self._body(-1, self._mesh(crown, leaves), [ob.x, ob.y, crown_z], float(rng.uniform(0, math.pi)))
            return body
        if ob.shape == "rock" and shape.rock_shape in ("angular", "cluster"):
            return self._build_rock(ob, shape.rock_shape, rng, z)
        if ob.shape == "rock" and shape.rock_shape == "slab":
            return self._build_slab(ob, rng, z)
        if ob.shape == "rock":
            radius = ob.size[0]
            squash = min(1.0, max(0.6, ob.size[1] / radius))
            collision = self.client.createCollisionShape(p.GEOM_SPHERE, radius=radius)
            visual = self._mesh(
                meshes.blob(radius, rng, bumpiness=0.2, squash=squash), pick_colour(self.palette, "rock", rng)
            )
            return self._body(collision, visual, [ob.x, ob.y, z + radius * (squash - 0.8)], ob.yaw)
        if ob.shape == "log":
            length, radius = ob.size[0], ob.size[1]
            collision = self.client.createCollisionShape(
                p.GEOM_CYLINDER,
                radius=radius,
                height=length,
                collisionFrameOrientation=p.getQuaternionFromEuler([0, math.pi / 2, 0]),
            )
            v, f = meshes.prism(6, radius, length)
            v = v[:, [2, 1, 0]] - [length / 2, 0, 0]  # lay the prism along x
            orn = self.client.getQuaternionFromEuler([0, 0, ob.yaw])
            return self.client.createMultiBody(
                0,
                collision,
                self._mesh((v, f[:, ::-1]), pick_colour(self.palette, "log", rng)),
                basePosition=[ob.x, ob.y, z + radius * 0.7],
                baseOrientation=orn,
            )
        if ob.shape == "fence":
            length, height, thickness = ob.size
            half = [length / 2, thickness, height / 2]
        else:  # crate
            half = [ob.size[0] / 2, ob.size[1] / 2, ob.size[2] / 2]
        part = "fence" if ob.shape == "fence" else "crate"
        collision = self.client.createCollisionShape(p.GEOM_BOX, halfExtents=half)
        visual = self.client.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=[*pick_colour(self.palette, part, rng), 1]
        )
        return self._body(collision, visual, [ob.x, ob.y, z + half[2] - 0.03], ob.yaw)

    def _build_rock(self, ob: Obstacle, rock_shape: str, rng: np.random.Generator, z: float) -> int:
        """An angular rock (a convex hull, its collision shape the same hull) or a cluster of two or three round
        stones (a sphere each), both inside the rock's footprint: radius `ob.size[0]` around (x, y)."""
        radius = ob.size[0]
        colour = pick_colour(self.palette, "rock", rng)
        if rock_shape == "angular":
            squash = min(1.0, max(0.6, ob.size[1] / radius))
            return self._solid_hull(ob, meshes.angular_rock(radius, rng, squash), colour, z)
        parts, spheres = [], []
        count = int(rng.integers(2, 4))
        start = rng.uniform(0, 2 * math.pi)
        for i, (size, reach) in enumerate([(0.55, 0.36), (0.45, 0.47), (0.38, 0.55)][:count]):
            r = radius * size * rng.uniform(0.9, 1.0)
            angle = start + 2 * math.pi * i / count + rng.uniform(-0.3, 0.3)
            # round, as its sphere is, and sunk 0.8 of its radius
            offset = (reach * radius * math.cos(angle), reach * radius * math.sin(angle), 0.2 * r)
            parts.append((meshes.blob(r, rng, bumpiness=0.12), offset))
            spheres.append((r, offset))
        collision = self.client.createCollisionShapeArray(
            shapeTypes=[p.GEOM_SPHERE] * count,
            radii=[r for r, _ in spheres],
            collisionFramePositions=[list(o) for _, o in spheres],
        )
        return self._body(collision, self._mesh(meshes.merged(parts), colour), [ob.x, ob.y, z], ob.yaw)

    def _build_human(self, path: HumanPath) -> tuple[int, int]:
        rng = np.random.default_rng(path.colour_seed)
        body_height = path.height - 0.22
        collision = self.client.createCollisionShape(
            p.GEOM_CYLINDER, radius=0.22, height=body_height, collisionFramePosition=[0, 0, body_height / 2]
        )
        v, f = meshes.prism(6, 0.2, body_height)
        v[:, 0] *= 0.7  # flatter front to back
        body = self.client.createMultiBody(
            0, collision, self._mesh((v, f), pick_colour(self.palette, "clothes", rng))
        )
        head = self.client.createMultiBody(
            0, -1, self._mesh(meshes.blob(0.12), pick_colour(self.palette, "skin", rng))
        )
        return body, head


def _crown(
    tree_shape: str, trunk_radius: float, height: float, canopy: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """The crown of a columnar tree (one tall ellipsoid from 0.45 to 1.25 of its height) or a broad one (two or
    three overlapping spheres around its top), relative to the foot of its trunk; like every crown, not solid."""
    if tree_shape == "columnar":
        half_height, across = 0.4 * height, max(0.5 * canopy, 2.0 * trunk_radius)
        crown = meshes.blob(across, rng, bumpiness=0.1, squash=half_height / across, rings=6)
        return crown[0] + [0.0, 0.0, 0.85 * height], crown[1]
    count = int(rng.integers(2, 4))
    start = rng.uniform(0, 2 * math.pi)
    parts = []
    for i in range(count):
        r = canopy * rng.uniform(0.55, 0.75)
        angle = start + 2 * math.pi * i / count + rng.uniform(-0.4, 0.4)
        reach = canopy * rng.uniform(0.45, 0.7)
        offset = (reach * math.cos(angle), reach * math.sin(angle), height - canopy * rng.uniform(0.3, 0.7))
        parts.append((meshes.blob(r, rng, bumpiness=0.15, squash=0.8), offset))
    return meshes.merged(parts)


def _light_direction(rng: np.random.Generator, elevation_range) -> list[float]:
    elevation = math.radians(rng.uniform(*elevation_range))
    azimuth = rng.uniform(-math.pi, math.pi)
    return [
        math.cos(elevation) * math.cos(azimuth),
        math.cos(elevation) * math.sin(azimuth),
        math.sin(elevation),
    ]
