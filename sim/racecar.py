"""bullet3's racecar driven by the project's command: steering servo plus a motor whose force
falls with speed, `F = m (Cm1 - Cm2 V) D` (the structure of the paper's vehicle model), and
surface effects (rolling resistance, water drag, lateral grip) applied from the surface map.
At neutral the motor brakes as an RC car's ESC does (drag brake): the wheels are held by a
velocity motor of bounded torque, so the car holds still on a slope and slows when coasting.
A negative throttle is the ESC's forward/brake/reverse mode: while the car rolls forward it
raises that torque (up to `brake_decel` more), once the car stands it drives backwards with
`reverse_fraction` of the forward force and top speed.
"""

from __future__ import annotations

import math
import re
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pybullet as p
import pybullet_data
from omegaconf import DictConfig, OmegaConf

from offroad_types import EVENT_CLASSES, Command
from sim.config import scratch_dir

WHEELS = (2, 3, 5, 7)
STEERING_HINGES = (4, 6)
WHEEL_RADIUS = 0.05
WHEELBASE, TRACK = 0.325, 0.2  # m, from the URDF's joint origins
WHEEL_OFFSETS = {"rl": (0.0, 0.1), "rr": (0.0, -0.1), "fl": (WHEELBASE, 0.1), "fr": (WHEELBASE, -0.1)}
# wheel contacts jitter at the physics rate; differencing velocity over ~50 ms filters that out
ACCEL_WINDOW = 12
# the stock URDF gives the chassis no collision shape; this box makes the body hit obstacles
_CHASSIS_COLLISION = (
    '<collision><origin rpy="0 0 0" xyz="0.16 0 0.045"/>'
    '<geometry><box size="0.44 0.2 0.08"/></geometry></collision>'
)


@lru_cache(maxsize=1)
def racecar_urdf() -> Path:
    """The stock racecar URDF with absolute mesh paths, a chassis collision box and light visuals."""
    source = Path(pybullet_data.getDataPath()) / "racecar" / "racecar.urdf"
    text = source.read_text()
    text = re.sub(r'filename="meshes/', f'filename="{source.parent}/meshes/', text)
    text = text.replace(
        '<material name="blue"/>\n    </visual>\n  </link>',
        f'<material name="blue"/>\n    </visual>\n    {_CHASSIS_COLLISION}\n  </link>',
        1,
    )
    # the lidar and steering-hinge meshes are thousands of triangles the cameras never need
    for link in ("laser", "left_steering_hinge", "right_steering_hinge"):
        text = re.sub(rf'(<link name="{link}">.*?)<visual>.*?</visual>', r"\1", text, count=1, flags=re.S)
    # wheels collide as spheres: one contact point on heightfield triangles, no edge catching
    text = text.replace('<cylinder length="0.045" radius="0.05"/>', '<sphere radius="0.05"/>')
    # the wheel meshes are ~2000 triangles each: draw plain cylinders where the collision shape was
    text = re.sub(
        r'<origin rpy="0 0 0" xyz="0 0 0"/>\s*<geometry>\s*<mesh filename="[^"]*_wheel\.obj"/>',
        '<origin rpy="0 0 0" xyz="0 0 -0.0225"/><geometry><cylinder length="0.045" radius="0.05"/>',
        text,
    )
    if _CHASSIS_COLLISION not in text:
        raise RuntimeError(f"unexpected racecar URDF layout in {source}")
    target = scratch_dir() / "racecar_collision.urdf"
    target.write_text(text)
    return target


@dataclass
class CarState:
    """Kinematic state of the car in ENU; accel is body-frame specific force (what an IMU reads)."""

    position: np.ndarray  # (3,) base position, m
    quaternion: np.ndarray  # (4,) x, y, z, w
    velocity: np.ndarray  # (3,) world frame, m/s
    gyro: np.ndarray  # (3,) body frame, rad/s
    accel: np.ndarray  # (3,) body frame specific force, m/s^2 (about [0, 0, +9.81] at rest, FLU)
    yaw: float
    pitch: float
    roll: float
    forward_speed: float


