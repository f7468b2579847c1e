"""planner.learning.sensor_labels on hand-built sensor traces: each collision rule, its exclusions, bumpiness
sources."""

from __future__ import annotations

import numpy as np
import pytest

from planner.learning.sensor_labels import GRAVITY, SensorLabelSettings, sensor_labels

DT = 0.2


def trace(
    speed,
    throttle,
    accel_x=None,
    accel_z=None,
    rms=None,
    positions=None,
    bumper=None,
    settings=SensorLabelSettings(),
):
    """Labels of a drive given per-row speed and throttle (level car, quiet IMU unless given)."""
    n = len(speed)
    accel = np.zeros((n, 3))
    accel[:, 0] = 0.0 if accel_x is None else accel_x
    accel[:, 2] = GRAVITY if accel_z is None else accel_z
    return sensor_labels(np.arange(n) * DT, throttle, speed, accel, rms, positions, settings, bumper=bumper)


def test_cruising_braking_and_starting_from_rest_are_no_collision():
    speed = [0.0, 0.0, 0.3, 0.8, 1.5, 2.0, 2.0, 1.3, 0.6, 0.0, 0.0]  # drag brake: 3.5 m/s^2
    throttle = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    assert not trace(speed, throttle)["collision"].any()


def test_an_impact_is_a_collision_and_pushing_on_after_it_too():
    speed = [2.0, 2.0, 2.0, 0.1, 0.0, 0.0, 0.0, 0.0]
    labels = trace(speed, [1.0] * 8)
    assert labels["collision"].tolist() == [0, 0, 0, 1, 1, 1, 1, 1]


def test_a_forward_specific_force_spike_is_a_collision():
    labels = trace([2.0] * 5, [0.5] * 5, accel_x=[0.0, 0.0, -30.0, 0.0, 0.0])
    assert labels["collision"].tolist() == [0, 0, 1, 0, 0]


def test_a_stall_nose_up_without_impact_is_a_climb_but_on_level_ground_it_is_stuck():
    speed = [1.0, 0.6, 0.3, 0.05, 0.0, 0.0, 0.0]  # slows gradually
    throttle = [1.0] * 7
    assert not trace(speed, throttle, accel_x=2.5)["collision"].any()  # g sin 15 degrees
    assert trace(speed, throttle, accel_x=0.0)["collision"].tolist() == [0, 0, 0, 1, 1, 1, 1]


def test_a_short_stall_or_a_light_throttle_is_not_stuck():
    assert not trace([0.5, 0.0, 0.0, 0.5], [1.0] * 4)["collision"].any()
    assert not trace([0.0] * 6, [0.3] * 6)["collision"].any()


def test_positions_that_do_not_advance_count_as_no_progress_when_configured():
    speed = [0.5] * 6  # wheel-speed says moving ...
    positions = np.zeros((6, 2))  # ... GPS says not
    assert not trace(speed, [1.0] * 6, positions=positions)["collision"].any()
    settings = SensorLabelSettings(stuck_distance_m=0.05)
    assert trace(speed, [1.0] * 6, positions=positions, settings=settings)["collision"][1:].all()


def test_a_bumper_switch_marks_its_rows():
    labels = trace([1.0] * 4, [0.5] * 4, bumper=[False, True, False, False])
    assert labels["collision"].tolist() == [0, 1, 0, 0]


def test_bumpiness_from_the_imu_window_where_known_else_from_the_row_samples():
    settings = SensorLabelSettings()
    accel_z = [GRAVITY, GRAVITY + 4.0, GRAVITY, GRAVITY]
    labels = trace([1.0] * 4, [0.5] * 4, accel_z=accel_z, rms=[np.nan, np.nan, 8.0, np.nan])
    sample = settings.sample_offset + settings.sample_scale * np.sqrt(16.0 / 2)
    assert labels["bumpiness"] == pytest.approx(
        [
            settings.sample_offset,
            sample,
            settings.rms_offset + 8.0 * settings.rms_scale,
            settings.sample_offset,
        ],
        abs=1e-5,
    )
    assert labels["bumpy"].tolist() == [0, 0, 1, 0]
    assert (
        labels["bumpiness"].dtype == np.float32
        and labels["bumpy"].dtype == np.uint8
        and labels["collision"].dtype == np.uint8
    )


def test_settings_refuse_a_stuck_run_of_no_rows():
    with pytest.raises(ValueError, match="stuck_steps"):
        SensorLabelSettings(stuck_steps=0)
