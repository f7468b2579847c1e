"""The real-data path checked against the sim's truth: a MAVLink drive, its sensor labels, positions and timing.

The tests' Rover-like peer (tests/rover_peer.py) drives the project's PyBullet racecar in-process
(SimCar), so the truth comes straight from the sim: SimCar logs, every peer tick, whether the car
touched an obstacle and the world-vertical acceleration of each physics step, the quantities
sim/labels.py labels collision and bumpiness from. The drive is tools.drive's own loop
(drive_once) over MavlinkVehicle with `record=true`'s recorder, and a scripted planner: from a start
7 m north of a tree in world 0 it drives south through a mud patch (rough ground), coasts on the drag
brake, then drives into the tree (steering at it) and keeps pushing against it, as a real car with
no episode end would. The recorded shard's labels (planner.learning.sensor_labels, applied by the
recorder) are compared with the truth of the peer ticks between the telemetry behind rows t-1 and t.
The in-process car has no camera, so frame times (image_time) are not checked here.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from rover_cars import SimCar
from rover_peer import rover_and_link

from offroad_types import Command
from planner.planners.base import Planner
from sim.labels import bumpiness
from tools.driving.loop import drive_once
from tools.recorder.recorder import open_recorder

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
GPS_NOISE_M = 0.3  # conf/sim/default.yaml sensors.gps.noise_std_m: what a recorded position may be off by
TREE = (14.8, -7.8)  # a tree of world 0 with mud on its north side and nothing else within 2 m of the line
START = (TREE[0], TREE[1] + 7.0, -math.pi / 2)  # facing it
SCRIPT = ((2.5, 1.0), (3.5, 0.0), (12.0, 1.0))  # (until s, throttle): mud, coast, into the tree and push


class ScriptedPlanner(Planner):
    """Steers at the tree with the throttle of SCRIPT at the time since the first plan."""

    def __init__(self) -> None:
        self.t0: float | None = None

    def plan(self, observation):
        self.t0 = observation.timestamp if self.t0 is None else self.t0
        t = observation.timestamp - self.t0
        throttle = next((thr for until, thr in SCRIPT if t < until), 0.0)
        bearing = math.atan2(TREE[1] - observation.y, TREE[0] - observation.x) - observation.yaw
        steer = max(-1.0, min(1.0, 2.0 * math.remainder(bearing, 2 * math.pi)))
        return Command(steer, throttle), {"script_t": t}


def drive_config(out_dir: Path):
    """conf/drive.yaml as a user's `vehicle=mavlink record=true` run gets it (no tlog: the test builds the link)."""
    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        return compose(
            "drive",
            [
                "planner=pursuit",
                "vehicle=mavlink",
                "vehicle.tlog=null",
                "record=true",
                f"record_dir={out_dir / 'dataset'}",
                f"duration_s={SCRIPT[-1][0]}",
                "print_every_s=0",
                "stop_at_goal=false",
            ],
        )


def truth_rows(log, row_times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sim collision and bumpiness of the steps between consecutive row times (the first row: nothing before it)."""
    times = np.array([tick.time for tick in log])
    collision = np.zeros(len(row_times), bool)
    bump = np.zeros(len(row_times))
    for t in range(1, len(row_times)):
        ticks = [log[i] for i in np.flatnonzero((times > row_times[t - 1]) & (times <= row_times[t]))]
        collision[t] = any(tick.contact for tick in ticks)
        bump[t] = bumpiness(np.concatenate([tick.vertical_accel for tick in ticks])) if ticks else np.nan
    return collision, bump


def f1(truth: np.ndarray, predicted: np.ndarray) -> float:
    """F1 of boolean labels."""
    tp = float(np.sum(truth & predicted))
    return 2 * tp / max(float(truth.sum() + predicted.sum()), 1.0)


@pytest.mark.timeout(150)
def test_a_recorded_mavlink_drive_matches_the_sims_truth(tmp_path):
    car = SimCar(world_seed=0, start=START, log_truth=True)
    cfg = drive_config(tmp_path)
    with rover_and_link({"car": car}, arm=True) as (peer, vehicle):
        recorder = open_recorder(cfg, tmp_path, "mavlink")
        drive_once(vehicle, ScriptedPlanner(), cfg, tmp_path, interactive=False, recorder=recorder)
        log = list(car.truth_log)
    (shard,) = (tmp_path / "dataset" / "shards").glob("*.h5")
    with h5py.File(shard) as f:
        rec = {
            name: f[name][:] for name in ("timestamps", "telemetry_time", "pose", "collision", "bumpiness")
        }
        assert json.loads(f.attrs["labels"])["collision"] == "sensors"
    first = json.loads((tmp_path / "drive.jsonl").read_text().splitlines()[0])
    origin = (
        first["observation"]["timestamp"] - rec["timestamps"][0]
    )  # the run's start on the monotonic clock
    telemetry = rec["telemetry_time"] + origin
    collision, bump = truth_rows(log, telemetry)
    predicted, known = rec["collision"].astype(bool), np.isfinite(bump)
    assert collision.sum() >= 10 and (~collision).sum() >= 20 and bump[known].max() > 3.0, (
        "the drive hits the tree and crosses mud"
    )
    assert f1(collision, predicted) >= 0.9, (collision.astype(int), predicted.astype(int))
    assert np.corrcoef(bump[known], rec["bumpiness"][known])[0, 1] >= 0.8
    truth_t = np.array([tick.time for tick in log])
    truth_xy = np.array([tick.position for tick in log])
    true_xy = np.stack([np.interp(telemetry, truth_t, truth_xy[:, k]) for k in range(2)], axis=1)
    error = np.hypot(*(rec["pose"][:, :2] - true_xy).T)
    assert np.percentile(error, 95) < GPS_NOISE_M, (
        f"recorded positions off the sim's by {np.percentile(error, 95):.2f} m (95th percentile)"
    )
    assert np.all(np.abs(rec["telemetry_time"] - rec["timestamps"]) < 1.0 / float(cfg.rate_hz)), (
        "telemetry within one control period of its row"
    )
