"""Read and validate a dataset directory (docs/dataset.md): manifest, shards, per-episode labels.

A directory of parts (part_0/ ... part_<K-1>/, one per collection job) reads as the one
dataset they make up. Only the small per-row arrays are loaded here; images stay on disk
(in their part) and are read by `planner.learning.data` one frame at a time.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from dataset_format import (
    MANIFEST,
    PART_PREFIX,
    SHARD_DIR,
    SHARD_GLOB,
    manifest_path,
    read_manifest,
    shard_paths,
)
from offroad_types import EVENT_CLASSES

MISSING_EVENT = -1  # contract sentinels of a row without that label (docs/dataset.md "Missing labels")
MISSING_FLAG = 255  # collision, bumpy
REQUIRED_DATASETS = ("images", "actions", "event", "collision", "bumpy", "pose", "speed")
PARTS_AGREE_ON = (
    "fingerprint",
    "seed",
    "world",
    "image_shape",
    "dt",
)  # what every part of one dataset shares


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
    source: str = "sim"  # shard attr `source`: "sim" (absent) or "recorded"
    camera: dict | None = None  # shard attr `camera` (recorded runs): width, height, fov_h_deg, intrinsics

    @property
    def length(self) -> int:
        """Number of rows (frames) in the episode."""
        return int(self.actions.shape[0])

    @property
    def ends_in_collision(self) -> bool:
        """True when the last row records a collision (windows may then run past the end)."""
        return bool(self.collision[-1] == 1)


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
        """The camera the data was taken with; None if unknown.

        A sim collection's config camera (its mounting) under its `camera` record (the rendered size,
        FOV and intrinsics, which a calibration sets); a recorded run's shard `camera` attribute.
        """
        config = self.manifest.get("config", {}).get("sim", {}).get("sensors", {}).get("camera")
        record = self.manifest.get("camera") or next((ep.camera for ep in self.episodes if ep.camera), None)
        if not config and not record:
            return None
        return {**(config or {}), **(record or {})}

    def geometry(self) -> dict:
        """Image height and width (pixels) and horizontal field of view (deg, None if unknown) of this data."""
        fov = (self.camera() or {}).get("fov_h_deg")
        return {
            "height": self.image_shape[0],
            "width": self.image_shape[1],
            "fov_h_deg": None if fov is None else float(fov),
        }


def load_dataset(root: str | Path) -> DatasetInfo:
    """Validate `root` (a dataset, or a directory of its parts) against docs/dataset.md and load every
    episode's labels; DataError if not."""
    root = Path(root).expanduser()
    if not root.is_dir():
        raise DataError(f"data_dir {root} does not exist or is not a directory")
    parts = part_dirs(root)
    if not parts:
        return _load_one(root)
    if manifest_path(root).exists():
        raise DataError(
            f"data_dir {root} holds both a {MANIFEST} and parts ({parts[0][1].name}, ...); "
            "a dataset is one or the other"
        )
    return _load_parts(root, parts)


def part_dirs(root: Path) -> list[tuple[int, Path]]:
    """The part_<i> folders of `root` as (i, path), sorted by i; DataError for a part_ name without a number."""
    parts = []
    for path in root.glob(f"{PART_PREFIX}*"):
        suffix = path.name[len(PART_PREFIX) :]
        if not path.is_dir() or not suffix.isdigit():
            raise DataError(
                f"{path} is not a part folder "
                f"(expected {PART_PREFIX}<index>/ as tools.collect shards=K writes)"
            )
        parts.append((int(suffix), path))
    return sorted(parts)


