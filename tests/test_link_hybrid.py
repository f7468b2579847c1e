"""The hybrid planner drives a Rover over MAVLink unchanged: the MJPEG camera stream in, RC overrides out.

The stream repeats one sim render, so the images say nothing about where the car goes: this checks
the plumbing (camera, estimator on telemetry, throttle and steering out, stop at the goal), with a
goal close enough that the static view cannot lead the car astray.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from rover_peer import RoverPeer, free_port
from sim.mjpeg_server import MjpegServer
from sim.simulator import OffroadSim
from test_link_drive import mavlink_overrides

REPO = Path(__file__).resolve().parent.parent


def camera_view():
    """What the sim car's camera sees at the start of world 0 (a real render, not a test pattern)."""
    sim = OffroadSim("default")
    try:
        return sim.reset(0, 0).observation.image
    finally:
        sim.close()


@pytest.mark.timeout(180)
def test_hybrid_planner_drives_a_rover_to_a_goal_over_mavlink(tmp_path):
    image, stop = camera_view(), threading.Event()
    stream = MjpegServer(port=0)

    def publish() -> None:
        while not stop.wait(0.1):
            stream.publish(image)

    publisher = threading.Thread(target=publish, daemon=True)
    publisher.start()
    port = free_port()
    try:
        with RoverPeer(f"udpout:127.0.0.1:{port}") as peer:
            proc = subprocess.run(
                [sys.executable, "-m", "tools.drive", f"hydra.run.dir={tmp_path}", "planner=hybrid",
                 *mavlink_overrides(port, peer), f"vehicle.camera={stream.url}", "goal=[4.0,0.0]", "duration_s=60"],
                cwd=REPO, capture_output=True, text=True, timeout=150)
            assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
            assert not peer.armed
    finally:
        stop.set()
        publisher.join()
        stream.close()
    assert json.loads((tmp_path / "summary.json").read_text())["end_reason"] == "goal", proc.stdout[-2000:]
    rows = [json.loads(line)["diagnostics"] for line in (tmp_path / "drive.jsonl").read_text().splitlines()]
    driving = [d for d in rows if d["status"] == "driving"]
    assert len(driving) >= 3 and all(d["estimator_status"] in ("warming_up", "ok") for d in driving)
    assert all(k in driving[-1] for k in ("time_estimator_s", "time_steering_s", "time_nmpc_s", "theta"))
    assert rows[-1]["status"] == "at_goal"
