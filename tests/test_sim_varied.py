"""`world=varied`: each world seed draws its own palette, tree shape and rock shape, never those of
`world=ood`; the same seed builds the same world; the new shapes are solid and labelled as the old
ones are; bad appearance keys are refused naming the key; `default` and `ood` render as before."""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import EMPTY_WORLD
from omegaconf import OmegaConf

from offroad_types import EVENT_CLASSES, NEUTRAL, Command
from sim.appearance import PALETTES, ROCK_SHAPES, TREE_SHAPES, Look, check, world_look
from sim.config import load_group_config
from sim.layout import Layout, Obstacle, Road, generate_layout
from sim.simulator import OffroadSim

ROOT = Path(__file__).resolve().parents[1]
NEW_PALETTES = ("autumn", "alpine", "spring")
OOD_LOOKS = {"palette": "arid", "tree_shape": "conifer", "rock_shape": "slab"}
FAR_ROAD = Road(np.array([[-30.0, -30.0], [-30.0, -20.0]]), 2.0)
# sha1 of the first camera image of world seed 0 (episode 0, conf/sim/default.yaml): pins the default and
# ood worlds byte for byte (the lists and shapes `world=varied` added must not change a single draw of them);
# update only with a change meant to alter those worlds' images
FIRST_IMAGE_SHA1 = {
    "default": "b5414dca846b",
    "ood": "48229941423c",
}


def varied(**changes):
    return load_group_config("world", "varied", changes)


def looks(seeds=range(12)) -> list[Look]:
    appearance = varied().appearance
    return [world_look(appearance, seed) for seed in seeds]


def test_the_new_palettes_have_every_part_and_no_colour_of_arid_or_temperate():
    for name in NEW_PALETTES:
        assert set(PALETTES[name]) == set(PALETTES["temperate"]) == set(PALETTES["arid"]), name
        for part, colours in PALETTES[name].items():
            for colour in colours:
                to_arid = min(math.dist(colour, other) for other in PALETTES["arid"][part])
                assert to_arid > 0.08, (name, part, colour, to_arid)
                if part != "skin":  # people's skin tones are alike in every palette
                    to_temperate = min(math.dist(colour, other) for other in PALETTES["temperate"][part])
                    assert to_temperate > 0.08, (name, part, colour, to_temperate)


def test_the_varied_world_lists_the_training_looks_and_never_the_ood_ones():
    allowed = check(varied().appearance)
    assert set(allowed["palette"]) == {"temperate", *NEW_PALETTES}
    assert set(allowed["tree_shape"]) == {"round", "columnar", "broad"}
    assert set(allowed["rock_shape"]) == {"boulder", "angular", "cluster"}
    ood = load_group_config("world", "ood").appearance
    for key, name in OOD_LOOKS.items():
        assert ood[key] == name and name not in allowed[key]
    assert set(TREE_SHAPES) == {"conifer", *allowed["tree_shape"]}
    assert set(ROCK_SHAPES) == {"slab", *allowed["rock_shape"]}
    lo, hi = varied().appearance.light_elevation_deg
    default_lo, default_hi = load_group_config("world", "default").appearance.light_elevation_deg
    ood_lo, ood_hi = ood.light_elevation_deg
    assert lo < default_lo and hi > default_hi and hi > ood_hi  # wider than default, not only the ood's


def test_looks_vary_across_world_seeds_and_the_same_seed_draws_the_same_look():
    drawn = looks()
    assert len({look.palette for look in drawn}) >= 2
    assert {look.tree_shape for look in drawn} == {"round", "columnar", "broad"}
    assert {look.rock_shape for look in drawn} == {"boulder", "angular", "cluster"}
    assert drawn == looks()
    assert all(look.palette not in OOD_LOOKS.values() for look in drawn)


def test_one_name_takes_no_draw_and_the_lists_leave_the_layout_as_it_was():
    appearance = load_group_config("world", "default").appearance
    assert {world_look(appearance, seed) for seed in range(5)} == {Look("temperate", "round", "boulder")}
    cfg = load_group_config("world", "default", {"appearance": {"palette": ["autumn"]}})
    assert world_look(cfg.appearance, 3).palette == "autumn"
    for seed in (0, 7):
        a, b = generate_layout(load_group_config("world", "default"), seed), generate_layout(varied(), seed)
        assert a.obstacles == b.obstacles and a.humans == b.humans and a.ramps == b.ramps
        assert a.patches == b.patches and a.start == b.start and a.goal == b.goal


