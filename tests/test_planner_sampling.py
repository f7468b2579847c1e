"""planner=sampling: valid, deterministic commands from a real trained ensemble; refusals; goal handling."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from planner_fixtures import trained_checkpoint
from programs import run_tool

from offroad_types import NEUTRAL, Observation
from planner.planners.frame_history import FrameHistory
from planner.planners.sampling import ARCS, SamplingPlanner

torch.set_num_threads(1)


def observation(
    seed: int = 0, x: float = 0.0, yaw: float = 0.0, image_age: float = 0.0, image=True
) -> Observation:
    rng = np.random.default_rng(seed)
    frame = rng.integers(0, 256, (72, 128, 3), dtype=np.uint8) if image else None
    return Observation(frame, 0.0, x, 0.0, yaw, 1.0, np.zeros(3), np.zeros(3), image_age=image_age)


@pytest.mark.slow
def test_commands_are_in_range_and_the_same_for_the_same_seed():
    runs = []
    for _ in range(2):
        planner = SamplingPlanner(trained_checkpoint(), goal=(20.0, 5.0), throttle=0.4, seed=3)
        runs.append([planner.plan(observation(i)) for i in range(4)])
    for (cmd_a, diag_a), (cmd_b, diag_b) in zip(*runs):
        assert cmd_a == cmd_b and diag_a == diag_b
        assert -1.0 <= cmd_a.steer <= 1.0 and cmd_a.throttle == pytest.approx(0.4)
        assert diag_a["status"] == "driving" and diag_a["candidates"] == 64
        assert 0.0 <= diag_a["p_collision"] <= 1.0 and math.isfinite(diag_a["cost"])


@pytest.mark.slow
def test_candidates_hold_every_arc_and_the_last_plan_shifted():
    planner = SamplingPlanner(trained_checkpoint(), goal=(20.0, 0.0), candidates=16)
    planner.previous = np.linspace(-0.5, 0.5, planner.horizon)
    steering = planner.candidate_steering()
    assert steering.shape == (16, planner.horizon) and np.abs(steering).max() <= 1.0
    assert np.allclose(steering[:ARCS, 0], np.linspace(-1, 1, ARCS))
    assert np.allclose(steering[ARCS], np.r_[planner.previous[1:], planner.previous[-1]])


@pytest.mark.slow
def test_stops_at_the_goal_without_an_image_and_on_a_lost_camera():
    planner = SamplingPlanner(trained_checkpoint(), goal=(0.5, 0.0))
    cmd, diag = planner.plan(observation())
    assert cmd == NEUTRAL and diag["status"] == "at_goal"
    planner = SamplingPlanner(trained_checkpoint(), goal=(20.0, 0.0))
    assert planner.plan(observation(image=False)) == (NEUTRAL, {"status": "no_image"})
    cmd, diag = planner.plan(observation(image_age=5.0))
    assert cmd.throttle == 0.0 and diag["status"] == "camera_lost"
    assert SamplingPlanner(trained_checkpoint()).plan(observation())[1]["status"] == "no_goal"


@pytest.mark.slow
def test_refuses_bad_settings(tmp_path):
    with pytest.raises(FileNotFoundError, match="tools.train"):
        SamplingPlanner(tmp_path / "missing.pt", goal=(1.0, 0.0))
    with pytest.raises(ValueError, match="candidates"):
        SamplingPlanner(trained_checkpoint(), goal=(1.0, 0.0), candidates=4)
    with pytest.raises(ValueError, match="throttle"):
        SamplingPlanner(trained_checkpoint(), goal=(1.0, 0.0), throttle=1.5)
    with pytest.raises(ValueError, match="either"):
        SamplingPlanner(trained_checkpoint(), goal=(1.0, 0.0), goal_latlon=(47.0, 8.0))
    with pytest.raises(ValueError, match="unknown classes"):
        SamplingPlanner(trained_checkpoint(), goal=(1.0, 0.0), event_costs={"lava": 1.0})
    for bad in (0, SamplingPlanner(trained_checkpoint(), goal=(1.0, 0.0)).horizon + 1):
        with pytest.raises(ValueError, match="scored_steps"):
            SamplingPlanner(trained_checkpoint(), goal=(1.0, 0.0), scored_steps=bad)


@pytest.mark.slow
def test_an_event_cost_adds_the_mean_predicted_probability_of_its_class():
    plain = SamplingPlanner(trained_checkpoint(), goal=(20.0, 5.0), seed=3)
    costly = SamplingPlanner(
        trained_checkpoint(), goal=(20.0, 5.0), seed=3, event_costs={"road": 1.0, "grass": 0.0}
    )
    cmd_plain, diag_plain = plain.plan(observation(0))
    cmd_costly, diag_costly = costly.plan(observation(0))
    assert diag_costly["cost"] > diag_plain["cost"]  # every candidate pays P(road) > 0
    assert SamplingPlanner(trained_checkpoint(), goal=(20.0, 5.0), seed=3, event_costs={}).plan(
        observation(0)
    ) == (cmd_plain, diag_plain)


@pytest.mark.slow
def test_scoring_fewer_steps_uses_the_predictions_up_to_that_step():
    full = SamplingPlanner(trained_checkpoint(), goal=(20.0, 5.0), seed=3)
    same = SamplingPlanner(trained_checkpoint(), goal=(20.0, 5.0), seed=3, scored_steps=full.horizon)
    short = SamplingPlanner(trained_checkpoint(), goal=(20.0, 5.0), seed=3, scored_steps=1)
    plans = [[p.plan(observation(i)) for i in range(3)] for p in (full, same, short)]
    assert plans[0] == plans[1]
    assert plans[2] != plans[0]
    for cmd, diag in plans[2]:
        assert -1.0 <= cmd.steer <= 1.0 and 0.0 <= diag["p_collision"] <= 1.0


@pytest.mark.timeout(240)
@pytest.mark.slow
def test_drive_defaults_run_the_shipped_model_in_closed_loop(tmp_path):
    """`python -m tools.drive planner=sampling` with no other planner arguments: the shipped checkpoint."""
    repo = Path(__file__).resolve().parents[1]
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.drive",
            "planner=sampling",
            f"hydra.run.dir={tmp_path}",
            "pace=false",
            "duration_s=120",
            "vehicle.sim_overrides={max_episode_steps: 150}",
        ],
        cwd=repo,
        capture_output=True,
        text=True,
        timeout=220,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    ticks = [json.loads(line) for line in (tmp_path / "drive.jsonl").read_text().splitlines()]
    planned = [t["diagnostics"] for t in ticks if t["diagnostics"].get("status") == "driving"]
    assert len(planned) >= 20 and all(0.0 <= d["p_collision"] <= 1.0 for d in planned)
    start, end = ticks[0]["diagnostics"]["distance_to_goal"], ticks[-1]["diagnostics"]["distance_to_goal"]
    assert end < start - 5.0, f"the car did not head for the goal: {start:.1f} m -> {end:.1f} m"


def test_frame_history_hands_back_the_frame_one_step_earlier():
    history = FrameHistory(step_s=0.2, keep_s=1.0)
    frames = {round(0.05 * i, 2): np.full((2, 2, 3), i, np.uint8) for i in range(30)}
    assert history.previous(frames[0.0], 0.0) is frames[0.0]  # nothing older yet: the image itself
    assert history.previous(frames[0.1], 0.1) is frames[0.0]  # the oldest kept one
    for t in (0.15, 0.2, 0.25, 0.3):
        partner = history.previous(frames[t], t)
    assert partner is frames[0.1]
    # a stale camera repeats its frame: kept once, and the answer does not move
    assert history.previous(frames[0.3], 0.3) is frames[0.1]
    for t in sorted(frames)[7:]:
        history.previous(frames[t], t)
    assert all(t >= 1.45 - 1.0 for t, _ in history.frames)
    history.reset()
    assert history.previous(frames[1.0], 1.0) is frames[1.0]
    with pytest.raises(ValueError):
        FrameHistory(step_s=1.0, keep_s=0.5)


@pytest.mark.slow
def test_a_two_frame_speed_model_plans_from_the_frame_its_gap_earlier():
    checkpoint = trained_checkpoint(motion=True)  # frame_gap_steps=2: the frame 0.4 s old
    ticks = [observation(i) for i in range(12)]
    for i, obs in enumerate(ticks):
        obs.timestamp = 0.05 * i
    runs = []
    for _ in range(2):
        planner = SamplingPlanner(checkpoint, goal=(20.0, 5.0), seed=3)
        runs.append([planner.plan(obs) for obs in ticks])
        assert planner.frames.previous(ticks[-1].image, ticks[-1].timestamp) is ticks[3].image  # 0.55 - 0.4 s
    assert runs[0] == runs[1]
    assert all(-1.0 <= cmd.steer <= 1.0 and diag["status"] == "driving" for cmd, diag in runs[0])
    planner.reset()
    assert not planner.frames.frames


@pytest.mark.slow
def test_extra_throttle_levels_score_every_steering_candidate_at_each_level():
    plain = SamplingPlanner(trained_checkpoint(), goal=(20.0, 5.0), throttle=0.4, seed=3)
    same_level = SamplingPlanner(
        trained_checkpoint(), goal=(20.0, 5.0), throttle=0.4, seed=3, extra_throttles=[0.4]
    )
    levels = SamplingPlanner(
        trained_checkpoint(), goal=(20.0, 5.0), throttle=0.4, seed=3, extra_throttles=[0.2, 0.0]
    )
    plain_previous = plain.previous
    for i in range(3):
        (cmd, diag), (dup, dup_diag) = plain.plan(observation(i)), same_level.plan(observation(i))
        # a repeated level ties with the first copy of every candidate, so the choice is unchanged
        assert dup == cmd and dup_diag["cost"] == diag["cost"] and dup_diag["candidates"] == 128
        levels.previous = plain_previous  # the same last plan, so the same steering candidates
        chosen, chosen_diag = levels.plan(observation(i))
        assert chosen_diag["candidates"] == 192 and chosen.throttle in (
            pytest.approx(0.4),
            pytest.approx(0.2),
            0.0,
        )
        assert (
            chosen_diag["cost"] <= diag["cost"] + 1e-6
        )  # the first level's candidates are among those scored
        plain_previous = plain.previous
    with pytest.raises(ValueError, match="extra_throttles"):
        SamplingPlanner(trained_checkpoint(), goal=(1.0, 0.0), extra_throttles=[1.5])


@pytest.mark.slow
def test_collision_over_steps_max_counts_the_riskiest_step():
    # over one scored step the mean and the max are the same number, so the plans agree
    one_mean = SamplingPlanner(trained_checkpoint(), goal=(20.0, 5.0), seed=3, scored_steps=1)
    one_max = SamplingPlanner(
        trained_checkpoint(), goal=(20.0, 5.0), seed=3, scored_steps=1, collision_over_steps="max"
    )
    assert [one_mean.plan(observation(i)) for i in range(3)] == [
        one_max.plan(observation(i)) for i in range(3)
    ]
    # over the horizon the max is at least the mean, for the candidate each planner chose
    mean = SamplingPlanner(trained_checkpoint(), goal=(20.0, 5.0), seed=3)
    peak = SamplingPlanner(trained_checkpoint(), goal=(20.0, 5.0), seed=3, collision_over_steps="max")
    assert peak.plan(observation(0))[1]["cost"] >= mean.plan(observation(0))[1]["cost"] - 1e-6
    with pytest.raises(ValueError, match="collision_over_steps"):
        SamplingPlanner(trained_checkpoint(), goal=(1.0, 0.0), collision_over_steps="median")


@pytest.mark.timeout(120)
@pytest.mark.slow
def test_drive_refuses_a_sim_camera_the_model_was_not_trained_with(tmp_path):
    """The checkpoint records its data's camera; tools.drive on the sim compares it with the sim's."""
    checkpoint = trained_checkpoint()
    assert SamplingPlanner(checkpoint).trained_camera["fov_h_deg"] > 0
    repo = Path(__file__).resolve().parents[1]

    args = [
        "planner=sampling",
        f"hydra.run.dir={tmp_path}",
        "pace=false",
        f"checkpoint={checkpoint}",
        "goal=[20,0]",
    ]
    tilted = subprocess.run(  # the refusal through a real `python -m`
        [
            sys.executable,
            "-m",
            "tools.drive",
            *args,
            "vehicle.sim_overrides={sensors: {camera: {tilt_down_deg: 31.0}}}",
        ],
        cwd=repo,
        capture_output=True,
        text=True,
        timeout=100,
    )
    assert tilted.returncode == 2 and "another camera" in tilted.stderr and "tilt_down_deg=" in tilted.stderr
    assert not (tmp_path / "drive.jsonl").exists()  # refused before the car moved
    same = run_tool("tools.drive", *args, "vehicle.sim_overrides={max_episode_steps: 3}", cwd=repo)
    assert same.returncode == 0, same.stdout + same.stderr
    assert json.loads((tmp_path / "summary.json").read_text())["ticks"] == 3
