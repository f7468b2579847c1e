"""`python -m tools.evaluate_drive`: one scored drive per world with the shipped model, resume, bad input, the
figure's legend."""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from planner_fixtures import trained_checkpoint
from programs import run_tool
from rover_peer import wait_until

from sim.config import load_group_config
from sim.layout import generate_layout
from tools.driving.metrics import mean_uncertainty, proportion_interval, speed_stats, timing_stats
from tools.driving.report import ReturnWeights, aggregate, hit_approach, legend_handles, outcome, score_run

REPO = Path(__file__).resolve().parent.parent
SHORT = "vehicle.sim_overrides={max_episode_steps: 12}"  # 12 ticks = 2.4 s of sim time per world


def start(out_dir: Path, *overrides: str) -> subprocess.Popen:
    """Start tools.evaluate_drive (sampling planner, shipped checkpoint by default) into out_dir, as a process."""
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tools.evaluate_drive",
            f"hydra.run.dir={out_dir}",
            "progress=false",
            *overrides,
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def finish(proc: subprocess.Popen, timeout: float = 240) -> str:
    out, _ = proc.communicate(timeout=timeout)
    return out


def evaluate(out_dir: Path, *overrides: str) -> tuple[int, str]:
    """Run tools.evaluate_drive as `start` does, inside this process: its exit code and stdout + stderr."""
    proc = run_tool(
        "tools.evaluate_drive", f"hydra.run.dir={out_dir}", "progress=false", *overrides, cwd=REPO
    )
    return proc.returncode, proc.stdout + proc.stderr


@pytest.mark.timeout(300)
@pytest.mark.slow
def test_scores_every_world_and_resumes_without_driving_again(tmp_path):
    code, out = evaluate(tmp_path, "worlds=2", "first_world=3", SHORT)
    assert code == 0, out
    result = json.loads((tmp_path / "closed_loop.json").read_text())
    assert set(result["worlds"]) == {"3", "4"} and result["totals"]["runs"] == 2
    assert result["checkpoint"] == "models/transformer_h10.pt"  # the sampling planner's model
    for seed, score in result["worlds"].items():
        summary = json.loads((tmp_path / f"world_{seed}" / "summary.json").read_text())
        assert score["end_reason"] == summary["end_reason"] and score["ticks"] == summary["ticks"]
        assert score["ticks"] <= 12 and score["sim_time_s"] == pytest.approx(0.2 * score["ticks"])
        if score["outcome"] != "collision":
            assert score["ticks"] == 12 and score["outcome"] == "episode_step_limit"
        assert score["path_length_m"] > 0.5  # the car drove
        start, end = score["start_distance_m"], score["final_distance_m"]
        assert score["progress"] == pytest.approx((start - end) / start, abs=1e-3)
        assert abs(start - end) <= score["path_length_m"] + 1e-3
    assert (tmp_path / "trajectories.png").stat().st_size > 10_000
    assert "| 3 |" in (tmp_path / "closed_loop.md").read_text()
    first_log = (tmp_path / "world_3" / "drive.jsonl").read_bytes()

    code, out = evaluate(tmp_path, "worlds=3", "first_world=3", SHORT)
    assert code == 0, out
    again = json.loads((tmp_path / "closed_loop.json").read_text())
    assert again["totals"]["runs"] == 3 and again["worlds"]["3"] == result["worlds"]["3"]
    assert (tmp_path / "world_3" / "drive.jsonl").read_bytes() == first_log

    code, out = evaluate(tmp_path, "worlds=3", "first_world=3", SHORT, "planner.throttle=0.3")
    assert code == 2 and "planner differ" in out and "new hydra.run.dir" in out


