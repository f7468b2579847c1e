"""PyBullet offroad world, racecar, sensors, labels, Gymnasium env and data collection.

Importing `sim` registers the Gymnasium env `OffroadRacecar-v0`.
"""

from __future__ import annotations

from typing import Any

import gymnasium

from sim.simulator import OffroadSim, SimStep

if "OffroadRacecar-v0" not in gymnasium.registry:
    gymnasium.register(id="OffroadRacecar-v0", entry_point="sim.env:OffroadRacecarEnv")


def make_sim(world: str = "default", sim: str = "default", **sim_overrides: Any) -> OffroadSim:
    """Build an OffroadSim from config names, with optional sim-config overrides (nested dicts)."""
    from sim.config import load_group_config

    return OffroadSim(load_group_config("world", world), load_group_config("sim", sim, sim_overrides))


__all__ = ["OffroadSim", "SimStep", "make_sim"]
