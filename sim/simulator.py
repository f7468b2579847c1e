"""OffroadSim: one PyBullet client holding a world and the racecar, stepped at the control
rate (physics at its own, finer rate), returning an Observation and labels every step.

Every reset rebuilds the client from scratch, so an episode depends only on
(world seed, episode seed) and never on what ran before in the same process.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from omegaconf import DictConfig

from offroad_types import NEUTRAL, Command, Observation
from sim.client import PhysicsClient
from sim.config import as_config
from sim.labels import StepLabels, bumpiness, event_label, near_distances, nearest_obstacle
from sim.layout import Layout, generate_layout
from sim.racecar import CarState, Racecar
from sim.randomization import Randomization
from sim.sensors import Camera, Gps, imu_reading
from sim.terrain import Terrain, build_terrain
from sim.world import World


@dataclass
class SimStep:
    """What one control step produced: the observation, its labels and whether the episode ended."""

    observation: Observation
    labels: StepLabels
    pose: np.ndarray  # float32 (5,): x, y, yaw, z, pitch (true, not noisy)
    command: Command  # applied during the step that ended here (NEUTRAL after reset)
    done: bool
    end_reason: str | None
    hit: str | None = None  # class of the obstacle the car touched during the step (None: no collision)
    contact: dict | None = None  # how the first touch happened (`contact_record`), None without one


CHASSIS_CENTRE_M = 0.16  # ahead of the base origin: the middle of the chassis collision box
CONTACT_LOOKBACK_STEPS = 6  # physics steps (25 ms): the car's velocity before the solver resolved the contact


def contact_record(
    car: CarState,
    velocity: np.ndarray,
    point: tuple[float, float, float],
    obstacle_velocity: tuple[float, float],
    time_s: float,
) -> dict:
    """Who ran into whom at a touch: the bearing of the contact point off the car's heading (deg, + left,
    from the chassis centre), both velocities just before it (ENU m/s) and how fast each closed the
    gap along the line from the chassis centre to the point; `struck_by` is "car" when the car closed
    it at least as fast as the obstacle did, else "obstacle" (a walker reaching the car's side or back)."""
    c, s = math.cos(car.yaw), math.sin(car.yaw)
    cx, cy = car.position[0] + CHASSIS_CENTRE_M * c, car.position[1] + CHASSIS_CENTRE_M * s
    dx, dy = point[0] - cx, point[1] - cy
    norm = math.hypot(dx, dy) or 1.0
    ux, uy = dx / norm, dy / norm
    car_closing = float(velocity[0] * ux + velocity[1] * uy)
    obstacle_closing = float(-(obstacle_velocity[0] * ux + obstacle_velocity[1] * uy))
    bearing = math.degrees(math.remainder(math.atan2(dy, dx) - car.yaw, 2 * math.pi))
    return {
        "time_s": round(time_s, 3),
        "bearing_deg": round(bearing, 1),
        "car_velocity": [round(float(v), 3) for v in velocity[:2]],
        "obstacle_velocity": [round(float(v), 3) for v in obstacle_velocity],
        "car_closing_mps": round(car_closing, 3),
        "obstacle_closing_mps": round(obstacle_closing, 3),
        "struck_by": "car" if car_closing >= obstacle_closing else "obstacle",
    }


class OffroadSim:
    """The simulated car in a procedural world. Not thread-safe; one per process or worker."""

    def __init__(
        self,
        world_cfg: Mapping[str, Any] | DictConfig | str = "default",
        sim_cfg: Mapping[str, Any] | DictConfig | str = "default",
        world_cache: int = 4,
    ):
        self.world_cfg = as_config(world_cfg, "world")
        self.cfg = as_config(sim_cfg, "sim")
        self.physics_dt = 1.0 / self.cfg.physics_hz
        self.substeps = int(round(self.cfg.control_dt / self.physics_dt))
        if self.substeps < 1 or abs(self.substeps * self.physics_dt - self.cfg.control_dt) > 1e-9:
            raise ValueError(f"control_dt {self.cfg.control_dt} must be a multiple of 1/physics_hz")
        self.control_dt = self.substeps * self.physics_dt
        self._near_distances = near_distances(self.cfg.labels.near_distance_m)
        self.client = PhysicsClient()
        self._cache: OrderedDict[int, tuple[Layout, Terrain]] = OrderedDict()
        self._cache_size = world_cache
        self.world: World | None = None
        self._built_seed: int | None = None
        self.car = Racecar(self.client, self.cfg.car, self.world_cfg.surfaces, self.physics_dt)
        self.randomization = Randomization(self.cfg.get("randomization"))

    # ---- episode ---------------------------------------------------------------------------
    def world_for(self, world_seed: int) -> tuple[Layout, Terrain]:
        """Layout and terrain of a world seed (cached: generating them is pure and costs ~0.2 s)."""
        if world_seed not in self._cache:
            layout = generate_layout(self.world_cfg, world_seed)
            self._cache[world_seed] = (layout, build_terrain(layout, self.world_cfg, world_seed))
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        self._cache.move_to_end(world_seed)
        return self._cache[world_seed]

    def add_world(self, world_seed: int, layout: Layout) -> None:
        """Register a hand-built layout under a world seed (terrain generated from it), e.g. for tests."""
        self._cache[world_seed] = (layout, build_terrain(layout, self.world_cfg, world_seed))
        if self._built_seed == world_seed:
            self._built_seed = None  # the client holds the old layout: rebuild at the next reset

    def reset(
        self, world_seed: int, episode_seed: int, start: tuple[float, float, float] | None = None
    ) -> SimStep:
        """Build the world afresh, place the car (at `start` or a seeded pose near the layout's start)."""
        layout, terrain = self.world_for(world_seed)
        self.rng = np.random.default_rng(np.random.SeedSequence([world_seed, episode_seed, 0xE715]))
        c = self.client
        if self.world is not None and self._built_seed == world_seed:
            # same world as the last episode: keep its static bodies, replace only the car
            # (bit-identical to a fresh build, tested; building costs ~0.3 s)
            c.removeBody(self.car.body)
        else:
            c.resetSimulation()
            c.setGravity(0, 0, -9.81)
            c.setTimeStep(self.physics_dt)
            c.setPhysicsEngineParameter(
                fixedTimeStep=self.physics_dt,
                numSolverIterations=self.cfg.solver_iterations,
                deterministicOverlappingPairs=1,
            )
            self.world = World(c, layout, terrain, self.world_cfg, world_seed)
            self._built_seed = world_seed
        self.world.update_humans(0.0)
        if start is None:
            sx, sy, syaw = layout.start
            start = (
                sx + self.rng.uniform(-1.5, 1.5),
                sy + self.rng.uniform(-1.5, 1.5),
                syaw + self.rng.uniform(-0.6, 0.6),
            )
        gx, gy = layout.goal
        self.goal = (gx + float(self.rng.uniform(-2, 2)), gy + float(self.rng.uniform(-2, 2)))
        self.car.spawn(start[0], start[1], start[2], terrain.ground_top)
        look = self.randomization.episode(c, self.world, world_seed, episode_seed, self.car.body)
        self.camera = Camera(c, self.cfg.sensors.camera, look)
        self.gps = Gps(self.cfg.sensors.gps)
        self.time = 0.0
        self.steps = 0
        for _ in range(int(0.3 / self.physics_dt)):  # let the suspension settle before t = 0
            self.step_physics(NEUTRAL)
        self.time = 0.0
        labels = self._labels(vertical=np.zeros(1), touched_ramp=False, airborne=0, collided=False)
        return self._step_result(NEUTRAL, labels)

    def step(self, command: Command) -> SimStep:
        """Apply a command for one control period and return the labelled result."""
        if not command.is_valid():
            raise ValueError(f"invalid command {command}; clamp it at the vehicle boundary")
        ground, obstacles = self.world.bodies.ground, self.world.bodies.obstacle_event
        ramps = self.world.bodies.ramps
        vertical = np.empty(self.substeps)
        touched_ramp, airborne, hit, contact = False, 0, None, None
        for k in range(self.substeps):
            self.step_physics(command, update_grip=(k % 8 == 0))
            vertical[k] = self.car.vertical_accel
            points = self.client.getContactPoints(bodyA=self.car.body)
            touching = {pt[2] for pt in points}
            touched_ramp |= bool(touching & ramps)
            if hit is None:
                hit_bodies = [b for b in touching if b in obstacles]
                if hit_bodies:
                    body = min(hit_bodies)
                    hit = obstacles[body]
                    # a person moves a control period at a time: their centre, not the overlap, says where
                    # they came from
                    at = (
                        self.client.getBasePositionAndOrientation(body)[0]
                        if hit == "human"
                        else next(pt[6] for pt in points if pt[2] == body)
                    )
                    contact = contact_record(
                        self.car.state(),
                        self.car.velocity_before(CONTACT_LOOKBACK_STEPS),
                        at,
                        self.world.human_velocity(body),
                        self.time,
                    )
            airborne += not (touching & ground)
        if self.world.reaction is None:
            self.world.update_humans(self.time)
        else:  # people who see the car coming wait for it
            state = self.car.state()
            self.world.update_humans(self.time, tuple(state.position[:2]), tuple(state.velocity[:2]))
        self.steps += 1
        labels = self._labels(vertical, touched_ramp, airborne / self.substeps, hit is not None)
        return self._step_result(command, labels, hit, contact)

    def step_physics(self, command: Command, n_steps: int = 1, update_grip: bool = True) -> None:
        """Advance physics by n_steps of physics_dt with a command (for lockstep bridges)."""
        for _ in range(n_steps):
            if update_grip:
                self.car.update_grip(self.world.surface_at)
            x, y, _ = self.car.position
            self.car.apply(command, self.world.surface_at(x, y))
            self.client.stepSimulation()
            self.car.after_physics_step()
            self.time += self.physics_dt

    def car_state(self) -> CarState:
        """True kinematic state of the car (ENU, body-frame IMU quantities)."""
        return self.car.state()

    def close(self) -> None:
        """Disconnect the PyBullet client."""
        self.client.disconnect()

    # ---- labels and observation ------------------------------------------------------------
    def _labels(
        self, vertical: np.ndarray, touched_ramp: bool, airborne: float, collided: bool
    ) -> StepLabels:
        near = self._near_distances
        pos, orn = self.client.getBasePositionAndOrientation(self.car.body)
        pose = (pos[0], pos[1], self.client.getEulerFromQuaternion(orn)[2])
        candidates = self.world.obstacles_near(pos[0], pos[1], max(near.values()) + 2.5)
        nearest = nearest_obstacle(
            self.client,
            self.car.body,
            self.world.bodies.obstacle_event,
            candidates,
            near,
            ahead_of=pose,
            max_bearing=math.radians(self.cfg.labels.near_bearing_deg),
        )
        surface = self.world.surface_at(pos[0], pos[1])
        event = event_label(nearest, touched_ramp, airborne, self.cfg.labels.airborne_fraction, surface)
        if collided and nearest is None:  # touching an obstacle always names it
            nearest = nearest_obstacle(
                self.client,
                self.car.body,
                self.world.bodies.obstacle_event,
                list(self.world.bodies.obstacle_event),
                0.05,
            )
            event = event_label(nearest, touched_ramp, airborne, self.cfg.labels.airborne_fraction, surface)
        bump = bumpiness(vertical)
        return StepLabels(event, collided, bump, bump > self.cfg.labels.bumpy_threshold)

    def _step_result(
        self, command: Command, labels: StepLabels, hit: str | None = None, contact: dict | None = None
    ) -> SimStep:
        state = self.car.state()
        sensors = self.cfg.sensors
        accel, gyro = imu_reading(state, sensors.imu, self.rng)
        lat, lon = self.gps.read(self.time, state.position[0], state.position[1], self.rng)
        obs = Observation(
            image=self.camera.render(state, self.world.light_direction, self.rng),
            timestamp=round(self.time, 9),
            x=float(state.position[0]),
            y=float(state.position[1]),
            yaw=float(state.yaw + self.rng.normal(0, sensors.heading_noise_std_rad)),
            speed=float(state.forward_speed + self.rng.normal(0, sensors.wheel_speed_noise_std)),
            accel=accel,
            gyro=gyro,
            pitch=float(state.pitch),
            lat=lat,
            lon=lon,
            goal_xy=self.goal,
            extras={
                "goal_latlon": self.gps.origin.to_latlon(*self.goal),
                "gps_xy": self.gps.origin.to_local(lat, lon),
                "bumpy": bool(labels.bumpy),
            },
        )
        pose = np.array(
            [state.position[0], state.position[1], state.yaw, state.position[2], state.pitch], np.float32
        )
        reason = self.end_reason(state, labels)
        return SimStep(obs, labels, pose, command, reason is not None, reason, hit, contact)

    def end_reason(self, state: CarState, labels: StepLabels, collision_ends: bool = True) -> str | None:
        """Why the episode ends after a step with this state and labels, or None; a car with a bumper
        switch drives on after a contact (`collision_ends=False`)."""
        if labels.collision and collision_ends:
            return "collision"
        rot = np.array(self.client.getMatrixFromQuaternion(state.quaternion)).reshape(3, 3)
        if rot[2, 2] < 0.3:
            return "flip"
        x, y = state.position[:2]
        if math.hypot(x - self.goal[0], y - self.goal[1]) < self.cfg.goal_radius_m:
            return "goal"
        if max(abs(x), abs(y)) > self.world_cfg.size_m / 2 - 1.0:
            return "out_of_map"
        if self.steps >= self.cfg.max_episode_steps:
            return "step_limit"
        return None