@pytest.mark.parametrize("world", sorted(FIRST_IMAGE_SHA1))
@pytest.mark.slow
def test_the_default_and_ood_worlds_render_as_before(world):
    sim = OffroadSim(world, "default")
    image = sim.reset(0, 0).observation.image
    sim.close()
    assert hashlib.sha1(image.tobytes()).hexdigest()[:12] == FIRST_IMAGE_SHA1[world]


SMALL = {
    **EMPTY_WORLD,
    "obstacles": {
        "tree": {"count": 6},
        "other_obstacle": {"count": 8, "kinds": ["rock"]},
        "human": {"count": 0},
    },
}


def built(world_cfg, seed: int) -> tuple[bytes, list]:
    """First image of a world and, for every body, its pose, visual shapes (colours, meshes) and collision shapes."""
    sim = OffroadSim(world_cfg, "default")
    image = sim.reset(seed, 0, start=(0.0, 0.0, 0.0)).observation.image.tobytes()
    c = sim.client
    bodies = [c.getBodyUniqueId(i) for i in range(c.getNumBodies())]
    state = [
        (c.getBasePositionAndOrientation(b), c.getVisualShapeData(b), c.getCollisionShapeData(b, -1))
        for b in bodies
        if b != sim.car.body
    ]
    sim.close()
    return image, state


def test_the_same_seed_builds_the_same_varied_world():
    cfg = varied(**SMALL)
    seed = next(s for s, look in enumerate(looks()) if look.rock_shape == "cluster")
    assert built(cfg, seed) == built(cfg, seed)


def farthest_solid(world_cfg, seed: int) -> list[tuple[Obstacle, float | None]]:
    """Each obstacle of a world and how far from its centre its collision shape reaches (horizontal rays cast
    at it from every side and several heights; None when no ray hits it)."""
    sim = OffroadSim(world_cfg, "default")
    sim.reset(seed, 0, start=(0.0, 0.0, 0.0))
    out = []
    angles = np.linspace(0, 2 * math.pi, 24, endpoint=False)
    for ob, body in zip(sim.world.layout.obstacles, sim.world.bodies.obstacle_event):
        (_, _, bottom), (_, _, top) = sim.client.getAABB(body)
        ground = sim.world.terrain.height_at(ob.x, ob.y)
        starts, ends = [], []
        for z in np.linspace(max(bottom, ground + 0.02), top, 6):
            for a in angles:
                far = ob.size[0] + 1.0
                starts.append([ob.x + far * math.cos(a), ob.y + far * math.sin(a), z])
                ends.append([ob.x, ob.y, z])
        hits = [h[3] for h in sim.client.rayTestBatch(starts, ends) if h[0] == body]
        out.append((ob, max((math.hypot(h[0] - ob.x, h[1] - ob.y) for h in hits), default=None)))
    sim.close()
    return out


@pytest.mark.parametrize("rock_shape", ["angular", "cluster", "slab"])
def test_rocks_are_solid_within_their_labelled_footprint(rock_shape):
    cfg = load_group_config(
        "world", "default", {**SMALL, "appearance": {"rock_shape": rock_shape, "tree_shape": "broad"}}
    )
    reaches = farthest_solid(cfg, 4)
    assert any(ob.shape == "rock" for ob, _ in reaches)
    for ob, reach in reaches:
        # rock radius, tree trunk radius: the footprint the layout placed it by and labels its event with
        assert reach is not None and 0.5 * ob.size[0] < reach <= ob.size[0] + 0.01, (ob, reach)


def scene(look: dict, obstacle: Obstacle) -> tuple[OffroadSim, int]:
    cfg = load_group_config("world", "default", {**EMPTY_WORLD, "appearance": look})
    layout = Layout(80.0, (0.0, 0.0, 0.0), (35.0, 0.0), [FAR_ROAD], [])
    layout.obstacles = [obstacle]
    sim = OffroadSim(cfg, "default")
    sim.add_world(7, layout)
    return sim, 7


NEW_SHAPES = [
    ({"tree_shape": "columnar"}, Obstacle("tree", "trunk", 14.0, 10.0, 0.0, (0.25, 4.0, 1.2), 1)),
    ({"tree_shape": "broad"}, Obstacle("tree", "trunk", 14.0, 10.0, 0.0, (0.25, 4.0, 1.2), 1)),
    ({"rock_shape": "angular"}, Obstacle("other_obstacle", "rock", 14.0, 10.0, 0.0, (0.45, 0.45, 0.0), 3)),
    ({"rock_shape": "cluster"}, Obstacle("other_obstacle", "rock", 14.0, 10.0, 0.0, (0.45, 0.45, 0.0), 3)),
    ({"rock_shape": "slab"}, Obstacle("other_obstacle", "rock", 14.0, 10.0, 0.0, (0.45, 0.45, 0.0), 3)),
]


