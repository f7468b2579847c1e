"""The sim camera from an OpenCV calibration file: the formats it reads, what it refuses, and that a
world point lands on the pixel cv2.projectPoints predicts (off-centre principal point, lens distortion)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pybullet as p
import pytest
from programs import run_tool

from sim.calibration import KEY, Intrinsics, load_calibration
from sim.config import load_group_config
from sim.layout import Layout, Road
from sim.sensors import camera_record
from sim.simulator import OffroadSim

ROOT = Path(__file__).resolve().parents[1]
K = np.array([[200.0, 0.0, 180.0], [0.0, 195.0, 100.0], [0.0, 0.0, 1.0]])  # off-centre principal point
DIST = np.array([-0.28, 0.09, 0.0015, -0.002, -0.01])  # barrel, with tangential terms
SIZE = (320, 240)


def write_filestorage(path: Path, k=K, dist=DIST, size=SIZE) -> Path:
    """A calibration as cv2.FileStorage writes it (the %YAML:1.0 / !!opencv-matrix format)."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", size[0])
    fs.write("image_height", size[1])
    fs.write("camera_matrix", np.asarray(k, dtype=np.float64))
    fs.write("distortion_coefficients", np.asarray(dist, dtype=np.float64).reshape(1, -1))
    fs.release()
    return path


def write_json(path: Path, **changes) -> Path:
    data = {
        "image_width": SIZE[0],
        "image_height": SIZE[1],
        "camera_matrix": K.tolist(),
        "distortion_coefficients": DIST.tolist(),
        **changes,
    }
    path.write_text(json.dumps(data))
    return path


def test_filestorage_yaml_plain_json_and_ros_yaml_read_the_same(tmp_path):
    stored = load_calibration(write_filestorage(tmp_path / "cam.yaml"))
    assert stored == load_calibration(write_json(tmp_path / "cam.json"))
    ros = tmp_path / "ros.yaml"
    ros.write_text(
        f"image_width: 320\nimage_height: 240\ncamera_matrix: {{rows: 3, cols: 3, data: {K.ravel().tolist()}}}\n"
        f"distortion_coefficients: {{rows: 1, cols: 5, data: {DIST.tolist()}}}\n"
    )
    assert stored == load_calibration(ros)
    assert stored == Intrinsics(320, 240, 200.0, 195.0, 180.0, 100.0, tuple(DIST))


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"camera_matrix": [[200.0, 0.0, 180.0], [0.0, 195.0, 100.0]]}, "camera_matrix must be 3x3, got 2x3"),
        (
            {"camera_matrix": [[-200.0, 0.0, 180.0], [0.0, 195.0, 100.0], [0, 0, 1]]},
            "focal lengths must be positive",
        ),
        (
            {"camera_matrix": [[200.0, 0.0, 180.0], [0.0, 0.0, 100.0], [0, 0, 1]]},
            "focal lengths must be positive",
        ),
        ({"distortion_coefficients": [0.1, 0.0, 0.0]}, "distortion_coefficients must hold 4 or 5 numbers"),
        ({"distortion_coefficients": [0.1] * 6}, "distortion_coefficients must hold 4 or 5 numbers"),
        ({"image_width": 0}, "image_width must be a positive integer"),
        ({"image_height": None}, "has no image_height"),
        ({"distortion_coefficients": [-1.0, 0.0, 0.0, 0.0, 0.0]}, "cannot be inverted"),
    ],
)
def test_bad_calibrations_are_refused_naming_the_key(tmp_path, changes, message):
    with pytest.raises(ValueError, match=KEY) as err:
        load_calibration(write_json(tmp_path / "bad.json", **changes))
    assert message in str(err.value)


def test_a_missing_or_unreadable_file_is_refused(tmp_path):
    with pytest.raises(ValueError, match=f"{KEY}=.*nope.yaml: no such file"):
        load_calibration(tmp_path / "nope.yaml")
    garbage = tmp_path / "garbage.json"
    garbage.write_text("{not json")
    with pytest.raises(ValueError, match="cannot be read as an OpenCV calibration"):
        load_calibration(garbage)


