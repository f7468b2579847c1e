"""Shared fixtures: small sim configs that keep tests fast, and hand-built scenes."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("OMP_NUM_THREADS", "1")

from sim.config import load_group_config  # noqa: E402

EMPTY_WORLD = {
    "hill_count": 0,
    "patches": {"mud": {"count": 0}, "wet_leaves": {"count": 0}, "waterhole": {"count": 0}},
    "obstacles": {"tree": {"count": 0}, "other_obstacle": {"count": 0}, "human": {"count": 0}},
    "jumps": {"count": 0},
    "road": {"branches": 0},
}


@pytest.fixture
def empty_world_cfg():
    """A flat world config with nothing placed: tests add hand-built layouts to it."""
    return load_group_config("world", "default", EMPTY_WORLD)


@pytest.fixture
def fast_sim_cfg():
    """Sim config with short episodes."""
    return load_group_config("sim", "default", {"max_episode_steps": 12})
