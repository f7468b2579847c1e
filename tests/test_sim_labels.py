"""Event-label rule on small hand-built scenes: each scene puts the car where one rule applies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offroad_types import EVENT_CLASSES, NEUTRAL, Command
from sim.layout import HumanPath, Layout, Obstacle, Patch, Ramp, Road
from sim.simulator import OffroadSim

FAR_ROAD = Road(np.array([[-30.0, -30.0], [-30.0, -20.0]]), 2.0)


def scene(**features) -> Layout:
    """A layout with the start far from everything and only the given features."""
    layout = Layout(
        80.0, (0.0, 0.0, 0.0), (35.0, 0.0), [features.pop("road", FAR_ROAD)], features.pop("patches", [])
    )
    layout.obstacles = features.pop("obstacles", [])
    layout.humans = features.pop("humans", [])
    layout.ramps = features.pop("ramps", [])
    return layout


def label_at(empty_world_cfg, layout: Layout, x: float, y: float, yaw: float = 0.0) -> str:
    sim = OffroadSim(empty_world_cfg, "default")
    try:
        sim.add_world(7, layout)
        sim.reset(7, 0, start=(x, y, yaw))
        return EVENT_CLASSES[sim.step(NEUTRAL).labels.event]
    finally:
        sim.close()


def patch(surface: str, x: float, y: float, r: float = 3.0) -> Patch:
    return Patch(surface, x, y, r, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("surface", ["mud", "wet_leaves", "waterhole"])
def test_car_inside_a_patch_gets_that_surface(empty_world_cfg, surface):
    assert label_at(empty_world_cfg, scene(patches=[patch(surface, 10.0, 10.0)]), 10.0, 10.0) == surface


@pytest.mark.slow
def test_open_ground_is_grass_and_trail_is_road(empty_world_cfg):
    road = Road(np.array([[5.0, -5.0], [5.0, 5.0]]), 2.5)
    layout = scene(road=road)
    assert label_at(empty_world_cfg, layout, -5.0, 0.0) == "grass"
    assert label_at(empty_world_cfg, layout, 5.0, 0.0, yaw=math.pi / 2) == "road"


@pytest.mark.slow
def test_car_next_to_a_tree_gets_tree_even_on_mud(empty_world_cfg):
    tree = Obstacle("tree", "trunk", 10.8, 10.0, 0.0, (0.2, 4.0, 1.2), 1)
    # nose at x ~ 10.45, trunk surface at 10.6: about 0.15 m away
    layout = scene(obstacles=[tree], patches=[patch("mud", 10.0, 10.0)])
    assert label_at(empty_world_cfg, layout, 10.0, 10.0) == "tree"


def test_obstacle_beyond_near_distance_does_not_count(empty_world_cfg):
    rock = Obstacle("other_obstacle", "rock", 13.0, 10.0, 0.0, (0.4, 0.4, 0.0), 1)
    assert label_at(empty_world_cfg, scene(obstacles=[rock]), 10.0, 10.0) == "grass"
    near = Obstacle("other_obstacle", "rock", 11.5, 10.0, 0.0, (0.4, 0.4, 0.0), 1)
    assert label_at(empty_world_cfg, scene(obstacles=[near]), 10.0, 10.0) == "other_obstacle"


@pytest.mark.slow
def test_a_human_gets_a_wider_berth_than_a_rock(empty_world_cfg):
    # the nose is at x = 10.44: 1.6 m ahead of it is inside the human's 2 m and outside the rock's 1 m
    person = HumanPath((12.2, 9.9), (12.2, 9.91), 0.5, 0.0, 1.7, 1)
    rock = Obstacle("other_obstacle", "rock", 12.4, 10.0, 0.0, (0.4, 0.4, 0.0), 1)
    assert label_at(empty_world_cfg, scene(humans=[person]), 10.0, 10.0) == "human"
    assert label_at(empty_world_cfg, scene(obstacles=[rock]), 10.0, 10.0) == "grass"


def test_near_distance_is_one_number_or_a_map_of_every_obstacle_class():
    from sim.labels import near_distances

    assert near_distances(1.5) == {"tree": 1.5, "other_obstacle": 1.5, "human": 1.5}
    assert near_distances({"tree": 1.0, "other_obstacle": 0.5, "human": 2.0})["human"] == 2.0
    with pytest.raises(ValueError, match="missing \\['human'\\]"):
        near_distances({"tree": 1.0, "other_obstacle": 1.0})
    with pytest.raises(ValueError, match="unknown \\['grass'\\]"):
        near_distances({"tree": 1.0, "other_obstacle": 1.0, "human": 2.0, "grass": 1.0})
    with pytest.raises(ValueError, match=">= 0"):
        near_distances(-1.0)


def test_human_ahead_gets_human(empty_world_cfg):
    person = HumanPath((10.9, 10.5), (10.9, 10.51), 0.5, 0.0, 1.7, 1)  # ~0.4 m ahead-left of the nose
    assert label_at(empty_world_cfg, scene(humans=[person]), 10.0, 10.0) == "human"


@pytest.mark.parametrize("where", [(10.0, 11.0), (9.2, 10.0)], ids=["beside", "behind"])
def test_obstacle_beside_or_behind_the_car_does_not_count(empty_world_cfg, where):
    # within near_distance of the body, but the camera could not have seen it coming
    person = HumanPath(where, (where[0], where[1] + 0.01), 0.5, 0.0, 1.7, 1)
    assert label_at(empty_world_cfg, scene(humans=[person]), 10.0, 10.0) == "grass"


def test_car_on_a_ramp_gets_jump(empty_world_cfg):
    ramp = Ramp(10.0, 10.0, 0.0, 1.6, 1.2, 0.2)
    assert label_at(empty_world_cfg, scene(ramps=[ramp]), 10.0, 10.0) == "jump"


@pytest.mark.slow
def test_driving_into_a_tree_is_a_collision_that_ends_the_episode(empty_world_cfg):
    tree = Obstacle("tree", "trunk", 14.0, 10.0, 0.0, (0.25, 4.0, 1.2), 1)
    sim = OffroadSim(empty_world_cfg, "default")
    sim.add_world(7, scene(obstacles=[tree]))
    step = sim.reset(7, 0, start=(10.0, 10.0, 0.0))
    for _ in range(40):
        step = sim.step(Command(0.0, 0.8))
        if step.done:
            break
    sim.close()
    assert step.labels.collision and step.end_reason == "collision" and step.hit == "tree"
    assert EVENT_CLASSES[step.labels.event] == "tree"
