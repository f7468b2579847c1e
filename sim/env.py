"""Gymnasium env `OffroadRacecar-v0`: the OffroadSim behind a Dict observation and a Box action.

Reward is BADGR-like: progress toward the goal, minus penalties on collision and bumpiness.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from offroad_types import Command
from sim.config import load_group_config
from sim.simulator import OffroadSim, SimStep

STATE_FIELDS = ("x", "y", "yaw", "speed", "pitch", "goal_dx", "goal_dy")


class OffroadRacecarEnv(gym.Env):
    """One car, one procedural world per reset seed; terminated on collision, flip, goal or leaving the map."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(
        self,
        world: str = "default",
        sim: str = "default",
        render_mode: str | None = None,
        collision_penalty: float = 10.0,
        bumpy_penalty: float = 0.5,
        sim_overrides: dict | None = None,
    ):
        self.sim = OffroadSim(load_group_config("world", world), load_group_config("sim", sim, sim_overrides))
        self.render_mode = render_mode
        self.collision_penalty, self.bumpy_penalty = collision_penalty, bumpy_penalty
        cam = self.sim.cfg.sensors.camera
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, (cam.height, cam.width, 3), np.uint8),
                "state": spaces.Box(-1e4, 1e4, (len(STATE_FIELDS),), np.float32),
            }
        )
        self.action_space = spaces.Box(np.array([-1.0, 0.0], np.float32), np.array([1.0, 1.0], np.float32))
        self._last: SimStep | None = None

    def _obs(self, step: SimStep) -> dict[str, np.ndarray]:
        return {"image": step.observation.image, "state": step.observation.state_vector()}

    def _goal_distance(self, step: SimStep) -> float:
        gx, gy = self.sim.goal
        return math.hypot(gx - step.pose[0], gy - step.pose[1])

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        world_seed = int(self.np_random.integers(2**31))
        episode_seed = int(self.np_random.integers(2**31))
        self._last = self.sim.reset(world_seed, episode_seed)
        return self._obs(self._last), self._info(self._last)

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        action = np.asarray(action, dtype=np.float64)
        command = Command.clamped(float(action[0]), float(action[1]))
        before = self._goal_distance(self._last)
        step = self.sim.step(command)
        reward = before - self._goal_distance(step)
        reward -= self.collision_penalty * step.labels.collision + self.bumpy_penalty * step.labels.bumpy
        self._last = step
        truncated = step.end_reason == "step_limit"
        terminated = step.done and not truncated
        return self._obs(step), float(reward), terminated, truncated, self._info(step)

    def _info(self, step: SimStep) -> dict[str, Any]:
        return {
            "event": step.labels.event,
            "collision": step.labels.collision,
            "bumpiness": step.labels.bumpiness,
            "end_reason": step.end_reason,
            "goal_distance": self._goal_distance(step),
            "pose": step.pose,
        }

    def render(self) -> np.ndarray | None:
        """Chase-camera view behind and above the car (rgb_array)."""
        if self.render_mode != "rgb_array":
            return None
        return chase_view(self.sim)

    def close(self) -> None:
        if self.sim.client.isConnected():
            self.sim.close()


def chase_view(sim: OffroadSim, width: int = 320, height: int = 240) -> np.ndarray:
    """RGB image from 2.5 m behind and 1.5 m above the car, looking at it."""
    import pybullet as p

    state = sim.car_state()
    x, y, z = state.position
    eye = [x - 2.5 * math.cos(state.yaw), y - 2.5 * math.sin(state.yaw), z + 1.5]
    view = sim.client.computeViewMatrix(
        eye, [x + 1.0 * math.cos(state.yaw), y + 1.0 * math.sin(state.yaw), z], [0, 0, 1]
    )
    proj = sim.client.computeProjectionMatrixFOV(60, width / height, 0.05, 60)
    rgba = sim.client.getCameraImage(
        width, height, view, proj, renderer=p.ER_TINY_RENDERER, lightDirection=sim.world.light_direction
    )[2]
    return np.asarray(rgba, np.uint8).reshape(height, width, 4)[:, :, :3].copy()
