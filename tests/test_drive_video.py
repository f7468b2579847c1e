"""`video=true`: tools.drive writes drive.mp4, one frame per tick, on the sim and over MAVLink (also when
interrupted), and drive_plan.png; a video value that is not a bool is one line naming the key, exit 2."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from omegaconf import OmegaConf
from programs import run_tool
from rover_peer import RoverPeer, free_port, wait_until

from sim.simulator import OffroadSim
from tools.driving.video import SCALE, GroundProjection

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]


def drive(out_dir: Path, *overrides: str) -> subprocess.Popen:
    """Start tools.drive as a user would, writing into out_dir."""
    return subprocess.Popen(
        [sys.executable, "-m", "tools.drive", f"hydra.run.dir={out_dir}", "print_every_s=0", *overrides],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def frames_of(path: Path) -> list[np.ndarray]:
    """Every frame OpenCV decodes from the video."""
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened(), path
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    return frames


def ticks_of(run_dir: Path) -> int:
    """The ticks of the run, as summary.json counts them; drive.jsonl holds one line each."""
    ticks = json.loads((run_dir / "summary.json").read_text())["ticks"]
    assert len((run_dir / "drive.jsonl").read_text().splitlines()) == ticks
    return ticks


def test_paths_are_drawn_where_the_sim_renders_the_ground(empty_world_cfg):
    """Car-frame ground points land within a pixel of where PyBullet's own view and projection put them."""
    sim = OffroadSim(empty_world_cfg, "default")
    try:
        sim.reset(0, 0)
        state = sim.car_state()
        view = np.array(sim.camera.view_matrix(state)).reshape(4, 4).T
        proj = np.array(sim.camera.projection).reshape(4, 4).T
        ground = sim.world_for(0)[1].ground_top
        points = np.array([[1.0, 0.0], [2.0, 0.5], [4.0, -1.0], [8.0, 2.0]])
        c, s = np.cos(state.yaw), np.sin(state.yaw)
        expected = []
        for x, y in points:
            wx, wy = state.position[0] + c * x - s * y, state.position[1] + s * x + c * y
            clip = proj @ view @ np.array([wx, wy, ground(wx, wy), 1.0])
            ndc = clip[:3] / clip[3]
            expected.append(((ndc[0] + 1) * 64, (1 - ndc[1]) * 36 - 1))  # docs/camera.md's pixel convention
    finally:
        sim.close()
    projection = GroundProjection.from_vehicle(OmegaConf.load(REPO / "conf" / "vehicle" / "sim.yaml"))
    drawn = [projection.pixels(np.array([[p * 0.999, p]]), (72, 128, 3))[0][-1] for p in points]
    assert np.abs(np.array(drawn) - expected).max() < 1.0


@pytest.mark.timeout(120)
def test_sim_drive_writes_one_frame_per_tick(tmp_path):
    proc = drive(tmp_path, "vehicle=sim", "planner=hybrid", "pace=false", "duration_s=3", "video=true")
    out, err = proc.communicate(timeout=110)
    assert proc.returncode == 0, err
    frames = frames_of(tmp_path / "drive.mp4")
    assert len(frames) == ticks_of(tmp_path) == 15  # 3 s at 5 Hz
    assert {frame.shape for frame in frames} == {(72 * SCALE, 128 * SCALE, 3)}
    assert min(float(frame.mean()) for frame in frames) > 20  # the camera image, not a black frame
    capture = cv2.VideoCapture(str(tmp_path / "drive.mp4"))
    assert capture.get(cv2.CAP_PROP_FPS) == pytest.approx(5.0)
    capture.release()
    still = cv2.imread(str(tmp_path / "drive_plan.png"))
    assert still is not None and still.shape == frames[0].shape


@pytest.mark.timeout(120)
def test_interrupted_mavlink_drive_leaves_a_playable_video(tmp_path):
    port = free_port()
    with RoverPeer(f"udpout:127.0.0.1:{port}") as peer:
        home = peer.home
        proc = drive(
            tmp_path,
            "planner=pursuit",
            "vehicle=mavlink",
            f"vehicle.link.url=udpin:127.0.0.1:{port}",
            "vehicle.arm=true",
            f"vehicle.origin={{lat:{home.lat},lon:{home.lon},alt:{home.alt}}}",
            "goal=[40.0,0.0]",
            "duration_s=60",
            "video=true",
        )
        assert wait_until(lambda: peer.armed and (peer.rc_input(3) or 0) > 1500, 30.0) is not None
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        assert not peer.armed
    assert json.loads((tmp_path / "summary.json").read_text())["end_reason"] == "interrupted"
    frames = frames_of(tmp_path / "drive.mp4")
    ticks = ticks_of(tmp_path)
    assert ticks >= 3 and len(frames) == ticks
    assert {frame.shape for frame in frames} == {
        (120 * SCALE, 160 * SCALE, 3)
    }  # conf/vehicle/mavlink.yaml's size


@pytest.mark.parametrize("value", ["maybe", "1"])
def test_a_video_value_that_is_not_a_bool_is_one_line(tmp_path, value):
    if value == "maybe":  # through a real `python -m`
        proc = drive(tmp_path, "vehicle=sim", "planner=pursuit", f"video={value}")
        _, err = proc.communicate(timeout=60)
    else:
        proc = run_tool(
            "tools.drive",
            f"hydra.run.dir={tmp_path}",
            "print_every_s=0",
            "vehicle=sim",
            "planner=pursuit",
            f"video={value}",
            cwd=REPO,
        )
        err = proc.stderr
    assert proc.returncode == 2, err
    shown = "'maybe'" if value == "maybe" else "1"
    assert err.strip() == f"tools.drive: error: video must be true or false, got {shown}"
    assert not (tmp_path / "drive.mp4").exists() and not (tmp_path / "drive.jsonl").exists()
