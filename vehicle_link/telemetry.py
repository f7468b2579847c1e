"""Vehicle telemetry state from MAVLink messages, and the NED/FRD -> ENU/FLU conversions for observations."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from offroad_types import GeoOrigin, wrap_angle
from vehicle_link.pwm import OVERRIDE_CHANNELS, UINT16_MAX

G0 = 9.80665  # m/s^2 per g; ArduPilot reports IMU accelerations in mG
MAV_MODE_FLAG_SAFETY_ARMED = 128

# Messages the observation needs, with the rate (Hz) requested by default via MAV_CMD_SET_MESSAGE_INTERVAL.
# HEARTBEAT is in ArduPilot's streamable map (GCS_Common.cpp): 4 Hz keeps a 1 s loss timeout meaningful.
DEFAULT_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 4.0,
    "GLOBAL_POSITION_INT": 10.0,
    "ATTITUDE": 20.0,
    "SCALED_IMU": 20.0,
    "VFR_HUD": 5.0,
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 2.0,
}


IMU_WINDOW_MAX = (
    1024  # body-z samples kept between observations (50 s at 20 Hz): bounded if nobody reads them
)
POSE_MESSAGES = (
    "GLOBAL_POSITION_INT",
    "ATTITUDE",
    "SCALED_IMU",
    "RAW_IMU",
    "VFR_HUD",
)  # what an observation's pose/speed/IMU come from
PWM_RANGE = (800.0, 2200.0)  # microseconds: anything an RC input reads


def bumper_settings(channel: int | str | None, pwm: float | str) -> tuple[int | None, float]:
    """(channel, threshold) of a bumper switch from the config; ValueError naming the key when either is not usable."""
    if channel is not None:
        text = str(channel).strip()
        if isinstance(channel, bool) or not text.isdigit() or not 1 <= int(text) <= OVERRIDE_CHANNELS:
            raise ValueError(
                f"bumper_channel={channel!r}: must be an RC input channel 1-{OVERRIDE_CHANNELS} "
                "(or null: no bumper switch)"
            )
        channel = int(text)
    try:
        threshold = float(pwm)
    except (TypeError, ValueError):
        threshold = math.nan
    if isinstance(pwm, bool) or not PWM_RANGE[0] <= threshold <= PWM_RANGE[1]:
        raise ValueError(
            f"bumper_pwm={pwm!r}: must be a PWM in microseconds, {PWM_RANGE[0]:g}-{PWM_RANGE[1]:g} "
            "(the switch reads closed above it)"
        )
    return channel, threshold


def vertical_window_stats(samples: ArrayLike) -> tuple[float, int]:
    """(RMS of the samples' deviation from their mean, count); NaN below 2 samples. The recorder's imu_vertical_rms."""
    z = np.asarray(samples, dtype=np.float64)
    if len(z) < 2:
        return float("nan"), len(z)
    return float(np.sqrt(np.mean(np.square(z - z.mean())))), len(z)


def frd_to_flu(v: np.ndarray | Sequence[float]) -> np.ndarray:
    """Body forward-right-down (ArduPilot) vector to forward-left-up (the project's body frame)."""
    return np.array([v[0], -v[1], -v[2]], dtype=np.float64)


def yaw_ned_to_enu(yaw_ned: float) -> float:
    """Heading clockwise from north (NED) to counter-clockwise from east (ENU), wrapped."""
    return wrap_angle(math.pi / 2.0 - yaw_ned)


@dataclass
class Telemetry:
    """Latest value of everything the link reads from the vehicle; times are monotonic seconds."""

    lat: float | None = None
    lon: float | None = None
    alt: float | None = None
    vel_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    roll: float = 0.0
    pitch: float = 0.0
    yaw_ned: float | None = None
    heading_ned: float | None = None
    accel_frd: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -G0]))
    gyro_frd: np.ndarray = field(default_factory=lambda: np.zeros(3))
    groundspeed: float = 0.0
    fix_type: int = 0
    satellites: int = 0
    battery_v: float | None = None
    armed: bool = False
    custom_mode: int | None = None
    times: dict[str, float] = field(default_factory=dict)
    # the latest STATUSTEXT lines as (monotonic time, severity, text)
    statustext: deque[tuple[float, int, str]] = field(default_factory=lambda: deque(maxlen=32))
    imu_z_window: deque[float] = field(
        default_factory=lambda: deque(maxlen=IMU_WINDOW_MAX)
    )  # body-z FLU since take_imu_window()
    bumper_channel: int | None = None  # RC input channel wired to a bumper switch (None: no switch)
    bumper_pwm: float = 1700.0  # the switch reads closed above this PWM
    bumper_window: bool | None = (
        None  # closed at any RC_CHANNELS since take_bumper() (None: no reading since)
    )

    def update(self, msg: Any, now: float) -> None:
        """Fold one message from the vehicle into the state."""
        kind = msg.get_type()
        self.times[kind] = now
        handler = getattr(self, f"_on_{kind.lower()}", None)
        if handler is not None:
            handler(msg, now)

    def has_fix(self) -> bool:
        """True once a position with non-zero lat/lon has arrived."""
        return self.lat is not None and self.lon is not None and not (self.lat == 0.0 and self.lon == 0.0)

    def texts_since(self, t0: float) -> list[str]:
        """STATUSTEXT lines received at or after monotonic time t0."""
        return [text for t, _sev, text in self.statustext if t >= t0]

    def take_imu_window(self) -> tuple[float, int]:
        """Stats of the body-z specific force received since the last call (vertical_window_stats), and start
        a new window."""
        stats = vertical_window_stats(self.imu_z_window)
        self.imu_z_window.clear()
        return stats

    def take_bumper(self) -> bool | None:
        """Whether the switch read closed in any RC_CHANNELS since the last call (None: no reading), and
        start a new window."""
        closed, self.bumper_window = self.bumper_window, None
        return closed

    def telemetry_time(self) -> float | None:
        """Monotonic time of the newest message an observation's pose, speed or IMU comes from (None before any)."""
        times = [self.times[kind] for kind in POSE_MESSAGES if kind in self.times]
        return max(times) if times else None

    def enu_state(self, origin: GeoOrigin) -> dict:
        """Local ENU pose, forward speed and FLU IMU vectors (the Observation's physical fields)."""
        lat, lon = self.lat, self.lon
        x, y = (
            origin.to_local(lat, lon)
            if lat is not None and lon is not None and self.has_fix()
            else (0.0, 0.0)
        )
        yaw_source = self.yaw_ned if self.yaw_ned is not None else (self.heading_ned or 0.0)
        yaw = yaw_ned_to_enu(yaw_source)
        v_east, v_north = self.vel_ned[1], self.vel_ned[0]
        speed = v_east * math.cos(yaw) + v_north * math.sin(yaw)
        return {
            "x": x,
            "y": y,
            "yaw": yaw,
            "speed": float(speed),
            "pitch": float(self.pitch),
            "accel": frd_to_flu(self.accel_frd),
            "gyro": frd_to_flu(self.gyro_frd),
        }

    def _on_heartbeat(self, msg: Any, now: float) -> None:
        self.armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
        self.custom_mode = int(msg.custom_mode)

    def _on_global_position_int(self, msg: Any, now: float) -> None:
        self.lat, self.lon, self.alt = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
        self.vel_ned = np.array([msg.vx, msg.vy, msg.vz], dtype=np.float64) * 0.01
        if msg.hdg != 65535:
            self.heading_ned = math.radians(msg.hdg * 0.01)

    def _on_attitude(self, msg: Any, now: float) -> None:
        self.roll, self.pitch, self.yaw_ned = float(msg.roll), float(msg.pitch), float(msg.yaw)
        self.gyro_frd = np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed], dtype=np.float64)

    def _on_scaled_imu(self, msg: Any, now: float) -> None:
        self.accel_frd = np.array([msg.xacc, msg.yacc, msg.zacc], dtype=np.float64) * (G0 / 1000.0)
        self.imu_z_window.append(-float(self.accel_frd[2]))  # FRD down -> FLU up
        self.gyro_frd = np.array([msg.xgyro, msg.ygyro, msg.zgyro], dtype=np.float64) * 1e-3

    _on_raw_imu = _on_scaled_imu  # ArduPilot fills RAW_IMU in the same mG and mrad/s units

    def _on_vfr_hud(self, msg: Any, now: float) -> None:
        self.groundspeed = float(msg.groundspeed)

    def _on_gps_raw_int(self, msg: Any, now: float) -> None:
        self.fix_type, self.satellites = int(msg.fix_type), int(msg.satellites_visible)

    def _on_sys_status(self, msg: Any, now: float) -> None:
        self.battery_v = msg.voltage_battery * 1e-3 if msg.voltage_battery != 65535 else None

    def _on_rc_channels(self, msg: Any, now: float) -> None:
        # ArduPilot (GCS_MAVLINK::send_rc_channels): chancount = the receiver's valid channels, chanN_raw = each
        # channel's radio_in (an RC override replaces it); a channel beyond chancount, 0 or UINT16_MAX has no reading
        channel = self.bumper_channel
        if channel is None or channel > int(msg.chancount):
            return
        pwm = int(getattr(msg, f"chan{channel}_raw"))
        if 0 < pwm < UINT16_MAX:
            self.bumper_window = bool(self.bumper_window) or pwm > self.bumper_pwm

    def _on_statustext(self, msg: Any, now: float) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("utf-8", "replace")
        self.statustext.append((now, int(msg.severity), text.rstrip("\x00")))
