"""Pure pieces of the link and the pursuit planner: PWM mapping, command gate, watchdog, frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offroad_types import GeoOrigin, Observation
from planner.planners.base import image_age_scale
from planner.planners.pursuit import PursuitPlanner
from vehicle_link import watchdog as wd
from vehicle_link.limits import CommandGate
from vehicle_link.pwm import ChannelMap, override_fields, release_fields
from vehicle_link.rover import mode_name, mode_number
from vehicle_link.telemetry import frd_to_flu, yaw_ned_to_enu


def test_pwm_mapping_trim_reversal_and_release():
    throttle = ChannelMap(3, 1000, 1500, 2000)
    assert throttle.to_pwm(0.0) == 1500 and throttle.to_pwm(1.0) == 2000 and throttle.to_pwm(-1.0) == 1000
    assert ChannelMap(1, reversed=True).to_pwm(1.0) == 1100
    assert throttle.to_value(1750) == pytest.approx(0.5)
    with pytest.raises(ValueError):
        throttle.to_pwm(float("nan"))
    fields = override_fields({1: 1600, 3: 1500})
    assert fields[0] == 1600 and fields[2] == 1500 and fields[1] == 65535 and len(fields) == 18
    released = release_fields([1, 3, 9])
    assert released[0] == 0 and released[2] == 0 and released[8] == 65534 and released[1] == 65535


def test_command_gate_refuses_clamps_and_caps():
    gate = CommandGate(throttle_cap=0.4)
    assert gate.check(float("nan"), 0.1) is None and gate.check(0.0, "x") is None
    assert gate.refused == 2
    cmd = gate.check(2.0, 0.9)
    assert (cmd.steer, cmd.throttle) == (1.0, 0.4) and gate.clamped == 0 + 1
    assert gate.check(-0.5, -1.0).throttle == -1.0 and gate.clamped == 1, (
        "the cap limits driving, never braking"
    )
    assert gate.check(0.0, -3.0).throttle == -1.0 and gate.clamped == 2


def test_watchdog_stall_recovers_but_link_loss_latches():
    w = wd.Watchdog(planner_deadline_s=0.5, heartbeat_timeout_s=1.0, resume_healthy_s=2.0)
    w.heartbeat(0.0)
    assert w.evaluate(0.1).state == wd.WAITING
    w.command(0.1)
    assert w.evaluate(0.2).drive_allowed
    assert w.evaluate(0.7).state == wd.PLANNER_STALE
    w.heartbeat(0.7)
    w.command(0.8)
    assert w.evaluate(0.9).drive_allowed, "a stall recovers with the next command"
    assert w.evaluate(1.8).state == wd.LINK_LOST
    w.heartbeat(2.0)
    w.command(2.0)
    state = w.evaluate(2.1)
    assert state.state == wd.AWAITING_RESUME and not state.drive_allowed and not state.can_resume
    assert not w.resume(2.1)
    for t in np.arange(2.5, 4.6, 0.5):
        w.heartbeat(float(t))
    assert w.evaluate(4.5).can_resume and w.resume(4.5)
    assert w.evaluate(4.5).state == wd.WAITING, "resuming needs a fresh command"


def test_rover_modes_and_frames():
    assert mode_number("manual") == 0 and mode_number("HOLD") == 4 and mode_number("GUIDED") == 15
    assert mode_name(15) == "GUIDED" and mode_name(99) == "MODE99"
    with pytest.raises(ValueError):
        mode_number("FLY")
    assert yaw_ned_to_enu(0.0) == pytest.approx(math.pi / 2)  # north
    assert yaw_ned_to_enu(math.pi / 2) == pytest.approx(0.0)  # east
    assert np.allclose(frd_to_flu([0.0, 0.0, -9.81]), [0.0, 0.0, 9.81])


def _obs(
    x=0.0, y=0.0, yaw=0.0, image_age=0.0, lat=None, lon=None, goal_xy=None, speed=0.0, timestamp=0.0
) -> Observation:
    return Observation(
        image=np.zeros((4, 4, 3), np.uint8),
        timestamp=timestamp,
        x=x,
        y=y,
        yaw=yaw,
        speed=speed,
        accel=np.zeros(3),
        gyro=np.zeros(3),
        lat=lat,
        lon=lon,
        goal_xy=goal_xy,
        image_age=image_age,
    )


def test_pursuit_steers_to_goal_and_stops_there():
    planner = PursuitPlanner(goal=[10.0, 10.0], throttle=0.4)
    cmd, diag = planner.plan(_obs())
    assert cmd.steer > 0.2 and cmd.throttle == pytest.approx(0.4)  # goal to the left -> steer left
    assert diag["distance_to_goal"] == pytest.approx(math.hypot(10, 10))
    cmd, _ = PursuitPlanner(goal=[10.0, -10.0]).plan(_obs())
    assert cmd.steer < -0.2
    cmd, diag = planner.plan(_obs(x=9.8, y=9.9))
    assert cmd.throttle == 0.0 and diag["status"] == "at_goal"
    cmd, diag = PursuitPlanner().plan(_obs(goal_xy=(5.0, 0.0)))
    assert cmd.steer == pytest.approx(0.0) and diag["goal_x"] == 5.0
    assert PursuitPlanner().plan(_obs())[1]["status"] == "no_goal"


def test_pursuit_latlon_goal_uses_the_observation_fix():
    origin = GeoOrigin()
    goal_lat, goal_lon = origin.to_latlon(20.0, 0.0)
    here_lat, here_lon = origin.to_latlon(5.0, 0.0)
    _, diag = PursuitPlanner(goal_latlon=[goal_lat, goal_lon]).plan(_obs(x=5.0, lat=here_lat, lon=here_lon))
    assert diag["goal_x"] == pytest.approx(20.0, abs=0.01) and diag["goal_y"] == pytest.approx(0.0, abs=0.01)


def test_pursuit_slows_then_stops_on_stale_camera():
    planner = PursuitPlanner(
        goal=[50.0, 0.0],
        throttle=0.5,
        require_camera=True,
        taper={"image_slow_after_s": 0.5, "image_stop_after_s": 1.5},
    )
    throttles = [planner.plan(_obs(image_age=age))[0].throttle for age in (0.1, 1.0, 1.6, math.inf)]
    assert (
        throttles[0] == pytest.approx(0.5)
        and 0.0 < throttles[1] < 0.5
        and throttles[2] == 0.0
        and throttles[3] == 0.0
    )
    assert planner.plan(_obs(image_age=math.inf))[1]["status"] == "camera_lost"
    assert image_age_scale(1.0, 0.5, 1.5) == pytest.approx(0.5)


def test_stopping_model_limits_speed_by_the_distance_left():
    from planner.control.stopping import StoppingModel

    model = StoppingModel(decel_mps2=2.5, reaction_s=0.4)
    for distance in (0.5, 2.0, 6.0):
        assert model.stopping_distance(model.speed_limit(distance)) == pytest.approx(distance)
    assert model.speed_limit(0.0) == 0.0 and model.throttle_scale(0.0, 10.0) == 1.0
    assert model.throttle_scale(model.speed_limit(3.0), 3.0) == 0.0


def test_pursuit_cuts_the_throttle_in_time_to_stop_and_boosts_a_stalled_car():
    planner = PursuitPlanner(goal=[2.5, 0.0], throttle=1.0, taper={"slow_radius_m": 0.0})
    fast, diag = planner.plan(_obs(speed=3.0))
    assert fast.throttle == 0.0 and diag["speed_limit"] < 3.0, "3 m/s cannot stop within 2.5 m: brake now"
    assert planner.plan(_obs(speed=0.5))[0].throttle == pytest.approx(1.0)
    stalled = PursuitPlanner(goal=[50.0, 0.0], throttle=0.3)
    throttles = [stalled.plan(_obs(timestamp=t, speed=0.0))[0].throttle for t in (0.0, 1.0, 2.0, 3.0)]
    assert throttles == pytest.approx([0.3, 0.4, 0.5, 0.6])
    assert stalled.plan(_obs(timestamp=4.0, speed=1.0))[0].throttle == pytest.approx(0.5), (
        "given back once moving"
    )