@pytest.mark.timeout(300)
@pytest.mark.slow
def test_ctrl_c_keeps_finished_worlds_and_a_rerun_completes(tmp_path):
    proc = start(tmp_path, "worlds=4", SHORT)
    assert wait_until(lambda: (tmp_path / "world_0" / "summary.json").is_file(), 200) is not None
    proc.send_signal(signal.SIGINT)
    out = finish(proc)
    assert proc.returncode == 130, out
    assert "rerun with hydra.run.dir" in out and not (tmp_path / "closed_loop.json").exists()
    kept = (tmp_path / "world_0" / "drive.jsonl").read_bytes()

    proc = start(tmp_path, "worlds=4", SHORT)
    out = finish(proc)
    assert proc.returncode == 0, out
    assert json.loads((tmp_path / "closed_loop.json").read_text())["totals"]["runs"] == 4
    assert (tmp_path / "world_0" / "drive.jsonl").read_bytes() == kept


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_a_collision_names_what_was_hit(tmp_path):
    """Pursuit drives straight at world 1's goal and hits an obstacle within seconds."""
    code, out = evaluate(tmp_path, "worlds=1", "first_world=1", "planner=pursuit", "planner.throttle=0.5")
    assert code == 0, out
    result = json.loads((tmp_path / "closed_loop.json").read_text())
    score = result["worlds"]["1"]
    assert result["checkpoint"] is None  # pursuit drives no model
    assert score["outcome"] == "collision" and score["hit"] in ("tree", "other_obstacle", "human")
    assert result["totals"]["hits"] == {score["hit"]: 1} and f"collision ({score['hit']})" in out
    summary = json.loads((tmp_path / "world_1" / "summary.json").read_text())
    assert summary["collision"] and summary["hit"] == score["hit"] and not summary["reached_goal"]
    contact = score["contact"]  # who ran into whom, from the sim's contact
    assert contact["struck_by"] in ("car", "obstacle") and -180 <= contact["bearing_deg"] <= 180
    totals = result["totals"]
    assert totals["collisions_car_drove_into"] + totals["collisions_obstacle_reached_car"] == 1
    assert totals["risk_by_throttle"] is None and score["warning_before"] is None  # pursuit predicts nothing


@pytest.mark.timeout(200)
@pytest.mark.slow
def test_a_comparison_pairs_the_worlds_with_a_reference_evaluation(tmp_path):
    reference, compared = tmp_path / "reference", tmp_path / "compared"
    _, out = evaluate(
        reference, "worlds=2", "first_world=1", "planner=pursuit", "planner.throttle=0.5", SHORT
    )
    code, out = evaluate(
        compared,
        "worlds=2",
        "first_world=1",
        "planner=pursuit",
        "planner.throttle=0.3",
        SHORT,
        f"compare_to={reference / 'closed_loop.json'}",
    )
    assert code == 0, out
    mine = json.loads((compared / "closed_loop.json").read_text())
    theirs = json.loads((reference / "closed_loop.json").read_text())["worlds"]
    paired = mine["paired"]
    assert paired["worlds"] == 2 and set(paired["outcomes"]) == {"1", "2"}
    goals = [(mine["worlds"][w]["outcome"] == "goal", theirs[w]["outcome"] == "goal") for w in ("1", "2")]
    g = paired["goal"]
    assert (g["both"], g["only_a"], g["only_b"], g["neither"]) == (
        sum(a and b for a, b in goals),
        sum(a and not b for a, b in goals),
        sum(b and not a for a, b in goals),
        sum(not a and not b for a, b in goals),
    )
    differences = [mine["worlds"][w]["return"] - theirs[w]["return"] for w in ("1", "2")]
    assert paired["return"]["mean_difference"] == pytest.approx(np.mean(differences), abs=1e-9)
    assert "Paired against" in (compared / "closed_loop.md").read_text()


@pytest.mark.timeout(200)
@pytest.mark.slow
def test_a_sweep_ranks_its_runs(tmp_path):
    proc = run_tool(
        "tools.evaluate_drive",
        "-m",
        f"hydra.sweep.dir={tmp_path}",
        "progress=false",
        "worlds=1",
        "first_world=1",
        "planner=pursuit",
        "planner.throttle=0.3,0.5",
        SHORT,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = json.loads((tmp_path / "sweep.json").read_text())
    assert sorted(r["overrides"][-2] for r in rows) == ["planner.throttle=0.3", "planner.throttle=0.5"]
    for row in rows:
        run = json.loads((tmp_path / row["run"] / "closed_loop.json").read_text())
        assert {k: row[k] for k in run["totals"]} == run["totals"]
    keys = [(-r["goals"], r["collisions"], -r["mean_progress"]) for r in rows]
    assert keys == sorted(keys)
    assert (tmp_path / "sweep.md").read_text().count("planner.throttle=") == 2


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["worlds=0"], "worlds must be at least 1"),
        (["vehicle=mavlink"], "needs vehicle=sim"),
        (["goal=[500,0]"], "goal=[500, 0] is outside the map of world 'default'"),
        (
            ["vehicle.world=nope"],
            "vehicle.world: unknown world config 'nope'; available: default, ood, reactive",
        ),
        (
            ["compare_to=/nonexistent/closed_loop.json"],
            "compare_to=/nonexistent/closed_loop.json: not a closed_loop.json",
        ),
    ],
)
@pytest.mark.slow
def test_refuses_bad_input(tmp_path, overrides, message):
    code, out = evaluate(tmp_path, *overrides)
    assert code == 2 and message in out


