"""`tools.drive ... record=true`: a drive on any vehicle written as a dataset (docs/dataset.md, "Recorded runs").

Each tick's frame, command and telemetry go to an append-only journal at once
(tools/recorder/journal.py); every normal way out of the drive finalises the journal into
`shards/episode_NNNNNN.h5` (labels from the car's sensors, written as `.h5.tmp` and renamed) and
rewrites `manifest.json` atomically. A journal left by a killed run is finalised by the next
recording into the same folder, or by `python -m tools.recording record_dir=DIR`.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
from omegaconf import DictConfig, OmegaConf

from dataset_format import (
    SHARD_DIR,
    SHARD_PREFIX,
    SHARD_SUFFIX,
    TMP_SUFFIX,
    code_version,
    manifest_path,
    read_manifest,
    shard_index,
    shard_paths,
    shard_stem,
)
from dataset_format import write_manifest as write_manifest_file
from offroad_types import EVENT_CLASSES, Command, Observation
from planner.learning.sensor_labels import SensorLabelSettings, sensor_labels
from tools.common.cli import check_folder
from tools.recorder.camera import camera_geometry
from tools.recorder.journal import JournalWriter, is_live, read_journal

JOURNAL_SUFFIX = ".journal"
KILLED = "killed"  # end_reason of a run whose journal was finalised after the fact
WRITE_CHUNK = 256  # rows per image write when finalising
NO_BUMPER = 255  # a row's bumper byte when the step brought no switch reading (or the vehicle has no switch)


class Recorder:
    """Journals every tick of one drive and turns the journal into a shard when closed."""

    def __init__(self, root: Path, index: int, meta: dict) -> None:
        self.root, self.index = root, index
        camera = meta["camera"]
        self.image_shape = (camera["height"], camera["width"], 3)
        self.journal = JournalWriter(
            root / SHARD_DIR / (shard_stem(index) + JOURNAL_SUFFIX),
            {**meta, "episode_index": index},
            self.image_shape,
        )
        self.nan2 = np.full(2, np.nan)

    @property
    def frames(self) -> int:
        """Frames journalled so far."""
        return self.journal.frames

    def add(self, obs: Observation, cmd: Command, origin: float) -> None:
        """Journal one tick: observation and command sent; `origin` is the run's start on the observation's clock."""
        if obs.image.shape != self.image_shape:
            raise ValueError(
                f"record: a frame of {obs.image.shape[1]}x{obs.image.shape[0]} px, not the camera's "
                f"{self.image_shape[1]}x{self.image_shape[0]} the recording was opened for"
            )
        extras = obs.extras
        age = (
            obs.image_age if math.isfinite(obs.image_age) else math.nan
        )  # no frame yet: capture time unknown
        telemetry = extras.get("telemetry_time")
        z = extras.get("z")
        first = (
            self.journal.frames == 0
        )  # no step ends at row 0: its IMU window is empty (whatever came before the drive)
        rms = None if first else extras.get("imu_vertical_rms")
        self.journal.append(
            {
                "images": obs.image,
                "actions": (cmd.steer, cmd.throttle),
                "timestamps": obs.timestamp - origin,
                "image_time": obs.timestamp - age - origin,
                "telemetry_time": math.nan if telemetry is None else telemetry - origin,
                "pose": (obs.x, obs.y, obs.yaw, math.nan if z is None else z, obs.pitch),
                "speed": obs.speed,
                "gps": self.nan2 if obs.lat is None else (obs.lat, obs.lon),
                "imu_accel": obs.accel,
                "imu_gyro": obs.gyro,
                "imu_vertical_rms": math.nan if rms is None else rms,
                "imu_samples": 0 if first else int(extras.get("imu_samples", 0)),
                "goal_xy": self.nan2 if obs.goal_xy is None else obs.goal_xy,
                "goal_latlon": extras.get("goal_latlon") or self.nan2,
                "bumper": bumper_byte(extras.get("bumper")),
            }
        )

    def close(self, end_reason: str) -> Path | None:
        """Close the journal, finalise it into the shard, rewrite the manifest; the shard's path (None: no frames)."""
        self.journal.close()
        shard = finalize_journal(self.journal.path, drive_end_reason(end_reason))
        if shard is None:
            print(f"recorded no frames; no shard written to {self.root}", flush=True)
        else:
            write_manifest(self.root)
            print(f"recorded {self.frames} frames to {shard}", flush=True)
        return shard


