"""A bumper switch feeding the recorder's collision labels: over MAVLink (RC_CHANNELS from the tests' Rover peer, a
press shorter than a control period) and on the sim vehicle (its chassis-to-obstacle contact), plus refused settings."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
from pathlib import Path

import h5py
import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from programs import run_tool
from rover_peer import rover_and_link

from offroad_types import Command
from planner.learning.sensor_labels import sensor_labels
from planner.planners.base import Planner
from tools.driving.loop import drive_once
from tools.recorder.recorder import NO_BUMPER, open_recorder
from vehicle_link.mavlink import MavlinkVehicle
from vehicle_link.sim import SimVehicle

ROOT = Path(__file__).resolve().parents[1]
CHANNEL, OPEN_PWM, CLOSED_PWM = 7, 1100, 1900  # the switch on RC7: open reads 1100 us, closed 1900 us
PRESS_TICK = 6  # the planner presses the switch right after the observation of this tick


def drive_config(out_dir: Path, vehicle: str, *overrides: str):
    """conf/drive.yaml as a user's `record=true` run gets it, with the vehicle's bumper overrides."""
    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        return compose(
            "drive",
            [
                "planner=pursuit",
                f"vehicle={vehicle}",
                "record=true",
                f"record_dir={out_dir / 'dataset'}",
                "print_every_s=0",
                "stop_at_goal=false",
                *overrides,
            ],
        )


def recorded(out_dir: Path) -> tuple[dict, dict]:
    """The run's one shard: its datasets and attributes."""
    (shard,) = (out_dir / "dataset" / "shards").glob("*.h5")
    with h5py.File(shard) as f:
        return {name: f[name][()] for name in f if name != "images"}, dict(f.attrs)


def jsonl_extras(out_dir: Path) -> list[dict]:
    return [
        json.loads(line)["observation"]["extras"]
        for line in (out_dir / "drive.jsonl").read_text().splitlines()
    ]


class Switch:
    """The receiver's inputs of the peer: RC7 open, closed in exactly one RC_CHANNELS message after press()."""

    def __init__(self) -> None:
        self._pressed = threading.Event()
        self.closed_messages = 0

    def press(self) -> None:
        self._pressed.set()

    def __call__(self, t: float) -> dict[int, int]:
        if self._pressed.is_set():
            self._pressed.clear()
            self.closed_messages += 1
            return {CHANNEL: CLOSED_PWM}
        return {CHANNEL: OPEN_PWM}


class PressingPlanner(Planner):
    """Drives gently east (throttle below the stuck rule's) and presses the switch once, at PRESS_TICK."""

    def __init__(self, switch: Switch) -> None:
        self.switch, self.ticks = switch, 0

    def plan(self, observation):
        if self.ticks == PRESS_TICK:
            self.switch.press()
        self.ticks += 1
        return Command(0.0, 0.4), {}


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_a_short_press_over_mavlink_is_the_collision_of_its_tick(tmp_path):
    switch = Switch()
    cfg = drive_config(
        tmp_path, "mavlink", "vehicle.tlog=null", f"vehicle.bumper_channel={CHANNEL}", "duration_s=3"
    )
    with rover_and_link({"rc_inputs": switch}, arm=True, bumper_channel=CHANNEL) as (peer, vehicle):
        recorder = open_recorder(cfg, tmp_path, "mavlink")
        drive_once(vehicle, PressingPlanner(switch), cfg, tmp_path, interactive=False, recorder=recorder)
        assert (
            vehicle.interval_results["RC_CHANNELS"] == "ACCEPTED"
            and vehicle.telemetry_rates_hz["RC_CHANNELS"] == 20.0
        )
        sent = [values[CHANNEL - 1] for _t, values in peer.log.rc_channels]
    arrays, attrs = recorded(tmp_path)
    assert switch.closed_messages == 1 and sent.count(CLOSED_PWM) == 1  # one 50 ms sample of a 200 ms tick
    assert len(sent) >= 3 * 20 * 0.8, "RC_CHANNELS streams at the requested 20 Hz"
    rows = len(arrays["timestamps"])
    assert rows >= 12 and arrays["bumper"].dtype == np.uint8
    expected = np.zeros(rows, np.uint8)
    expected[PRESS_TICK + 1] = 1  # pressed after tick 6's observation: latched until tick 7's
    np.testing.assert_array_equal(arrays["bumper"], expected)
    np.testing.assert_array_equal(arrays["collision"], expected)
    assert [e["bumper"] for e in jsonl_extras(tmp_path)] == expected.astype(bool).tolist()
    assert json.loads(attrs["labels"])["collision"] == "sensors+bumper"