@pytest.mark.parametrize(
    "tool, args",
    [
        ("collect", ["out_dir={out}"]),
        (
            "drive",
            [
                "vehicle=sim",
                "planner=pursuit",
                "duration_s=1",
                "hydra.run.dir={out}",
                "vehicle.sim_overrides={{sensors: {{camera: {{calibration: '{cal}'}}}}}}",
            ],
        ),
    ],
)
@pytest.mark.slow
def test_tools_refuse_a_bad_calibration_in_one_line_before_any_work(tmp_path, tool, args):
    cal = write_json(tmp_path / "bad.json", camera_matrix=[[1.0, 0.0], [0.0, 1.0]])
    out = tmp_path / "out"
    argv = [a.format(out=out, cal=cal) for a in args]
    if tool == "collect":  # through a real `python -m`, Hydra's files in tmp_path (not the repo's outputs/)
        argv += [f"sim.sensors.camera.calibration={cal}", f"hydra.run.dir={tmp_path / 'hydra'}"]
        run = subprocess.run(
            [sys.executable, "-m", f"tools.{tool}", *argv], cwd=ROOT, capture_output=True, text=True
        )
    else:
        run = run_tool(f"tools.{tool}", *argv, cwd=ROOT)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert (
        len(lines) == 1
        and lines[0].startswith(f"tools.{tool}: error: {KEY}=")
        and "camera_matrix must be 3x3" in lines[0]
    )
    assert not (out / "shards").exists()


def test_the_record_names_the_rendered_camera(tmp_path):
    plain = load_group_config("sim", "default").sensors.camera
    assert camera_record(plain) == {"width": 128, "height": 72, "fov_h_deg": 100.0, "intrinsics": None}
    calibrated = load_group_config(
        "sim", "default", {"sensors": {"camera": {"calibration": str(write_json(tmp_path / "c.json"))}}}
    )
    record = camera_record(calibrated.sensors.camera)
    assert (record["width"], record["height"]) == SIZE
    assert record["intrinsics"] == {"fx": 200.0, "fy": 195.0, "cx": 180.0, "cy": 100.0, "dist": DIST.tolist()}
    assert record["fov_h_deg"] == pytest.approx(
        np.degrees(np.arctan(180.5 / 200) + np.arctan(139.5 / 200)), abs=1e-4
    )


def marker_errors(world_cfg, calibration: Path, dist: np.ndarray) -> list[float]:
    """Pixel distance between a small marker's rendered centroid and cv2.projectPoints of its centre, over a 3x3
    grid."""
    camera = {"calibration": str(calibration), "noise_std": 0.0, "height_m": 1.5, "tilt_down_deg": 0.0}
    sim = OffroadSim(world_cfg, load_group_config("sim", "default", {"sensors": {"camera": camera}}))
    try:
        sim.add_world(
            7,
            Layout(
                80.0,
                (0.0, 0.0, 0.0),
                (35.0, 0.0),
                [Road(np.array([[-30.0, -30.0], [-30.0, -20.0]]), 2.0)],
                [],
            ),
        )
        sim.reset(7, 0, start=(0.0, 0.0, 0.3))
        state = sim.car_state()
        view = np.array(sim.camera.view_matrix(state)).reshape(4, 4).T  # world -> OpenGL eye
        flip = np.diag(
            [1.0, -1.0, -1.0]
        )  # OpenGL eye (x right, y up, z back) -> OpenCV (x right, y down, z forward)
        rotation, translation = flip @ view[:3, :3], flip @ view[:3, 3]
        rvec = cv2.Rodrigues(rotation)[0]
        visual = sim.client.createVisualShape(p.GEOM_SPHERE, radius=0.04, rgbaColor=[1, 0, 1, 1])
        marker = sim.client.createMultiBody(0, -1, visual, basePosition=[0, 0, -5])
        errors = []
        for u in (0.12, 0.5, 0.88):
            for v in (0.12, 0.5, 0.88):
                pixel = np.array([[[u * SIZE[0], v * SIZE[1]]]])
                ray = cv2.undistortPoints(
                    pixel, K, dist, criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
                ).ravel()
                point_cam = 1.8 * np.array([ray[0], ray[1], 1.0])
                point = rotation.T @ (point_cam - translation)
                sim.client.resetBasePositionAndOrientation(marker, point.tolist(), [0, 0, 0, 1])
                image = sim.camera.render(state, sim.world.light_direction, sim.rng).astype(float)
                r, g, b = image[..., 0], image[..., 1], image[..., 2]
                weight = (np.minimum(r, b) - g > 60).astype(float)  # the magenta marker, whatever its shading
                assert weight.sum() > 0, f"marker not seen at {u, v}"
                rows, cols = np.indices(weight.shape)
                seen = np.array([(cols * weight).sum(), (rows * weight).sum()]) / weight.sum()
                expected = cv2.projectPoints(point.reshape(1, 3), rvec, translation, K, dist)[0].ravel()
                errors.append(float(np.linalg.norm(seen - expected)))
        return errors
    finally:
        sim.close()


