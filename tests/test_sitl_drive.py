"""docs/sitl.md's commands, as written, drive world 0's goal through the JSON backend path.

The Rover peer plays ArduPilot SITL: a MAVLink TCP server that boots when the drive tool connects,
reads RC overrides through rover.parm's RC1/RC3 ranges and Rover's deadzone, and sends its servo
outputs to the bridge process frame by frame, as `ardurover --model JSON` does. Only ports and the
output folder are added to the documented commands.
"""

from __future__ import annotations

import json
import math
import re
import shlex
import socket
import subprocess
import sys
import urllib.request
from pathlib import Path

import h5py
import numpy as np
import pytest
from rover_cars import JsonCar
from rover_peer import RoverPeer, free_port, wait_until
from test_sitl_cli import read_line_matching

from offroad_types import GeoOrigin

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "sitl.md").read_text()


def documented(prefix: str) -> list[list[str]]:
    """Every command line in docs/sitl.md that starts with `prefix`, split into arguments."""
    return [shlex.split(line.strip()) for line in DOC.splitlines() if line.strip().startswith(prefix)]


def documented_home() -> GeoOrigin:
    """The --home of the documented ardurover command."""
    (command,) = documented("build/sitl/bin/ardurover")
    lat, lon, alt, _ = command[command.index("--home") + 1].split(",")
    return GeoOrigin(float(lat), float(lon), float(alt))


@pytest.fixture
def bridge():
    """The documented bridge command on free ports; yields (udp port, http port)."""
    (command,) = documented("python -m sim.ardupilot_json")
    udp, http = free_port(), free_port(socket.SOCK_STREAM)
    proc = subprocess.Popen(
        [sys.executable, *command[1:], "--port", str(udp), "--camera-port", str(http)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        read_line_matching(proc.stdout, r"SITL JSON bridge ready", 90)
        yield udp, http
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def published_world(bridge_ports: tuple[int, int]) -> dict:
    """The bridge's /world.json: goal, start and car pose in local ENU metres."""
    return json.loads(
        urllib.request.urlopen(f"http://127.0.0.1:{bridge_ports[1]}/world.json", timeout=5).read()
    )


def drive_documented(
    command: list[str],
    bridge_ports: tuple[int, int],
    out: Path,
    goal: tuple[float, float] | None = None,
    extra: tuple[str, ...] = (),
    **peer_kwargs,
) -> tuple[str, dict, float]:
    """Run a documented drive command against the peer-as-SITL; (output, summary, distance from goal at rest).

    `goal` (local ENU metres) overrides the published goal, as `goal=[x,y]` does for a user; `extra`
    are further overrides."""
    udp, http = bridge_ports
    world = published_world(bridge_ports)
    if goal is not None:
        world["goal"] = {"x": goal[0], "y": goal[1]}
    extra = [*extra, *([] if goal is None else [f"goal=[{goal[0]:.3f},{goal[1]:.3f}]"])]
    mavlink = free_port(socket.SOCK_STREAM)
    with RoverPeer(
        f"tcpin:127.0.0.1:{mavlink}", car=JsonCar(udp), home=documented_home(), **peer_kwargs
    ) as peer:
        proc = subprocess.run(
            [
                sys.executable,
                *command[1:],
                f"hydra.run.dir={out}",
                f"vehicle.link.url=tcp:127.0.0.1:{mavlink}",
                f"vehicle.camera=http://127.0.0.1:{http}/stream.mjpg",
                f"vehicle.world_url=http://127.0.0.1:{http}/world.json",
                *extra,
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=150,
        )
        output = proc.stdout + proc.stderr
        assert proc.returncode == 0, output[-3000:]
        assert not peer.armed
        assert wait_until(lambda: math.hypot(*peer.truth().velocity[:2]) < 0.05, 10.0) is not None, (
            "the car comes to rest"
        )
        x, y = peer.truth().position[:2]
    rest = math.hypot(x - world["goal"]["x"], y - world["goal"]["y"])
    return output, json.loads((out / "summary.json").read_text()), rest


@pytest.mark.timeout(300)
def test_documented_pursuit_reaches_the_published_goal_and_rests_there(bridge, tmp_path):
    (command,) = [c for c in documented("python -m tools.drive vehicle=sitl") if "planner=pursuit" in c]
    assert not any(a.startswith(("goal=", "vehicle.throttle_cap", "vehicle.rc")) for a in command)
    output, summary, rest = drive_documented(
        command,
        bridge,
        tmp_path,
        extra=("record=true",),
        prearm_s=3.0,
        prearm_text="PreArm: Accels inconsistent",
    )
    assert summary["end_reason"] == "goal", output[-3000:]
    recorded_frames_follow_the_ticks(tmp_path / "dataset", period=0.2)
    assert rest < 1.5, f"came to rest {rest:.2f} m from the goal"
    assert re.search(
        r"RC mapping from the vehicle: steering RC1 1000/1500/2000 dz 30, throttle RC3 1000/1500/2000 dz 30",
        output,
    )
    assert "vehicle not armed yet: PreArm: Accels inconsistent" in output


@pytest.mark.timeout(300)
def test_documented_learned_planner_reaches_the_published_goal_and_rests_there(bridge, tmp_path):
    (command,) = [c for c in documented("python -m tools.drive vehicle=sitl") if "planner=sampling" in c]
    output, summary, rest = drive_documented(command, bridge, tmp_path)
    assert summary["end_reason"] == "goal", output[-3000:]
    assert rest < 1.5, f"came to rest {rest:.2f} m from the goal"


def recorded_frames_follow_the_ticks(record_dir: Path, period: float) -> None:
    """The recorded run's camera frames and telemetry are each within one control period of their tick."""
    (shard,) = sorted((record_dir / "shards").glob("*.h5"))
    with h5py.File(shard, "r") as f:
        ticks, image, telemetry = (f[k][:] for k in ("timestamps", "image_time", "telemetry_time"))
        mean_brightness = f["images"][:].reshape(len(ticks), -1).mean(axis=1)
    framed = np.isfinite(image)
    assert framed[1:].all(), "every tick after the first has a camera frame"
    assert np.all(ticks[framed] - image[framed] < period) and np.all(image[framed] <= ticks[framed] + 1e-6)
    assert np.all(np.abs(ticks - telemetry) < period)
    assert (mean_brightness[framed] > 10).all(), "the frames are the bridge's camera, not blank"