def bumper_byte(closed: bool | None) -> int:
    """A row's bumper byte from the observation's extras["bumper"]: 1 closed, 0 open, NO_BUMPER without a reading."""
    return NO_BUMPER if closed is None else int(bool(closed))


def has_bumper(vehicle_cfg: DictConfig) -> bool:
    """Whether the configured vehicle has a bumper switch (vehicle.bumper_channel set, or the sim's vehicle.bumper)."""
    return vehicle_cfg.get("bumper_channel") is not None or vehicle_cfg.get("bumper") is True


def drive_end_reason(reason: str) -> str:
    """A shard's end_reason from the drive's: episode_collision -> collision, link_lost (...) -> link_lost."""
    return reason.removeprefix("episode_").split(" (")[0]


# ---------------------------------------------------------------- opening a recording
def open_recorder(cfg: DictConfig, out_dir: Path, vehicle_name: str) -> Recorder | None:
    """The drive's recorder (None unless record=true), after every check of record_dir; ValueError naming the key.

    Refused: a folder holding a sim collection, recorded runs of another camera or control rate,
    a path that cannot be written. A killed run's journal in the folder is finalised first.
    """
    if not cfg.get("record", False):
        return None
    root = check_folder("record_dir", cfg.record_dir if cfg.get("record_dir") else Path(out_dir) / "dataset")
    camera = camera_geometry(cfg.vehicle)
    dt = 1.0 / float(cfg.rate_hz)
    check_not_collection(root)
    try:
        (root / SHARD_DIR).mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=root / SHARD_DIR).close()
    except OSError as exc:
        raise ValueError(f"record_dir={root} is not writable: {exc.strerror or exc}") from None
    if finalize_leftovers(root):
        write_manifest(root)
    check_compatible(root, camera, dt)
    bumper = has_bumper(cfg.vehicle)
    meta = {
        "vehicle": vehicle_name,
        "camera": camera,
        "dt": dt,
        "started_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "bumper": bumper,
        "labels": {
            "collision": "sensors+bumper" if bumper else "sensors",
            "bumpiness": "sensors",
            "bumpy": "sensors",
            "pose": "sim" if vehicle_name == "sim" else "gps",
            "event": None,
        },
        "config": OmegaConf.to_container(cfg, resolve=True),
        **sim_attrs(cfg.vehicle),
    }
    while True:
        try:
            return Recorder(root, next_index(root), meta)
        except FileExistsError:  # another recording took that index in the meantime
            continue


def sim_attrs(vehicle_cfg: DictConfig) -> dict:
    """World name and seeds of a sim vehicle (shard attributes a sim collection also has); {} for a real one."""
    if "sim_overrides" not in vehicle_cfg:
        return {}
    return {
        "world": str(vehicle_cfg.world),
        "world_seed": int(vehicle_cfg.world_seed),
        "episode_seed": int(vehicle_cfg.episode_seed),
    }


def check_not_collection(root: Path) -> None:
    """ValueError when `root` holds a sim collection (a manifest without source: recorded, parts, or sim shards)."""
    if manifest_path(root).is_file():
        try:
            source = read_manifest(root).get("source")
        except json.JSONDecodeError:
            source = None
        if source != "recorded":
            raise ValueError(
                f"record_dir={root} holds a dataset that is not a recording (its manifest.json has no "
                "source: recorded); record into another folder"
            )
    if any(root.glob("part_*")):
        raise ValueError(
            f"record_dir={root} holds the parts of a tools.collect dataset; record into another folder"
        )
    for path in shard_paths(root):
        if shard_attrs(path).get("source") != "recorded":
            raise ValueError(
                f"record_dir={root} holds {path.name}, which is not a recorded run (no source: recorded); "
                "record into another folder"
            )


