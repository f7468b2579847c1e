"""Write one episode as an HDF5 shard (docs/dataset.md), atomically: temp name, then rename.

The format's names (where a shard goes, its temporary name) are dataset_format's."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from dataset_format import TMP_SUFFIX
from sim.simulator import SimStep


@dataclass
class EpisodeRecorder:
    """Accumulates SimSteps of one episode; `write` turns them into a shard."""

    steps: list[SimStep] = field(default_factory=list)

    def add(self, step: SimStep) -> None:
        self.steps.append(step)

    def arrays(self) -> dict[str, np.ndarray]:
        """Column arrays in the shard's layout (row t's action is the one applied after it)."""
        s = self.steps
        actions = np.array(
            [[st.command.steer, st.command.throttle] for st in s[1:]] + [[0.0, 0.0]], np.float32
        )
        return {
            "images": np.stack([st.observation.image for st in s]),
            "actions": actions,
            "timestamps": np.array([st.observation.timestamp for st in s], np.float64),
            "event": np.array([st.labels.event for st in s], np.int8),
            "collision": np.array([st.labels.collision for st in s], np.uint8),
            "bumpiness": np.array([st.labels.bumpiness for st in s], np.float32),
            "bumpy": np.array([st.labels.bumpy for st in s], np.uint8),
            "pose": np.stack([st.pose for st in s]).astype(np.float32),
            "speed": np.array([st.observation.speed for st in s], np.float32),
            "gps": np.array([[st.observation.lat, st.observation.lon] for st in s], np.float64),
            "imu_accel": np.stack([st.observation.accel for st in s]).astype(np.float32),
            "imu_gyro": np.stack([st.observation.gyro for st in s]).astype(np.float32),
        }

    def write(self, path: Path, attrs: dict) -> dict[str, np.ndarray]:
        """Write the shard under a temporary name and rename it into place; returns the arrays."""
        arrays = self.arrays()
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + TMP_SUFFIX)
        with h5py.File(tmp, "w") as f:
            for name, data in arrays.items():
                if name == "images":
                    f.create_dataset(name, data=data, chunks=(1, *data.shape[1:]), compression="lzf")
                else:
                    f.create_dataset(name, data=data)
            for key, value in attrs.items():
                f.attrs[key] = value
        os.replace(tmp, path)
        return arrays
