"""A MAVLink peer for the tests that behaves as ArduPilot Rover documents, with a car that really moves.

What it reproduces (ArduPilot sources named in docs/vehicle.md): HEARTBEAT as MAV_TYPE_GROUND_ROVER /
MAV_AUTOPILOT_ARDUPILOTMEGA with the Rover mode number in custom_mode and the armed flag;
COMMAND_ACK for MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE and MAV_CMD_SET_MESSAGE_INTERVAL;
arming refused (FAILED + "PreArm: ..." STATUSTEXT) until its checks pass; RC_CHANNELS_OVERRIDE accepted
only from the GCS system id (SYSID_MYGCS, MAV_GCS_SYSID from 4.7) and ignored after RC_OVERRIDE_TIME; telemetry
only at requested intervals;
MAVLink 2 signing with unsigned packets rejected except RADIO_STATUS; RC_CHANNELS as GCS_MAVLINK::send_rc_channels
sends it (chancount = the receiver's channels, each channel's input with an RC override in its place; the receiver's
inputs over time given by `rc_inputs`); parameters answered to
PARAM_REQUEST_READ (SITL's Rover with rover.parm by default, under the names of the firmware it plays: 4.5/4.6 or
4.7, tests/rover_rc.py), optionally only `param_delay_s` after boot as a booting SITL; AUTOPILOT_VERSION for
MAV_CMD_REQUEST_MESSAGE (COMMAND_ACK first, then the message, as GCS_MAVLINK::handle_command_request_message).
MANUAL mode reads
RC1/RC3 through RCn_MIN/TRIM/MAX/DZ as ArduPilot does and drives servo 1/3, which move the project's
PyBullet racecar in-process (SimCar) or through the SITL JSON bridge (JsonCar), as SITL's JSON
backend does. Over TCP (`tcpin:`) it boots only once a client connects, as SITL does on 5760.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field

import numpy as np
from rover_cars import CarTruth, SimCar
from rover_rc import THROTTLE_HIGH, ManualMode, control_in, gcs_sysid_name, rover_params

from offroad_types import GeoOrigin
from vehicle_link.connection import mavutil
from vehicle_link.pwm import UINT16_MAX
from vehicle_link.rover import ROVER_MODE_NAMES, ROVER_MODES
from vehicle_link.signing import allow_unsigned

mav = mavutil.mavlink
G0 = 9.80665
DEFAULT_INTERVALS = {mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0}  # everything else streams only when requested
FIRMWARE_46 = (4, 6, 2, 255)  # (major, minor, patch, FIRMWARE_VERSION_TYPE): Rover 4.6.2 official
FIRMWARE_47 = (4, 7, 0, 0)  # Rover 4.7.0-dev, today's ArduPilot master


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A currently free loopback port (UDP by default, socket.SOCK_STREAM for TCP)."""
    with socket.socket(socket.AF_INET, kind) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@dataclass
class PeerLog:
    """What the peer saw, for assertions."""

    overrides: list = field(default_factory=list)  # (monotonic t, sysid, chan1, chan3)
    ignored_overrides: int = 0
    rejected_signature: int = 0
    commands: list = field(default_factory=list)  # (command id, param1, param2, result)
    arm_requests: list = field(
        default_factory=list
    )  # monotonic t of every MAV_CMD_COMPONENT_ARM_DISARM(1) received
    rc_channels: list = field(
        default_factory=list
    )  # (monotonic t, the 18 chanN_raw values) of every RC_CHANNELS sent
    gcs_heartbeats: int = 0


