"""The JSON bridge against a fake SITL: real UDP on loopback, lockstep, restarts, bad packets, frames."""

from __future__ import annotations

import json
import logging
import math
import socket
import struct

import numpy as np
import pytest

from sim.ardupilot_json import JsonBridge
from sim.config import load_group_config
from sim.layout import Layout, Road
from sim.simulator import OffroadSim
from sim.sitl_protocol import MAGIC_16, build_servo_packet
from tests.test_sitl_protocol import ardupilot_parse

pytestmark = pytest.mark.timeout(120)

NORTH, EAST = math.pi / 2, 0.0  # ENU yaw of a car facing north / east


class FakeSitl:
    """Sends servo packets as ArduPilot SITL does and reads the one reply each must get."""

    def __init__(self, port: int):
        self.address = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.frame_count = 0

    def frame(
        self, steer: int = 1500, throttle: int = 1500, rate: int = 1200, count: int | None = None
    ) -> dict:
        """Send one frame (the next count unless given) and return the parsed reply."""
        pwm = [1500] * 16
        pwm[0], pwm[2] = steer, throttle
        if count is not None:
            self.frame_count = count
        self.sock.sendto(build_servo_packet(rate, self.frame_count, pwm), self.address)
        self.frame_count += 1
        data = self.sock.recv(4096)
        ardupilot_parse(data)  # SITL's own parser accepts it
        return json.loads(data)

    def run(self, n: int, **kw) -> dict:
        """Send n frames; return the last reply."""
        for _ in range(n):
            reply = self.frame(**kw)
        return reply

    def silent_for(self, seconds: float) -> bool:
        """True when nothing arrives within `seconds`."""
        self.sock.settimeout(seconds)
        try:
            self.sock.recv(4096)
            return False
        except TimeoutError:
            return True
        finally:
            self.sock.settimeout(5.0)

    def close(self) -> None:
        self.sock.close()


def flat_world() -> Layout:
    road = Road(np.array([[-30.0, 0.0], [30.0, 0.0]]), 8.0)
    return Layout(80.0, (0.0, 0.0, 0.0), (35.0, 0.0), [road], [])


@pytest.fixture
def bridge_at(empty_world_cfg):
    """Start a bridge whose car sits on a flat world at a given ENU yaw; yields (bridge, fake SITL)."""
    made = []

    def make(yaw: float, camera_port: int | None = None, camera_hz: float = 10.0):
        sim = OffroadSim(
            empty_world_cfg, load_group_config("sim", "default", {"physics_hz": 1200, "control_dt": 1 / 1200})
        )
        sim.add_world(3, flat_world())
        bridge = JsonBridge(
            sim, world_seed=3, start=(0.0, 0.0, yaw), port=0, camera_port=camera_port, camera_hz=camera_hz
        ).start()
        sitl = FakeSitl(bridge.port)
        made.append((bridge, sitl))
        return bridge, sitl

    yield make
    for bridge, sitl in made:
        sitl.close()
        bridge.close()


def test_one_reply_per_packet_with_timestamps_advancing_by_one_frame(bridge_at):
    bridge, sitl = bridge_at(NORTH)
    stamps = [sitl.frame()["timestamp"] for _ in range(60)]
    assert stamps == pytest.approx([k / 1200 for k in range(1, 61)], abs=1e-12)
    assert sitl.silent_for(0.2)  # no extra replies queued behind them
    assert bridge.stats.frames == 60 and bridge.stats.dropped == 0


def test_at_rest_accel_body_is_minus_g_in_frd_and_nothing_moves(bridge_at):
    _, sitl = bridge_at(NORTH)
    reply = sitl.run(240)
    assert reply["imu"]["accel_body"] == pytest.approx([0.0, 0.0, -9.81], abs=0.3)
    assert reply["imu"]["gyro"] == pytest.approx([0.0, 0.0, 0.0], abs=0.02)
    assert reply["velocity"] == pytest.approx([0.0, 0.0, 0.0], abs=0.05)
    roll, pitch, yaw = reply["attitude"]
    assert abs(roll) < 0.03 and abs(pitch) < 0.03 and yaw == pytest.approx(0.0, abs=0.03)  # facing north
    assert reply["position"][:2] == pytest.approx([0.0, 0.0], abs=0.05)


