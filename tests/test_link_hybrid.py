"""The hybrid planner drives a Rover over MAVLink unchanged, closed loop: docs/sitl.md's default (hybrid) command
against the Rover peer playing SITL, whose servo outputs move the bridge's PyBullet car, whose live
camera stream (MJPEG) is what the planner sees.

This checks the plumbing end to end (camera in, MHE on telemetry, CMA-ES steering and NMPC throttle
out as RC overrides, stop at the goal), so the goal is 6 m ahead of world 0's start on open ground:
how often the hybrid planner reaches far goals is measured by `tools.evaluate_drive`, not here.
"""

from __future__ import annotations

import json
import math

import pytest
from test_sitl_drive import bridge, documented, drive_documented, published_world  # noqa: F401  (bridge: a fixture)

pytestmark = pytest.mark.slow

AHEAD_M = 6.0


@pytest.mark.timeout(300)
def test_documented_default_hybrid_planner_reaches_a_goal_ahead_over_mavlink(bridge, tmp_path):  # noqa: F811
    (command,) = [
        c
        for c in documented("python -m tools.drive vehicle=sitl")
        if not any(a.startswith("planner=") for a in c)
    ]
    start = published_world(bridge)["start"]
    goal = (start["x"] + AHEAD_M * math.cos(start["yaw"]), start["y"] + AHEAD_M * math.sin(start["yaw"]))
    # no tick deadline: on a loaded runner every tick overran 0.15 s and the planner, as designed, held the car
    # at the safe command for the whole run; the deadline itself is tested in test_planner_hybrid.py
    output, summary, rest = drive_documented([*command, "deadline_s=null"], bridge, tmp_path, goal=goal)
    assert summary["end_reason"] == "goal", output[-3000:]
    assert rest < 1.5, f"came to rest {rest:.2f} m from the goal"
    rows = [json.loads(line)["diagnostics"] for line in (tmp_path / "drive.jsonl").read_text().splitlines()]
    driving = [d for d in rows if d["status"] == "driving"]
    estimator = [d["estimator_status"] for d in driving]
    assert len(driving) >= 10 and set(estimator) <= {"warming_up", "ok", "max_iterations"}, estimator
    assert estimator.count("ok") >= len(estimator) / 2, estimator  # the window fills and the MHE converges
    assert all(
        k in driving[-1]
        for k in ("time_estimator_s", "time_steering_s", "time_nmpc_s", "theta", "sigma_plan")
    )
    assert rows[-1]["status"] == "at_goal"
