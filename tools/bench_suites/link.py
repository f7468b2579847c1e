"""Benchmark of the MAVLink link: command() -> bytes on the wire, and telemetry throughput under command load.

A fake vehicle on a raw loopback UDP socket sends heartbeats and telemetry at a fixed rate
and reads what the link sends, so the figures measure the link, not a peer's physics.
"""

from __future__ import annotations

import socket
import statistics
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from vehicle_link.mavlink import MavlinkVehicle


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class FakeVehicle:
    """Loopback UDP endpoint speaking as vehicle 1: heartbeats at 4 Hz plus telemetry at `rate_hz`."""

    def __init__(self, link_port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.target = ("127.0.0.1", link_port)
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.telemetry_sent = 0
        self.packets_sent = 0  # telemetry plus heartbeats
        self.overrides_received = 0
        self.rate_hz = 0.0
        self._stop = threading.Event()
        self._sender = threading.Thread(target=self._send_loop, daemon=True)
        self._reader: threading.Thread | None = None
        self._telemetry = [
            self.mav.global_position_int_encode(0, 473977420, 85455940, 488000, 0, 10, 20, 0, 9000).pack(
                self.mav
            ),
            self.mav.attitude_encode(0, 0.01, 0.02, 1.57, 0.0, 0.0, 0.1).pack(self.mav),
            self.mav.scaled_imu_encode(0, 10, 0, -1000, 0, 0, 100, 0, 0, 0).pack(self.mav),
            self.mav.vfr_hud_encode(0.0, 1.0, 90, 30, 0.0, 0.0).pack(self.mav),
            self.mav.sys_status_encode(0, 0, 0, 200, 12100, 1500, 90, 0, 0, 0, 0, 0, 0).pack(self.mav),
        ]
        self._heartbeat = self.mav.heartbeat_encode(10, 3, 1, 0, 3).pack(self.mav)

    def start(self) -> None:
        """Start sending heartbeats (and telemetry once rate_hz > 0)."""
        self._sender.start()

    def start_reader(self) -> None:
        """Count RC_CHANNELS_OVERRIDE packets arriving from the link in a thread."""
        self._reader = threading.Thread(target=self._read_loop, daemon=True)
        self._reader.start()

    def close(self) -> None:
        """Stop the threads and close the socket."""
        self._stop.set()
        self._sender.join(timeout=5)
        if self._reader is not None:
            self._reader.join(timeout=5)
        self.sock.close()

    def wait_override(self, steer_pwm: int, timeout: float = 0.5) -> float | None:
        """perf_counter time when an override with chan1 == steer_pwm arrived, None on timeout."""
        self.sock.settimeout(timeout)
        end = time.perf_counter() + timeout
        while time.perf_counter() < end:
            try:
                data, _ = self.sock.recvfrom(4096)
            except TimeoutError:
                return None
            arrived = time.perf_counter()
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() == "RC_CHANNELS_OVERRIDE" and msg.chan1_raw == steer_pwm:
                    return arrived
        return None

    def drain(self) -> None:
        """Discard whatever is queued on the socket."""
        self.sock.setblocking(False)
        try:
            while True:
                self.sock.recvfrom(4096)
        except BlockingIOError:
            pass
        finally:
            self.sock.setblocking(True)

    def _send_loop(self) -> None:
        next_hb = next_tm = time.perf_counter()
        i = 0
        while not self._stop.is_set():
            now = time.perf_counter()
            if now >= next_hb:
                self.sock.sendto(self._heartbeat, self.target)
                self.packets_sent += 1
                next_hb += 0.25
            if self.rate_hz > 0:
                while now >= next_tm:
                    self.sock.sendto(self._telemetry[i % len(self._telemetry)], self.target)
                    self.telemetry_sent += 1
                    self.packets_sent += 1
                    i += 1
                    next_tm += 1.0 / self.rate_hz
            else:
                next_tm = now
            time.sleep(0.002)

    def _read_loop(self) -> None:
        self.sock.settimeout(0.1)
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(4096)
            except (TimeoutError, OSError):
                continue
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() == "RC_CHANNELS_OVERRIDE":
                    self.overrides_received += 1


def _vehicle(port: int) -> MavlinkVehicle:
    return MavlinkVehicle(
        mode=None,
        telemetry_rates_hz={},
        require_fix=False,
        throttle_cap=1.0,
        link={"url": f"udpin:127.0.0.1:{port}", "connect_timeout_s": 5.0},
        watchdog={"planner_deadline_s": 5.0},
    )


@contextmanager
def _linked() -> Iterator[tuple[FakeVehicle, MavlinkVehicle]]:
    """A started fake vehicle and a link connected to it; both closed on exit."""
    port = _free_port()
    fake = FakeVehicle(port)
    fake.start()
    vehicle = _vehicle(port)
    try:
        vehicle.start()
        yield fake, vehicle
    finally:
        vehicle.close()
        fake.close()


def _latency_rows(samples: int) -> list[dict]:
    with _linked() as (fake, vehicle):
        latencies = []
        for i in range(samples):
            steer = -0.9 + 1.8 * (i % 97) / 96.0
            fake.drain()
            t0 = time.perf_counter()
            vehicle.command(steer, 0.3)
            arrived = fake.wait_override(vehicle.steer_map.to_pwm(-steer))
            if arrived is not None:
                latencies.append((arrived - t0) * 1e3)
            time.sleep(0.01)
    ms = sorted(latencies)
    return [
        {"name": "command_latency_p50", "value": statistics.median(ms), "unit": "ms", "samples": len(ms)},
        {
            "name": "command_latency_p95",
            "value": ms[int(0.95 * (len(ms) - 1))],
            "unit": "ms",
            "samples": len(ms),
        },
        {"name": "command_latency_max", "value": ms[-1], "unit": "ms", "samples": len(ms)},
    ]


def _throughput_rows(rate_hz: float, duration_s: float, command_hz: float) -> list[dict]:
    with _linked() as (fake, vehicle):
        fake.start_reader()
        base_rx, base_tx, base_packets = vehicle.counters["received"], fake.telemetry_sent, fake.packets_sent
        base_overrides = fake.overrides_received
        fake.rate_hz = rate_hz
        t0 = time.perf_counter()
        lags, times = [], []
        next_cmd = t0
        while time.perf_counter() - t0 < duration_s:
            vehicle.command(0.1, 0.2)
            next_cmd += 1.0 / command_hz
            time.sleep(max(0.0, next_cmd - time.perf_counter()))
            times.append(time.perf_counter() - t0)
            lags.append((fake.packets_sent - base_packets) - (vehicle.counters["received"] - base_rx))
        elapsed = time.perf_counter() - t0
        fake.rate_hz = 0.0
        time.sleep(0.3)
        sent = fake.telemetry_sent - base_tx
        received = vehicle.counters["received"] - base_rx - (fake.packets_sent - base_packets - sent)
        overrides = fake.overrides_received - base_overrides
    slope = float(np.polyfit(times, lags, 1)[0]) if len(times) > 2 else 0.0
    tag = f"{rate_hz:g}Hz"
    return [
        {
            "name": f"telemetry_rx_rate@{tag}",
            "value": received / elapsed,
            "unit": "msg/s",
            "sent": sent,
            "received": received,
        },
        {"name": f"telemetry_lost@{tag}", "value": max(0, sent - received), "unit": "msgs", "sent": sent},
        {"name": f"telemetry_backlog_max@{tag}", "value": max(lags), "unit": "msgs"},
        {"name": f"telemetry_backlog_growth@{tag}", "value": slope, "unit": "msg/s"},
        {
            "name": f"override_rate_under_load@{tag}",
            "value": overrides / elapsed,
            "unit": "Hz",
            "command_hz": command_hz,
        },
    ]


def run(cfg) -> list[dict]:
    """Rows: command latency percentiles, then per telemetry rate: rx rate, loss, backlog, override rate."""
    get = cfg.get if hasattr(cfg, "get") else (lambda key, default: default)
    rows = _latency_rows(int(get("latency_samples", 200)))
    for rate in list(get("telemetry_rates_hz", [200, 1000])):
        rows += _throughput_rows(float(rate), float(get("duration_s", 5.0)), float(get("command_hz", 20.0)))
    return rows
