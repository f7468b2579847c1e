"""Sim benchmark: the floor (bare physics + one camera render per control step) against
labelled frames written per second by tools.collect with 1 and 2 workers."""

from __future__ import annotations

import tempfile
import time

from omegaconf import DictConfig, OmegaConf

from offroad_types import Command
from sim.collection import collect
from sim.config import CONF_DIR, load_group_config
from sim.simulator import OffroadSim


def bare_loop_fps(world: str, control_steps: int) -> float:
    """Control steps per second of physics substeps plus one render, nothing else."""
    sim = OffroadSim(world, "default")
    sim.reset(0, 0)
    command = Command(0.2, 0.6)
    started = time.perf_counter()
    for _ in range(control_steps):
        sim.step_physics(command, sim.substeps)
        sim.camera.render(sim.car_state(), sim.world.light_direction, sim.rng)
    fps = control_steps / (time.perf_counter() - started)
    sim.close()
    return fps


def collection_fps(world: str, episodes: int, workers: int) -> tuple[float, int]:
    """Labelled frames per second of a fresh collection (and its sample count)."""
    with tempfile.TemporaryDirectory() as out:
        cfg = OmegaConf.create(
            {
                "world": load_group_config("world", world),
                "sim": load_group_config("sim", "default"),
                "out_dir": out,
                "episodes": episodes,
                "workers": workers,
                "seed": 0,
                "episodes_per_world": 4,
                "overwrite": False,
                "progress": False,
                "exploration": OmegaConf.load(
                    CONF_DIR / "collect.yaml"
                ).exploration,  # tools.collect's own policy settings
            }
        )
        manifest = collect(cfg)
    return manifest["frames_per_second"], manifest["samples"]


def run(cfg: DictConfig) -> list[dict]:
    world = cfg.get("world", "default")
    steps, episodes = int(cfg.get("control_steps", 200)), int(cfg.get("collect_episodes", 8))
    floor = bare_loop_fps(world, steps)
    one, n1 = collection_fps(world, episodes, 1)
    two, n2 = collection_fps(world, episodes, 2)
    return [
        {
            "name": "bare loop (physics + 1 render per step)",
            "value": floor,
            "unit": "steps/s",
            "samples": steps,
        },
        {"name": "collect, 1 worker", "value": one, "unit": "frames/s", "samples": n1},
        {"name": "collect, 2 workers", "value": two, "unit": "frames/s", "samples": n2},
        {"name": "collect 1 worker / bare loop", "value": one / floor, "unit": "ratio"},
        {"name": "collect 2 workers / 1 worker", "value": two / one, "unit": "ratio"},
    ]