class RoverPeer:
    """Runs in a thread: MAVLink in, physics, telemetry out at the requested intervals."""

    def __init__(
        self,
        url: str,
        car=None,
        sysid: int = 1,
        sysid_my_gcs: int = 255,
        rc_override_time_s: float = 3.0,
        prearm_s: float = 0.5,
        prearm_text: str = "PreArm: AHRS: waiting for home",
        never_arm: bool = False,
        signing_key: bytes | None = None,
        home: GeoOrigin = GeoOrigin(),
        params: dict[str, float] | None = None,
        answer_params: bool = True,
        rc_inputs: Callable[[float], dict[int, int]] | None = None,
        rc_channels: int = 16,
        firmware: tuple[int, int, int, int] = FIRMWARE_46,
        answer_version: bool = True,
        param_delay_s: float = 0.0,
    ) -> None:
        """`rc_inputs(t)`: the receiver's PWM per channel at t s after boot (channels it leaves out read their trim,
        1500); `rc_channels`: how many channels the receiver gives (RC_CHANNELS.chancount); `firmware`: the version it
        reports and whose parameter names it has (4.7 renames SYSID_MYGCS); `answer_version=False`: a vehicle that sends
        nothing for MAV_CMD_REQUEST_MESSAGE; `param_delay_s`: it answers parameter reads only this long after boot."""
        self.conn = mavutil.mavlink_connection(
            url, source_system=sysid, source_component=1, dialect="ardupilotmega"
        )
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=allow_unsigned)
        self.car = car if car is not None else SimCar()
        self.sysid = sysid
        names = rover_params(firmware)
        self.gcs_sysid_name = gcs_sysid_name(names)
        self.params = {
            **names,
            self.gcs_sysid_name: sysid_my_gcs,
            "RC_OVERRIDE_TIME": rc_override_time_s,
            **(params or {}),
        }
        self.firmware, self.answer_version, self.param_delay_s = (
            tuple(firmware),
            bool(answer_version),
            float(param_delay_s),
        )
        self.answer_params = answer_params
        self.rc_inputs, self.rc_channels = rc_inputs, int(rc_channels)
        self.manual = ManualMode(self.params)
        self.servo = (1500, 1500)  # servo 1, servo 3 PWM last output
        self.prearm_s, self.prearm_text, self.never_arm = prearm_s, prearm_text, never_arm
        self.home = home
        self.tick_s = self.car.tick_s
        self.mode = ROVER_MODES["MANUAL"]
        self.armed = False
        self.muted = False
        self.log = PeerLog()
        self.intervals: dict[int, float] = dict(DEFAULT_INTERVALS)  # message id -> interval s
        self._due: dict[int, float] = {}
        self._override: dict[int, tuple[int, float]] = {}  # channel -> (pwm, time)
        self._boot: float | None = None  # set when the vehicle boots (at once, or when a TCP client connects)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="rover-peer", daemon=True)

    # ---------------------------------------------------------------- control
    def start(self) -> RoverPeer:
        """Start the peer thread."""
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the thread, close the socket and the car."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.conn.close()
        self.car.close()

    def __enter__(self) -> RoverPeer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def truth(self) -> CarTruth:
        """True car state (thread-safe copy)."""
        with self._lock:
            return self.car.truth()

    def rc_input(self, channel: int, now: float | None = None) -> int | None:
        """Override PWM in force on a channel, None when released or timed out (RC_Channel::has_override)."""
        now = time.monotonic() if now is None else now
        timeout = float(self.params["RC_OVERRIDE_TIME"])
        with self._lock:
            value, t = self._override.get(channel, (0, -math.inf))
        if value == 0 or timeout == 0:
            return None
        if timeout > 0 and now - t >= timeout:
            return None
        return value

    def servo_outputs(self) -> tuple[int, int]:
        """Servo 1 / servo 3 PWM for the RC inputs now: MANUAL and armed drive, anything else holds throttle at trim."""
        driving = self.armed and self.mode == ROVER_MODES["MANUAL"]
        steer_pwm = self.rc_input(int(self.params["RCMAP_ROLL"])) if driving else None
        return self.manual.outputs(
            steer_pwm, self.rc_input(int(self.params["RCMAP_THROTTLE"])), driving, self.tick_s
        )

    @property
    def gcs_sysid(self) -> int:
        """The system id RC overrides are taken from (SYSID_MYGCS, MAV_GCS_SYSID from 4.7)."""
        return int(self.params.get(self.gcs_sysid_name, 255))  # a test may delete it: Rover's default then

    def booted(self) -> bool:
        """True once the vehicle runs: at once on UDP, after a client connected on TCP (SITL's SERIAL0 waits)."""
        if self._boot is None and getattr(self.conn, "port", True) is not None:
            self._boot = time.monotonic()
        return self._boot is not None

    # ---------------------------------------------------------------- loop
    def _run(self) -> None:
        next_tick = time.monotonic()
        while not self._stop.is_set():
            self._receive()
            if self.booted():
                self.servo = self.servo_outputs()
                with self._lock:
                    self.car.drive(*self.servo)
                if not self.muted:
                    self._send_due(time.monotonic())
            next_tick += self.tick_s
            delay = next_tick - time.monotonic()
            if delay < -0.5:
                next_tick, delay = time.monotonic(), 0.0
            self._stop.wait(max(0.0, delay))

    def _receive(self) -> None:
        while True:
            msg = self.conn.recv_msg()
            if msg is None:
                return
            self._handle(msg)

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            if "signature" in str(getattr(msg, "reason", "")):
                self.log.rejected_signature += 1
            return
        now = time.monotonic()
        if kind == "HEARTBEAT" and msg.get_srcSystem() == self.gcs_sysid:
            self.log.gcs_heartbeats += 1
        elif kind == "RC_CHANNELS_OVERRIDE":
            self._on_override(msg, now)
        elif kind == "COMMAND_LONG" and msg.target_system in (0, self.sysid):
            self._on_command(msg, now)
        elif (
            kind == "SET_MODE"
            and msg.target_system == self.sysid
            and msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        ):
            self._set_mode(int(msg.custom_mode))
        elif kind == "PARAM_REQUEST_READ" and msg.target_system == self.sysid:
            self._send_param(msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode())
        elif kind == "PARAM_SET" and msg.target_system == self.sysid:
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
            if name in self.params:
                self.params[name] = float(msg.param_value)
                self._send_param(name)

    def _send_param(self, name: str) -> None:
        """PARAM_VALUE for a known name; unknown names get no answer, as in ArduPilot."""
        name = name.rstrip("\x00")
        if not self.answer_params or self.muted or name not in self.params:
            return
        if self._boot is None or time.monotonic() - self._boot < self.param_delay_s:
            return  # still booting: parameter reads go unanswered
        names = sorted(self.params)
        self.conn.mav.param_value_send(
            name.encode(), float(self.params[name]), mav.MAV_PARAM_TYPE_REAL32, len(names), names.index(name)
        )

    def _on_override(self, msg, now: float) -> None:
        if msg.get_srcSystem() != self.gcs_sysid:  # GCS_Common.cpp: only accept control from our gcs
            self.log.ignored_overrides += 1
            return
        if msg.target_system not in (0, self.sysid):
            return
        values = [getattr(msg, f"chan{i}_raw") for i in range(1, 19)]
        with self._lock:
            for i, v in enumerate(values):
                if i < 8 and v != UINT16_MAX:
                    self._override[i + 1] = (v, now)  # 0 releases the channel
                elif i >= 8 and v not in (0, UINT16_MAX):
                    self._override[i + 1] = (0 if v == UINT16_MAX - 1 else v, now)
        self.log.overrides.append((now, msg.get_srcSystem(), values[0], values[2]))

    def _on_command(self, msg, now: float) -> None:
        cmd = msg.command
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 == 1:
                self.log.arm_requests.append(now)
            result = self._arm(now) if msg.param1 == 1 else self._disarm()
        elif cmd == mav.MAV_CMD_DO_SET_MODE:
            result = (
                self._set_mode(int(msg.param2))
                if int(msg.param1) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                else mav.MAV_RESULT_DENIED
            )
        elif cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(int(msg.param1), int(msg.param2), now)
        elif cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            result = (
                mav.MAV_RESULT_ACCEPTED
                if int(msg.param1) == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION
                else mav.MAV_RESULT_FAILED
            )
            if not self.answer_version:
                self.log.commands.append((cmd, msg.param1, msg.param2, None))
                return  # a vehicle that says nothing at all
        else:
            result = mav.MAV_RESULT_UNSUPPORTED
        self.log.commands.append((cmd, msg.param1, msg.param2, result))
        if not self.muted:
            self.conn.mav.command_ack_send(cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
            if cmd == mav.MAV_CMD_REQUEST_MESSAGE and result == mav.MAV_RESULT_ACCEPTED:
                self._send_autopilot_version()

    def _arm(self, now: float) -> int:
        if self.armed:
            return mav.MAV_RESULT_ACCEPTED
        if self.never_arm:
            return self._refuse("PreArm: Hardware safety switch")
        if self._boot is None or now - self._boot < self.prearm_s:
            return self._refuse(self.prearm_text)
        channel = int(self.params["RCMAP_THROTTLE"])
        throttle = self.rc_input(channel)
        if throttle is not None and control_in(self.params, channel, throttle, THROTTLE_HIGH) != 0:
            return self._refuse(f"Arm: Throttle (RC{channel}) is not neutral")
        self.armed = True
        self._statustext(mav.MAV_SEVERITY_INFO, "Throttle armed")
        return mav.MAV_RESULT_ACCEPTED

    def _refuse(self, text: str) -> int:
        self._statustext(mav.MAV_SEVERITY_CRITICAL, text)
        return mav.MAV_RESULT_FAILED

    def _disarm(self) -> int:
        if self.armed:
            self.armed = False
            self._statustext(mav.MAV_SEVERITY_INFO, "Throttle disarmed")
        return mav.MAV_RESULT_ACCEPTED

    def _set_mode(self, number: int) -> int:
        if number not in ROVER_MODE_NAMES or number == ROVER_MODES["INITIALISING"]:
            return mav.MAV_RESULT_FAILED
        self.mode = number
        return mav.MAV_RESULT_ACCEPTED

    def _set_interval(self, msg_id: int, interval_us: int, now: float) -> int:
        if msg_id not in self._senders():
            return mav.MAV_RESULT_FAILED  # set_message_interval: unknown message id
        if interval_us == 0 and msg_id in DEFAULT_INTERVALS:
            self.intervals[msg_id] = DEFAULT_INTERVALS[msg_id]  # 0 = back to the default rate
        elif interval_us in (0, -1):
            self.intervals.pop(msg_id, None)  # no default stream here / -1 = stop
        else:
            self.intervals[msg_id] = max(interval_us, 1000) / 1e6
            self._due[msg_id] = now
        return mav.MAV_RESULT_ACCEPTED

    # ---------------------------------------------------------------- telemetry
    def _statustext(self, severity: int, text: str) -> None:
        if not self.muted:
            self.conn.mav.statustext_send(severity, text.encode())

    def _send_due(self, now: float) -> None:
        senders = self._senders()
        truth = self.truth()
        for msg_id, interval in list(self.intervals.items()):
            if now >= self._due.get(msg_id, now):
                self._due[msg_id] = max(self._due.get(msg_id, now) + interval, now - interval)
                senders[msg_id](truth, now)

    def _senders(self) -> dict:
        return {
            mav.MAVLINK_MSG_ID_HEARTBEAT: self._send_heartbeat,
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._send_position,
            mav.MAVLINK_MSG_ID_ATTITUDE: self._send_attitude,
            mav.MAVLINK_MSG_ID_SCALED_IMU: self._send_imu,
            mav.MAVLINK_MSG_ID_VFR_HUD: self._send_vfr_hud,
            mav.MAVLINK_MSG_ID_SYS_STATUS: self._send_sys_status,
            mav.MAVLINK_MSG_ID_GPS_RAW_INT: self._send_gps_raw,
            mav.MAVLINK_MSG_ID_RC_CHANNELS: self._send_rc_channels,
        }

    def _boot_ms(self, now: float) -> int:
        return int((now - (self._boot or now)) * 1000) & 0xFFFFFFFF

    def _latlon(self, truth: CarTruth) -> tuple[float, float]:
        return self.home.to_latlon(float(truth.position[0]), float(truth.position[1]))

    @staticmethod
    def _yaw_ned(truth: CarTruth) -> float:
        return (math.pi / 2.0 - truth.yaw) % (2.0 * math.pi)

    def _send_heartbeat(self, truth: CarTruth, now: float) -> None:
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        state = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
        self.conn.mav.heartbeat_send(
            mav.MAV_TYPE_GROUND_ROVER, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode, state
        )

    def _send_position(self, truth: CarTruth, now: float) -> None:
        lat, lon = self._latlon(truth)
        ve, vn, vu = truth.velocity
        hdg = int(round(math.degrees(self._yaw_ned(truth)) * 100)) % 36000
        self.conn.mav.global_position_int_send(
            self._boot_ms(now),
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
            int((self.home.alt + truth.position[2]) * 1000),
            int(truth.position[2] * 1000),
            int(round(vn * 100)),
            int(round(ve * 100)),
            int(round(-vu * 100)),
            hdg,
        )

    def _send_attitude(self, truth: CarTruth, now: float) -> None:
        g = truth.gyro
        yaw = self._yaw_ned(truth)
        self.conn.mav.attitude_send(
            self._boot_ms(now),
            truth.roll,
            truth.pitch,
            yaw if yaw <= math.pi else yaw - 2 * math.pi,
            g[0],
            -g[1],
            -g[2],
        )

    def _send_imu(self, truth: CarTruth, now: float) -> None:
        a = truth.accel * (1000.0 / G0)
        g = truth.gyro * 1000.0
        self.conn.mav.scaled_imu_send(
            self._boot_ms(now), int(a[0]), int(-a[1]), int(-a[2]), int(g[0]), int(-g[1]), int(-g[2]), 0, 0, 0
        )

    def _send_vfr_hud(self, truth: CarTruth, now: float) -> None:
        speed = float(np.hypot(truth.velocity[0], truth.velocity[1]))
        hdg = int(math.degrees(self._yaw_ned(truth))) % 360
        self.conn.mav.vfr_hud_send(
            0.0,
            speed,
            hdg,
            int(abs(self.manual.throttle)),
            float(truth.position[2]),
            float(truth.velocity[2]),
        )

    def _send_sys_status(self, truth: CarTruth, now: float) -> None:
        self.conn.mav.sys_status_send(0, 0, 0, 200, 12100, 1500, 90, 0, 0, 0, 0, 0, 0)

    def _send_gps_raw(self, truth: CarTruth, now: float) -> None:
        lat, lon = self._latlon(truth)
        speed = float(np.hypot(truth.velocity[0], truth.velocity[1]))
        self.conn.mav.gps_raw_int_send(
            int((now - (self._boot or now)) * 1e6),
            3,
            int(lat * 1e7),
            int(lon * 1e7),
            int(self.home.alt * 1000),
            80,
            120,
            int(speed * 100),
            UINT16_MAX,
            12,
        )

    def _send_autopilot_version(self) -> None:
        """AUTOPILOT_VERSION as GCS_MAVLINK::send_autopilot_version fills it:
        flight_sw_version = major.minor.patch.type."""
        major, minor, patch, kind = self.firmware
        version = (major << 24) | (minor << 16) | (patch << 8) | kind
        git = list(b"3e5f7a9c")  # flight_custom_version: the git hash's first 8 characters
        capabilities = mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        self.conn.mav.autopilot_version_send(capabilities, version, 0, 0, 0, git, [0] * 8, [0] * 8, 0, 0, 0)

    def _send_rc_channels(self, truth: CarTruth, now: float) -> None:
        received = self.rc_inputs(now - (self._boot or now)) if self.rc_inputs is not None else {}
        values = []
        for channel in range(1, 19):
            override = self.rc_input(channel, now)
            radio = received.get(channel, 1500) if channel <= self.rc_channels else 0
            values.append(override if override is not None else radio)
        self.log.rc_channels.append((now, values))
        self.conn.mav.rc_channels_send(self._boot_ms(now), self.rc_channels, *values, 255)


def drive_for(vehicle, seconds: float, steer: float, throttle: float, rate_hz: float = 10.0) -> None:
    """Call vehicle.command at rate_hz for `seconds`, as a control loop would."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        vehicle.command(steer, throttle)
        time.sleep(1.0 / rate_hz)


def wait_until(predicate, timeout: float, poll: float = 0.01) -> float | None:
    """Seconds until predicate() was true, or None when `timeout` passed first."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if predicate():
            return time.monotonic() - t0
        time.sleep(poll)
    return None


@contextmanager
def rover_and_link(
    peer_kwargs: dict | None = None,
    peer_url: str | None = None,
    link_url: str | None = None,
    **vehicle_kwargs,
):
    """A started RoverPeer and an unstarted MavlinkVehicle pointed at it (udpout -> udpin on a free port)."""
    from vehicle_link.mavlink import MavlinkVehicle

    port = free_port()
    peer = RoverPeer(peer_url or f"udpout:127.0.0.1:{port}", **(peer_kwargs or {})).start()
    options = {
        "link": {"url": link_url or f"udpin:127.0.0.1:{port}", "connect_timeout_s": 5.0},
        "origin": asdict(peer.home),
        "arming": {"timeout_s": 5.0},
        "throttle_cap": 1.0,
    }
    for key, value in vehicle_kwargs.items():  # link={...}, arming={...} add to these defaults
        options[key] = {**options[key], **value} if key in ("link", "arming") else value
    vehicle = MavlinkVehicle(**options)
    try:
        yield peer, vehicle
    finally:
        vehicle.close()
        peer.close()
