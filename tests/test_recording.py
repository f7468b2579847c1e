"""`tools.drive ... record=true`: drives on the sim and over MAVLink written as datasets (docs/dataset.md,
"Recorded runs"), appended run after run, kept whole through Ctrl-C, SIGTERM and SIGKILL, bad record_dirs refused."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
from omegaconf import OmegaConf
from programs import run_tool
from rover_peer import RoverPeer, free_port, wait_until

from planner.learning.shards import load_dataset
from tools.recorder.camera import camera_geometry
from tools.recorder.journal import JournalWriter, is_live, row_dtype

REPO = Path(__file__).resolve().parent.parent
CONTRACT_FIELDS = (
    "images",
    "actions",
    "timestamps",
    "event",
    "collision",
    "bumpiness",
    "bumpy",
    "pose",
    "speed",
    "gps",
    "imu_accel",
    "imu_gyro",
    "image_time",
    "telemetry_time",
    "imu_vertical_rms",
    "imu_samples",
)
SIM_STEPS = ["vehicle=sim", "pace=false", "duration_s=20", "vehicle.sim_overrides={max_episode_steps: 8}"]


def drive(out_dir: Path, *overrides: str) -> subprocess.Popen:
    """tools.drive with the pursuit planner and record=true, as a user would start it.

    Its temporary files go into out_dir/tmp, so that a killed run's (the sim's assets) are removed with tmp_path.
    """
    (out_dir / "tmp").mkdir(parents=True, exist_ok=True)
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tools.drive",
            f"hydra.run.dir={out_dir}",
            "planner=pursuit",
            "record=true",
            *overrides,
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "TMPDIR": str(out_dir / "tmp")},
    )


def drive_here(out_dir: Path, *overrides: str) -> subprocess.CompletedProcess:
    """drive()'s run inside this process, for the runs that end by themselves (the sim's temporary files go in
    this process's own folder, removed when it ends)."""
    return run_tool(
        "tools.drive", f"hydra.run.dir={out_dir}", "planner=pursuit", "record=true", *overrides, cwd=REPO
    )


def finished(proc: subprocess.Popen, timeout: float = 120) -> str:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out + err
    return out


def jsonl(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "drive.jsonl").read_text().splitlines()]


def shard(path: Path) -> tuple[dict, dict]:
    with h5py.File(path, "r") as f:
        return {k: f[k][()] for k in f}, dict(f.attrs)


@pytest.mark.timeout(300)
@pytest.mark.slow
def test_sim_drives_append_to_one_dataset(tmp_path):
    data = tmp_path / "data"
    done = drive_here(tmp_path / "run0", *SIM_STEPS, f"record_dir={data}")
    assert done.returncode == 0, done.stdout + done.stderr
    out = done.stdout
    assert "rec=1 frames" in out and f"recorded 8 frames to {data / 'shards' / 'episode_000000.h5'}" in out
    arrays, attrs = shard(data / "shards" / "episode_000000.h5")
    rows = jsonl(tmp_path / "run0")
    assert {name: arrays[name].shape[0] for name in CONTRACT_FIELDS} == {
        name: len(rows) for name in CONTRACT_FIELDS
    }
    assert arrays["images"].shape[1:] == (72, 128, 3) and arrays["images"].dtype == np.uint8
    sent = np.array([[r["command"]["steer"], r["command"]["throttle"]] for r in rows], np.float32)
    np.testing.assert_array_equal(arrays["actions"], sent)
    np.testing.assert_allclose(arrays["timestamps"], [r["t"] for r in rows], atol=1e-4)
    assert np.all(arrays["image_time"] <= arrays["timestamps"]) and np.all(
        arrays["telemetry_time"] <= arrays["timestamps"]
    )
    assert (arrays["event"] == -1).all() and set(np.unique(arrays["collision"])) <= {0, 1}
    assert (
        arrays["imu_samples"][0] == 0 and (arrays["imu_samples"][1:] == 48).all()
    )  # 240 Hz physics, 5 Hz control
    assert np.isfinite(arrays["imu_vertical_rms"][1:]).all() and np.isfinite(arrays["bumpiness"]).all()
    np.testing.assert_allclose(
        arrays["gps"], [[r["observation"]["lat"], r["observation"]["lon"]] for r in rows]
    )
    assert attrs["source"] == "recorded" and attrs["vehicle"] == "sim" and attrs["episode_index"] == 0
    assert json.loads(attrs["camera"]) == {"width": 128, "height": 72, "fov_h_deg": 100.0, "intrinsics": None}
    assert json.loads(attrs["labels"]) == {
        "collision": "sensors",
        "bumpiness": "sensors",
        "bumpy": "sensors",
        "pose": "sim",
        "event": None,
    }
    assert attrs["end_reason"] == "step_limit" and attrs["dt"] == pytest.approx(0.2) and "started_at" in attrs

    done = drive_here(tmp_path / "run1", *SIM_STEPS, f"record_dir={data}", "vehicle.episode_seed=1")
    assert done.returncode == 0, done.stdout + done.stderr
    manifest = json.loads((data / "manifest.json").read_text())
    assert manifest["source"] == "recorded" and manifest["episodes"] == 2 and manifest["samples"] == 16
    assert (
        manifest["unlabelled"] == 16 and sum(manifest["class_counts"].values()) == 0 and manifest["complete"]
    )
    assert manifest["camera"]["fov_h_deg"] == 100.0 and manifest["image_shape"] == [72, 128, 3]
    info = load_dataset(data)
    assert [ep.index for ep in info.episodes] == [0, 1] and [ep.length for ep in info.episodes] == [8, 8]
    assert sorted(p.name for p in (data / "shards").iterdir()) == ["episode_000000.h5", "episode_000001.h5"]


