"""`python -m sim.ardupilot_json` as a user runs it: starts, answers SITL, stops cleanly on Ctrl-C."""

from __future__ import annotations

import json
import re
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from sim.sitl_protocol import build_servo_packet

pytestmark = pytest.mark.slow

pytestmark = pytest.mark.timeout(120)
ROOT = Path(__file__).resolve().parents[1]


def read_line_matching(stream, pattern: str, timeout_s: float) -> re.Match:
    """The first stdout line matching pattern, read on a helper thread so the wait has a timeout."""
    found: list[re.Match] = []

    def scan() -> None:
        for line in stream:
            match = re.search(pattern, line)
            if match:
                found.append(match)
                return

    reader = threading.Thread(target=scan, daemon=True)
    reader.start()
    reader.join(timeout_s)
    assert found, f"no line matching {pattern!r} within {timeout_s} s"
    return found[0]


def test_bridge_process_answers_sitl_and_exits_cleanly_on_sigint():
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sim.ardupilot_json",
            "--port",
            "0",
            "--camera-port",
            "0",
            "--start",
            "0",
            "0",
            "1.57",
            "--log-level",
            "WARNING",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        ready = read_line_matching(
            proc.stdout, r"ready: udp 127\.0\.0\.1:(\d+), camera (http://\S+), physics 240 Hz", 60
        )
        assert ready.group(2).endswith("/stream.mjpg")
        world = read_line_matching(
            proc.stdout,
            r"goal at \(.*\) m, served at (http://\S+/world\.json); start SITL with --home (\S+)",
            5,
        )
        assert world.group(1) == ready.group(2).replace("stream.mjpg", "world.json")
        assert world.group(2) == "47.397742,8.545594,488,0"
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sitl:
            sitl.settimeout(5.0)
            for k in range(3):
                sitl.sendto(build_servo_packet(1200, k, [1500] * 16), ("127.0.0.1", int(ready.group(1))))
                reply = json.loads(sitl.recv(4096))
        assert reply["timestamp"] == pytest.approx(3 / 1200)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=15) == 0
        assert "SITL JSON bridge stopped" in proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)


def test_bad_pwm_range_is_a_clear_usage_error():
    result = subprocess.run(
        [sys.executable, "-m", "sim.ardupilot_json", "--steering", "2000,1500,1000"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "min < trim < max" in result.stderr
