"""sim.visibility geometry and step-0 counting, and the tools.label_visibility CLI on a real collection."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf
from programs import run_tool
from recorded_fixtures import write_recorded_dataset

from offroad_types import EVENT_INDEX
from sim.config import load_group_config
from sim.layout import HumanPath, Layout, Obstacle
from sim.visibility import CameraFootprint, step0_obstacle_places

ROOT = Path(__file__).resolve().parents[1]
CAMERA = load_group_config("sim", "default").sensors.camera


def test_default_camera_sees_the_ground_from_0_6_m_and_50_degrees_each_side():
    fp = CameraFootprint.from_config(CAMERA)
    assert math.isclose(math.degrees(fp.half_fov_rad), 50.0)
    assert 0.55 < fp.ground_start_m < 0.65
    pose = (1.0, 2.0, math.pi / 2)  # facing +y
    assert fp.where((1.0, 5.0), pose) == "in_view"
    assert fp.where((1.0, 2.45), pose) == "under_view"
    assert fp.where((1.0, 1.0), pose) == "outside_fov"  # behind
    assert fp.where((4.0, 3.0), pose) == "outside_fov"  # 70 degrees to the right
    assert fp.where((1.8, 5.0), pose) == "in_view"  # 15 degrees to the right


def test_tilting_the_camera_down_brings_the_ground_closer():
    steep = CameraFootprint.from_config(OmegaConf.merge(CAMERA, {"tilt_down_deg": 30.0}))
    assert steep.ground_start_m < CameraFootprint.from_config(CAMERA).ground_start_m


def layout_with(obstacles, humans=()):
    return Layout(40.0, (0.0, 0.0, 0.0), (30.0, 0.0), [], [], list(obstacles), list(humans))


def test_an_obstacle_ahead_is_in_view_and_one_passed_beside_is_not():
    tree_ahead = Obstacle("tree", "trunk", 6.0, 0.0, 0.0, (0.2, 0.2, 4.0), 0)
    rock_beside = Obstacle("other_obstacle", "rock", 3.0, 0.8, 0.0, (0.3, 0.3, 0.3), 1)
    rows = 12
    pose = np.zeros((rows, 5), np.float32)
    pose[:, 0] = np.linspace(0.0, 5.5, rows)  # driving along +x
    event = np.full(rows, EVENT_INDEX["road"])
    event[10:] = EVENT_INDEX["tree"]  # near the tree at the end
    event[6] = EVENT_INDEX["other_obstacle"]  # x = 3.0: level with the rock
    counts = step0_obstacle_places(
        layout_with([tree_ahead, rock_beside]), event, pose, 0.2, [1, 2], CameraFootprint.from_config(CAMERA)
    )
    assert counts["tree"] == {"in_view": 4}  # targets 10 and 11, each reached with stride 1 and 2
    # from x = 2.5 (stride 1) the rock is 0.5 m ahead and 0.8 m aside: outside the 100-degree view
    # from x = 2.0 (stride 2) it is 1 m ahead, 0.8 m aside: 47 degrees off the camera axis, in view
    assert counts["other_obstacle"] == {"outside_fov": 1, "in_view": 1}
    assert sum(counts["human"].values()) == 0


def test_a_walking_human_is_located_where_it_was_at_the_window_start():
    # walks along y through x = 4 at 6 m/s; at t = 1 s it is right ahead of the car
    walker = HumanPath((4.0, -6.0), (4.0, 6.0), speed=6.0, phase=0.0, height=1.7, colour_seed=0)
    pose = np.zeros((6, 5), np.float32)
    pose[:, 0] = np.linspace(0.0, 2.0, 6)
    event = np.full(6, EVENT_INDEX["grass"])
    event[5] = EVENT_INDEX["human"]  # row 5, t = 1.0 s
    footprint = CameraFootprint.from_config(CAMERA)
    # stride 1: start row 4 (t = 0.8 s, camera at x = 1.9): human at (4, -1.2), 30 degrees off the axis
    assert step0_obstacle_places(layout_with([], [walker]), event, pose, 0.2, [1], footprint)["human"] == {
        "in_view": 1
    }
    # stride 3: start row 2 (t = 0.4 s, camera at x = 1.1): human at (4, -3.6), 51 degrees off the axis
    assert step0_obstacle_places(layout_with([], [walker]), event, pose, 0.2, [3], footprint)["human"] == {
        "outside_fov": 1
    }


@pytest.mark.slow
def test_cli_reports_a_collection_and_refuses_a_missing_dir(tmp_path):
    data = tmp_path / "data"
    collect = [
        sys.executable,
        "-m",
        "tools.collect",
        f"out_dir={data}",
        f"hydra.run.dir={tmp_path / 'c'}",
        "episodes=2",
        "workers=1",
        "seed=5",
        "sim.max_episode_steps=30",
        "progress=false",
    ]
    assert subprocess.run(collect, cwd=ROOT, capture_output=True, timeout=300).returncode == 0
    run = ["tools.label_visibility", f"hydra.run.dir={tmp_path / 'v'}"]
    ok = run_tool(*run, f"data_dir={data}", cwd=ROOT)
    assert ok.returncode == 0, ok.stderr
    assert "| tree |" in ok.stdout and "outside_fov" in ok.stdout
    report = json.loads((tmp_path / "v" / "visibility.json").read_text())
    assert set(report["counts"]) == {"tree", "other_obstacle", "human"} and report["strides"] == [1, 2, 3]
    manifest = json.loads((data / "manifest.json").read_text())
    obstacle_rows = sum(manifest["class_counts"][k] for k in ("tree", "other_obstacle", "human"))
    counted = sum(sum(c.values()) for c in report["counts"].values())
    assert counted <= 3 * obstacle_rows  # each labelled row is step 0 of at most one window per stride
    bad = subprocess.run(  # through a real `python -m`
        [sys.executable, "-m", *run, f"data_dir={tmp_path / 'nope'}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "does not exist" in bad.stderr
    runs = write_recorded_dataset(tmp_path / "runs", episodes=1, frames=20)
    recorded = run_tool(*run, f"data_dir={runs}", cwd=ROOT)
    assert recorded.returncode == 2 and recorded.stderr.strip().splitlines() == [
        f"tools.label_visibility: error: data_dir: {runs} holds recorded runs; label_visibility rebuilds "
        "each episode's world and needs a tools.collect dataset"
    ]