@pytest.mark.timeout(180)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl_c", "sigterm"])
@pytest.mark.slow
def test_interrupted_run_keeps_every_frame(tmp_path, signum):
    proc = drive(tmp_path, "vehicle=sim", "duration_s=60")  # paced at 5 Hz
    assert (
        wait_until(lambda: (tmp_path / "drive.jsonl").exists() and len(jsonl(tmp_path)) >= 4, 90.0)
        is not None
    )
    proc.send_signal(signum)
    finished(proc)
    arrays, attrs = shard(tmp_path / "dataset" / "shards" / "episode_000000.h5")
    assert attrs["end_reason"] == "interrupted" and len(arrays["images"]) == len(jsonl(tmp_path)) >= 4
    assert not list((tmp_path / "dataset" / "shards").glob("*.journal"))


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_killed_run_is_finalised_by_the_next_recording(tmp_path):
    data = tmp_path / "data"
    proc = drive(tmp_path / "killed", "vehicle=sim", "duration_s=60", f"record_dir={data}")
    assert (
        wait_until(
            lambda: (tmp_path / "killed" / "drive.jsonl").exists() and len(jsonl(tmp_path / "killed")) >= 4,
            90.0,
        )
        is not None
    )
    proc.kill()
    proc.communicate(timeout=30)
    assert list(
        (tmp_path / "killed" / "tmp").glob("offroad_*")
    )  # what SIGKILL leaves behind stays in tmp_path
    journal = data / "shards" / "episode_000000.journal"
    assert journal.is_dir() and not is_live(journal) and not (data / "shards" / "episode_000000.h5").exists()
    lines = len(jsonl(tmp_path / "killed"))

    finished(drive(tmp_path / "next", *SIM_STEPS, f"record_dir={data}"))
    arrays, attrs = shard(data / "shards" / "episode_000000.h5")
    assert attrs["end_reason"] == "killed" and abs(len(arrays["images"]) - lines) <= 1
    assert np.all(np.diff(arrays["timestamps"]) > 0) and not journal.exists()
    assert shard(data / "shards" / "episode_000001.h5")[1]["episode_index"] == 1
    assert json.loads((data / "manifest.json").read_text())["samples"] == len(arrays["images"]) + 8