class RammingPlanner(Planner):
    """Steers at the static obstacle nearest to the car's start, drives into it and keeps pushing (below the stuck
    rule's throttle: the car's other sensors see little of the contact, the bumper sees all of it)."""

    def __init__(self, vehicle: SimVehicle) -> None:
        self.vehicle = vehicle
        self.target: tuple[float, float] | None = None

    def plan(self, observation):
        if self.target is None:
            self.target = min(
                ((o.x, o.y) for o in self.vehicle.sim.world.layout.obstacles),
                key=lambda p: math.hypot(p[0] - observation.x, p[1] - observation.y),
            )
        bearing = math.atan2(self.target[1] - observation.y, self.target[0] - observation.x) - observation.yaw
        return Command(max(-1.0, min(1.0, 2.0 * math.remainder(bearing, 2 * math.pi))), 0.45), {}


@pytest.mark.timeout(180)
@pytest.mark.slow
def test_the_sim_vehicle_with_a_bumper_labels_its_contact_rows(tmp_path):
    cfg = drive_config(tmp_path, "sim", "vehicle.bumper=true", "duration_s=10", "pace=false")
    vehicle = SimVehicle(bumper=True)
    planner = RammingPlanner(vehicle)
    recorder = open_recorder(cfg, tmp_path, "sim")
    summary = drive_once(vehicle, planner, cfg, tmp_path, interactive=False, recorder=recorder)
    target = planner.target
    arrays, attrs = recorded(tmp_path)
    bumper = arrays["bumper"]
    assert set(np.unique(bumper)) <= {0, 1} and NO_BUMPER not in bumper
    contact = np.flatnonzero(bumper)
    assert len(contact) >= 3, "the car reached the obstacle and pushed on against it"
    assert (
        summary["end_reason"] != "episode_collision" and not summary["collision"]
    )  # contact does not end the run
    assert (arrays["collision"][contact] == 1).all()
    sensors_only = sensor_labels(
        arrays["timestamps"],
        arrays["actions"][:, 1],
        arrays["speed"],
        arrays["imu_accel"],
        arrays["imu_vertical_rms"],
        arrays["pose"][:, :2],
    )["collision"]
    assert sensors_only[contact].mean() < 0.5, "without the switch most contact rows go unlabelled"
    assert not bumper[: contact[0]].any() and len(bumper) > contact[0] + 2
    position = arrays["pose"][contact[0], :2]
    assert (
        math.hypot(position[0] - target[0], position[1] - target[1]) < 3.0
    )  # touching the obstacle driven at
    assert [bool(e["bumper"]) for e in jsonl_extras(tmp_path)] == bumper.astype(bool).tolist()
    assert json.loads(attrs["labels"])["collision"] == "sensors+bumper"


def test_without_a_switch_nothing_changes():
    vehicle = MavlinkVehicle()
    assert "RC_CHANNELS" not in vehicle.telemetry_rates_hz and vehicle.bumper_channel is None
    assert MavlinkVehicle(bumper_channel=9, telemetry_rates_hz={"RC_CHANNELS": 50.0}).telemetry_rates_hz == {
        "RC_CHANNELS": 50.0
    }


@pytest.mark.parametrize(
    "override, message",
    [
        ("vehicle.bumper_channel=19", "bumper_channel=19: must be an RC input channel 1-18"),
        ("vehicle.bumper_channel=0", "bumper_channel=0: must be an RC input channel 1-18"),
        ("vehicle.bumper_pwm=high", "bumper_pwm='high': must be a PWM in microseconds"),
        ("vehicle.bumper_channel=3", "bumper_channel=3: is the configured throttle channel"),
    ],
)
@pytest.mark.slow
def test_a_bad_bumper_setting_is_one_line_before_the_vehicle_starts(tmp_path, override, message):
    args = [
        f"hydra.run.dir={tmp_path}",
        "planner=pursuit",
        "vehicle=mavlink",
        "vehicle.link.url=udpin:127.0.0.1:9",
        "vehicle.tlog=null",
        "record=true",
        override,
    ]
    if override == "vehicle.bumper_channel=19":  # one case through a real `python -m`
        proc = subprocess.run(
            [sys.executable, "-m", "tools.drive", *args], cwd=ROOT, capture_output=True, text=True, timeout=90
        )
    else:
        proc = run_tool("tools.drive", *args, cwd=ROOT)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.startswith("tools.drive: error: vehicle: ") and message in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "vehicle ready" not in proc.stdout


def test_the_sim_bumper_must_be_a_boolean():
    with pytest.raises(ValueError, match="bumper='yes': must be true or false"):
        SimVehicle(bumper="yes")
