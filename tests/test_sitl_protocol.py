"""SITL JSON wire format, PWM mapping, lockstep clock and NED/FRD conversions (no sockets)."""

from __future__ import annotations

import json
import math
import re
import struct

import numpy as np
import pytest

from sim.sitl_frames import attitude_ned, enu_to_ned, flu_to_frd
from sim.sitl_lockstep import Lockstep
from sim.sitl_protocol import (
    MAGIC_16,
    MAGIC_32,
    ProtocolError,
    SensorFrame,
    build_reply,
    build_servo_packet,
    drive_from_pwm,
    parse_servo_packet,
)

# The rows of ArduPilot's keytable (libraries/SITL/SIM_JSON.h) this bridge must satisfy:
# (section, key, number of values, required)
AP_KEYS = [
    ("", "timestamp", 1, True),
    ("imu", "gyro", 3, True),
    ("imu", "accel_body", 3, True),
    ("", "position", 3, False),
    ("", "attitude", 3, False),
    ("", "quaternion", 4, False),
    ("", "velocity", 3, True),
]


def ardupilot_parse(datagram: bytes) -> dict[str, list[float]]:
    """What SIM_JSON.cpp recv_fdm/parse_sensors reads from one datagram (the same string search)."""
    text = datagram.decode("ascii").replace("\n", "\0")
    last = text.rfind("\0")
    first = text.rfind("\0", 0, last) if last > 0 else -1
    assert last > 0 and first >= 0, "SITL needs the JSON between two newlines"
    json_text = text[first + 1 : last]
    out = {}
    for section, key, count, required in AP_KEYS:
        p = json_text.find(section)
        q = json_text.find(key, p + len(section) + 1) if p >= 0 else -1
        if q < 0:
            assert not required, f"ArduPilot would reject the frame: no {section}/{key}"
            continue
        value = json_text[q + len(key) + 2 :]  # SITL skips `key":` and reads right after the colon
        if count == 1:
            out[key] = [float(re.match(r"[-+0-9.eE]+", value).group())]
        else:
            assert value.startswith("["), f"{key}: SITL expects '[' right after the colon"
            out[key] = [float(x) for x in value[1 : value.index("]")].split(",")][:count]
            assert len(out[key]) == count
    assert "attitude" in out or "quaternion" in out, "ArduPilot needs attitude or quaternion"
    return out


def test_16_and_32_channel_packets_parse_as_sitl_sends_them():
    pwm16 = list(range(1000, 1016))
    data = struct.pack("<HHI16H", MAGIC_16, 1200, 77, *pwm16)
    packet = parse_servo_packet(data)
    assert (packet.frame_rate, packet.frame_count, packet.pwm) == (1200, 77, tuple(pwm16))
    assert len(data) == 40 and build_servo_packet(1200, 77, pwm16) == data
    pwm32 = list(range(1100, 1132))
    packet = parse_servo_packet(struct.pack("<HHI32H", MAGIC_32, 400, 2**32 - 1, *pwm32))
    assert (packet.frame_rate, packet.frame_count, packet.pwm) == (400, 2**32 - 1, tuple(pwm32))


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\x1aH\xb0\x04",  # a header fragment
        struct.pack("<HHI16H", 12345, 1200, 1, *[1500] * 16),  # bad magic
        struct.pack("<HHI32H", MAGIC_16, 1200, 1, *[1500] * 32),  # 16-channel magic, 32-channel length
        struct.pack("<HHI16H", MAGIC_16, 1200, 1, *[1500] * 16) + b"\0",  # trailing byte
        struct.pack("<HHI16H", MAGIC_16, 0, 1, *[1500] * 16),  # frame_rate 0: no time step
        b'{"not": "a servo packet"}',
    ],
)
def test_malformed_datagrams_are_protocol_errors(data):
    with pytest.raises(ProtocolError):
        parse_servo_packet(data)


def test_rover_pwm_maps_to_steer_left_positive_and_throttle_below_trim_to_a_negative_throttle():
    def cmd(steer_pwm: int, throttle_pwm: int):
        pwm = [1500] * 16
        pwm[0], pwm[2] = steer_pwm, throttle_pwm
        return drive_from_pwm(tuple(pwm))

    assert cmd(1500, 1500) == cmd(0, 0) == cmd(1500, 0)  # trim and undriven channels are neutral
    assert cmd(1500, 1500).steer == 0.0 and cmd(1500, 1500).throttle == 0.0
    assert cmd(2000, 2000).steer == -1.0 and cmd(2000, 2000).throttle == 1.0  # above trim: right turn, full
    assert (
        cmd(1000, 1000).steer == 1.0 and cmd(1000, 1000).throttle == -1.0
    )  # below trim: left; brake/reverse
    assert cmd(1750, 1750).steer == pytest.approx(-0.5) and cmd(1750, 1750).throttle == pytest.approx(0.5)
    assert cmd(1500, 1250).throttle == pytest.approx(-0.5)
    assert cmd(2100, 2150).steer == -1.0 and cmd(2100, 2150).throttle == 1.0  # clamped