@pytest.mark.slow
def test_refuses_a_model_of_another_camera(tmp_path):
    code, out = evaluate(
        tmp_path,
        f"checkpoint={trained_checkpoint()}",
        "vehicle.sim_overrides={sensors: {camera: {fov_h_deg: 90.0}}}",
    )
    assert code == 2 and "another camera" in out and "fov_h_deg" in out
    assert not list(tmp_path.glob("world_*"))  # refused before any world was driven


def write_run(
    run_dir: Path,
    path: list[tuple[float, float]],
    goal: tuple[float, float],
    end_reason: str,
    reason: str | None = None,
) -> None:
    run_dir.mkdir()
    lines = [
        {"observation": {"x": x, "y": y}, "diagnostics": {"goal_x": goal[0], "goal_y": goal[1]}}
        for x, y in path
    ]
    (run_dir / "drive.jsonl").write_text("\n".join(json.dumps(line) for line in lines) + "\n")
    (run_dir / "summary.json").write_text(
        json.dumps({"end_reason": end_reason, "ticks": len(path), "final_status": {"reason": reason}})
    )


def test_trajectories_legend_names_every_mark():
    labels = [handle.get_label() for handle in legend_handles()]
    assert labels == [
        "road",
        "tree",
        "other obstacle",
        "human's walking line",
        "start",
        "goal",
        "end: goal reached",
        "end: collision",
        "end: other (step limit, flip, ...)",
    ]


def test_score_of_a_known_path(tmp_path):
    write_run(
        tmp_path / "a", [(0.0, 0.0), (3.0, 0.0), (3.0, 4.0)], (10.0, 0.0), "episode_collision", "hit human"
    )
    write_run(tmp_path / "b", [(0.0, 0.0), (9.5, 0.0)], (10.0, 0.0), "goal")
    weights = ReturnWeights(episode_steps=10, position_weight=1.0, bumpiness_weight=0.5)
    a, b = score_run(tmp_path / "a", 0.2, weights), score_run(tmp_path / "b", 0.2, weights)
    assert a["outcome"] == "collision" and a["hit"] == "human" and b["hit"] is None
    assert a["path_length_m"] == pytest.approx(7.0)
    assert a["start_distance_m"] == 10.0 and a["final_distance_m"] == pytest.approx(
        math.hypot(7, 4), abs=1e-3
    )
    assert a["progress"] == pytest.approx(1 - math.hypot(7, 4) / 10, abs=1e-4) and a[
        "sim_time_s"
    ] == pytest.approx(0.6)
    assert b["outcome"] == "goal" and b["progress"] == pytest.approx(0.95)
    assert outcome("episode_step_limit") == "episode_step_limit"
    # return: the first tick heads at the goal (0), the second turns 90 degrees off it (-0.5);
    # the collision then costs 1 + 1 + 0.5 for each of the 8 ticks left of the 10-tick episode
    assert a["return"] == pytest.approx(-0.5 - 8 * 2.5) and b["return"] == pytest.approx(0.0)
    totals = aggregate({0: a, 1: b})
    assert totals == {
        "runs": 2,
        "goals": 1,
        "collisions": 1,
        "hits": {"human": 1},
        "hits_in_camera_view_before": 0,
        "collisions_car_drove_into": 0,
        "collisions_obstacle_reached_car": 0,  # no contact was recorded
        "recoveries": 0,
        "unheeded_warnings": 0,
        "mean_progress": pytest.approx((a["progress"] + 0.95) / 2, abs=1e-4),
        "mean_path_length_m": pytest.approx(8.25),
        "goal_rate_ci95": pytest.approx([0.0945, 0.9055], abs=1e-4),
        "collision_rate_ci95": pytest.approx([0.0945, 0.9055], abs=1e-4),
        "mean_return": pytest.approx(-10.25),
        "mean_speed_m_s": 0.0,
        "std_speed_m_s": 0.0,
        "mean_uncertainty": None,
    }


