"""Shared fixtures: small sim configs that keep tests fast, and hand-built scenes."""

from __future__ import annotations

import atexit
import getpass
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("OMP_NUM_THREADS", "1")

from planner_fixtures import SHARED_ENV  # noqa: E402

from planner.models.inductor_cache import use_private_inductor_cache  # noqa: E402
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


def _remove_empty_tmp_root() -> None:
    try:
        (Path(tempfile.gettempdir()) / f"pytest-of-{getpass.getuser()}").rmdir()
    except OSError:
        pass  # absent, or holds a failed test's folder (kept to debug it) or another run's


def pytest_configure(config):
    """A passing run leaves nothing in the temp folder: pytest's per-user root goes once it is empty.

    tmp_path_retention_policy = "failed" removes the passing tests' folders; pytest removes its numbered
    base folder at exit, so this handler is registered first, to run after pytest's own (atexit is LIFO).

    What tests build once and share (planner_fixtures.built_once: datasets, trained ensembles) lives in one
    folder per run, made here by the process that runs the session (with xdist: the controller, before it starts
    the workers, which inherit its environment) and removed when that process ends the run."""
    atexit.register(_remove_empty_tmp_root)
    use_private_inductor_cache()  # a test that builds a torch optimizer would leave /tmp/torchinductor_<user>
    if SHARED_ENV not in os.environ:
        shared = tempfile.mkdtemp(prefix="offroad_tests_")
        os.environ[SHARED_ENV] = shared

        def remove_shared() -> None:
            shutil.rmtree(shared, ignore_errors=True)
            os.environ.pop(SHARED_ENV, None)

        config.add_cleanup(remove_shared)


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist's loadgroup (pyproject's addopts) a module's tests that use a module-scoped fixture
    of it run in one worker, so that it builds the fixture once."""
    for item in items:
        fixtures = item._fixtureinfo.name2fixturedefs.values()
        if any(defs[-1].scope == "module" for defs in fixtures):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
