"""A periodic worker thread that stops cleanly and reports (not swallows) the exceptions of its body."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger(__name__)


class PeriodicThread:
    """Calls `body()` every `period_s` until stopped; an exception goes to `on_error` and the loop goes on."""

    def __init__(
        self, name: str, period_s: float, body: Callable[[], None], on_error: Callable[[BaseException], None]
    ) -> None:
        self.period_s = float(period_s)
        self._body = body
        self._on_error = on_error
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Ask the loop to end and wait for it."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def _run(self) -> None:
        next_time = time.monotonic()
        while not self._stop.is_set():
            try:
                self._body()
            except Exception as exc:  # reported to the owner, which turns it into a safe state
                log.exception("%s failed", self._thread.name)
                self._on_error(exc)
            next_time += self.period_s
            delay = next_time - time.monotonic()
            if delay < -self.period_s:  # fell far behind: do not burst to catch up
                next_time, delay = time.monotonic(), 0.0
            self._stop.wait(max(0.0, delay))
