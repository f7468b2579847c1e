"""`vehicle=mavlink`: drive an ArduPilot Rover (real car, SITL, or anything speaking MAVLink like it) as a GCS.

Threads: a receiver folding telemetry into state, a 1 Hz GCS heartbeat, and an RC override
streamer that also runs the watchdog and keeps overrides flowing at >= 2/3 stream_hz (default
20 Hz) whatever the planner's rate, so RC_OVERRIDE_TIME never lapses. `command()` sends at once,
so its latency is one socket write.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from config_settings import plain, settings_of
from offroad_types import NEUTRAL, Command, GeoOrigin, Observation
from vehicle_link import watchdog as wd
from vehicle_link.base import Vehicle, VehicleStatus
from vehicle_link.camera import CameraReader
from vehicle_link.connection import describe, mavutil, open_connection
from vehicle_link.errors import ArmingError, LinkError
from vehicle_link.firmware import FirmwareVersion, describe_firmware, expected, param_candidates
from vehicle_link.limits import CommandGate
from vehicle_link.params import DriveSettings, advisories, lookup, settings_from_vehicle, wanted_params
from vehicle_link.prearm import is_transient
from vehicle_link.pwm import ChannelMap, override_fields, release_fields
from vehicle_link.rover import (
    DEFAULT_GCS_SYSID,
    MAV_COMP_ID_AUTOPILOT1,
    MAV_COMP_ID_MISSIONPLANNER,
    mode_name,
    mode_number,
)
from vehicle_link.signing import allow_unsigned, load_key
from vehicle_link.telemetry import DEFAULT_RATES_HZ, Telemetry, bumper_settings
from vehicle_link.threads import PeriodicThread
from vehicle_link.tlog import TlogWriter
from vehicle_link.world import WorldInfo, fetch_world, origin_offset_m

log = logging.getLogger(__name__)
mav = mavutil.mavlink


def result_name(result: int | None) -> str:
    """MAV_RESULT name for an ack result, 'NO_ACK' for None."""
    if result is None:
        return "NO_ACK"
    entry = mav.enums["MAV_RESULT"].get(result)
    return entry.name.replace("MAV_RESULT_", "") if entry else str(result)


def _git_hash(custom_version: bytes | str | Iterable[int]) -> str | None:
    """AUTOPILOT_VERSION.flight_custom_version as ArduPilot fills it (the git hash's first 8 characters).

    None if not text.
    """
    raw = bytes(custom_version) if not isinstance(custom_version, (bytes, str)) else custom_version
    text = (raw.decode("ascii", "replace") if isinstance(raw, bytes) else raw).rstrip("\x00")
    return text if text and all(c in "0123456789abcdefABCDEF" for c in text) else None


@dataclass(frozen=True)
class LinkSettings:
    """`vehicle.link`: the connection, who is who on it, how long to wait for answers, MAVLink2 signing."""

    url: str = "udpin:0.0.0.0:14550"
    baud: int = 57600
    gcs_sysid: int = DEFAULT_GCS_SYSID
    gcs_compid: int = MAV_COMP_ID_MISSIONPLANNER
    vehicle_sysid: int | None = 1  # None: the first autopilot heard
    vehicle_compid: int = MAV_COMP_ID_AUTOPILOT1
    connect_timeout_s: float = 10.0
    ack_timeout_s: float = 1.0
    signing_key_file: str | None = None
    signing_key_env: str | None = None


@dataclass(frozen=True)
class RCSettings:
    """`vehicle.rc`: the RC override channels (the fallback when the vehicle's RCn_* are not read) and their stream."""

    steer: ChannelMap = ChannelMap(1)
    throttle: ChannelMap = ChannelMap(3)
    read_params: bool = True
    param_timeout_s: float = 3.0
    stream_hz: float = 20.0


@dataclass(frozen=True)
class WatchdogSettings:
    """`vehicle.watchdog`: what sends neutral (vehicle_link/watchdog.py) and whether a trip also switches to HOLD."""

    heartbeat_timeout_s: float = 1.0
    planner_deadline_s: float = 0.5
    resume_healthy_s: float = 2.0
    failsafe_hold: bool = False


@dataclass(frozen=True)
class ArmingSettings:
    """`vehicle.arming`: how long `start()` keeps asking to arm (only with vehicle.arm=true)."""

    timeout_s: float = 20.0
    settle_timeout_s: float = 90.0
    retry_s: float = 1.0


class MavlinkVehicle(Vehicle):
    """ArduPilot Rover over MAVLink: RC override steering/throttle, telemetry as ENU observations.

    The groups of settings (`link`, `rc`, `watchdog`, `arming`) are their dataclasses or config
    mappings of their fields; the others are plain values.
    """

    def __init__(
        self,
        link: LinkSettings | Mapping | None = None,
        telemetry_rates_hz: dict[str, float] | None = None,
        mode: str | int | None = "MANUAL",
        arm: bool = False,
        arming: ArmingSettings | Mapping | None = None,
        rc: RCSettings | Mapping | None = None,
        watchdog: WatchdogSettings | Mapping | None = None,
        throttle_cap: float = 0.5,
        geofence_radius_m: float | None = 50.0,
        origin: dict | None = None,
        world_url: str | None = None,
        home_tolerance_m: float = 5.0,
        require_fix: bool = True,
        fix_timeout_s: float = 15.0,
        tlog: str | None = None,
        camera: int | str | None = None,
        image_width: int = 160,
        image_height: int = 120,
        camera_fov_h_deg: float | None = None,
        camera_calibration: str | None = None,
        bumper_channel: int | None = None,
        bumper_pwm: float = 1700.0,
    ) -> None:
        link = settings_of(LinkSettings, link, "vehicle.link")
        rc = settings_of(RCSettings, rc, "vehicle.rc")
        watchdog = settings_of(WatchdogSettings, watchdog, "vehicle.watchdog")
        arming = settings_of(ArmingSettings, arming, "vehicle.arming")
        if rc.stream_hz < 15.0:
            raise ValueError(
                f"vehicle.rc.stream_hz={rc.stream_hz}: must be >= 15 so RC overrides never fall below 10 Hz"
            )
        self.bumper_channel, self.bumper_pwm = bumper_settings(bumper_channel, bumper_pwm)
        self.url, self.baud = str(link.url), int(link.baud)
        self.gcs_sysid, self.gcs_compid = int(link.gcs_sysid), int(link.gcs_compid)
        self.target_sysid = None if link.vehicle_sysid is None else int(link.vehicle_sysid)
        self.target_compid = int(link.vehicle_compid)
        self.connect_timeout_s, self.ack_timeout_s = float(link.connect_timeout_s), float(link.ack_timeout_s)
        rates = plain(telemetry_rates_hz)
        self.telemetry_rates_hz = dict(DEFAULT_RATES_HZ if rates is None else rates)
        if self.bumper_channel is not None and "RC_CHANNELS" not in self.telemetry_rates_hz:
            # the fastest telemetry rate (the IMU's 20 Hz by default): a press shorter than a control period is seen
            self.telemetry_rates_hz["RC_CHANNELS"] = max(
                self.telemetry_rates_hz.values(), default=DEFAULT_RATES_HZ["ATTITUDE"]
            )
        self.drive_mode = None if mode is None else mode_number(mode)
        self.arm_requested, self.arm_timeout_s, self.arm_retry_s = (
            bool(arm),
            float(arming.timeout_s),
            float(arming.retry_s),
        )
        self.arm_settle_timeout_s = max(float(arming.settle_timeout_s), self.arm_timeout_s)
        self.steer_map, self.throttle_map = rc.steer, rc.throttle
        self.read_params, self.param_timeout_s = bool(rc.read_params), float(rc.param_timeout_s)
        self.settings = DriveSettings(self.steer_map, self.throttle_map, "config", {})
        self._check_bumper_channel("the configured")
        self.stream_hz = float(rc.stream_hz)
        self.failsafe_hold = bool(watchdog.failsafe_hold)
        self.geofence_radius_m = None if geofence_radius_m is None else float(geofence_radius_m)
        origin = plain(origin)
        self.origin = GeoOrigin(**origin) if origin else None
        self.world_url, self.home_tolerance_m = world_url, float(home_tolerance_m)
        self.world: WorldInfo | None = None
        self.require_fix, self.fix_timeout_s = bool(require_fix), float(fix_timeout_s)
        self.signing_key = load_key(link.signing_key_file, link.signing_key_env)
        self.tlog_path = tlog
        self.camera_source = camera
        self.image_shape = (int(image_height), int(image_width), 3)
        # the camera's geometry, for whoever records the frames (tools.recording); the link itself never uses it
        self.camera_fov_h_deg = None if camera_fov_h_deg is None else float(camera_fov_h_deg)
        self.camera_calibration = camera_calibration

        self.gate = CommandGate(throttle_cap)
        self.watchdog = wd.Watchdog(
            watchdog.planner_deadline_s, watchdog.heartbeat_timeout_s, watchdog.resume_healthy_s
        )
        self.telemetry = Telemetry(bumper_channel=self.bumper_channel, bumper_pwm=self.bumper_pwm)
        self.interval_results: dict[str, str] = {}
        self.counters: Counter = Counter()
        self.other_systems: set[int] = set()
        self._lock = threading.RLock()
        self._ack_cond = threading.Condition(self._lock)
        self._acks: dict[int, tuple[int, float]] = {}
        self._params: dict[str, float] = {}
        self.firmware_version: FirmwareVersion | None = (
            None  # from AUTOPILOT_VERSION; None until (unless) it arrives
        )
        self._firmware_git: str | None = None
        self._send_lock = threading.Lock()
        self._heartbeat_seen = threading.Event()
        self._target: Command = NEUTRAL
        self._last_override_t = -float("inf")
        self._last_state = wd.WAITING
        self._hold_engaged = False
        self._armed_by_us = False
        self._started = self._stopped = self._closed = False
        self._rx_stop = threading.Event()
        self._connection: mavutil.mavfile | None = None  # the pymavlink link, open from start() to close()
        self._tlog: TlogWriter | None = None
        self._camera: CameraReader | None = None
        self._rx_thread: threading.Thread | None = None
        self._heartbeat_thread: PeriodicThread | None = None
        self._streamer: PeriodicThread | None = None

    # ----------------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Open the link, wait for the vehicle, request telemetry, set the mode, stream neutral, arm if configured."""
        if self._started:
            return
        self._started = True
        try:
            self._open()
            self._wait_heartbeat()
            self._read_firmware()
            self._read_settings()
            if self.world_url:
                self._read_world(self.world_url)
            self._request_telemetry()
            if self.drive_mode is not None:
                self.set_mode(self.drive_mode)
            self._streamer = PeriodicThread(
                "rc-override", 0.5 / self.stream_hz, self._stream_tick, self._thread_error
            )
            self._streamer.start()
            if self.require_fix:
                self._wait_fix()
                if self.world is not None:
                    self._check_home()
            if self.arm_requested:
                self._arm()
            self._settle_link("before driving")
            if self.camera_source is not None:
                self._camera = CameraReader(
                    self.camera_source, self.image_shape[1], self.image_shape[0]
                ).start()
        except BaseException:
            self.close()
            raise

    def _open(self) -> None:
        if self.tlog_path:
            self._tlog = TlogWriter(self.tlog_path)
        conn = self._connection = open_connection(self.url, self.baud, self.gcs_sysid, self.gcs_compid)
        if self.signing_key is not None:
            conn.setup_signing(self.signing_key, sign_outgoing=True, allow_unsigned_callback=allow_unsigned)
        conn.mav.set_send_callback(self._on_sent)
        self._rx_thread = threading.Thread(target=self._receive_loop, name="mavlink-rx", daemon=True)
        self._rx_thread.start()
        self._heartbeat_thread = PeriodicThread(
            "gcs-heartbeat", 1.0, self._send_heartbeat, self._thread_error
        )
        self._heartbeat_thread.start()

    def _conn(self) -> mavutil.mavfile:
        """The open pymavlink connection; RuntimeError before start() opened it."""
        if self._connection is None:
            raise RuntimeError("not connected: call start() first")
        return self._connection

    def stop(self) -> None:
        """Neutral, release the RC overrides, HOLD if configured, disarm if this link armed the vehicle."""
        if self._stopped or self._connection is None:
            return
        self._stopped = True
        with self._lock:
            self.watchdog.stop()
            self._target = NEUTRAL
        try:
            for _ in range(3):
                self._send_override(NEUTRAL)
                time.sleep(0.02)
            for _ in range(3):
                self._send(
                    "rc_channels_override_send",
                    self._tsys(),
                    self.target_compid,
                    *release_fields([self.steer_map.channel, self.throttle_map.channel]),
                )
                time.sleep(0.02)
            if self.failsafe_hold:
                self._send_set_mode(mode_number("HOLD"))
            if self._armed_by_us:
                self._disarm()
        except Exception:  # the link may already be gone; stop must not raise
            log.exception("error while stopping the vehicle on %s", self.describe())

    def close(self) -> None:
        """Stop, end every thread, close the link, the camera and the tlog."""
        if self._closed:
            return
        self.stop()
        self._closed = True
        for thread in (self._streamer, self._heartbeat_thread):
            if thread is not None:
                thread.stop()
        self._rx_stop.set()
        if self._rx_thread is not None and self._rx_thread.is_alive():
            self._rx_thread.join(timeout=5.0)
        if self._camera is not None:
            self._camera.close()
        if self._connection is not None:
            self._connection.close()
        if self._tlog is not None:
            self._tlog.close()

    def describe(self) -> str:
        """The connection as shown in messages."""
        return describe(self.url, self.baud)

    @property
    def firmware(self) -> dict | None:
        """The autopilot's version as read at connect (JSON-ready, for summary.json); None when it did not say."""
        if self.firmware_version is None:
            return None
        return {**self.firmware_version.as_dict(), "git": self._firmware_git}

    # ----------------------------------------------------------------- driving
    def command(self, steer: float, throttle: float) -> bool:
        """Clamp/refuse, remember as the target, send at once; False when refused or held at neutral."""
        if self._connection is None:
            raise LinkError("command() before start(): the MAVLink vehicle is not connected")
        cmd = self.gate.check(steer, throttle)
        now = time.monotonic()
        with self._lock:
            if cmd is None:
                self._target = NEUTRAL
                log.warning("refused non-finite command steer=%r throttle=%r", steer, throttle)
                return False
            self._target = cmd
            self.watchdog.command(now)
            allowed = self._drive_allowed(now)
        if not self._stopped:
            self._send_override(cmd if allowed else NEUTRAL)
        return allowed

    def resume(self) -> bool:
        """After a latched trip: drive again if the link has been healthy long enough (re-enters the drive mode)."""
        with self._lock:
            ok = self.watchdog.resume(time.monotonic())
        if ok and self._hold_engaged and self.drive_mode is not None:
            self.set_mode(self.drive_mode)
            self._hold_engaged = False
        return ok

    def _drive_allowed(self, now: float) -> bool:
        self._check_geofence()
        return self.watchdog.evaluate(now).drive_allowed

    def _check_geofence(self) -> None:
        if self.geofence_radius_m is None or self.origin is None or not self.telemetry.has_fix():
            return
        x, y = self.origin.to_local(*self._position())
        distance = math.hypot(x, y)
        if distance > self.geofence_radius_m:
            self.watchdog.fault(
                wd.GEOFENCE, f"{distance:.1f} m from origin > geofence {self.geofence_radius_m:.1f} m"
            )

    def _position(self) -> tuple[float, float]:
        """The latest (lat, lon); RuntimeError before any position arrived (callers check has_fix() first)."""
        lat, lon = self.telemetry.lat, self.telemetry.lon
        if lat is None or lon is None:
            raise RuntimeError("no position from the vehicle yet: wait for a fix first")
        return lat, lon

    def _stream_tick(self) -> None:
        now = time.monotonic()
        with self._lock:
            allowed = self._drive_allowed(now)
            state = self.watchdog.evaluate(now)
            cmd = self._target if allowed else NEUTRAL
            previous, self._last_state = self._last_state, state.state
        if state.state != previous:
            self._on_state_change(previous, state)
        # ticks at 2x stream_hz, sends only when nothing went out for a full period: between
        # 2/3 and 1x stream_hz on its own, and no extra radio load while command() keeps up
        if not self._stopped and now - self._last_override_t >= 1.0 / self.stream_hz:
            self._send_override(cmd)

    def _on_state_change(self, previous: str, state: wd.WatchdogState) -> None:
        level = logging.INFO if state.drive_allowed or state.state == wd.WAITING else logging.WARNING
        log.log(level, "watchdog %s -> %s (%s)", previous, state.state, state.reason)
        tripped = state.state in (wd.PLANNER_STALE, wd.LINK_LOST, wd.FAULT, wd.GEOFENCE, wd.AWAITING_RESUME)
        if tripped and self.failsafe_hold and not self._hold_engaged:
            self._hold_engaged = True
            self._send_set_mode(mode_number("HOLD"))
        if state.drive_allowed and self._hold_engaged and self.drive_mode is not None:
            self._hold_engaged = False
            self._send_set_mode(self.drive_mode)

    def _thread_error(self, exc: BaseException) -> None:
        with self._lock:
            self.counters["thread_errors"] += 1
            self.watchdog.fault(wd.FAULT, f"{type(exc).__name__}: {exc}")

    # ----------------------------------------------------------------- observations
    def observe(self) -> Observation:
        """Newest telemetry as an ENU Observation, with the camera frame and its age.

        With a bumper_channel, extras["bumper"] is whether the switch read closed in any RC_CHANNELS received
        since the previous observe() (a press shorter than a control period is kept), None when none arrived.
        """
        with self._lock:
            t = self.telemetry
            origin = self.origin or GeoOrigin()
            state = t.enu_state(origin)
            lat, lon = (t.lat, t.lon) if t.has_fix() else (None, None)
            imu_rms, imu_samples = t.take_imu_window()
            extras = {
                "mode": self._mode_name(),
                "armed": t.armed,
                "fix_type": t.fix_type,
                "satellites": t.satellites,
                "battery_v": t.battery_v,
                "groundspeed": t.groundspeed,
                "z": None if t.alt is None else t.alt - origin.alt,
                "imu_vertical_rms": imu_rms,
                "imu_samples": imu_samples,
                "telemetry_time": t.telemetry_time(),
            }
            if self.bumper_channel is not None:
                extras["bumper"] = t.take_bumper()
        image, age = self._camera.latest() if self._camera is not None else (None, float("inf"))
        if image is None:
            image = np.zeros(self.image_shape, dtype=np.uint8)
        goal = self.world.goal if self.world is not None else None
        return Observation(
            image=image,
            timestamp=time.monotonic(),
            lat=lat,
            lon=lon,
            goal_xy=goal,
            image_age=age,
            extras=extras,
            **state,
        )

    def status(self) -> VehicleStatus:
        """Link, mode, arming and watchdog state with message ages."""
        now = time.monotonic()
        with self._lock:
            state = self.watchdog.evaluate(now)
            ages = {kind: now - t for kind, t in self.telemetry.times.items()}
            return VehicleStatus(
                connected=self._connection is not None and not self._closed,
                armed=self.telemetry.armed,
                mode=self._mode_name(),
                link_healthy=state.link_healthy,
                watchdog=state.state,
                drive_allowed=state.drive_allowed,
                can_resume=state.can_resume,
                reason=state.reason,
                heartbeat_age=ages.get("HEARTBEAT", float("inf")),
                message_ages=ages,
                refused_commands=self.gate.refused,
                clamped_commands=self.gate.clamped,
                watchdog_trips=self.watchdog.trips,
            )

    def _check_bumper_channel(self, whose: str) -> None:
        """ValueError when the bumper switch shares a channel this link overrides.

        RC_CHANNELS would report the override, not the switch.
        """
        for role, channel_map in (("steer", self.steer_map), ("throttle", self.throttle_map)):
            if self.bumper_channel == channel_map.channel:
                raise ValueError(
                    f"bumper_channel={self.bumper_channel}: is {whose} {role} channel; the link "
                    "overrides it, so RC_CHANNELS reports the override, not the switch"
                )

    def _mode_name(self) -> str:
        return "UNKNOWN" if self.telemetry.custom_mode is None else mode_name(self.telemetry.custom_mode)

    # ----------------------------------------------------------------- receive
    def _receive_loop(self) -> None:
        while not self._rx_stop.is_set():
            try:
                msg = self._conn().recv_match(blocking=True, timeout=0.05)
            except Exception:  # a broken socket/serial read: count it, keep going until closed
                self.counters["rx_errors"] += 1
                self._rx_stop.wait(0.05)
                continue
            if msg is not None:
                self._handle(msg)

    def _handle(self, msg: Any) -> None:  # a pymavlink message (untyped)
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self.counters["bad_signature" if "signature" in reason else "bad_data"] += 1
            return
        if self._tlog is not None:
            self._tlog.write(msg.get_msgbuf())
        src = msg.get_srcSystem()
        if (
            self.target_sysid is None
            and kind == "HEARTBEAT"
            and msg.type != mav.MAV_TYPE_GCS
            and msg.autopilot != mav.MAV_AUTOPILOT_INVALID
        ):
            self.target_sysid = src
        if src != self.target_sysid:
            self.counters["ignored_other_system"] += 1
            self.other_systems.add(src)
            return
        if kind == "HEARTBEAT" and msg.get_srcComponent() != self.target_compid:
            self.counters["ignored_other_component"] += 1
            return
        now = time.monotonic()
        with self._lock:
            self.counters["received"] += 1
            self.telemetry.update(msg, now)
            if kind == "HEARTBEAT":
                self.watchdog.heartbeat(now)
                self._heartbeat_seen.set()
            elif kind == "COMMAND_ACK":
                self._acks[msg.command] = (msg.result, now)
                self._ack_cond.notify_all()
            elif kind == "AUTOPILOT_VERSION":
                self.firmware_version = FirmwareVersion.decode(msg.flight_sw_version)
                self._firmware_git = _git_hash(msg.flight_custom_version)
            elif kind == "PARAM_VALUE":
                name = (
                    msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode("ascii", "replace")
                )
                self._params[name.rstrip("\x00")] = float(msg.param_value)

    # ----------------------------------------------------------------- send
    def _on_sent(self, msg: Any) -> None:
        if self._tlog is not None:
            self._tlog.write(msg.get_msgbuf())

    def _send(self, method: str, *args: Any) -> None:
        with self._send_lock:
            getattr(self._conn().mav, method)(*args)

    def _tsys(self) -> int:
        return self.target_sysid or 0

    def _send_heartbeat(self) -> None:
        self._send("heartbeat_send", mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)

    def _send_override(self, cmd: Command) -> None:
        # ArduPilot steering is positive to the right (Rover/mode.h); the project's steer is positive left.
        steer_pwm = self.steer_map.to_pwm(-cmd.steer)
        # 0 -> trim (neutral); below trim the Rover passes to its ESC, which brakes while rolling forward, then reverses
        throttle_pwm = self.throttle_map.to_pwm(cmd.throttle)
        fields = override_fields({self.steer_map.channel: steer_pwm, self.throttle_map.channel: throttle_pwm})
        self._send("rc_channels_override_send", self._tsys(), self.target_compid, *fields)
        self._last_override_t = time.monotonic()
        self.counters["overrides_sent"] += 1

    def _send_set_mode(self, number: int) -> None:
        self._send(
            "command_long_send",
            self._tsys(),
            self.target_compid,
            mav.MAV_CMD_DO_SET_MODE,
            0,
            mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            number,
            0,
            0,
            0,
            0,
            0,
        )

    def command_long(self, command: int, params: list[float], timeout: float | None = None) -> int | None:
        """Send COMMAND_LONG and wait for its COMMAND_ACK; the MAV_RESULT, or None on timeout."""
        timeout = self.ack_timeout_s if timeout is None else timeout
        p = (list(params) + [0.0] * 7)[:7]
        sent_at = time.monotonic()
        self._send("command_long_send", self._tsys(), self.target_compid, command, 0, *p)
        deadline = sent_at + timeout
        with self._ack_cond:
            while True:
                ack = self._acks.get(command)
                if ack is not None and ack[1] >= sent_at:
                    return ack[0]
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._ack_cond.wait(remaining)

    def _wait_for(self, predicate: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if predicate():
                    return True
            time.sleep(0.02)
        with self._lock:
            return predicate()

    # ----------------------------------------------------------------- start-up steps
    def _wait_heartbeat(self) -> None:
        if self._heartbeat_seen.wait(self.connect_timeout_s):
            return
        hints = []
        if self.counters["bad_signature"]:
            hints.append(
                f"{self.counters['bad_signature']} packets failed the signature check "
                "(signing key mismatch, or the vehicle does not sign)"
            )
        if self.other_systems:
            hints.append(
                f"heard MAVLink systems {sorted(self.other_systems)} "
                f"but not the configured vehicle_sysid={self.target_sysid}"
            )
        if self.counters["bad_data"] and not self.counters["received"]:
            hints.append(
                f"{self._conn().mav.total_bytes_received} bytes arrived but no valid MAVLink packet: "
                f"wrong baud rate ({self.baud}) or not a MAVLink port"
            )
        if not hints:
            hints.append(
                "nothing received: check the connection string, that the vehicle or router is running "
                "and sends MAVLink 2 (SERIALn_PROTOCOL=2)"
            )
        raise LinkError(
            f"no heartbeat from the vehicle on {self.describe()} within {self.connect_timeout_s:.1f} s; "
            + "; ".join(hints)
        )

    def _request_telemetry(self) -> None:
        for name, rate in self.telemetry_rates_hz.items():
            msg_id = getattr(mav, f"MAVLINK_MSG_ID_{name}")
            interval_us = 1e6 / float(rate) if rate > 0 else -1
            result = None
            for _ in range(2):
                result = self.command_long(mav.MAV_CMD_SET_MESSAGE_INTERVAL, [msg_id, interval_us])
                if result is not None:
                    break
            self.interval_results[name] = result_name(result)
            if result != mav.MAV_RESULT_ACCEPTED:
                log.warning("SET_MESSAGE_INTERVAL %s at %.1f Hz: %s", name, rate, result_name(result))
        if self.interval_results and all(r == "NO_ACK" for r in self.interval_results.values()):
            hint = (
                " (is signing configured the same on both ends?)"
                if self.signing_key is None
                else " (does the vehicle have the same signing key?)"
            )
            raise LinkError(
                f"vehicle on {self.describe()} sends heartbeats but acknowledged no MAV_CMD_SET_MESSAGE_INTERVAL{hint}"
            )

    def set_mode(self, mode: str | int, timeout: float = 5.0) -> None:
        """Set a Rover mode by name or number; waits for COMMAND_ACK and the HEARTBEAT showing it."""
        number = mode_number(mode)
        t0 = time.monotonic()
        result = None
        while time.monotonic() - t0 < timeout:
            result = self.command_long(
                mav.MAV_CMD_DO_SET_MODE, [mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number]
            )
            if result == mav.MAV_RESULT_ACCEPTED and self._wait_for(
                lambda: self.telemetry.custom_mode == number, 2.0
            ):
                return
            if result is not None and result != mav.MAV_RESULT_ACCEPTED:
                break
        texts = self.telemetry.texts_since(t0)
        raise ArmingError(
            f"vehicle on {self.describe()} did not enter {mode_name(number)}: ack {result_name(result)}; "
            f"vehicle said: {texts or 'nothing'}"
        )

    def _read_firmware(self) -> None:
        """Ask for AUTOPILOT_VERSION (MAV_CMD_REQUEST_MESSAGE, as ArduPilot answers: COMMAND_ACK, then the message)."""
        for _ in range(2):
            self.command_long(mav.MAV_CMD_REQUEST_MESSAGE, [mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION])
            if self._wait_for(lambda: self.firmware_version is not None, self.ack_timeout_s):
                git = f" (git {self._firmware_git})" if self._firmware_git else ""
                log.info(
                    "vehicle on %s runs %s%s", self.describe(), describe_firmware(self.firmware_version), git
                )
                return
        log.warning(
            "the vehicle on %s sent no AUTOPILOT_VERSION for MAV_CMD_REQUEST_MESSAGE: firmware unknown, reading "
            "each renamed parameter under both names (SYSID_MYGCS or MAV_GCS_SYSID, whichever it has)",
            self.describe(),
        )

    def _request_params(
        self, names: list[str], done: Callable[[], bool], timeout: float, attempts: int = 2
    ) -> None:
        """PARAM_REQUEST_READ for the names not answered yet, `attempts` times within `timeout`, until done() holds."""
        deadline = time.monotonic() + timeout
        for attempt in range(attempts):  # a second request for what the first did not bring (lossy radios)
            with self._lock:
                unanswered = [n for n in names if n not in self._params]
            for name in unanswered:
                self._send(
                    "param_request_read_send", self._tsys(), self.target_compid, name.encode("ascii"), -1
                )
            if self._wait_for(done, (deadline - time.monotonic()) / (attempts - attempt)):
                return

    def _read_settings(self) -> None:
        """Read the RC mapping and link parameters under the names the firmware uses (both when it is unknown); the
        config is the fallback for a vehicle that answers none, even after connect_timeout_s of booting."""
        if not self.read_params:
            log.info("%s (vehicle.rc.read_params=false)", self.settings.describe())
            return
        required, info = wanted_params(self.steer_map, self.throttle_map)
        firmware = self.firmware_version
        keys = required + [key for key in info if expected(key, firmware) is not False]
        awaited = [key for key in keys if expected(key, firmware)]  # not what an unknown version may lack
        # a known firmware's own name; both names when the version is unknown
        first = {key: param_candidates(key, firmware)[: 1 if firmware is not None else 2] for key in keys}
        names = [name for key in keys for name in first[key]]

        def answered(key: str) -> bool:
            return any(name in self._params for name in param_candidates(key, None))

        # a booting vehicle (SITL while it starts) sends heartbeats seconds before it answers parameter reads
        boot_wait = max(self.param_timeout_s, self.connect_timeout_s)
        if not self._wait_first_param(names, boot_wait):
            log.warning(
                "the vehicle on %s answered no PARAM_REQUEST_READ within %.1f s; driving with the configured "
                "channels (vehicle.rc.steer / rc.throttle)",
                self.describe(),
                boot_wait,
            )
            log.info("%s", self.settings.describe())
            return
        self._request_params(names, lambda: all(answered(k) for k in awaited), self.param_timeout_s)
        others = [
            param_candidates(key, firmware)[1]
            for key in keys
            if firmware is not None and len(param_candidates(key, firmware)) > 1 and not answered(key)
        ]
        if others:  # a build whose names are not its version's (a development build from before the rename)
            self._request_params(others, lambda: all(answered(k) for k in awaited), self.param_timeout_s)
        with self._lock:
            values = dict(self._params)
        self.settings = settings_from_vehicle(
            values, self.steer_map, self.throttle_map, self.gcs_sysid, self.describe(), firmware
        )
        self.steer_map, self.throttle_map = self.settings.steer, self.settings.throttle
        self._check_bumper_channel(f"the vehicle's (RCMAP_*, {self.describe()})")
        for note in advisories(values):
            log.warning("vehicle on %s: %s", self.describe(), note)
        found = lookup(values, "GCS_SYSID")
        if firmware is None and found is not None:
            log.info(
                "vehicle on %s names its parameters as ArduPilot %s does (%s)",
                self.describe(),
                "4.7" if found[0].startswith("MAV_") else "4.5/4.6",
                found[0],
            )
        log.info("%s", self.settings.describe())

    def _wait_first_param(self, names: list[str], timeout: float) -> bool:
        """Ask for `names` about once a second until the vehicle answers any of them; False after `timeout`."""
        deadline = time.monotonic() + timeout
        while True:
            for name in names:
                self._send(
                    "param_request_read_send", self._tsys(), self.target_compid, name.encode("ascii"), -1
                )
            remaining = deadline - time.monotonic()
            if self._wait_for(lambda: bool(self._params), min(1.0, max(0.0, remaining))):
                return True
            if time.monotonic() >= deadline:
                return False

    def _read_world(self, url: str) -> None:
        """The goal and origin the simulator publishes at `url` (vehicle.world_url); the local frame is the sim's."""
        self.world = fetch_world(url)
        if self.origin is None:
            self.origin = self.world.origin
        elif origin_offset_m(self.origin, self.world.origin) > 1.0:
            o = self.world.origin
            raise LinkError(
                f"vehicle.origin {self.origin} is {origin_offset_m(self.origin, o):.0f} m from the simulator's GPS "
                f"origin ({self.world_url}): set vehicle.origin={{lat: {o.lat}, lon: {o.lon}, alt: {o.alt}}}"
            )
        log.info("goal (%.1f, %.1f) m from %s", *self.world.goal, self.world_url)

    def _check_home(self) -> None:
        """The vehicle's position must be the simulated car's: SITL's home is the sim's GPS origin."""
        o, world = self.origin, self.world
        if o is None or world is None:
            raise RuntimeError("home check before the simulator's world and the origin were read")
        x, y = o.to_local(*self._position())
        off = math.hypot(x - world.car[0], y - world.car[1])
        if off > self.home_tolerance_m:
            raise LinkError(
                f"the vehicle reports a position {off:.0f} m from the simulated car: SITL's home is not the sim's "
                f"GPS origin; restart ardurover with --home {o.lat},{o.lon},{o.alt:g},0"
            )

    def _wait_fix(self) -> None:
        if not self._wait_for(self.telemetry.has_fix, self.fix_timeout_s):
            raise LinkError(
                f"no position (GLOBAL_POSITION_INT with a fix) from the vehicle on {self.describe()} "
                f"within {self.fix_timeout_s:.1f} s"
            )
        with self._lock:
            if self.origin is None:
                self.origin = GeoOrigin(*self._position(), self.telemetry.alt or 0.0)
        log.info("local ENU origin %s", self.origin)

    def _arm(self) -> None:
        """Arm, retrying while pre-arm checks fail; checks that clear by themselves (sensors settling, EKF,
        GPS, home) keep the wait going up to arm_settle_timeout_s, anything else gives up at arm_timeout_s."""
        t0 = time.monotonic()
        result, reason, reported = None, None, set()
        while True:
            self._settle_link("before arming")  # never arm into a lost link, nor with a loss latched
            attempt = time.monotonic()
            result = self.command_long(mav.MAV_CMD_COMPONENT_ARM_DISARM, [1])
            if result == mav.MAV_RESULT_ACCEPTED and self._wait_for(lambda: self.telemetry.armed, 2.0):
                self._armed_by_us = True
                log.info("armed %s after %.1f s", self.describe(), time.monotonic() - t0)
                return
            time.sleep(self.arm_retry_s)
            texts = [t for t in self.telemetry.texts_since(attempt) if "arm" in t.lower()]
            reason = texts[-1] if texts else reason
            if reason is not None and reason not in reported:
                reported.add(reason)
                log.info("vehicle not armed yet: %s", reason)
            waited = time.monotonic() - t0
            settling = reason is not None and is_transient(reason)
            if waited >= (self.arm_settle_timeout_s if settling else self.arm_timeout_s):
                break
        limit = self.arm_settle_timeout_s if settling else self.arm_timeout_s
        raise ArmingError(
            f"vehicle on {self.describe()} did not arm within {limit:.0f} s (last ack {result_name(result)}): "
            + (
                f"it says {reason!r}; fix that on the vehicle, or arm from the transmitter without vehicle.arm=true"
                if reason
                else "it gave no reason; check the vehicle's pre-arm messages in a ground station"
            )
        )

    def _settle_link(self, when: str) -> None:
        """A heartbeat loss during start-up (before any command): wait for the link to be back and healthy for
        resume_healthy_s, then carry on, logging it; LinkError (nothing driven, not armed here) when it stays away."""
        with self._lock:
            self.watchdog.evaluate(time.monotonic())  # latch a loss now, not only at the streamer's next tick
            reason = self.watchdog.latched_detail if self.watchdog.latched == wd.LINK_LOST else None
        if reason is None:  # nothing latched, or a fault the run reports as it always does
            return
        t0 = time.monotonic()
        log.warning(
            "vehicle on %s: %s during start-up, before any command was sent; waiting for it %s",
            self.describe(),
            reason,
            when,
        )
        limit = self.connect_timeout_s + self.watchdog.resume_healthy_s
        if not self._wait_for(lambda: self.watchdog.clear_before_driving(time.monotonic()), limit):
            raise LinkError(
                f"the vehicle on {self.describe()} lost its heartbeat during start-up ({reason}) and the link was "
                f"not healthy again within {limit:.1f} s; "
                f"nothing was driven{' or armed' if not self._armed_by_us else ''}: "
                f"check the vehicle and the radio, then start again"
            )
        log.info(
            "vehicle on %s: heartbeat back and healthy for %.1f s after %.1f s; the loss came before any command was "
            "sent, so the run goes on %s",
            self.describe(),
            self.watchdog.resume_healthy_s,
            time.monotonic() - t0,
            when,
        )

    def _disarm(self) -> None:
        result = self.command_long(mav.MAV_CMD_COMPONENT_ARM_DISARM, [0], timeout=2.0)
        if result == mav.MAV_RESULT_ACCEPTED and self._wait_for(lambda: not self.telemetry.armed, 2.0):
            self._armed_by_us = False
            log.info("disarmed %s", self.describe())
        else:
            log.error(
                "disarm on %s not confirmed (ack %s): disarm the vehicle by hand",
                self.describe(),
                result_name(result),
            )
