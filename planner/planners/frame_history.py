"""The recent camera frames, so a two-frame model gets the image of `frame_gap_steps` steps earlier.

Training pairs each image with the one gap x stride rows (gap x 0.2 s at 1x) before it; the
planner runs at its own tick rate and camera frames arrive when they arrive, so it keeps the
recent frames with their capture times and hands back the one captured closest to gap x 0.2 s
before the newest.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class FrameHistory:
    """Recent (capture time, image) pairs; `previous` adds a frame and returns its partner."""

    def __init__(self, step_s: float, keep_s: float) -> None:
        """`step_s` is how old the partner frame should be; frames older than `keep_s` are dropped."""
        if not 0 < step_s < keep_s:
            raise ValueError(f"need 0 < step_s < keep_s, got step_s={step_s}, keep_s={keep_s}")
        self.step_s, self.keep_s = float(step_s), float(keep_s)
        self.frames: deque[tuple[float, np.ndarray]] = deque()

    def reset(self) -> None:
        """Forget every frame (a new run)."""
        self.frames.clear()

    def previous(self, image: np.ndarray, capture_time: float) -> np.ndarray:
        """Record `image` (once per capture time) and return the kept frame captured closest to step_s before it.

        Until older frames exist, that is the oldest kept one, at the start the image itself:
        no motion, as for the first rows of a training episode.
        """
        if not self.frames or capture_time > self.frames[-1][0]:
            self.frames.append((capture_time, image))
        while capture_time - self.frames[0][0] > self.keep_s:
            self.frames.popleft()
        target = capture_time - self.step_s
        return min(self.frames, key=lambda frame: abs(frame[0] - target))[1]
