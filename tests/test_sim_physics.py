"""The car feels the surfaces; the same seed gives the same world, images and labels bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import EMPTY_WORLD

from offroad_types import Command
from sim.config import load_group_config
from sim.layout import HumanPath, Layout, Obstacle, Patch, Road
from sim.simulator import OffroadSim


def surface_world(surface: str | None) -> Layout:
    """Flat world: a long straight road along x at y=0, or one huge patch of `surface` there."""
    patches = [] if surface is None else [Patch(surface, 10.0, 0.0, 14.0, (0.0,) * 3, (0.0,) * 3)]
    road_y = 0.0 if surface is None else 35.0
    road = Road(np.array([[-20.0, road_y], [30.0, road_y]]), 6.0)
    return Layout(80.0, (0.0, 0.0, 0.0), (35.0, 0.0), [road], patches)


def drive(world_cfg, surface: str | None, command: Command, steps: int = 20) -> tuple[float, float]:
    """Mean forward speed and mean lateral slip speed over the second half of a drive."""
    sim = OffroadSim(world_cfg, "default")
    sim.add_world(3, surface_world(surface))
    sim.reset(3, 0, start=(0.0, 0.0, 0.0))
    speeds, slips = [], []
    for k in range(steps):
        sim.step(command)
        state = sim.car_state()
        heading = np.array([math.cos(state.yaw), math.sin(state.yaw)])
        if k >= steps // 2:
            speeds.append(state.velocity[:2] @ heading)
            slips.append(abs(state.velocity[0] * -heading[1] + state.velocity[1] * heading[0]))
    sim.close()
    return float(np.mean(speeds)), float(np.mean(slips))


@pytest.mark.slow
def test_top_speed_on_flat_road_is_about_3_mps(empty_world_cfg):
    speed, _ = drive(empty_world_cfg, None, Command(0.0, 1.0), steps=30)
    assert 2.5 < speed < 3.5


@pytest.mark.parametrize("surface", ["mud", "waterhole"])
@pytest.mark.slow
def test_mud_and_water_are_slower_than_road_at_the_same_throttle(empty_world_cfg, surface):
    road, _ = drive(empty_world_cfg, None, Command(0.0, 0.8))
    slow, _ = drive(empty_world_cfg, surface, Command(0.0, 0.8))
    assert slow < 0.7 * road


@pytest.mark.slow
def test_wet_leaves_slip_sideways_more_than_road(empty_world_cfg):
    _, road_slip = drive(empty_world_cfg, None, Command(0.8, 0.8))
    _, leaf_slip = drive(empty_world_cfg, "wet_leaves", Command(0.8, 0.8))
    assert leaf_slip > 1.5 * road_slip


@pytest.mark.slow
def test_same_seed_same_bytes_and_other_seed_other_world(fast_sim_cfg):
    def rollout(world_seed: int):
        sim = OffroadSim("default", fast_sim_cfg)
        steps = [sim.reset(world_seed, 5)]
        steps += [sim.step(Command(0.3, 0.7)) for _ in range(6)]
        sim.close()
        return (
            np.stack([s.observation.image for s in steps]),
            np.stack([s.pose for s in steps]),
            [s.labels for s in steps],
        )

    a, b, c = rollout(11), rollout(11), rollout(12)
    assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes() and a[2] == b[2]
    assert a[0].tobytes() != c[0].tobytes()


@pytest.mark.slow
def test_reset_does_not_depend_on_what_ran_before(fast_sim_cfg):
    """A reset in the world already built (kept bodies) or after another world equals a fresh build."""

    def rollout(sim: OffroadSim, world_seed: int, episode_seed: int) -> bytes:
        steps = [sim.reset(world_seed, episode_seed)] + [sim.step(Command(0.4, 0.9)) for _ in range(8)]
        return b"".join(s.observation.image.tobytes() + s.pose.tobytes() for s in steps)

    fresh = OffroadSim("default", fast_sim_cfg)
    expected = rollout(fresh, 21, 1)
    fresh.close()
    used = OffroadSim("default", fast_sim_cfg)
    rollout(used, 21, 4)  # same world, other episode: the reset keeps the world's bodies
    same_world = rollout(used, 21, 1)
    rollout(used, 99, 4)  # another world: the reset rebuilds
    other_world = rollout(used, 21, 1)
    used.close()
    assert same_world == expected and other_world == expected


@pytest.mark.slow
def test_goal_is_30_to_60_m_from_the_start_and_gps_matches_position():
    sim = OffroadSim("default", "default")
    for seed in range(5):
        step = sim.reset(seed, 0)
        gx, gy = sim.goal
        assert 27.0 < math.hypot(gx - step.pose[0], gy - step.pose[1]) < 63.0
        x, y = sim.gps.origin.to_local(step.observation.lat, step.observation.lon)
        assert math.hypot(x - step.pose[0], y - step.pose[1]) < 2.0
    sim.close()


def test_at_rest_the_imu_reads_gravity_up(empty_world_cfg):
    sim = OffroadSim(empty_world_cfg, "default")
    sim.add_world(3, surface_world(None))
    sim.reset(3, 0, start=(0.0, 0.0, 0.0))
    step = sim.step(Command(0.0, 0.0))
    sim.close()
    assert np.allclose(step.observation.accel, [0.0, 0.0, 9.81], atol=0.5)


def test_humans_walk_between_steps(empty_world_cfg):
    from sim.layout import HumanPath

    layout = surface_world(None)
    layout.humans = [HumanPath((5.0, 10.0), (15.0, 10.0), 1.0, 0.0, 1.7, 3)]
    sim = OffroadSim(empty_world_cfg, "default")
    sim.add_world(3, layout)
    sim.reset(3, 0, start=(0.0, 0.0, 0.0))
    body = sim.world.bodies.humans[0][0]
    before = sim.client.getBasePositionAndOrientation(body)[0]
    for _ in range(5):
        sim.step(Command(0.0, 0.0))
    after = sim.client.getBasePositionAndOrientation(body)[0]
    sim.close()
    assert 0.6 < math.dist(before[:2], after[:2]) < 1.4  # 1 m/s for about 1 s


@pytest.mark.slow
def test_car_starts_upright_on_slopes_at_any_physics_rate():
    for hz in (240, 1200):
        sim = OffroadSim("default", load_group_config("sim", "default", {"physics_hz": hz}))
        for world_seed in range(4):
            for episode_seed in range(3):
                sim.reset(world_seed, episode_seed)
                rot = np.array(sim.client.getMatrixFromQuaternion(sim.car_state().quaternion)).reshape(3, 3)
                assert rot[2, 2] > 0.9, (hz, world_seed, episode_seed)
        sim.close()


def _on_slope(empty_world_cfg, slope_deg: float, sim_cfg=None) -> OffroadSim:
    """Flat road with gravity tilted by slope_deg about y: the same forces as a slope, nose uphill (+x)."""
    sim = OffroadSim(empty_world_cfg, sim_cfg or "default")
    sim.add_world(3, surface_world(None))
    sim.reset(3, 0, start=(0.0, 0.0, 0.0))
    g, a = 9.81, math.radians(slope_deg)
    sim.client.setGravity(-g * math.sin(a), 0.0, -g * math.cos(a))
    return sim


@pytest.mark.slow
def test_at_neutral_the_drag_brake_holds_the_car_on_a_12_degree_slope(empty_world_cfg):
    sim = _on_slope(empty_world_cfg, 12.0)
    sim.step(Command(0.0, 0.0))  # settle on the wheels
    start = sim.car_state().position.copy()
    for _ in range(150):  # 30 s
        sim.step(Command(0.0, 0.0))
    moved = float(np.linalg.norm(sim.car_state().position[:2] - start[:2]))
    sim.close()
    assert moved <= 0.2


@pytest.mark.slow
def test_without_the_drag_brake_the_car_rolls_back_down(empty_world_cfg):
    sim = _on_slope(
        empty_world_cfg, 12.0, load_group_config("sim", "default", {"car": {"drag_brake_decel": 0.0}})
    )
    start = sim.car_state().position.copy()
    for _ in range(25):  # 5 s
        sim.step(Command(0.0, 0.0))
    rolled = float(sim.car_state().position[0] - start[0])
    sim.close()
    assert rolled < -1.0


def _rolling_at_2_m_s(empty_world_cfg) -> OffroadSim:
    sim = OffroadSim(empty_world_cfg, "default")
    sim.add_world(3, surface_world(None))
    sim.reset(3, 0, start=(0.0, 0.0, 0.0))
    for _ in range(5):
        sim.step(Command(0.0, 0.0))  # braked at rest first: the drive must release the wheels
    for _ in range(15):
        sim.step(Command(0.0, 1.0))
    assert sim.car_state().forward_speed > 2.0
    return sim


@pytest.mark.slow
def test_the_car_drives_off_after_braking_and_a_negative_throttle_brakes_harder(empty_world_cfg):
    def stopping_distance(throttle: float) -> float:
        sim = _rolling_at_2_m_s(empty_world_cfg)
        x0 = sim.car_state().position[0]
        for _ in range(480):  # at most 2 s, until the car stands
            sim.step_physics(Command(0.0, throttle))
            if sim.car_state().forward_speed < 0.05:
                break
        distance = float(sim.car_state().position[0] - x0)
        assert abs(sim.car_state().forward_speed) < 0.1
        sim.close()
        return distance

    assert stopping_distance(-1.0) < 0.8 * stopping_distance(0.0)


def test_a_negative_throttle_held_after_the_car_stands_backs_it_up_slower_than_it_drives(empty_world_cfg):
    sim = _rolling_at_2_m_s(empty_world_cfg)
    for _ in range(15):  # 3 s: brake, stand, reverse
        sim.step(Command(0.0, -1.0))
    state = sim.car_state()
    sim.close()
    assert -1.8 < state.forward_speed < -0.3, "reversing with half the forward force and top speed"
    assert state.velocity[0] < 0.0


@pytest.mark.slow
def test_humans_never_walk_through_obstacles_or_near_the_start():
    sim = OffroadSim("default", "default")
    for world_seed in range(3):
        sim.reset(world_seed, 0)
        world, start = sim.world, sim.world.layout.start
        humans = {body for body, _, _ in world.bodies.humans}
        solids = [b for b in world.bodies.obstacle_event if b not in humans] + sorted(world.bodies.ramps)
        for t in np.arange(0.0, 40.0, 0.5):
            world.update_humans(float(t))
            for body, _, path in world.bodies.humans:
                x, y, _ = path.position(float(t))
                assert math.hypot(x - start[0], y - start[1]) > 5.0, (world_seed, t)
                touching = [s for s in solids if sim.client.getClosestPoints(body, s, 0.05)]
                assert not touching, (
                    world_seed,
                    t,
                    [world.bodies.obstacle_event.get(s, "ramp") for s in touching],
                )
    sim.close()


def _scene(obstacles: list, humans: list) -> Layout:
    layout = Layout(
        80.0, (0.0, 0.0, 0.0), (30.0, 0.0), [Road(np.array([[-30.0, -30.0], [-30.0, -20.0]]), 2.0)], []
    )
    layout.obstacles, layout.humans = obstacles, humans
    return layout


def _drive_until_hit(sim: OffroadSim, throttle: float, steps: int = 60):
    for _ in range(steps):
        step = sim.step(Command(0.0, throttle))
        if step.done:
            return step
    return step


def test_a_collision_records_that_the_car_drove_into_a_rock_ahead(empty_world_cfg):
    sim = OffroadSim(empty_world_cfg, "default")
    sim.add_world(21, _scene([Obstacle("other_obstacle", "rock", 6.0, 0.0, 0.0, (0.45, 0.45, 0.0), 3)], []))
    sim.reset(21, 0, start=(0.0, 0.0, 0.0))
    step = _drive_until_hit(sim, 0.6)
    sim.close()
    assert step.end_reason == "collision" and step.hit == "other_obstacle"
    contact = step.contact
    assert abs(contact["bearing_deg"]) < 30 and contact["struck_by"] == "car"
    assert contact["car_closing_mps"] > 0.5 and contact["obstacle_velocity"] == [0.0, 0.0]


@pytest.mark.slow
def test_a_walker_reaching_the_side_of_a_standing_car_struck_it(empty_world_cfg):
    walker = HumanPath((0.15, -4.0), (0.15, 4.0), 1.2, 0.0, 1.75, 4)  # walks north across the car's middle
    sim = OffroadSim(empty_world_cfg, "default")
    sim.add_world(22, _scene([], [walker]))
    sim.reset(22, 0, start=(0.0, 0.0, 0.0))
    step = _drive_until_hit(sim, 0.0, 40)
    sim.close()
    assert step.end_reason == "collision" and step.hit == "human"
    contact = step.contact
    assert contact["struck_by"] == "obstacle" and contact["bearing_deg"] < -45  # on the car's right side
    assert contact["obstacle_closing_mps"] > 0.5 and abs(contact["car_closing_mps"]) < 0.2
    seeing = OffroadSim(
        load_group_config("world", "default", {**EMPTY_WORLD, "walker_reaction": {"enabled": True}}),
        "default",
    )
    seeing.add_world(22, _scene([], [walker]))
    seeing.reset(22, 0, start=(0.0, 0.0, 0.0))
    step = _drive_until_hit(seeing, 0.0, 40)
    seeing.close()
    assert step.hit is None, "a walker who sees a standing car in their way waits instead of walking into it"


@pytest.mark.slow
def test_walkers_who_see_the_car_coming_wait_for_it_only_when_the_world_says_so():
    walker = HumanPath(
        (8.0, -3.0), (8.0, 3.0), 1.0, 0.25, 1.75, 4
    )  # 1.5 m from the car's lane, walking into it

    def run(reaction: bool) -> tuple[list[float], list[float], str | None]:
        cfg = load_group_config("world", "default", {**EMPTY_WORLD, "walker_reaction": {"enabled": reaction}})
        sim = OffroadSim(cfg, "default")
        sim.add_world(23, _scene([], [walker]))
        sim.reset(23, 0, start=(4.0, 0.0, 0.0))
        body = sim.world.bodies.humans[0][0]
        walked, planned, hit = [], [], None
        for _ in range(25):
            step = sim.step(Command(0.0, 0.4))
            walked.append(sim.client.getBasePositionAndOrientation(body)[0][1])
            planned.append(walker.position(sim.time)[1])
            if step.done:
                hit = step.hit
                break
        sim.close()
        return walked, planned, hit

    blind, blind_plan, _ = run(False)
    careful, careful_plan, careful_hit = run(True)
    assert blind == pytest.approx(blind_plan, abs=1e-6), (
        "off: people walk blind to the car, on the sim's clock"
    )
    assert careful_hit is None, (
        "a person who waits for the car is not run into by a car driving straight past"
    )
    waiting = [abs(b - a) < 1e-9 for a, b in zip(careful, careful[1:])]
    assert any(waiting) and not all(waiting), "the person waited while the car came, then walked on"
    assert min(abs(y) for y in careful[: waiting.index(True) + 1]) > 0.5, "they stopped before the car's lane"
