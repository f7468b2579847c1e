"""The append-only journal a recorded run writes frame by frame, so that a killed run keeps every complete frame.

`shards/episode_NNNNNN.journal/` holds `meta.json` (written once, at the start), `frames.bin`
(fixed-size binary records, one per control tick, each ending in a CRC-32 of the rest) and
`lock` (held with flock while the run records: a journal whose lock can be taken belongs to
no running process). Each record is written and flushed to the OS at its tick, so SIGKILL
loses nothing written; a thread fsyncs the file right behind the writes against power loss.
A torn or damaged record (a size that is not a multiple of the record, a CRC that does not
match) is dropped on reading.
"""

from __future__ import annotations

import fcntl
import json
import os
import threading
import zlib
from pathlib import Path

import numpy as np

META, FRAMES, LOCK = "meta.json", "frames.bin", "lock"
FORMAT_VERSION = 2  # 2: the bumper switch byte


def row_dtype(image_shape: tuple[int, int, int], version: int = FORMAT_VERSION) -> np.dtype:
    """One record of a journal of format `version`: the frame and everything the shard's row holds, then a CRC-32
    of the bytes before it."""
    bumper = [("bumper", np.uint8)] if version >= 2 else []
    return np.dtype(
        [
            ("images", np.uint8, tuple(image_shape)),
            ("actions", np.float32, (2,)),
            ("timestamps", np.float64),
            ("image_time", np.float64),
            ("telemetry_time", np.float64),
            ("pose", np.float32, (5,)),
            ("speed", np.float32),
            ("gps", np.float64, (2,)),
            ("imu_accel", np.float32, (3,)),
            ("imu_gyro", np.float32, (3,)),
            ("imu_vertical_rms", np.float32),
            ("imu_samples", np.uint16),
            ("goal_xy", np.float64, (2,)),
            ("goal_latlon", np.float64, (2,)),
            *bumper,
            ("crc", np.uint32),
        ],
        align=False,
    )


class JournalWriter:
    """Creates a journal folder (claiming its episode index: the folder must not exist) and appends records."""

    def __init__(self, path: Path, meta: dict, image_shape: tuple[int, int, int]) -> None:
        self.path = Path(path)
        self.path.mkdir(parents=False, exist_ok=False)  # FileExistsError: another run has this index
        self._lock = open(self.path / LOCK, "w")
        fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        tmp = self.path / (META + ".tmp")
        tmp.write_text(json.dumps({**meta, "image_shape": list(image_shape), "format": FORMAT_VERSION}))
        os.replace(tmp, self.path / META)
        self.dtype = row_dtype(image_shape)
        self._record = np.zeros(1, self.dtype)
        self._file = open(self.path / FRAMES, "ab", buffering=0)
        self.frames = 0
        self._dirty = threading.Event()
        self._closing = False
        self._syncer = threading.Thread(target=self._sync_loop, name="journal-fsync", daemon=True)
        self._syncer.start()

    def append(self, fields: dict) -> None:
        """Write one record (every field of row_dtype but crc) and hand it to the OS at once."""
        record = self._record
        for name, value in fields.items():
            record[name] = value
        body = record.tobytes()[:-4]
        record["crc"] = zlib.crc32(body)
        self._file.write(record.tobytes())
        self.frames += 1
        self._dirty.set()

    def _sync_loop(self) -> None:
        while not self._closing:
            self._dirty.wait()
            self._dirty.clear()
            if not self._file.closed:
                os.fsync(self._file.fileno())

    def close(self) -> None:
        """Flush to disk, end the fsync thread, release the lock (the journal stays until finalised)."""
        self._closing = True
        self._dirty.set()
        self._syncer.join(timeout=5.0)
        os.fsync(self._file.fileno())
        self._file.close()
        self._lock.close()


def is_live(path: Path) -> bool:
    """True while a running recorder holds the journal's lock."""
    lock_path = Path(path) / LOCK
    if not lock_path.exists():
        return False
    with open(lock_path, "a") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(lock, fcntl.LOCK_UN)
    return False


def read_journal(path: Path) -> tuple[dict, np.ndarray, int]:
    """(meta, the complete records with a matching CRC, how many records were dropped); ValueError without meta."""
    path = Path(path)
    try:
        meta = json.loads((path / META).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: no readable {META} ({exc})") from None
    dtype = row_dtype(tuple(meta["image_shape"]), int(meta.get("format", 1)))
    data = (path / FRAMES).read_bytes() if (path / FRAMES).exists() else b""
    whole = len(data) // dtype.itemsize
    rows = np.frombuffer(data, dtype=dtype, count=whole)
    raw = np.frombuffer(data, dtype=np.uint8, count=whole * dtype.itemsize).reshape(whole, dtype.itemsize)
    good = np.array([zlib.crc32(r[:-4].tobytes()) == c for r, c in zip(raw, rows["crc"])], dtype=bool)
    dropped = int(whole - good.sum()) + (1 if len(data) % dtype.itemsize else 0)
    return meta, rows[good], dropped