def _load_one(root: Path) -> DatasetInfo:
    """One dataset directory: manifest.json and shards/."""
    manifest_file = manifest_path(root)
    if not manifest_file.is_file():
        raise DataError(f"data_dir {root} has no {MANIFEST}; is it a `tools.collect` output?")
    try:
        manifest = read_manifest(root)
    except json.JSONDecodeError as exc:
        raise DataError(f"{manifest_file} is not valid JSON: {exc}") from exc
    classes = list(manifest.get("class_counts", {}).keys())
    if classes != list(EVENT_CLASSES):
        raise DataError(
            f"{manifest_file}: class_counts lists classes {classes}, expected {list(EVENT_CLASSES)} in that order"
        )
    paths = shard_paths(root)
    if not paths:
        raise DataError(f"data_dir {root} has no shards (expected {root / SHARD_DIR / SHARD_GLOB})")
    listed = [int(v) for v in manifest.get("image_shape", ())]
    if listed and len(listed) != 3:
        raise DataError(f"{manifest_path(root)}: image_shape {listed} is not [height, width, channels]")
    image_shape = (listed[0], listed[1], listed[2]) if listed else None
    episodes: list[Episode] = []
    for path in paths:
        episode, shape = _read_episode(path)
        if image_shape and shape != image_shape:
            raise DataError(f"{path}: images are {shape}, manifest.json says image_shape {list(image_shape)}")
        image_shape = image_shape or shape
        if episodes and _fov(episode.camera) != _fov(episodes[0].camera):
            raise DataError(
                f"{path}: camera field of view {_fov(episode.camera)} deg differs from {episodes[0].path.name}'s "
                f"({_fov(episodes[0].camera)} deg); one data dir holds one camera"
            )
        episodes.append(episode)
    episodes.sort(key=lambda ep: ep.index)
    assert image_shape is not None  # set by the first shard: `paths` is not empty
    return DatasetInfo(root=root, manifest=manifest, episodes=tuple(episodes), image_shape=image_shape)


def _load_parts(root: Path, parts: list[tuple[int, Path]]) -> DatasetInfo:
    """The parts of one collection as one dataset: each complete, all agreeing, every episode once."""
    for i, path in parts:
        if not manifest_path(path).is_file() or not shard_paths(path):
            raise DataError(
                f"{path} is incomplete: no {MANIFEST} or no episodes yet; run or rerun its job "
                f"(tools.collect shard={i} shards=K) to finish it"
            )
    loaded = [(i, _load_one(path)) for i, path in parts]
    first = loaded[0][1]
    count = first.manifest.get("part", {}).get("count")
    total = first.manifest.get("part", {}).get("dataset_episodes")
    for i, info in loaded:
        part = info.manifest.get("part", {})
        if part.get("index") != i or part.get("count") != count or part.get("dataset_episodes") != total:
            raise DataError(
                f"{info.root}: its manifest's part {part} does not match the folder name or "
                f"{first.root.name}'s (part {first.manifest.get('part')}); every part must come from "
                "one tools.collect shards=K"
            )
        for key in PARTS_AGREE_ON:
            if info.manifest.get(key) != first.manifest.get(key):
                raise DataError(
                    f"{info.root} differs from {first.root} in {key} ({info.manifest.get(key)!r} vs "
                    f"{first.manifest.get(key)!r}): the parts were collected with different configs "
                    "or seeds"
                )
        for ep in info.episodes:
            if ep.index % count != i:
                raise DataError(
                    f"{ep.path} holds episode {ep.index}, which belongs to {PART_PREFIX}{ep.index % count}"
                )
        expected = len(range(i, total, count))
        if len(info.episodes) != expected or not info.manifest.get("complete"):
            raise DataError(
                f"{info.root} is incomplete: {len(info.episodes)} of its {expected} episodes; rerun its "
                f"job (shard={i} shards={count}) to finish it, or use that part alone as data_dir"
            )
    missing = sorted(set(range(count)) - {i for i, _ in loaded})
    if missing:
        raise DataError(
            f"data_dir {root}: {', '.join(f'{PART_PREFIX}{i}' for i in missing)} of {count} parts missing; "
            f"run their jobs (shard={missing[0]} shards={count} ...)"
        )
    episodes = sorted((ep for _, info in loaded for ep in info.episodes), key=lambda ep: ep.index)
    if [ep.index for ep in episodes] != list(range(total)):
        raise DataError(f"data_dir {root}: the parts' episode indices are not 0..{total - 1} once each")
    return DatasetInfo(
        root=root,
        manifest=merge_manifests([info.manifest for _, info in loaded]),
        episodes=tuple(episodes),
        image_shape=first.image_shape,
    )


