"""The tools as a user runs them: bad inputs refused in one line (exit 2), before the car moves for tools.drive;
the sim's clock and summary.json of a drive."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import programs
import pytest
from rover_peer import free_port

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parent.parent


def run_tool(tool: str, *overrides: str) -> subprocess.CompletedProcess:
    """`python -m tools.<tool> <overrides>` from the repo, inside this process (tests/programs.py)."""
    return programs.run_tool(f"tools.{tool}", *overrides, cwd=REPO)


def assert_refused(proc: subprocess.CompletedProcess, tool: str, *fragments: str) -> None:
    """Exit 2, one `tools.<tool>: error:` line on stderr holding every fragment, no traceback."""
    assert proc.returncode == 2, proc.stdout[-1000:] + proc.stderr[-2000:]
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"tools.{tool}: error: "), proc.stderr
    assert all(fragment in lines[0] for fragment in fragments), lines[0]
    assert "Traceback" not in proc.stdout + proc.stderr


@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    ("overrides", "fragments"),
    [
        (["goal=[1,2,3]"], ["goal=[1, 2, 3]", "two numbers", "3 values"]),
        (["goal=[500,0]"], ["goal=[500, 0]", "outside the map", "[-39, 39] m", "80 m square"]),
        (["goal_latlon=[47.5,8.5]"], ["goal_latlon=[47.5, 8.5]", "outside the map"]),
        (["vehicle.world=nope"], ["vehicle.world", "'nope'", "available: default, ood, reactive"]),
        (
            ["vehicle=mavlink", "goal=[80,0]"],
            ["goal is 80.0 m from the origin", "vehicle.geofence_radius_m=50"],
        ),
        (["vehicle=mavlink", "+vehicle.bogus=1"], ["vehicle: ", "unexpected keyword argument 'bogus'"]),
    ],
    ids=[
        "goal_shape",
        "goal_off_map",
        "goal_latlon_off_map",
        "unknown_world",
        "goal_outside_geofence",
        "vehicle_key",
    ],
)
def test_bad_goal_or_world_is_refused_before_the_car_moves(tmp_path, overrides, fragments):
    proc = run_tool("drive", "planner=pursuit", f"hydra.run.dir={tmp_path}", *overrides)
    assert_refused(proc, "drive", *fragments)
    assert not (tmp_path / "drive.jsonl").exists()


@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    ("content", "fragment"),
    [(b"", "is empty (0 bytes)"), (b"hello world\n", "not a file torch.save wrote")],
    ids=["empty", "text"],
)
def test_unreadable_checkpoint_says_why(tmp_path, content, fragment):
    path = tmp_path / "model.pt"
    path.write_bytes(content)
    proc = run_tool("drive", f"checkpoint={path}", f"hydra.run.dir={tmp_path / 'run'}")
    assert_refused(proc, "drive", str(path), fragment)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("tool", ["drive", "train", "evaluate_model"])
def test_output_dir_that_is_a_file_is_refused(tmp_path, tool):
    file = tmp_path / "taken"
    file.write_text("a file")
    assert_refused(run_tool(tool, f"hydra.run.dir={file}"), tool, f"hydra.run.dir={file}", "is a file")
    assert_refused(
        run_tool(tool, f"hydra.run.dir={file / 'run'}"), tool, f"is inside {file}, which is a file"
    )


@pytest.mark.timeout(120)
def test_collect_out_dir_that_is_a_file_is_refused(tmp_path):
    file = tmp_path / "taken"
    file.write_text("a file")
    # a real `python -m` process, so the entry point's own exit path is covered too
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.collect",
            f"out_dir={file / 'data'}",
            "episodes=1",
            f"hydra.run.dir={tmp_path / 'run'}",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert_refused(proc, "collect", f"out_dir={file / 'data'} is inside {file}, which is a file")


@pytest.mark.timeout(120)
def test_no_vehicle_answering_is_one_line_and_nothing_claims_it_stopped(tmp_path):
    port = free_port()
    proc = run_tool(
        "drive",
        "vehicle=mavlink",
        "planner=pursuit",
        f"vehicle.link.url=udpin:127.0.0.1:{port}",
        "vehicle.link.connect_timeout_s=1",
        f"hydra.run.dir={tmp_path}",
    )
    assert_refused(proc, "drive", f"no heartbeat from the vehicle on udpin:127.0.0.1:{port}")
    assert "stopped safely" not in proc.stdout and "run ended before driving" in proc.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["end_reason"] == "error" and summary["ticks"] == 0 and not summary["reached_goal"]


@pytest.mark.timeout(120)
def test_lockstep_sim_limits_and_prints_simulated_time(tmp_path):
    proc = run_tool(
        "drive",
        "planner=pursuit",
        "pace=false",
        "duration_s=3",
        "print_every_s=1",
        f"hydra.run.dir={tmp_path}",
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["end_reason"] == "duration" and summary["clock"] == "sim"
    assert summary["ticks"] == 15 and summary["run_time_s"] == pytest.approx(3.0)  # 0.2 s control period
    lines = [line for line in proc.stdout.splitlines() if line.startswith("sim_t=")]
    assert len(lines) == 3, proc.stdout  # at 0, 1 and 2 s of simulated time
    assert "driving for up to 3 s of simulated time" in proc.stdout
    assert "after 3.0 s of simulated time" in proc.stdout
    assert not summary["collision"] and summary["hit"] is None and not summary["reached_goal"]


@pytest.mark.parametrize(
    ("tool", "overrides", "fragments"),
    [
        ("drive", ["planner=nope"], ["Could not find 'planner/nope'", "available: badgr, hybrid"]),
        ("drive", ["nope=1"], ["Could not override 'nope'", "use +nope=1"]),
        ("drive", ["goal=[1,2"], ["no viable alternative at input '[1,2'"]),
        ("evaluate_drive", ["-m", "planner=pursuit,nope"], ["Could not find 'planner/nope'"]),
        ("train", ["model=nope"], ["Could not find 'model/nope'", "available:"]),
        ("collect", ["world=nowhere"], ["Could not find 'world/nowhere'"]),
        ("study", ["study.nope=1"], ["Could not override 'study.nope'"]),
    ],
    ids=[
        "group_option",
        "unknown_key",
        "malformed",
        "sweep_value",
        "train_model",
        "collect_world",
        "study_key",
    ],
)
def test_an_override_hydra_cannot_compose_is_one_line(tmp_path, tool, overrides, fragments):
    """What Hydra reports over several lines with exit 1 is one line and exit 2 before the tool starts."""
    assert_refused(run_tool(tool, *overrides, f"hydra.run.dir={tmp_path}"), tool, *fragments)
    assert not list(tmp_path.iterdir())