def check_compatible(root: Path, camera: dict, dt: float) -> None:
    """ValueError when the folder's recorded runs have another camera geometry or control period than this run."""
    for path in shard_paths(root):
        attrs = shard_attrs(path)
        theirs = json.loads(attrs.get("camera", "null"))
        if theirs != camera:
            raise ValueError(
                f"record_dir={root}: its runs were recorded with camera {json.dumps(theirs)} ({path.name}), "
                f"this vehicle's camera is {json.dumps(camera)}; one dataset holds one camera, record into "
                "another folder"
            )
        if not math.isclose(float(attrs.get("dt", dt)), dt, rel_tol=1e-6):
            raise ValueError(
                f"record_dir={root}: its runs were recorded at rate_hz={1 / float(attrs['dt']):g} "
                f"({path.name}), this run's rate_hz is {1 / dt:g}; record into another folder"
            )


def shard_attrs(path: Path) -> dict:
    """A shard's attributes as plain Python values."""
    with h5py.File(path, "r") as f:
        return plain_attrs(f)


def plain_attrs(f: h5py.File) -> dict:
    """An open shard's attributes, numpy scalars as Python values."""
    return {k: (v.item() if hasattr(v, "item") and np.ndim(v) == 0 else v) for k, v in f.attrs.items()}


def next_index(root: Path) -> int:
    """One past the highest episode index among the folder's shards and journals (0 for an empty folder)."""
    indices = [
        i for i in (shard_index(p.name) for p in (root / SHARD_DIR).glob(f"{SHARD_PREFIX}*")) if i is not None
    ]
    return max(indices, default=-1) + 1


# ---------------------------------------------------------------- journal -> shard
def finalize_leftovers(root: Path) -> list[Path]:
    """Finalise every journal in the folder that no running recorder holds; the shards written."""
    written = []
    for journal in sorted((root / SHARD_DIR).glob(f"{SHARD_PREFIX}*{JOURNAL_SUFFIX}")):
        if journal.is_dir() and not is_live(journal):
            shard = finalize_journal(journal, KILLED)
            if shard is not None:
                written.append(shard)
    return written


def finalize_journal(journal: Path, end_reason: str) -> Path | None:
    """Write the journal's frames as its shard (tmp + rename) and delete the journal; the shard (None: no frames)."""
    shard = journal.with_name(journal.name.removesuffix(JOURNAL_SUFFIX) + SHARD_SUFFIX)
    if shard.exists():  # finalised before; the process died before removing the journal
        shutil.rmtree(journal)
        return shard
    meta, rows, dropped = read_journal(journal)
    if len(rows) == 0:
        shutil.rmtree(journal)
        return None
    tmp = shard.with_name(shard.name + TMP_SUFFIX)
    with h5py.File(tmp, "w") as f:
        for name, data in shard_arrays(rows, bool(meta.get("bumper"))).items():
            f.create_dataset(name, data=data)
        images = f.create_dataset(
            "images",
            shape=rows["images"].shape,
            dtype=np.uint8,
            chunks=(1, *rows["images"].shape[1:]),
            compression="lzf",
        )
        for start in range(0, len(rows), WRITE_CHUNK):
            images[start : start + WRITE_CHUNK] = rows["images"][start : start + WRITE_CHUNK]
        for key, value in shard_metadata(meta, rows, end_reason, dropped).items():
            f.attrs[key] = value
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, shard)
    shutil.rmtree(journal)
    return shard


def shard_arrays(rows: np.ndarray, bumper: bool = False) -> dict[str, np.ndarray]:
    """Every per-row dataset of the shard but the images: the journal's columns (`bumper` too when the vehicle has
    a switch), labels from the car's sensors (a closed switch is a collision; a row without a reading is not)."""
    n = len(rows)
    names = (
        "actions",
        "timestamps",
        "image_time",
        "telemetry_time",
        "pose",
        "speed",
        "gps",
        "imu_accel",
        "imu_gyro",
        "imu_vertical_rms",
        "imu_samples",
    ) + (("bumper",) if bumper else ())
    arrays = {name: np.ascontiguousarray(rows[name]) for name in names}
    closed = arrays["bumper"] == 1 if bumper else None
    labels = sensor_labels(
        arrays["timestamps"],
        arrays["actions"][:, 1],
        arrays["speed"],
        arrays["imu_accel"],
        arrays["imu_vertical_rms"],
        arrays["pose"][:, :2],
        SensorLabelSettings(),
        bumper=closed,
    )
    return {
        **arrays,
        "event": np.full(n, -1, np.int8),
        "collision": labels["collision"].astype(np.uint8),
        "bumpiness": labels["bumpiness"].astype(np.float32),
        "bumpy": labels["bumpy"].astype(np.uint8),
    }