@pytest.mark.parametrize("dist", [np.zeros(5), DIST], ids=["pinhole", "distorted"])
@pytest.mark.slow
def test_a_world_point_lands_where_projectpoints_puts_it(tmp_path, empty_world_cfg, dist):
    calibration = write_filestorage(tmp_path / "cam.yaml", dist=dist)
    errors = marker_errors(empty_world_cfg, calibration, dist)
    assert max(errors) < 0.75, errors  # measured: 0.17 px (pinhole) and 0.29 px (distorted)


def test_the_image_has_the_calibrations_size(tmp_path, empty_world_cfg):
    calibration = write_json(tmp_path / "c.json")
    sim = OffroadSim(
        empty_world_cfg,
        load_group_config("sim", "default", {"sensors": {"camera": {"calibration": str(calibration)}}}),
    )
    try:
        sim.add_world(
            7,
            Layout(
                80.0,
                (0.0, 0.0, 0.0),
                (35.0, 0.0),
                [Road(np.array([[-30.0, -30.0], [-30.0, -20.0]]), 2.0)],
                [],
            ),
        )
        image = sim.reset(7, 0).observation.image
    finally:
        sim.close()
    assert image.shape == (SIZE[1], SIZE[0], 3) and image.dtype == np.uint8


@pytest.mark.slow
def test_a_calibration_of_the_fov_camera_renders_its_images(tmp_path, empty_world_cfg):
    """fx = fy = (W/2) / tan(fov_h/2), cx = W/2, cy = H/2 - 1 is the FOV camera in TinyRenderer's pixel convention."""
    fx = 64 / np.tan(np.radians(50.0))
    calibration = write_json(
        tmp_path / "fov.json",
        image_width=128,
        image_height=72,
        distortion_coefficients=[0.0] * 5,
        camera_matrix=[[fx, 0.0, 64.0], [0.0, fx, 35.0], [0.0, 0.0, 1.0]],
    )
    images = []
    for camera in ({}, {"calibration": str(calibration)}):
        sim = OffroadSim(
            empty_world_cfg, load_group_config("sim", "default", {"sensors": {"camera": camera}})
        )
        try:
            sim.add_world(
                7,
                Layout(
                    80.0,
                    (0.0, 0.0, 0.0),
                    (35.0, 0.0),
                    [Road(np.array([[-30.0, -30.0], [-30.0, 10.0]]), 2.0)],
                    [],
                ),
            )
            images.append(sim.reset(7, 0, start=(-28.0, -10.0, 1.2)).observation.image.astype(int))
        finally:
            sim.close()
    assert np.mean(images[0] != images[1]) < 0.001


def test_a_recorded_sim_drive_names_the_calibrated_camera(tmp_path):
    from omegaconf import OmegaConf

    from tools.recorder.camera import camera_geometry

    calibration = write_json(tmp_path / "c.json")
    vehicle = OmegaConf.create({"sim_overrides": {"sensors": {"camera": {"calibration": str(calibration)}}}})
    assert camera_geometry(vehicle) == camera_record(
        load_group_config("sim", "default", vehicle.sim_overrides).sensors.camera
    )
    assert camera_geometry(vehicle)["intrinsics"]["fx"] == 200.0
