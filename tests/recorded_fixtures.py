"""Recorded-format dataset dirs (contract of docs/dataset.md "Recorded runs") built from synthetic sim shards.

A recorded run differs from a sim episode by its attributes (`source`, `vehicle`, `camera`,
`labels`, `started_at`), the time and IMU-window datasets, and missing-label sentinels (event -1
until tools.label imports intervals); the manifest is the recorder's (tools.recorder.recorder.write_manifest).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
from planner_fixtures import write_synthetic_dataset

from tools.recorder.recorder import write_manifest


def write_recorded_dataset(
    root: str | Path,
    episodes: int = 3,
    frames: int = 60,
    seed: int = 5,
    image_shape=(72, 128, 3),
    fov_h_deg: float = 100.0,
    missing_events: bool = True,
) -> Path:
    """A recorded-format dir of `episodes` runs: synthetic shards re-attributed as recorded, events -1 if
    `missing_events`."""
    root = Path(root)
    sim = write_synthetic_dataset(
        root.with_name(root.name + "_sim"),
        episodes=episodes,
        frames=frames,
        seed=seed,
        image_shape=image_shape,
    )
    (root / "shards").mkdir(parents=True)
    camera = {"width": image_shape[1], "height": image_shape[0], "fov_h_deg": fov_h_deg, "intrinsics": None}
    for src in sorted((sim / "shards").glob("episode_*.h5")):
        dst = root / "shards" / src.name
        shutil.copyfile(src, dst)
        with h5py.File(dst, "r+") as f:
            rows = len(f["event"])
            f.attrs.update(
                {
                    "source": "recorded",
                    "vehicle": "sim",
                    "camera": json.dumps(camera),
                    "labels": json.dumps(
                        {"collision": "sensors", "bumpiness": "sensors", "pose": "gps", "event": None}
                    ),
                    "started_at": "2026-01-01T12:00:00",
                }
            )
            times = f["timestamps"][()]
            f.create_dataset("image_time", data=times - 0.01)
            f.create_dataset("telemetry_time", data=times - 0.02)
            f.create_dataset("imu_vertical_rms", data=f["bumpiness"][()])
            f.create_dataset("imu_samples", data=np.full(rows, 10, dtype=np.uint16))
            if missing_events:
                f["event"][...] = -1
    write_manifest(root)  # the recorder's own manifest of a recorded dir
    shutil.rmtree(sim)
    return root
