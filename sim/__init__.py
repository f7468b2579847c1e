"""PyBullet offroad world, racecar, sensors, labels, Gymnasium env and data collection.

Importing `sim` registers the Gymnasium env `OffroadRacecar-v0`.
"""

from __future__ import annotations

import os
import sys
from typing import Any

import gymnasium


def _import_pybullet_quietly() -> None:
    """Import pybullet with stderr silenced: it prints its build time there, and a tool's stderr is for errors."""
    if "pybullet" in sys.modules:
        return
    sys.stderr.flush()
    saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet  # noqa: F401
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


_import_pybullet_quietly()

from sim.simulator import OffroadSim, SimStep  # noqa: E402

if "OffroadRacecar-v0" not in gymnasium.registry:
    from sim.config import load_group_config

    # the episode length the env truncates at (conf/sim/default.yaml), so spec.max_episode_steps tells it
    gymnasium.register(
        id="OffroadRacecar-v0",
        entry_point="sim.env:OffroadRacecarEnv",
        max_episode_steps=int(load_group_config("sim", "default").max_episode_steps),
    )


def make_sim(world: str = "default", sim: str = "default", **sim_overrides: Any) -> OffroadSim:
    """Build an OffroadSim from config names, with optional sim-config overrides (nested dicts)."""
    from sim.config import load_group_config

    return OffroadSim(load_group_config("world", world), load_group_config("sim", sim, sim_overrides))


__all__ = ["OffroadSim", "SimStep", "make_sim"]
