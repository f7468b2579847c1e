"""Collision and bumpiness labels from what any car measures (BADGR-style self-supervision), numpy only.

Row t describes the step ending at t (docs/dataset.md); `throttle[t]` is the command sent at row t,
so the throttle in force during step t is `throttle[t - 1]`.

collision[t] = 1 when any of:
  - impact: the forward speed fell faster than the car can brake, `(speed[t-1] - speed[t]) / dt >
    impact_decel`, or the forward specific force of row t is below `-impact_specific_force`;
  - stuck: throttle at least `stuck_throttle` in force and no progress (|speed| below `stuck_speed`,
    or the position moved less than `stuck_distance_m` over the step) for `stuck_steps` rows in a
    row; every row of such a run is labelled (labels are made after the drive, so a run is known
    whole) when it began with an impact (within a row of its start) or the car was about level
    (median forward specific force, g sin pitch at rest, at most `climb_specific_force`): nose up
    and no impact is a car stalled on a slope it cannot climb, not one against an obstacle;
  - bumper: the optional per-row bumper switch was closed.
bumpiness[t] = `rms_offset + rms_scale * imu_vertical_rms[t]` where that window RMS is known (finite),
else `sample_offset + sample_scale * sqrt(mean((a_z - g)^2))` over row t's and row t-1's single
body-z samples (the step's two ends; weaker); bumpy = bumpiness > `bumpy_threshold`, the sim's rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

GRAVITY = 9.80665


@dataclass(frozen=True)
class SensorLabelSettings:
    """Thresholds of the rules above; defaults tuned on sim collections and drives (docs/dataset.md)."""

    impact_decel: float = 4.0  # m/s^2 of speed lost per second; at most 3.9 in 92,000 collision-free sim rows
    impact_specific_force: float = 10.0  # m/s^2 of forward specific force below zero in the row's IMU sample
    stuck_throttle: float = 0.5  # throttle in force that should move the car (below it mud may stall the car)
    stuck_speed: float = 0.1  # m/s: |speed| below this is no progress
    stuck_distance_m: float = 0.0  # metres per step: less than this is no progress (0 = position not used)
    stuck_steps: int = 3  # rows in a row of pushing without progress that make "stuck"
    climb_specific_force: float = (
        0.7  # m/s^2 (g sin 4 deg): a stall without impact nose-up beyond this is a climb
    )
    rms_offset: float = 0.15  # bumpiness from imu_vertical_rms: offset, m/s^2 ...
    rms_scale: float = 1.1  # ... and scale (fitted to the sim on a 20 Hz IMU drive)
    sample_offset: float = 0.94  # bumpiness from the single per-row samples: offset, m/s^2 ...
    sample_scale: float = 0.63  # ... and scale
    bumpy_threshold: float = 7.0  # m/s^2, as the sim's labels.bumpy_threshold

    def __post_init__(self) -> None:
        if self.stuck_steps < 1:
            raise ValueError(f"stuck_steps must be >= 1, got {self.stuck_steps}")


def _runs(mask: np.ndarray, length: int) -> list[tuple[int, int]]:
    """(start, stop) of every run of True in `mask` at least `length` rows long."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2]) if b - a >= length]


def collision_labels(
    timestamps: np.ndarray,
    throttle: np.ndarray,
    speed: np.ndarray,
    imu_accel: np.ndarray,
    positions: np.ndarray | None,
    settings: SensorLabelSettings,
    bumper: np.ndarray | None = None,
) -> np.ndarray:
    """Per-row collision flags (bool (T,)) from impact, stuck and bumper rules."""
    n = len(timestamps)
    hit = np.zeros(n, bool)
    if n == 0:
        return hit
    dt = np.diff(timestamps)
    with np.errstate(invalid="ignore", divide="ignore"):
        decel = np.where(dt > 0, (speed[:-1] - speed[1:]) / np.where(dt > 0, dt, 1.0), 0.0)
    impact = np.zeros(n, bool)
    impact[1:] = decel > settings.impact_decel
    impact |= imu_accel[:, 0] < -settings.impact_specific_force
    hit |= impact
    no_progress = np.abs(speed) < settings.stuck_speed
    if positions is not None and settings.stuck_distance_m > 0:
        step = np.full(n, np.inf)
        step[1:] = np.hypot(*(positions[1:, :2] - positions[:-1, :2]).T)
        no_progress |= step < settings.stuck_distance_m  # NaN positions compare False: no evidence
    pushing = np.zeros(n, bool)
    pushing[1:] = throttle[:-1] >= settings.stuck_throttle
    for start, stop in _runs(pushing & no_progress, settings.stuck_steps):
        struck = impact[max(start - 1, 0) : start + 2].any()
        level = np.median(imu_accel[start:stop, 0]) <= settings.climb_specific_force
        hit[start:stop] |= bool(
            struck or level
        )  # nose up with no impact: stalled on a slope, not on an obstacle
    if bumper is not None:
        hit |= np.asarray(bumper, bool)
    return hit


def bumpiness_labels(
    imu_accel: np.ndarray, imu_vertical_rms: np.ndarray | None, settings: SensorLabelSettings
) -> np.ndarray:
    """Per-row bumpiness (float32 (T,), m/s^2): from the step's IMU window where known, else from the row samples."""
    dev = np.square(imu_accel[:, 2].astype(np.float64) - GRAVITY)
    pair = np.sqrt((dev + np.concatenate([dev[:1], dev[:-1]])) / 2.0)
    estimate = settings.sample_offset + settings.sample_scale * pair
    if imu_vertical_rms is not None:
        rms = np.asarray(imu_vertical_rms, np.float64)
        estimate = np.where(np.isfinite(rms), settings.rms_offset + settings.rms_scale * rms, estimate)
    return np.maximum(estimate, 0.0).astype(np.float32)


def sensor_labels(
    timestamps: ArrayLike,
    throttle: ArrayLike,
    speed: ArrayLike,
    imu_accel: ArrayLike,
    imu_vertical_rms: ArrayLike | None,
    positions: ArrayLike | None,
    settings: SensorLabelSettings = SensorLabelSettings(),
    bumper: ArrayLike | None = None,
) -> dict[str, np.ndarray]:
    """collision uint8, bumpiness float32 and bumpy uint8 (T,) per row from the car's own sensors.

    timestamps (T,) s; throttle (T,) the command sent at each row; speed (T,) forward m/s;
    imu_accel (T, 3) body FLU specific force; imu_vertical_rms (T,) or None (NaN = unknown);
    positions (T, 2+) local metres or None; bumper (T,) bool or None (no switch).
    """
    timestamps = np.asarray(timestamps, np.float64)
    n = len(timestamps)
    throttle = np.asarray(throttle, np.float64).reshape(n)
    speed = np.asarray(speed, np.float64).reshape(n)
    imu_accel = np.asarray(imu_accel, np.float64).reshape(n, 3)
    positions = None if positions is None else np.asarray(positions, np.float64).reshape(n, -1)
    bumper = None if bumper is None else np.asarray(bumper, bool).reshape(n)
    rms = None if imu_vertical_rms is None else np.asarray(imu_vertical_rms, np.float64).reshape(n)
    collision = collision_labels(timestamps, throttle, speed, imu_accel, positions, settings, bumper)
    bumpiness = bumpiness_labels(imu_accel, rms, settings)
    return {
        "collision": collision.astype(np.uint8),
        "bumpiness": bumpiness,
        "bumpy": (bumpiness > settings.bumpy_threshold).astype(np.uint8),
    }
