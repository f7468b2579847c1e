"""ArduPilot SITL JSON-backend wire format: servo packets in, one line of sensor JSON out.

Facts from ArduPilot libraries/SITL/SIM_JSON.h, SIM_JSON.cpp and examples/JSON/readme.md:
- SITL sends little-endian `uint16 magic, uint16 frame_rate, uint32 frame_count, uint16 pwm[N]`,
  N = 16 with magic 18458, or N = 32 with magic 29569 (SERVO_32_ENABLE = 1). No padding.
- SITL turns every '\\n' of what it receives into NUL and parses the text between the last two,
  so a reply is "\\n" + JSON + "\\n". Its parser finds `"key":` with strstr and reads the value
  right after the colon, so the JSON must be compact (no space after ':').
- Required: timestamp (s, physics time), imu.gyro (rad/s, body FRD), imu.accel_body (m/s^2,
  body FRD specific force), velocity (m/s, NED), plus attitude [roll, pitch, yaw] (rad) or a
  quaternion; position (m, NED from SITL's home).
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass

import numpy as np

from offroad_types import Command

MAGIC_16 = 18458
MAGIC_32 = 29569
_HEADER = struct.Struct("<HHI")
_LAYOUTS = {MAGIC_16: struct.Struct("<HHI16H"), MAGIC_32: struct.Struct("<HHI32H")}


class ProtocolError(ValueError):
    """A datagram that is not a SITL servo packet (it is dropped, never answered)."""


@dataclass(frozen=True)
class ServoPacket:
    """One SITL output frame: the physics step it asks for and the servo PWM values (us)."""

    frame_rate: int  # Hz; the step to take is 1 / frame_rate
    frame_count: int
    pwm: tuple[int, ...]


def parse_servo_packet(data: bytes) -> ServoPacket:
    """Decode a 16- or 32-channel servo packet; ProtocolError on anything else."""
    if len(data) < _HEADER.size:
        raise ProtocolError(f"{len(data)}-byte datagram is shorter than a servo packet header")
    magic = _HEADER.unpack_from(data)[0]
    layout = _LAYOUTS.get(magic)
    if layout is None:
        raise ProtocolError(f"bad magic {magic} (expected {MAGIC_16} or {MAGIC_32})")
    if len(data) != layout.size:
        raise ProtocolError(f"magic {magic} needs {layout.size} bytes, got {len(data)}")
    _, frame_rate, frame_count, *pwm = layout.unpack(data)
    if frame_rate == 0:
        raise ProtocolError("frame_rate 0")
    return ServoPacket(frame_rate, frame_count, tuple(pwm))


def build_servo_packet(frame_rate: int, frame_count: int, pwm: list[int] | tuple[int, ...]) -> bytes:
    """Encode a servo packet as SITL sends it (16 or 32 channels by the length of pwm)."""
    magic = {16: MAGIC_16, 32: MAGIC_32}[len(pwm)]
    return _LAYOUTS[magic].pack(magic, frame_rate, frame_count, *pwm)


@dataclass(frozen=True)
class ChannelMap:
    """PWM range of one servo output (SERVOn_MIN/TRIM/MAX) and its direction."""

    min: int = 1000
    trim: int = 1500
    max: int = 2000
    reversed: bool = False

    def normalized(self, pwm: int) -> float:
        """PWM -> [-1, 1] about trim; 0 (a channel SITL is not driving) or out-of-band values read as trim."""
        if pwm < self.min - 200 or pwm > self.max + 200:
            return 0.0
        span = (self.max - self.trim) if pwm >= self.trim else (self.trim - self.min)
        value = max(-1.0, min(1.0, (pwm - self.trim) / span))
        return -value if self.reversed else value


# Rover ground steering above trim turns right (clockwise in NED); the sim's steer is positive left.
ROVER_STEERING = ChannelMap(reversed=True)
ROVER_THROTTLE = ChannelMap()


def drive_from_pwm(
    pwm: tuple[int, ...],
    steering: ChannelMap = ROVER_STEERING,
    throttle: ChannelMap = ROVER_THROTTLE,
    steer_index: int = 0,
    throttle_index: int = 2,
) -> Command:
    """The racecar command of a Rover's servo outputs: throttle below trim is a negative throttle, which
    the racecar's ESC turns into a brake while rolling forward and reverse once it stands."""
    return Command.clamped(steering.normalized(pwm[steer_index]), throttle.normalized(pwm[throttle_index]))


@dataclass(frozen=True)
class SensorFrame:
    """What SITL needs back for one frame, already in NED / FRD."""

    timestamp: float
    gyro: np.ndarray  # rad/s, body FRD
    accel_body: np.ndarray  # m/s^2, body FRD specific force
    position: np.ndarray  # m, NED from home
    attitude: tuple[float, float, float]  # roll, pitch, yaw (rad)
    velocity: np.ndarray  # m/s, NED


def _vec(v) -> list[float]:
    return [float(x) for x in v]


def build_reply(frame: SensorFrame) -> bytes:
    """The newline-framed compact JSON line SITL parses; ValueError on a non-finite value."""
    body = {
        "timestamp": float(frame.timestamp),
        "imu": {"gyro": _vec(frame.gyro), "accel_body": _vec(frame.accel_body)},
        "position": _vec(frame.position),
        "attitude": _vec(frame.attitude),
        "velocity": _vec(frame.velocity),
    }
    return ("\n" + json.dumps(body, separators=(",", ":"), allow_nan=False) + "\n").encode("ascii")