@pytest.mark.slow
def test_finalize_cli_drops_a_torn_record(tmp_path):
    shape = (4, 6, 3)
    meta = {
        "vehicle": "mavlink",
        "camera": {"width": 6, "height": 4, "fov_h_deg": None, "intrinsics": None},
        "dt": 0.2,
        "started_at": "2026-01-01T00:00:00",
        "labels": {"event": None},
        "episode_index": 0,
    }
    (tmp_path / "shards").mkdir()
    writer = JournalWriter(tmp_path / "shards" / "episode_000000.journal", meta, shape)
    for t in range(3):
        writer.append(
            {
                "images": np.full(shape, t, np.uint8),
                "actions": (0.1 * t, 0.5),
                "timestamps": 0.2 * t,
                "speed": 1.0,
                "imu_vertical_rms": math.nan,
                "goal_xy": (math.nan, math.nan),
                "goal_latlon": (math.nan, math.nan),
            }
        )
    writer.close()
    with open(tmp_path / "shards" / "episode_000000.journal" / "frames.bin", "ab") as f:
        f.write(b"\x01" * (row_dtype(shape).itemsize // 2))  # the write a power cut interrupted

    def finalize(record_dir: Path) -> subprocess.CompletedProcess:
        return run_tool(
            "tools.recording", f"record_dir={record_dir}", f"hydra.run.dir={tmp_path / 'h'}", cwd=REPO
        )

    done = finalize(tmp_path)
    assert done.returncode == 0 and "finalised 1 journal(s); 1 episodes, 3 frames" in done.stdout, done.stderr
    arrays, attrs = shard(tmp_path / "shards" / "episode_000000.h5")
    assert attrs["dropped_records"] == 1 and attrs["end_reason"] == "killed"
    assert [int(img[0, 0, 0]) for img in arrays["images"]] == [0, 1, 2]
    refused = finalize(tmp_path / "nothing")
    assert refused.returncode == 2 and refused.stderr.splitlines() == [
        f"tools.recording: error: record_dir={tmp_path / 'nothing'} is not a record_dir (no shards/ folder)"
    ]


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_mavlink_drive_records_imu_windows(tmp_path):
    port = free_port()
    with RoverPeer(f"udpout:127.0.0.1:{port}") as peer:
        home = peer.home
        proc = drive(
            tmp_path,
            "vehicle=mavlink",
            f"vehicle.link.url=udpin:127.0.0.1:{port}",
            "vehicle.arm=true",
            "vehicle.throttle_cap=1.0",
            f"vehicle.origin={{lat:{home.lat},lon:{home.lon},alt:{home.alt}}}",
            "goal=[40.0,0.0]",
            "duration_s=4",
            "planner.throttle=0.5",
        )
        finished(proc, timeout=90)
    arrays, attrs = shard(tmp_path / "dataset" / "shards" / "episode_000000.h5")
    rows = jsonl(tmp_path)
    assert len(arrays["images"]) == len(rows) >= 10 and attrs["vehicle"] == "mavlink"
    assert json.loads(attrs["camera"]) == {"width": 160, "height": 120, "fov_h_deg": None, "intrinsics": None}
    assert json.loads(attrs["labels"])["pose"] == "gps" and attrs["end_reason"] == "duration"
    assert (
        arrays["imu_samples"][0] == 0 and np.mean(arrays["imu_samples"] >= 1) >= 0.8
    )  # 20 Hz SCALED_IMU, 5 Hz control
    several = arrays["imu_samples"] >= 2
    assert (
        np.isfinite(arrays["imu_vertical_rms"][several]).all()
        and np.isnan(arrays["imu_vertical_rms"][~several]).all()
    )
    assert np.isnan(
        arrays["image_time"]
    ).all()  # no camera configured: the frames are blank, their time unknown
    assert np.all(arrays["telemetry_time"] <= arrays["timestamps"]) and np.isfinite(arrays["gps"]).all()
    assert arrays["pose"][-1, 0] > arrays["pose"][0, 0] + 0.5  # the car drove east, toward the goal
    np.testing.assert_array_equal(
        arrays["actions"][:, 1], np.float32([r["command"]["throttle"] for r in rows])
    )


def fake_recorded_shard(root: Path, camera: dict) -> None:
    (root / "shards").mkdir(parents=True)
    with h5py.File(root / "shards" / "episode_000000.h5", "w") as f:
        f.attrs.update(source="recorded", camera=json.dumps(camera), dt=0.2)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("case", ["collection", "camera", "read_only"])
@pytest.mark.slow
def test_bad_record_dir_is_one_line(tmp_path, case):
    target = tmp_path / "data"
    if case == "collection":
        target.mkdir()
        (target / "manifest.json").write_text(json.dumps({"samples": 1, "class_counts": {}}))
        expected = "holds a dataset that is not a recording"
    elif case == "camera":
        fake_recorded_shard(target, {"width": 64, "height": 48, "fov_h_deg": 90.0, "intrinsics": None})
        expected = "one dataset holds one camera"
    else:
        read_only = tmp_path / "read_only"
        read_only.mkdir(mode=0o500)
        # root writes through file modes: a kernel file system refuses it instead
        target = Path("/sys/offroad_record_test") if os.geteuid() == 0 else read_only / "data"
        expected = "is not writable"
    if case == "collection":  # one case through a real `python -m`
        proc = drive(tmp_path / "run", "vehicle=sim", f"record_dir={target}")
        out, err = proc.communicate(timeout=90)
    else:
        proc = drive_here(tmp_path / "run", "vehicle=sim", f"record_dir={target}")
        out, err = proc.stdout, proc.stderr
    if case == "read_only":
        read_only.chmod(0o700)
    assert proc.returncode == 2 and err.startswith(f"tools.drive: error: record_dir={target}"), out + err
    assert expected in err and len(err.strip().splitlines()) == 1 and "vehicle ready" not in out


def test_calibration_file_gives_intrinsics_and_fov(tmp_path):
    path = tmp_path / "calibration.yaml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", 320)
    storage.write("image_height", 240)
    storage.write("camera_matrix", np.array([[160.0, 0, 159.5], [0, 160.0, 119.5], [0, 0, 1]]))
    storage.write("distortion_coefficients", np.array([[-0.1, 0.01, 0.0, 0.0, 0.0]]))
    storage.release()
    vehicle = OmegaConf.create(
        {"image_width": 160, "image_height": 120, "camera_fov_h_deg": None, "camera_calibration": str(path)}
    )
    camera = camera_geometry(vehicle)
    assert camera["intrinsics"] == {
        "fx": 80.0,
        "fy": 80.0,
        "cx": 79.5,
        "cy": 59.5,
        "dist": [-0.1, 0.01, 0.0, 0.0, 0.0],
    }
    assert camera["fov_h_deg"] == pytest.approx(90.0)
    vehicle.camera_calibration = str(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="vehicle.camera_calibration=.*missing.yaml: no such file"):
        camera_geometry(vehicle)
