"""Telemetry log writer: MAVProxy/pymavlink .tlog format (8-byte big-endian microsecond stamp + raw packet)."""

from __future__ import annotations

import struct
import threading
import time
from pathlib import Path


class TlogWriter:
    """Appends every sent and received MAVLink packet to a .tlog that mavutil and MAVProxy read back."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._lock = threading.Lock()
        self.count = 0

    def write(self, packet: bytes, stamp: float | None = None) -> None:
        """Log one raw packet with its wall-clock time (s since the epoch)."""
        usec = (
            int((time.time() if stamp is None else stamp) * 1e6) & ~3
        )  # low bits clear, as mavutil writes them
        with self._lock:
            if self._file.closed:
                return
            self._file.write(struct.pack(">Q", usec) + bytes(packet))
            self.count += 1

    def close(self) -> None:
        """Flush and close the file."""
        with self._lock:
            if not self._file.closed:
                self._file.close()
