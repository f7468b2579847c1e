"""The Gymnasium env: registered on import with its episode length, passes Gymnasium's checker, deterministic
resets, and leaves nothing behind when closed."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim  # noqa: F401  registers OffroadRacecar-v0

OVERRIDES = {"max_episode_steps": 5}


@pytest.mark.slow
def test_env_passes_gymnasium_checker():
    env = gym.make("OffroadRacecar-v0", sim_overrides=OVERRIDES)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.slow
def test_reset_with_seed_is_deterministic_and_episode_truncates_at_step_limit():
    env = gym.make("OffroadRacecar-v0", sim_overrides=OVERRIDES)
    first, _ = env.reset(seed=4)
    second, _ = env.reset(seed=4)
    assert np.array_equal(first["image"], second["image"]) and np.array_equal(first["state"], second["state"])
    other, _ = env.reset(seed=5)
    assert not np.array_equal(first["image"], other["image"])
    env.reset(seed=4)
    ends = [env.step(np.array([0.0, 0.5], np.float32))[2:4] for _ in range(5)]
    assert ends[-1] == (False, True) or any(terminated for terminated, _ in ends)
    env.close()


@pytest.mark.slow
def test_rgb_array_render_is_a_chase_view_of_the_car():
    env = gym.make("OffroadRacecar-v0", render_mode="rgb_array", sim_overrides=OVERRIDES)
    env.reset(seed=1)
    frame = env.render()
    env.close()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    centre = frame[100:200, 120:200].reshape(-1, 3).astype(int)
    assert centre.std(axis=0).max() > 10  # the car and ground, not a blank image


def test_registered_spec_tells_the_episode_length_the_env_truncates_at():
    env = gym.make("OffroadRacecar-v0")
    assert env.spec.max_episode_steps == 300 == env.unwrapped.sim.cfg.max_episode_steps
    env.close()


CLOSE_SCRIPT = """
import gymnasium as gym, sim
env = gym.make("OffroadRacecar-v0", sim_overrides={"max_episode_steps": 5})
env.reset(seed=0)
env.step(env.action_space.sample())
env.close()
"""

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.timeout(180)
@pytest.mark.parametrize(
    "command",
    [
        ["-c", CLOSE_SCRIPT],
        [
            "-m",
            "tools.collect",
            "out_dir=data",
            "episodes=2",
            "workers=2",
            "episodes_per_world=1",
            "sim.max_episode_steps=3",
            "progress=false",
            "hydra.run.dir=run",
        ],
    ],
    ids=["env_close", "collect_two_workers"],
)
@pytest.mark.slow
def test_nothing_left_in_the_temp_dir_and_no_resource_warning(tmp_path, command):
    """The per-process asset folder (offroad_*) goes with its process, workers of a collection included."""
    temp = tmp_path / "tmp"
    temp.mkdir()
    proc = subprocess.run(
        [sys.executable, "-W", "always::ResourceWarning", *command],
        cwd=tmp_path,
        env={**os.environ, "TMPDIR": str(temp), "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=150,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "ResourceWarning" not in proc.stderr, proc.stderr
    assert list(temp.iterdir()) == []
