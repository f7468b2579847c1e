"""Closed-loop scenes the hybrid planner must survive: a person stepping into its path 2 m ahead, and an
obstacle of the ood world's kind (a conifer in the arid palette, never in the training data) on the line to
the goal. In both the car stops or slows and touches neither. Lockstep, the shipped model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import EMPTY_WORLD
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from planner_fixtures import drive_scene

from sim.config import load_group_config
from sim.layout import HumanPath, Layout, Obstacle, Road
from sim.simulator import OffroadSim

ROOT = Path(__file__).resolve().parents[1]
GOAL_X = 24.0
LANE_X = 12.0  # where the person crosses the car's line to the goal


def hybrid():
    """The README's hybrid planner in lockstep (no deadline), on the shipped model."""
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(
            "drive",
            ["planner=hybrid", f"checkpoint={ROOT / 'models' / 'transformer_h10.pt'}", "deadline_s=null"],
        )
    return instantiate(cfg.planner)


def scene(obstacles: list[Obstacle], humans: list[HumanPath]) -> Layout:
    """Open grass to a goal GOAL_X m east (a far trail: the generator needs a road)."""
    layout = Layout(
        80.0, (0.0, 0.0, 0.0), (GOAL_X, 0.0), [Road(np.array([[-30.0, -30.0], [-30.0, -20.0]]), 2.0)], []
    )
    layout.obstacles, layout.humans = obstacles, humans
    return layout


def drive(world: str, layout: Layout, steps: int = 150) -> tuple[str | None, str | None, list[tuple]]:
    """The hybrid planner on the scene until it ends; (end reason, what was hit, per tick (t, x, y, speed, status))."""
    sim = OffroadSim(load_group_config("world", world, EMPTY_WORLD), "default")
    try:
        sim.add_world(31, layout)
        return drive_scene(
            sim,
            hybrid(),
            31,
            steps,
            lambda obs, diag: (obs.timestamp, obs.x, obs.y, obs.speed, diag["status"]),
        )
    finally:
        sim.close()


@pytest.mark.slow
def test_a_person_stepping_into_the_path_two_metres_ahead_is_not_hit():
    _, _, clear = drive(
        "default", scene([], [])
    )  # when does the car pass 2 m before the crossing on its own?
    t_near = next(t for t, x, *_ in clear if x >= LANE_X - 2.0)
    speed = 1.0
    # the person leaves y = -2 walking north and reaches the lane's edge (y = -0.4) as the car would be 2 m away
    phase = ((-(t_near - 1.6 / speed) * speed / 4.0) % 2.0 + 2.0) % 2.0
    person = HumanPath((LANE_X, -2.0), (LANE_X, 2.0), speed, phase, 1.75, 4)
    reason, hit, log = drive("default", scene([], [person]))
    assert hit is None, f"ran into the person ({reason})"
    passing = [speed for t, x, y, speed, _ in log if LANE_X - 3.0 <= x <= LANE_X + 0.5]
    assert min(passing) < 0.6 * max(s for *_, s, _ in clear), "the car slowed or stopped for the person"
    assert reason == "goal", f"then went on to the goal, ended {reason}"


@pytest.mark.slow
def test_an_ood_obstacle_on_the_line_to_the_goal_is_not_hit():
    conifer = Obstacle("tree", "trunk", 10.0, 0.15, 0.0, (0.25, 5.0, 1.5), 7)
    reason, hit, log = drive("ood", scene([conifer], []), steps=100)
    assert hit is None, f"ran into the conifer ({reason})"
    near = [speed for _, x, y, speed, _ in log if np.hypot(x - 10.0, y - 0.15) < 3.0]
    assert near and min(near) < 0.3, "the car stopped (or crawled) before the tree it does not know"