def test_reply_is_one_compact_newline_framed_json_line_that_ardupilot_parses():
    frame = SensorFrame(
        1.25,
        np.array([0.1, -0.2, 0.3]),
        np.array([0.0, 0.0, -9.81]),
        np.array([3.0, -4.0, 0.5]),
        (0.01, -0.02, 1.5),
        np.array([1.0, 2.0, -0.1]),
    )
    reply = build_reply(frame)
    assert reply.startswith(b"\n") and reply.endswith(b"\n") and reply.count(b"\n") == 2
    assert b" " not in reply  # SITL reads the value right after ':' and sscanf's '[' right after it
    body = json.loads(reply)
    assert set(body) == {"timestamp", "imu", "position", "attitude", "velocity"}
    parsed = ardupilot_parse(reply)
    assert parsed["timestamp"] == [1.25]
    assert parsed["gyro"] == [0.1, -0.2, 0.3] and parsed["accel_body"] == [0.0, 0.0, -9.81]
    assert parsed["position"] == [3.0, -4.0, 0.5] and parsed["velocity"] == [1.0, 2.0, -0.1]
    assert parsed["attitude"] == [0.01, -0.02, 1.5]
    # a tiny value is written in exponent form, which SITL's atof reads too
    tiny = build_reply(SensorFrame(1e-7, np.zeros(3), np.zeros(3), np.zeros(3), (0.0, 0.0, 0.0), np.zeros(3)))
    assert ardupilot_parse(tiny)["timestamp"] == [1e-7]


def test_non_finite_state_is_never_sent():
    with pytest.raises(ValueError):
        build_reply(
            SensorFrame(0.1, np.array([math.nan, 0, 0]), np.zeros(3), np.zeros(3), (0, 0, 0), np.zeros(3))
        )


def test_frame_conversions_enu_flu_to_ned_frd():
    assert enu_to_ned([1.0, 2.0, 3.0]).tolist() == [2.0, 1.0, -3.0]  # east 1, north 2, up 3
    assert flu_to_frd([0.0, 0.0, 9.81]).tolist() == [0.0, 0.0, -9.81]  # gravity reaction at rest
    assert flu_to_frd([0.0, 0.0, 0.5]).tolist() == [0.0, 0.0, -0.5]  # CCW yaw rate -> negative FRD z


def _quat(roll: float, pitch_nose_down: float, yaw: float) -> np.ndarray:
    """PyBullet-style quaternion (x, y, z, w) from FLU/ENU extrinsic XYZ angles (as getQuaternionFromEuler)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch_nose_down / 2), math.sin(pitch_nose_down / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


@pytest.mark.parametrize(
    "enu_yaw, ned_yaw",
    [
        (math.pi / 2, 0.0),
        (0.0, math.pi / 2),
        (math.pi, -math.pi / 2),
        (-math.pi / 2, math.pi),
        (math.pi / 4, math.pi / 4),
    ],
)
def test_heading_north_is_ned_yaw_zero_and_east_is_plus_90(enu_yaw, ned_yaw):
    roll, pitch, yaw = attitude_ned(_quat(0.0, 0.0, enu_yaw))
    assert roll == pytest.approx(0.0, abs=1e-9) and pitch == pytest.approx(0.0, abs=1e-9)
    assert math.remainder(yaw - ned_yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_nose_up_is_positive_pitch_and_right_side_down_is_positive_roll():
    # PyBullet's pitch about the left (y) axis is positive nose-down; 0.2 rad nose-up, facing north
    _, pitch, yaw = attitude_ned(_quat(0.0, -0.2, math.pi / 2))
    assert pitch == pytest.approx(0.2) and yaw == pytest.approx(0.0, abs=1e-9)
    # positive roll about forward (x) lifts the left side: right side down, ArduPilot's positive roll
    roll, _, _ = attitude_ned(_quat(0.3, 0.0, 0.3))
    assert roll == pytest.approx(0.3)


def test_lockstep_steps_per_frame_duplicates_restarts_and_rate_changes():
    clock = Lockstep(1.0 / 1200)
    steps = [clock.advance(k, 1200) for k in range(5)]
    assert [s.kind for s in steps] == ["step"] * 5 and [s.n_steps for s in steps] == [1] * 5
    assert [s.timestamp for s in steps] == pytest.approx([k / 1200 for k in range(1, 6)])
    dup = clock.advance(4, 1200)
    assert (dup.kind, dup.n_steps, dup.timestamp) == ("duplicate", 0, steps[-1].timestamp)
    gap = clock.advance(8, 1200)  # frames 5..7 lost: still one frame of time, counted as missed
    assert (gap.n_steps, gap.missed) == (1, 3) and gap.timestamp == pytest.approx(6 / 1200)
    slow = [clock.advance(9 + k, 400) for k in range(3)]  # SIM_RATE_HZ changed to 400: 3 physics steps each
    assert slow[0].rate_changed and [s.n_steps for s in slow] == [3, 3, 3]
    assert slow[-1].timestamp == pytest.approx(6 / 1200 + 3 / 400)
    fast = [clock.advance(12 + k, 2400) for k in range(4)]  # faster than physics: a step every other frame
    assert set(s.n_steps for s in fast) <= {0, 1} and sum(s.n_steps for s in fast) == 2
    restart = clock.advance(0, 1200)
    assert (restart.kind, restart.n_steps, restart.timestamp) == ("restart", 1, pytest.approx(1 / 1200))
