"""The Gymnasium env: registered on import, passes Gymnasium's checker, deterministic resets."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import sim  # noqa: F401  registers OffroadRacecar-v0

OVERRIDES = {"max_episode_steps": 5}


def test_env_passes_gymnasium_checker():
    env = gym.make("OffroadRacecar-v0", sim_overrides=OVERRIDES)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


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


def test_rgb_array_render_is_a_chase_view_of_the_car():
    env = gym.make("OffroadRacecar-v0", render_mode="rgb_array", sim_overrides=OVERRIDES)
    env.reset(seed=1)
    frame = env.render()
    env.close()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    centre = frame[100:200, 120:200].reshape(-1, 3).astype(int)
    assert centre.std(axis=0).max() > 10  # the car and ground, not a blank image