class Racecar:
    """The racecar in one PyBullet client: command in, physics forces out, state queries."""

    def __init__(self, client, car_cfg: DictConfig, surfaces_cfg: DictConfig, physics_dt: float):
        self.client, self.physics_dt = client, physics_dt
        self.cfg = SimpleNamespace(**OmegaConf.to_container(car_cfg))  # plain floats: read every physics step
        self.surface_params = [
            SimpleNamespace(**surfaces_cfg[name]) if name in surfaces_cfg else None for name in EVENT_CLASSES
        ]
        self.body = -1
        self.steer_angle = 0.0
        self._surface_of_wheel = [-1] * len(WHEELS)
        self._velocities: deque[np.ndarray] = deque(maxlen=ACCEL_WINDOW + 1)

    def spawn(self, x: float, y: float, yaw: float, ground_top: Callable[[float, float], float]) -> None:
        """Load the car at (x, y, yaw), tilted to the ground under its wheels and just above it."""
        c, s = math.cos(yaw), math.sin(yaw)
        wheel_xy = {
            name: (x + c * dx - s * dy, y + s * dx + c * dy) for name, (dx, dy) in WHEEL_OFFSETS.items()
        }
        h = {name: ground_top(*xy) for name, xy in wheel_xy.items()}
        pitch = math.atan2((h["fl"] + h["fr"] - h["rl"] - h["rr"]) / 2, WHEELBASE)  # nose up positive
        roll = math.atan2((h["fr"] + h["rr"] - h["fl"] - h["rl"]) / 2, TRACK)  # right side up positive
        orn = self.client.getQuaternionFromEuler([roll, -pitch, yaw])
        rear = (h["rl"] + h["rr"]) / 2
        tilted = {
            "rl": rear,
            "rr": rear,
            "fl": rear + WHEELBASE * math.sin(pitch),
            "fr": rear + WHEELBASE * math.sin(pitch),
        }
        lift = max(0.0, max(h[name] - tilted[name] for name in h))  # no wheel may start inside the ground
        z = rear + lift + 0.015
        self.body = self.client.loadURDF(str(racecar_urdf()), [x, y, z], orn)
        self.mass = sum(
            self.client.getDynamicsInfo(self.body, link)[0]
            for link in range(-1, self.client.getNumJoints(self.body))
        )
        for wheel in WHEELS:
            self.client.setJointMotorControl2(self.body, wheel, p.VELOCITY_CONTROL, targetVelocity=0, force=0)
            self.client.changeDynamics(self.body, wheel, lateralFriction=self.cfg.wheel_friction)
        self.steer_angle = 0.0
        self._sent_steer = None
        self._brake_torque = None  # the holding torque last sent, None while the motor drives
        self._surface_of_wheel = [-1] * len(WHEELS)
        self._velocities.clear()
        self.after_physics_step()

    def velocity_before(self, steps: int) -> np.ndarray:
        """World-frame velocity (3,) of `steps` physics steps ago (at most the kept window): how the car
        moved before a contact that the last step's solver already resolved."""
        return np.asarray(self._velocities[max(0, len(self._velocities) - 1 - steps)], dtype=np.float64)

    @property
    def position(self) -> tuple[float, float, float]:
        """Base position after the last physics step (cached: read once per step)."""
        return self._pos

    def apply(self, command: Command, surface_id: int) -> None:
        """Set steering, motor torque (or the brake) and the surface's resistance for the next physics step."""
        target = command.steer * self.cfg.max_steer_rad
        max_delta = self.cfg.steer_rate_rad_s * self.physics_dt
        self.steer_angle += min(max_delta, max(-max_delta, target - self.steer_angle))
        if self.steer_angle != self._sent_steer:
            self.client.setJointMotorControlArray(
                self.body,
                STEERING_HINGES,
                p.POSITION_CONTROL,
                targetPositions=[self.steer_angle] * 2,
                forces=[20.0] * 2,
            )
            self._sent_steer = self.steer_angle
        vx, vy, _ = self._velocities[-1]
        qx, qy, qz, qw = self._orn
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        forward = vx * math.cos(yaw) + vy * math.sin(yaw)
        throttle = command.throttle
        if abs(throttle) <= self.cfg.neutral_throttle:
            self._hold_wheels(self.cfg.drag_brake_decel)
        elif throttle < 0.0 and forward > self.cfg.reverse_below_speed:
            self._hold_wheels(self.cfg.drag_brake_decel - throttle * self.cfg.brake_decel)
        elif throttle > 0.0:
            self._drive(self.mass * max(0.0, self.cfg.cm1 - self.cfg.cm2 * max(forward, 0.0)) * throttle)
        else:  # standing or already backing: reverse with a fraction of the motor's force and top speed
            fraction = self.cfg.reverse_fraction
            self._drive(
                self.mass
                * fraction
                * max(0.0, self.cfg.cm1 - self.cfg.cm2 * max(-forward, 0.0) / fraction)
                * throttle
            )
        surface = self.surface_params[surface_id]
        speed = math.hypot(vx, vy)
        if speed > 1e-3:  # rolling resistance and drag, opposite to motion
            magnitude = self.mass * (
                surface.rolling * math.tanh(speed / 0.3) + surface.drag_quadratic * speed**2
            )
            self.client.applyExternalForce(
                self.body,
                -1,
                [-magnitude * vx / speed, -magnitude * vy / speed, 0.0],
                self._pos,
                p.WORLD_FRAME,
            )

    def _drive(self, force: float) -> None:
        """Motor torque for a signed force along the car's heading (positive forward)."""
        if self._brake_torque is not None:  # release the holding motor, or it would fight the drive torque
            self.client.setJointMotorControlArray(
                self.body,
                WHEELS,
                p.VELOCITY_CONTROL,
                targetVelocities=[0.0] * len(WHEELS),
                forces=[0.0] * len(WHEELS),
            )
            self._brake_torque = None
        torque = force * WHEEL_RADIUS / len(WHEELS)
        # positive joint torque drives the car forward (checked in tests)
        self.client.setJointMotorControlArray(
            self.body, WHEELS, p.TORQUE_CONTROL, forces=[torque] * len(WHEELS)
        )

    def _hold_wheels(self, decel: float) -> None:
        """Brake: every wheel is driven toward zero spin with at most the torque that gives `decel` m/s^2.

        Sent only when the torque changes: the motor keeps its setting between physics steps.
        """
        torque = self.mass * decel * WHEEL_RADIUS / len(WHEELS)
        if torque != self._brake_torque:
            self.client.setJointMotorControlArray(
                self.body,
                WHEELS,
                p.VELOCITY_CONTROL,
                targetVelocities=[0.0] * len(WHEELS),
                forces=[torque] * len(WHEELS),
            )
            self._brake_torque = torque

    def update_grip(self, surface_under: Callable[[float, float], int]) -> None:
        """Scale each wheel's sideways friction by the grip of the surface under it."""
        for i, wheel in enumerate(WHEELS):
            wx, wy, _ = self.client.getLinkState(self.body, wheel)[0]
            sid = surface_under(wx, wy)
            if sid != self._surface_of_wheel[i]:
                # the wheel frame's z is the axle: scale friction along it (sideways) only
                grip = self.surface_params[sid].lateral_grip
                self.client.changeDynamics(self.body, wheel, anisotropicFriction=[1.0, 1.0, grip])
                self._surface_of_wheel[i] = sid

    def after_physics_step(self) -> None:
        """Read pose and velocity once; acceleration is differenced over a window (a low-pass, as an IMU's)."""
        self._pos, self._orn = self.client.getBasePositionAndOrientation(self.body)
        self._velocities.append(self.client.getBaseVelocity(self.body)[0])

    @property
    def accel_world(self) -> np.ndarray:
        """World-frame acceleration over the last ACCEL_WINDOW physics steps (m/s^2)."""
        if len(self._velocities) < 2:
            return np.zeros(3)
        first, last = np.array(self._velocities[0]), np.array(self._velocities[-1])
        return (last - first) / ((len(self._velocities) - 1) * self.physics_dt)

    @property
    def vertical_accel(self) -> float:
        """World-vertical component of accel_world, without building arrays (per physics step)."""
        if len(self._velocities) < 2:
            return 0.0
        return (self._velocities[-1][2] - self._velocities[0][2]) / (
            (len(self._velocities) - 1) * self.physics_dt
        )

    def state(self) -> CarState:
        """Pose, velocities and IMU-like readings right now."""
        pos, orn = self.client.getBasePositionAndOrientation(self.body)
        lin, ang = self.client.getBaseVelocity(self.body)
        rot = np.array(self.client.getMatrixFromQuaternion(orn)).reshape(3, 3)  # body -> world
        roll, pitch, yaw = self.client.getEulerFromQuaternion(orn)
        specific_force = rot.T @ (self.accel_world + np.array([0.0, 0.0, 9.81]))
        lin = np.array(lin)
        return CarState(
            np.array(pos),
            np.array(orn),
            lin,
            rot.T @ np.array(ang),
            specific_force,
            yaw,
            -pitch,
            roll,
            float(lin @ rot[:, 0]),
        )