def test_speed_uncertainty_and_planning_time_of_a_run():
    records = [
        {
            "observation": {"x": 0.0, "y": 0.0, "speed": s},
            "diagnostics": {"uncertainty": u, "plan_time_s": p, "time_nmpc_s": p / 2},
        }
        for s, u, p in [(1.0, 0.1, 0.010), (2.0, 0.3, 0.020), (3.0, None, 0.030)]
    ]
    assert speed_stats(records) == {"mean_speed_m_s": 2.0, "std_speed_m_s": pytest.approx(0.8165, abs=1e-4)}
    assert mean_uncertainty(records) == pytest.approx(0.2)
    timing = timing_stats(records)
    assert timing["plan_time"]["median_ms"] == pytest.approx(20.0) and timing["time_nmpc"][
        "median_ms"
    ] == pytest.approx(10.0)
    assert timing["plan_time"]["p95_ms"] == pytest.approx(29.0)
    assert proportion_interval(0, 0) is None and proportion_interval(10, 10)[1] == 1.0


def write_ticks(run_dir: Path, poses: list[tuple[float, float, float, float]]) -> None:
    """A drive.jsonl of (sim time, x, y, yaw) ticks."""
    run_dir.mkdir()
    lines = [{"observation": {"timestamp": t, "x": x, "y": y, "yaw": yaw}} for t, x, y, yaw in poses]
    (run_dir / "drive.jsonl").write_text("\n".join(json.dumps(line) for line in lines) + "\n")


def test_hit_approach_finds_the_hit_obstacle_a_second_before(tmp_path):
    layout = generate_layout(load_group_config("world", "default"), 0)
    camera = load_group_config("sim", "default").sensors.camera
    tree = next(o for o in layout.obstacles if o.event == "tree")
    # driving east straight at the tree: 3 m short of it a second (5 ticks) before the hit, dead ahead
    write_ticks(tmp_path / "ahead", [(0.2 * i, tree.x - 3.0 + 0.5 * i, tree.y, 0.0) for i in range(6)])
    a = hit_approach(tmp_path / "ahead", layout, "tree", 1.0, 0.2, camera)
    assert a == {"seconds_before": 1.0, "distance_m": 3.0, "bearing_deg": 0.0, "in_camera_view": True}
    # the same path heading north: the tree is off to the right, outside the 100-degree view
    write_ticks(
        tmp_path / "beside", [(0.2 * i, tree.x - 3.0 + 0.5 * i, tree.y, math.pi / 2) for i in range(6)]
    )
    b = hit_approach(tmp_path / "beside", layout, "tree", 1.0, 0.2, camera)
    assert b["bearing_deg"] < -80 and not b["in_camera_view"]
    # a human is looked up where its path puts it at each tick's time
    human = layout.humans[0]
    hx, hy, _ = human.position(10.0)
    write_ticks(
        tmp_path / "human",
        [(9.0, hx - 4.0, hy, 0.0)] + [(9.0 + 0.2 * i, hx - 0.3, hy, 0.0) for i in range(1, 6)],
    )
    c = hit_approach(tmp_path / "human", layout, "human", 1.0, 0.2, camera)
    then = human.position(9.0)
    assert c["distance_m"] == pytest.approx(math.hypot(then[0] - (hx - 4.0), then[1] - hy), abs=1e-3)
    assert (
        hit_approach(tmp_path / "human", dataclasses.replace(layout, humans=[]), "human", 1.0, 0.2, camera)
        is None
    )


def test_a_cut_summary_counts_as_not_driven(tmp_path):
    """A summary.json cut by an interrupt (or none) means the world is driven again on resume."""
    from tools.driving.evaluation import is_finished

    assert not is_finished(tmp_path)
    (tmp_path / "summary.json").write_text('{"end_reason": "go')
    assert not is_finished(tmp_path)
    (tmp_path / "summary.json").write_text(json.dumps({"end_reason": "episode_goal"}))
    assert is_finished(tmp_path)
