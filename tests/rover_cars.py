"""What the test peer's servo outputs drive: the PyBullet racecar in-process, or the SITL JSON bridge over UDP.

Both take the Rover's servo 1 / servo 3 PWM, as SITL's JSON backend hands them to a physics
simulator, and report the car's true state in ENU / body FLU.
"""

from __future__ import annotations

import json
import math
import socket
import time
from dataclasses import dataclass

import numpy as np

from sim.sitl_frames import enu_to_ned, flu_to_frd
from sim.sitl_protocol import build_servo_packet, drive_from_pwm


@dataclass
class CarTruth:
    """True car state in ENU / body FLU, as both backends report it."""

    position: np.ndarray
    velocity: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    yaw: float
    pitch: float = 0.0
    roll: float = 0.0


@dataclass(frozen=True)
class TickTruth:
    """What the sim knows about one tick: when it ended (monotonic s), obstacle contact, per-physics-step vertical
    accel, x/y."""

    time: float
    contact: bool
    vertical_accel: tuple[float, ...]
    position: tuple[float, float]


def servo_frame(servo1: int, servo3: int) -> tuple[int, ...]:
    """16 servo outputs as SITL sends them: steering on 1, throttle on 3, the rest idle at 1500."""
    pwm = [1500] * 16
    pwm[0], pwm[2] = int(servo1), int(servo3)
    return tuple(pwm)


class SimCar:
    """The project's PyBullet racecar (sim.make_sim), stepped tick_steps physics steps per tick."""

    def __init__(
        self,
        world: str = "default",
        world_seed: int = 0,
        episode_seed: int = 0,
        start: tuple[float, float, float] | None = (0.0, 0.0, 0.0),
        tick_steps: int = 4,
        log_truth: bool = False,
    ) -> None:
        from sim import make_sim

        self.sim = make_sim(world=world)
        self.sim.reset(world_seed=world_seed, episode_seed=episode_seed, start=start)
        self.tick_steps = tick_steps
        self.tick_s = tick_steps * self.sim.physics_dt
        self.truth_log: list[TickTruth] | None = [] if log_truth else None

    def drive(self, servo1: int, servo3: int) -> None:
        """One tick under these servo outputs (mapped as the JSON bridge maps them); logs its truth when asked."""
        command = drive_from_pwm(servo_frame(servo1, servo3))
        if self.truth_log is None:
            self.sim.step_physics(command, self.tick_steps)
            return
        car, obstacles = self.sim.car, self.sim.world.bodies.obstacle_event
        vertical, contact = [], False
        for _ in range(self.tick_steps):  # what sim.OffroadSim.step labels from, per physics step
            self.sim.step_physics(command, 1)
            vertical.append(car.vertical_accel)
            contact |= any(pt[2] in obstacles for pt in self.sim.client.getContactPoints(bodyA=car.body))
        self.truth_log.append(TickTruth(time.monotonic(), contact, tuple(vertical), tuple(car.position[:2])))

    def truth(self) -> CarTruth:
        """Current true state."""
        s = self.sim.car_state()
        return CarTruth(
            s.position.copy(),
            s.velocity.copy(),
            s.gyro.copy(),
            s.accel.copy(),
            float(s.yaw),
            float(s.pitch),
            float(s.roll),
        )

    def close(self) -> None:
        """Release the PyBullet client."""
        self.sim.close()


class JsonCar:
    """The car of a running `python -m sim.ardupilot_json`, driven frame by frame as SITL drives it (lockstep)."""

    def __init__(self, port: int, host: str = "127.0.0.1", frame_rate: int = 50) -> None:
        self.address, self.frame_rate = (host, port), int(frame_rate)
        self.tick_s = 1.0 / self.frame_rate
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.frame_count = 0
        self._truth: CarTruth | None = None
        self.drive(1500, 1500)

    def drive(self, servo1: int, servo3: int) -> None:
        """Send one servo frame and wait for its reply; re-send the same frame when none comes (as SITL does)."""
        packet = build_servo_packet(self.frame_rate, self.frame_count, servo_frame(servo1, servo3))
        for _ in range(30):
            self.sock.sendto(packet, self.address)
            try:
                reply = json.loads(self.sock.recv(4096))
                break
            except TimeoutError:
                continue
        else:
            raise TimeoutError(
                f"the JSON bridge on udp {self.address[1]} did not answer frame {self.frame_count}"
            )
        self.frame_count += 1
        self._truth = self._from_reply(reply)

    @staticmethod
    def _from_reply(reply: dict) -> CarTruth:
        roll, pitch, yaw_ned = reply["attitude"]
        return CarTruth(
            enu_to_ned(reply["position"]),
            enu_to_ned(reply["velocity"]),  # NED <-> ENU is its own inverse
            flu_to_frd(reply["imu"]["gyro"]),
            flu_to_frd(reply["imu"]["accel_body"]),
            math.remainder(math.pi / 2 - yaw_ned, 2 * math.pi),
            float(pitch),
            float(roll),
        )

    def truth(self) -> CarTruth:
        """State from the last reply."""
        return self._truth

    def close(self) -> None:
        """Close the socket (the bridge keeps running)."""
        self.sock.close()