def merge_manifests(manifests: list[dict]) -> dict:
    """The manifest of the dataset the parts make up: counts summed, shared keys kept, each part listed."""
    first = manifests[0]

    def summed(key: str) -> dict:
        out: dict = {}
        for m in manifests:
            for name, value in m.get(key, {}).items():
                out[name] = (
                    {k: out.get(name, {}).get(k, 0) + v for k, v in value.items()}
                    if isinstance(value, dict)
                    else out.get(name, 0) + value
                )
        return out

    versions = sorted({m.get("code_version", "") for m in manifests})
    return {
        "samples": sum(m["samples"] for m in manifests),
        "episodes": sum(m["episodes"] for m in manifests),
        "episodes_requested": first["part"]["dataset_episodes"],
        "complete": all(m.get("complete") for m in manifests),
        "class_counts": {name: summed("class_counts").get(name, 0) for name in EVENT_CLASSES},
        "end_reasons": dict(sorted(summed("end_reasons").items())),
        "encounters": summed("encounters"),
        "frames_per_second": round(sum(m.get("frames_per_second", 0.0) for m in manifests), 2),
        **{key: first.get(key) for key in PARTS_AGREE_ON},
        "world_seeds": dict(
            sorted(
                ((k, v) for m in manifests for k, v in m.get("world_seeds", {}).items()),
                key=lambda kv: int(kv[0]),
            )
        ),
        "code_version": ",".join(versions),
        "config": first.get("config", {}),
        "parts": [
            {
                "index": m["part"]["index"],
                "episodes": m["episodes"],
                "samples": m["samples"],
                "frames_per_second": m.get("frames_per_second"),
                "code_version": m.get("code_version"),
            }
            for m in manifests
        ],
    }


def _fov(camera: dict | None) -> float | None:
    """Horizontal field of view of a shard's camera attribute, None when it has none."""
    return None if not camera or camera.get("fov_h_deg") is None else float(camera["fov_h_deg"])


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
                raise DataError(
                    f"{path}: images must be uint8 (T, H, W, 3), got {f['images'].dtype} {f['images'].shape}"
                )
            arrays = {name: f[name][()] for name in REQUIRED_DATASETS if name != "images"}
            index = int(f.attrs.get("episode_index", int(path.stem.split("_")[-1])))
            world_seed = int(f.attrs.get("world_seed", -1))
            source = str(f.attrs.get("source", "sim"))
            camera = json.loads(f.attrs["camera"]) if "camera" in f.attrs else None
    except OSError as exc:
        raise DataError(f"{path}: cannot be read as HDF5 ({exc})") from exc
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: attribute camera is not valid JSON ({exc})") from exc
    for name, array in arrays.items():
        if array.shape[0] != rows:
            raise DataError(f"{path}: {name} has {array.shape[0]} rows, images has {rows}")
    if arrays["actions"].shape[1:] != (2,) or arrays["pose"].shape[1:] != (5,):
        raise DataError(f"{path}: actions must be (T, 2) and pose (T, 5)")
    event = arrays["event"].astype(np.int64)
    if rows and (event.min() < MISSING_EVENT or event.max() >= len(EVENT_CLASSES)):
        raise DataError(
            f"{path}: event labels outside 0..{len(EVENT_CLASSES) - 1} (or {MISSING_EVENT}: no label)"
        )
    for name in ("collision", "bumpy"):
        if not np.isin(arrays[name], (0, 1, MISSING_FLAG)).all():
            raise DataError(f"{path}: {name} labels must be 0, 1 or {MISSING_FLAG} (no label)")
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
        source=source,
        camera=camera,
    )
    return episode, shape
