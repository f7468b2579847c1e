"""Read and validate a dataset directory (docs/dataset.md): manifest, shards, per-episode labels.

Only the small per-row arrays are loaded here; images stay on disk and are read by
`planner.learning.data` one frame at a time.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from offroad_types import EVENT_CLASSES

REQUIRED_DATASETS = ("images", "actions", "event", "collision", "bumpy", "pose", "speed")


class DataError(ValueError):
    """A dataset directory that is missing, empty, or does not follow docs/dataset.md."""


@dataclass(frozen=True)
class Episode:
    """Labels and actions of one shard (one episode), everything but the images."""

    path: Path
    index: int
    world_seed: int
    actions: np.ndarray  # float32 (T, 2)
    event: np.ndarray  # int64 (T,)
    collision: np.ndarray  # uint8 (T,)
    bumpy: np.ndarray  # uint8 (T,)
    pose: np.ndarray  # float32 (T, 5)
    speed: np.ndarray  # float32 (T,) forward speed, m/s

    @property
    def length(self) -> int:
        """Number of rows (frames) in the episode."""
        return int(self.actions.shape[0])

    @property
    def ends_in_collision(self) -> bool:
        """True when the last row records a collision (windows may then run past the end)."""
        return bool(self.collision[-1])


@dataclass(frozen=True)
class DatasetInfo:
    """A validated dataset directory: its manifest and episodes, sorted by episode index."""

    root: Path
    manifest: dict
    episodes: tuple[Episode, ...]
    image_shape: tuple[int, int, int]

    def fingerprint(self) -> dict:
        """What identifies this data for a checkpoint: episode count and indices, image shape, seed."""
        return {
            "episodes": [ep.index for ep in self.episodes],
            "image_shape": list(self.image_shape),
            "seed": self.manifest.get("seed"),
            "world": self.manifest.get("world"),
        }

    def camera(self) -> dict | None:
        """The sim camera settings the data was collected with (manifest config), None if not recorded."""
        camera = self.manifest.get("config", {}).get("sim", {}).get("sensors", {}).get("camera")
        return dict(camera) if camera else None


def load_dataset(root: str | Path) -> DatasetInfo:
    """Validate `root` against docs/dataset.md and load every episode's labels; DataError if not."""
    root = Path(root).expanduser()
    manifest_path = root / "manifest.json"
    if not root.is_dir():
        raise DataError(f"data_dir {root} does not exist or is not a directory")
    if not manifest_path.is_file():
        raise DataError(f"data_dir {root} has no manifest.json; is it a `tools.collect` output?")
    try:
        manifest = json.loads(manifest_path.read_text())
    except json.JSONDecodeError as exc:
        raise DataError(f"{manifest_path} is not valid JSON: {exc}") from exc
    classes = list(manifest.get("class_counts", {}).keys())
    if classes != list(EVENT_CLASSES):
        raise DataError(
            f"{manifest_path}: class_counts lists classes {classes}, expected {list(EVENT_CLASSES)} in that order"
        )
    paths = sorted((root / "shards").glob("episode_*.h5"))
    if not paths:
        raise DataError(f"data_dir {root} has no shards (expected {root / 'shards' / 'episode_*.h5'})")
    image_shape = tuple(int(v) for v in manifest.get("image_shape", ()))
    episodes = []
    for path in paths:
        episode, shape = _read_episode(path)
        if image_shape and shape != image_shape:
            raise DataError(f"{path}: images are {shape}, manifest.json says image_shape {list(image_shape)}")
        image_shape = image_shape or shape
        episodes.append(episode)
    episodes.sort(key=lambda ep: ep.index)
    return DatasetInfo(root=root, manifest=manifest, episodes=tuple(episodes), image_shape=image_shape)


def _read_episode(path: Path) -> tuple[Episode, tuple[int, int, int]]:
    """Load one shard's label arrays and check their shapes agree."""
    try:
        with h5py.File(path, "r") as f:
            missing = [name for name in REQUIRED_DATASETS if name not in f]
            if missing:
                raise DataError(f"{path}: missing datasets {missing}")
            rows = f["images"].shape[0]
            shape = tuple(int(v) for v in f["images"].shape[1:])
            if len(shape) != 3 or shape[2] != 3 or f["images"].dtype != np.uint8:
                raise DataError(f"{path}: images must be uint8 (T, H, W, 3), got {f['images'].dtype} {f['images'].shape}")
            arrays = {name: f[name][()] for name in REQUIRED_DATASETS if name != "images"}
            index = int(f.attrs.get("episode_index", int(path.stem.split("_")[-1])))
            world_seed = int(f.attrs.get("world_seed", -1))
    except OSError as exc:
        raise DataError(f"{path}: cannot be read as HDF5 ({exc})") from exc
    for name, array in arrays.items():
        if array.shape[0] != rows:
            raise DataError(f"{path}: {name} has {array.shape[0]} rows, images has {rows}")
    if arrays["actions"].shape[1:] != (2,) or arrays["pose"].shape[1:] != (5,):
        raise DataError(f"{path}: actions must be (T, 2) and pose (T, 5)")
    event = arrays["event"].astype(np.int64)
    if rows and (event.min() < 0 or event.max() >= len(EVENT_CLASSES)):
        raise DataError(f"{path}: event labels outside 0..{len(EVENT_CLASSES) - 1}")
    episode = Episode(
        path=path,
        index=index,
        world_seed=world_seed,
        actions=arrays["actions"].astype(np.float32),
        event=event,
        collision=arrays["collision"].astype(np.uint8),
        bumpy=arrays["bumpy"].astype(np.uint8),
        pose=arrays["pose"].astype(np.float32),
        speed=arrays["speed"].astype(np.float32).reshape(rows),
    )
    return episode, shape
