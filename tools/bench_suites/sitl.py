"""SITL bridge benchmark: the JSON bridge's lockstep frame rate against SITL's default 1200 Hz, with
the camera streamed to an OpenCV reader, against the physics-only floor (no network, no camera).

The bridge runs as its own process (`python -m sim.ardupilot_json`), as users run it; this process
plays SITL: it sends a servo packet, waits for the reply, and sends the next, as fast as it can.
"""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
from omegaconf import DictConfig

from offroad_types import Command
from sim import make_sim
from sim.sitl_protocol import build_servo_packet

SITL_RATE_HZ = 1200  # SIM_RATE_HZ default (libraries/SITL/SITL.cpp)
ROOT = Path(__file__).resolve().parents[2]


def physics_floor_hz(world: str, seed: int, episode_seed: int, frames: int) -> float:
    """Physics steps per second at 1/1200 s, with the bridge's grip cadence and nothing else."""
    sim = make_sim(world=world, physics_hz=SITL_RATE_HZ, control_dt=1.0 / SITL_RATE_HZ)
    sim.reset(seed, episode_seed)
    command = Command(0.0, 0.4)
    started = time.perf_counter()
    for k in range(frames):
        sim.step_physics(command, update_grip=k % 8 == 0)
    rate = frames / (time.perf_counter() - started)
    sim.close()
    return rate


class _StreamReader:
    """Counts the frames an OpenCV VideoCapture gets from the bridge's MJPEG stream."""

    def __init__(self, url: str):
        self.url, self.frames, self._stop = url, 0, threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        capture = cv2.VideoCapture(
            self.url,
            cv2.CAP_FFMPEG,
            [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, 10000, cv2.CAP_PROP_READ_TIMEOUT_MSEC, 3000],
        )
        while not self._stop.is_set() and capture.isOpened():
            ok, _ = capture.read()
            if not ok:
                break
            self.frames += 1
        capture.release()

    def stop(self) -> int:
        self._stop.set()
        self._thread.join(timeout=10)
        return self.frames


def bridge_rate(
    world: str, seed: int, episode_seed: int, frames: int, camera_hz: float | None
) -> tuple[float, int]:
    """Lockstep frames per second through a bridge process, and camera frames OpenCV received."""
    cmd = [
        sys.executable,
        "-m",
        "sim.ardupilot_json",
        "--port",
        "0",
        "--world",
        world,
        "--seed",
        str(seed),
        "--episode-seed",
        str(episode_seed),
        "--physics-hz",
        str(SITL_RATE_HZ),
        "--log-level",
        "WARNING",
        "--camera-port",
        "0" if camera_hz else "-1",
        "--camera-hz",
        str(camera_hz or 1),
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    reader = None
    try:
        ready = _ready_line(proc, timeout_s=120)
        port, url = int(ready.group(1)), ready.group(2)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.settimeout(5.0)
        pwm = [1500] * 16
        pwm[2] = 1700
        address = ("127.0.0.1", port)
        for k in range(SITL_RATE_HZ):  # 1 s of sim time to warm up; the camera reader opens meanwhile
            sock.sendto(build_servo_packet(SITL_RATE_HZ, k, pwm), address)
            sock.recv(4096)
            if k == 0 and url != "off":
                reader = _StreamReader(url)
        seen_before = reader.frames if reader else 0
        started = time.perf_counter()
        for k in range(SITL_RATE_HZ, SITL_RATE_HZ + frames):
            sock.sendto(build_servo_packet(SITL_RATE_HZ, k, pwm), address)
            sock.recv(4096)
        rate = frames / (time.perf_counter() - started)
        sock.close()
        seen = (reader.stop() - seen_before) if reader else 0
        return rate, seen
    finally:
        if reader:
            reader.stop()
        proc.terminate()
        proc.wait(timeout=15)


def _ready_line(proc: subprocess.Popen, timeout_s: float) -> re.Match:
    found: list[re.Match] = []

    def scan() -> None:
        for line in proc.stdout:
            match = re.search(r"ready: udp \S+:(\d+), camera (\S+),", line)
            if match:
                found.append(match)
                return

    scanner = threading.Thread(target=scan, daemon=True)
    scanner.start()
    scanner.join(timeout_s)
    if not found:
        raise RuntimeError(f"the bridge did not start within {timeout_s} s")
    return found[0]


def run(cfg: DictConfig) -> list[dict]:
    world, seed, episode_seed = (
        cfg.get("world", "default"),
        int(cfg.get("seed", 0)),
        int(cfg.get("episode_seed", 0)),
    )
    frames, camera_hz = int(cfg.get("frames", 6000)), float(cfg.get("camera_hz", 10.0))
    floor = physics_floor_hz(world, seed, episode_seed, frames)
    bare, _ = bridge_rate(world, seed, episode_seed, frames, None)
    streamed, camera_frames = bridge_rate(world, seed, episode_seed, frames, camera_hz)
    sim_seconds = frames / SITL_RATE_HZ
    return [
        {
            "name": "physics-only floor (step_physics at 1/1200 s)",
            "value": floor,
            "unit": "steps/s",
            "samples": frames,
        },
        {"name": "bridge lockstep, no camera", "value": bare, "unit": "frames/s", "samples": frames},
        {
            "name": f"bridge lockstep, camera {camera_hz:g} Hz to OpenCV",
            "value": streamed,
            "unit": "frames/s",
            "samples": frames,
        },
        {"name": "bridge with camera / physics floor", "value": streamed / floor, "unit": "ratio"},
        {
            "name": "bridge with camera / SITL 1200 Hz (>= 1 keeps real time)",
            "value": streamed / SITL_RATE_HZ,
            "unit": "ratio",
        },
        {
            "name": "camera frames read by OpenCV per sim second",
            "value": camera_frames / sim_seconds,
            "unit": "Hz",
            "samples": camera_frames,
        },
    ]
