"""Camera reader: OpenCV VideoCapture (device index, file or stream URL) in its own thread, newest frame kept."""

from __future__ import annotations

import logging
import threading
import time

import cv2
import numpy as np

log = logging.getLogger(__name__)


def parse_source(source: int | str) -> int | str:
    """Device index for "0"/0, otherwise the file path or URL unchanged."""
    if isinstance(source, int):
        return source
    text = str(source).strip()
    return int(text) if text.isdigit() else text


class CameraReader:
    """Reads frames continuously so `latest()` is always the newest; reopens a lost source after `reopen_s`."""

    def __init__(
        self,
        source: int | str,
        width: int | None = None,
        height: int | None = None,
        reopen_s: float = 1.0,
        file_realtime: bool = True,
    ) -> None:
        self.source = parse_source(source)
        self.width, self.height = width, height
        self.reopen_s = float(reopen_s)
        self.file_realtime = file_realtime
        self._frame: np.ndarray | None = None
        self._stamp = -float("inf")
        self.frames = 0
        self.failures = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"camera:{self.source}", daemon=True)

    def start(self) -> CameraReader:
        """Start the reader thread."""
        self._thread.start()
        return self

    def latest(self) -> tuple[np.ndarray | None, float]:
        """(newest RGB frame or None, its age in seconds; inf when there never was one)."""
        with self._lock:
            return self._frame, time.monotonic() - self._stamp

    def close(self) -> None:
        """Stop the thread and release the device."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _open(self) -> cv2.VideoCapture | None:
        cap = cv2.VideoCapture(self.source)
        if not cap.isOpened():
            cap.release()
            self.failures += 1
            log.warning("camera %r could not be opened; retrying in %.1f s", self.source, self.reopen_s)
            return None
        if isinstance(self.source, int):
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # newest frame, not a queue of old ones
        return cap

    def _frame_period(self, cap: cv2.VideoCapture) -> float:
        is_file = isinstance(self.source, str) and "://" not in self.source
        fps = cap.get(cv2.CAP_PROP_FPS) if is_file and self.file_realtime else 0.0
        return 1.0 / fps if fps and fps > 0 else 0.0

    def _run(self) -> None:
        while not self._stop.is_set():
            cap = self._open()
            if cap is None:
                self._stop.wait(self.reopen_s)
                continue
            period = self._frame_period(cap)
            try:
                while not self._stop.is_set():
                    started = time.monotonic()
                    ok, bgr = cap.read()
                    if not ok or bgr is None:
                        self.failures += 1
                        break
                    self._store(bgr)
                    if period:
                        self._stop.wait(max(0.0, period - (time.monotonic() - started)))
            finally:
                cap.release()
            self._stop.wait(self.reopen_s)

    def _store(self, bgr: np.ndarray) -> None:
        if self.width and self.height and (bgr.shape[1], bgr.shape[0]) != (self.width, self.height):
            bgr = cv2.resize(bgr, (self.width, self.height), interpolation=cv2.INTER_AREA)
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        with self._lock:
            self._frame, self._stamp = rgb, time.monotonic()
            self.frames += 1