@pytest.mark.parametrize(
    ("look", "obstacle"), NEW_SHAPES, ids=[next(iter(look.values())) for look, _ in NEW_SHAPES]
)
def test_driving_into_a_new_shape_is_a_collision_labelled_by_its_class(look, obstacle):
    sim, seed = scene(look, obstacle)
    step = sim.reset(seed, 0, start=(10.0, 10.0, 0.0))
    for _ in range(30):
        step = sim.step(Command(0.0, 0.8))
        if step.done:
            break
    sim.close()
    assert step.labels.collision and step.end_reason == "collision" and step.hit == obstacle.event
    assert EVENT_CLASSES[step.labels.event] == obstacle.event


@pytest.mark.parametrize("rock_shape", ["angular", "cluster", "slab"])
def test_a_new_rock_is_near_within_the_near_distance_as_a_boulder_is(rock_shape):
    def label(x: float) -> str:
        sim, seed = scene(
            {"rock_shape": rock_shape},
            Obstacle("other_obstacle", "rock", x, 10.0, 0.0, (0.4, 0.4, 0.0), 1),
        )
        sim.reset(seed, 0, start=(10.0, 10.0, 0.0))
        event = EVENT_CLASSES[sim.step(NEUTRAL).labels.event]
        sim.close()
        return event

    assert label(11.5) == "other_obstacle" and label(13.0) == "grass"


@pytest.mark.parametrize("rock_shape", ["boulder", "angular", "cluster", "slab"])
def test_a_rock_is_seen_where_it_is_solid(rock_shape):
    """From 2 m the camera sees the rock: moving its body away changes the image (an obstacle drawn under the
    ground, yet solid above it, could not be told from grass)."""
    sim, seed = scene(
        {"rock_shape": rock_shape}, Obstacle("other_obstacle", "rock", 12.0, 10.0, 0.5, (0.4, 0.3, 0.0), 5)
    )
    sim.reset(seed, 0, start=(10.0, 10.0, 0.0))
    (body,) = sim.world.bodies.obstacle_event
    state = sim.car.state()
    with_rock = sim.camera.render(state, sim.world.light_direction, np.random.default_rng(0)).astype(int)
    pos, orn = sim.client.getBasePositionAndOrientation(body)
    sim.client.resetBasePositionAndOrientation(body, [pos[0], pos[1], pos[2] - 50.0], orn)
    without = sim.camera.render(state, sim.world.light_direction, np.random.default_rng(0)).astype(int)
    sim.close()
    assert (np.abs(with_rock - without).sum(axis=2) > 20).sum() > 100  # pixels of 128 x 72


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"palette": "x"}, "world.appearance.palette: unknown palette 'x'; known: temperate, arid"),
        ({"palette": []}, "world.appearance.palette: empty list"),
        (
            {"tree_shape": ["round", "oak"]},
            "world.appearance.tree_shape: unknown tree shape 'oak'; known: round",
        ),
        (
            {"rock_shape": "pebble"},
            "world.appearance.rock_shape: unknown rock shape 'pebble'; known: boulder",
        ),
    ],
)
def test_bad_appearance_keys_are_refused_naming_the_key(changes, message):
    appearance = OmegaConf.merge(varied().appearance, changes)
    with pytest.raises(ValueError) as err:
        world_look(appearance, 0)
    assert message in str(err.value)


@pytest.mark.slow
def test_collect_refuses_a_bad_look_with_exit_2_naming_the_key(tmp_path):
    run_ = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.collect",
            f"out_dir={tmp_path / 'out'}",
            f"hydra.run.dir={tmp_path / 'hydra'}",
            "episodes=1",
            "workers=1",
            "world=varied",
            "world.appearance.tree_shape=[round,oak]",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert run_.returncode == 2
    lines = run_.stderr.strip().splitlines()
    assert len(lines) == 1, run_.stderr
    assert lines[0].startswith("tools.collect: error: world.appearance.tree_shape: unknown tree shape 'oak'")
    assert not (tmp_path / "out").exists()  # refused before any work: no dataset dir, no manifest
