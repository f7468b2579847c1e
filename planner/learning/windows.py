"""Cut an episode into prediction windows: H future actions and the labels they lead to.

A window starts at row t with a stride of k frames (k = 1, 2, 3 stands for 1x, 2x, 3x
speed). Step j = 1..H covers rows t+(j-1)k+1 .. t+jk: its action is the mean of the
actions applied over those frames, its displacement is that of row t+jk, and it is a
collision (bumpy) step if any covered row is. Its event class follows `label_rule`:
`stride_priority` (the default) takes the sim's own priority over all covered rows (the
first obstacle met in any of them, else jump if any row is one, else the last row's
surface): a planner that skips 0.4 s must know what it passes in that 0.4 s.
`last_frame` (checkpoints trained before that rule) takes row t+jk's class alone. Windows never cross an
episode boundary. An episode that ends in a collision is padded as BADGR does: rows past
the end repeat the last row (collision stays 1, the car stays put) and the action is the
last one applied; every other episode only yields windows that fit inside it.
A step whose covered rows include a row without that label (docs/dataset.md "Missing labels":
event -1, collision/bumpy 255) has no label: event -1, collision/bumpy NaN, whatever the
other covered rows say (a stride's label summarises all of its rows, so it is unknown when one
of them is); the loss and the metrics skip it.
The window also carries the car's speed at its start, scaled like the throttle (times
stride / max stride): at stride k the data stands for a car k times as fast.
"""

from __future__ import annotations

import numpy as np

from offroad_types import EVENT_INDEX, OBSTACLE_CLASSES
from planner.learning.shards import MISSING_EVENT, MISSING_FLAG, Episode

LABEL_RULES = ("stride_priority", "last_frame")
_OBSTACLE_IDS = np.array([EVENT_INDEX[name] for name in OBSTACLE_CLASSES])
_JUMP = EVENT_INDEX["jump"]


def stride_events(events: np.ndarray) -> np.ndarray:
    """Event class per step of (H, k) covered rows' classes by the sim's priority (see module doc)."""
    obstacle = np.isin(events, _OBSTACLE_IDS)
    jump = events == _JUMP
    first_obstacle = events[np.arange(len(events)), np.argmax(obstacle, axis=1)]
    return np.where(obstacle.any(axis=1), first_obstacle, np.where(jump.any(axis=1), _JUMP, events[:, -1]))


def _flag_target(flags: np.ndarray) -> np.ndarray:
    """Per step of (H, k) covered rows' 0/1 flags: 1 if any row is set, NaN if any row has no label."""
    target = flags.max(axis=1).astype(np.float32)
    return np.where((flags == MISSING_FLAG).any(axis=1), np.float32(np.nan), target)


def valid_strides(episode: Episode, horizon: int, strides: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Window starts of an episode and, per start, how many of the sorted `strides` fit there."""
    last = episode.length - 1
    starts = np.arange(max(last, 0))
    count: np.ndarray | int  # an int 0 without strides
    if episode.ends_in_collision:
        count = np.full(starts.shape, len(strides))
    else:
        count = sum(((starts + horizon * k) <= last).astype(np.int64) for k in strides)
    keep = count > 0
    return starts[keep], np.asarray(count)[keep]


def make_window(
    episode: Episode,
    start: int,
    stride: int,
    horizon: int,
    max_stride: int,
    label_rule: str = "stride_priority",
) -> dict[str, np.ndarray]:
    """Actions (H, 2) and targets of the window at `start` with `stride` (see module doc).

    The throttle feature is the mean throttle times stride / max_stride, so throttle 1 at
    the largest stride means the fastest speed the data shows; `speed` (m/s) is scaled alike.
    """
    last = episode.length - 1
    steps = np.arange(1, horizon + 1)
    covered = start + (steps[:, None] - 1) * stride + 1 + np.arange(stride)[None, :]  # (H, k) rows
    rows = np.minimum(covered, last)
    applied = np.minimum(covered - 1, max(last - 1, 0))  # actions[t'] acts from t' to t'+1
    actions = episode.actions[applied].mean(axis=1)
    actions[:, 1] *= stride / max_stride
    target = rows[:, -1]
    x0, y0, yaw0 = episode.pose[start, 0], episode.pose[start, 1], episode.pose[start, 2]
    dx = episode.pose[target, 0] - x0
    dy = episode.pose[target, 1] - y0
    c, s = np.cos(yaw0), np.sin(yaw0)
    displacement = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)
    return {
        "actions": actions.astype(np.float32),
        "speed": np.asarray(episode.speed[start] * stride / max_stride, dtype=np.float32),
        "event_now": np.asarray(episode.event[start], dtype=np.int64),  # label-persistence reference only
        "event": np.where(
            (episode.event[rows] == MISSING_EVENT).any(axis=1),
            MISSING_EVENT,
            stride_events(episode.event[rows]) if label_rule == "stride_priority" else episode.event[target],
        ).astype(np.int64),
        "collision": _flag_target(episode.collision[rows]),
        "bumpy": _flag_target(episode.bumpy[rows]),
        "displacement": displacement.astype(np.float32),
    }
