"""`python -m tools.drive` end to end: pursuit over MAVLink to a goal, Ctrl-C stops safely, and vehicle=sim."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from programs import run_tool
from pymavlink import mavutil
from rover_peer import FIRMWARE_47, RoverPeer, free_port, wait_until

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parent.parent


def drive(out_dir: Path, *overrides: str) -> subprocess.Popen:
    """Start tools.drive with the pursuit planner as a user would, writing into out_dir."""
    return subprocess.Popen(
        [sys.executable, "-m", "tools.drive", f"hydra.run.dir={out_dir}", "planner=pursuit", *overrides],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def mavlink_overrides(port: int, peer: RoverPeer) -> list[str]:
    home = peer.home
    return [
        "vehicle=mavlink",
        f"vehicle.link.url=udpin:127.0.0.1:{port}",
        "vehicle.arm=true",
        "vehicle.throttle_cap=1.0",
        f"vehicle.origin={{lat:{home.lat},lon:{home.lon},alt:{home.alt}}}",
        "print_every_s=0.5",
    ]


@pytest.mark.timeout(90)
def test_pursuit_drives_to_a_local_goal_over_mavlink(tmp_path):
    port = free_port()
    with RoverPeer(f"udpout:127.0.0.1:{port}") as peer:
        proc = drive(
            tmp_path,
            *mavlink_overrides(port, peer),
            "goal=[4.0,0.0]",
            "duration_s=30",
            "planner.throttle=0.5",
        )
        out, _ = proc.communicate(timeout=60)
        assert proc.returncode == 0, out
        assert not peer.armed
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["end_reason"] == "goal", out
    assert summary["firmware"]["version"] == "4.6.2" and summary["firmware"]["type"] == "official"
    assert "link=ok" in out and "mode=MANUAL" in out and "armed=yes" in out and "goal_dist=" in out
    assert f"results written to {tmp_path}" in out
    rows = [json.loads(line) for line in (tmp_path / "drive.jsonl").read_text().splitlines()]
    assert len(rows) > 5 and {"observation", "command", "diagnostics", "status"} <= set(rows[-1])
    assert rows[-1]["diagnostics"]["distance_to_goal"] <= 1.0
    log = mavutil.mavlink_connection(str(tmp_path / "vehicle.tlog"))
    assert log.recv_match(type="RC_CHANNELS_OVERRIDE") is not None


@pytest.mark.timeout(90)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl_c", "sigterm"])
def test_ctrl_c_stops_the_car_and_releases_it(tmp_path, signum):
    port = free_port()
    with RoverPeer(f"udpout:127.0.0.1:{port}") as peer:
        proc = drive(tmp_path, *mavlink_overrides(port, peer), "goal=[40.0,0.0]", "duration_s=60")
        assert wait_until(lambda: peer.armed and (peer.rc_input(3) or 0) > 1500, 30.0) is not None
        proc.send_signal(signum)
        out, _ = proc.communicate(timeout=20)
        assert proc.returncode == 0, out
        assert "vehicle stopped safely" in out
        assert not peer.armed and peer.rc_input(3) is None and peer.rc_input(1) is None
    assert json.loads((tmp_path / "summary.json").read_text())["end_reason"] == "interrupted"


@pytest.mark.timeout(90)
def test_drive_on_the_sim_vehicle(tmp_path):
    proc = run_tool(
        "tools.drive",
        f"hydra.run.dir={tmp_path}",
        "planner=pursuit",
        "vehicle=sim",
        "pace=false",
        "duration_s=20",
        "vehicle.sim_overrides={max_episode_steps: 10}",
        cwd=REPO,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["end_reason"] == "episode_step_limit" and summary["ticks"] == 10
    assert "mode=SIM" in out


@pytest.mark.timeout(90)
def test_link_loss_ends_the_run_at_neutral(tmp_path):
    port = free_port()
    with RoverPeer(f"udpout:127.0.0.1:{port}") as peer:
        proc = drive(tmp_path, *mavlink_overrides(port, peer), "goal=[40.0,0.0]", "duration_s=60")
        assert wait_until(lambda: peer.armed and (peer.rc_input(3) or 0) > 1500, 30.0) is not None
        peer.muted = True
        assert wait_until(lambda: peer.rc_input(3) in (1500, None), 2.0) is not None
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 0, out
        assert not peer.armed and peer.rc_input(3) is None
    assert json.loads((tmp_path / "summary.json").read_text())["end_reason"].startswith("link_lost")


@pytest.mark.timeout(90)
def test_a_parameter_under_neither_name_is_one_line_and_exit_2(tmp_path):
    port = free_port()
    with RoverPeer(f"udpout:127.0.0.1:{port}", firmware=FIRMWARE_47) as peer:
        del peer.params["MAV_GCS_SYSID"]
        proc = drive(
            tmp_path, *mavlink_overrides(port, peer), "goal=[4.0,0.0]", "vehicle.rc.param_timeout_s=0.6"
        )
        out, _ = proc.communicate(timeout=60)
        assert proc.returncode == 2, out
        assert not peer.armed
    errors = [line for line in out.splitlines() if line.startswith("tools.drive: error: ")]
    assert (
        len(errors) == 1 and "neither MAV_GCS_SYSID nor SYSID_MYGCS" in errors[0] and "4.7.0-dev" in errors[0]
    ), out
    assert "Traceback" not in out and "run ended before driving" in out