@pytest.mark.parametrize("yaw, axis, ned_yaw", [(NORTH, 0, 0.0), (EAST, 1, math.pi / 2)])
def test_driving_north_is_plus_n_and_driving_east_is_plus_e(bridge_at, yaw, axis, ned_yaw):
    _, sitl = bridge_at(yaw)
    reply = sitl.run(1800, throttle=1900)  # 1.5 s at 80 % throttle
    velocity, position = reply["velocity"], reply["position"]
    assert velocity[axis] > 1.0 and abs(velocity[1 - axis]) < 0.2 * velocity[axis]
    assert position[axis] > 0.5 and abs(position[1 - axis]) < 0.2 * position[axis]
    assert math.remainder(reply["attitude"][2] - ned_yaw, 2 * math.pi) == pytest.approx(0.0, abs=0.1)


def test_steering_right_turns_clockwise_positive_frd_yaw_rate(bridge_at):
    _, sitl = bridge_at(NORTH)
    sitl.run(600, throttle=1800)
    start_yaw = sitl.frame(throttle=1800)["attitude"][2]
    reply = sitl.run(900, steer=1900, throttle=1800)  # above trim: Rover steers right
    assert reply["imu"]["gyro"][2] > 0.2  # clockwise seen from above = positive about FRD down
    assert math.remainder(reply["attitude"][2] - start_yaw, 2 * math.pi) > 0.2  # heading increased
    assert reply["velocity"][1] > 0.0  # drifting east of north


def test_frame_count_going_back_resets_the_sim(bridge_at):
    bridge, sitl = bridge_at(NORTH)
    first = sitl.frame(throttle=2000)
    moved = sitl.run(1200, throttle=2000)
    assert moved["position"][0] > first["position"][0] + 0.5
    again = sitl.frame(count=0)  # SITL restarted
    assert again["timestamp"] == pytest.approx(1 / 1200)
    assert again["position"] == pytest.approx(first["position"], abs=0.01)
    assert bridge.stats.restarts == 1


def test_a_resent_frame_is_answered_again_without_stepping(bridge_at):
    bridge, sitl = bridge_at(NORTH)
    sitl.run(100, throttle=2000)
    last = sitl.frame(throttle=2000)
    resent = sitl.frame(throttle=2000, count=sitl.frame_count - 1)
    assert resent == last and bridge.stats.duplicates == 1
    assert sitl.frame(throttle=2000)["timestamp"] == pytest.approx(last["timestamp"] + 1 / 1200)


def test_malformed_packets_are_logged_and_dropped_and_the_next_good_one_is_answered(bridge_at, caplog):
    bridge, sitl = bridge_at(NORTH)
    before = sitl.run(10)["timestamp"]
    caplog.set_level(logging.WARNING, logger="sim.ardupilot_json")
    for junk in (
        b"\x00\x01",
        struct.pack("<HHI16H", 4242, 1200, 10, *[1500] * 16),
        struct.pack("<HHI16H", MAGIC_16, 1200, 10, *[1500] * 16)[:-2],
        b"hello SITL",
    ):
        sitl.sock.sendto(junk, sitl.address)
    assert sitl.silent_for(0.3)
    assert bridge.stats.dropped == 4
    assert sum("dropped a datagram" in r.getMessage() for r in caplog.records) == 4
    assert any("bad magic 4242" in r.getMessage() for r in caplog.records)
    assert sitl.frame()["timestamp"] == pytest.approx(before + 1 / 1200)


def test_32_channel_packets_and_frame_rate_changes(bridge_at):
    _, sitl = bridge_at(NORTH)
    t0 = sitl.run(12)["timestamp"]
    pwm = [1500] * 32
    sitl.sock.sendto(build_servo_packet(400, sitl.frame_count, pwm), sitl.address)
    reply = json.loads(sitl.sock.recv(4096))
    assert reply["timestamp"] == pytest.approx(t0 + 1 / 400)


def test_throttle_below_trim_brakes_harder_than_trim(bridge_at):
    def speed_lost(brake_pwm: int) -> float:
        _, sitl = bridge_at(NORTH)
        fast = sitl.run(1800, throttle=1900)["velocity"][0]
        return fast - sitl.run(240, throttle=brake_pwm)["velocity"][0]  # 0.2 s

    at_trim, below = speed_lost(1500), speed_lost(1000)
    assert at_trim > 0.3, "the drag brake slows the car at trim"
    assert below > at_trim + 0.3, f"full brake lost {below:.2f} m/s against {at_trim:.2f} at trim"