def shard_metadata(meta: dict, rows: np.ndarray, end_reason: str, dropped: int) -> dict:
    """The shard's attributes (docs/dataset.md): the journal's metadata, the goal, how the run ended."""
    attrs = {
        "episode_index": int(meta.get("episode_index", -1)),
        "source": "recorded",
        "vehicle": meta["vehicle"],
        "dt": float(meta["dt"]),
        "end_reason": end_reason,
        "code_version": code_version(),
        "started_at": meta["started_at"],
        "camera": json.dumps(meta["camera"]),
        "labels": json.dumps(meta["labels"]),
        "config": json.dumps(meta.get("config", {})),
        "dropped_records": dropped,
        **{k: meta[k] for k in ("world", "world_seed", "episode_seed") if k in meta},
    }
    for key in ("goal_xy", "goal_latlon"):
        known = rows[key][np.isfinite(rows[key]).all(axis=1)]
        if len(known):
            attrs[key] = known[-1].astype(np.float64)
    return attrs


# ---------------------------------------------------------------- manifest
def write_manifest(root: Path) -> dict:
    """Rewrite manifest.json (tmp + rename) from the folder's shards: counts, camera, end reasons, configs."""
    summaries = []
    for path in shard_paths(root):
        with h5py.File(path, "r") as f:
            summaries.append((plain_attrs(f), f["event"][()], tuple(f["images"].shape[1:])))
    counts = np.zeros(len(EVENT_CLASSES), np.int64)
    for _attrs, event, _shape in summaries:
        counts += np.bincount(event[event >= 0].astype(np.int64), minlength=len(EVENT_CLASSES))
    last = summaries[-1][0] if summaries else {}
    vehicles: dict[str, int] = {}
    reasons: dict[str, int] = {}
    for attrs, _event, _shape in summaries:
        vehicles[attrs["vehicle"]] = vehicles.get(attrs["vehicle"], 0) + 1
        reasons[attrs["end_reason"]] = reasons.get(attrs["end_reason"], 0) + 1
    worlds = sorted({a["world"] for a, _e, _s in summaries if "world" in a})
    manifest = {
        "source": "recorded",
        "samples": int(sum(len(e) for _a, e, _s in summaries)),
        "episodes": len(summaries),
        "episodes_requested": len(summaries),
        "complete": not any((root / SHARD_DIR).glob(f"{SHARD_PREFIX}*{JOURNAL_SUFFIX}")),
        "class_counts": {name: int(c) for name, c in zip(EVENT_CLASSES, counts)},
        "unlabelled": int(sum(int(np.sum(e < 0)) for _a, e, _s in summaries)),
        "end_reasons": dict(sorted(reasons.items())),
        "vehicles": dict(sorted(vehicles.items())),
        "image_shape": list(summaries[0][2]) if summaries else None,
        "dt": last.get("dt"),
        "camera": json.loads(last["camera"]) if summaries else None,
        "world": worlds[0] if len(worlds) == 1 else None,
        "seed": None,
        "world_seeds": {
            str(a["episode_index"]): int(a["world_seed"]) for a, _e, _s in summaries if "world_seed" in a
        },
        "runs": [
            {
                "index": int(a["episode_index"]),
                "vehicle": a["vehicle"],
                "started_at": a["started_at"],
                "samples": len(e),
                "end_reason": a["end_reason"],
            }
            for a, e, _s in summaries
        ],
        "code_version": ",".join(sorted({str(a["code_version"]) for a, _e, _s in summaries})),
        "config": json.loads(last.get("config", "{}")),
    }
    write_manifest_file(root, manifest, tag=str(os.getpid()))
    return manifest
