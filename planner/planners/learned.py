"""What every planner over the learned ensemble shares: the checkpoint, the camera frames, the goal checks.

`EnsemblePlanner` loads and validates the checkpoint, keeps the earlier frame a two-frame model
needs, and answers the ticks on which there is nothing to plan (no goal, no image, at the goal)
before a subclass searches; the sampling and hybrid planners differ only in that search.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from config_settings import settings_of
from offroad_types import NEUTRAL, Command, Observation
from planner.control.stopping import CAR_STOPPING
from planner.models.checkpoint import load_checkpoint
from planner.models.device import resolve_device
from planner.planners.base import (
    GoalPair,
    Planner,
    ThrottleTaper,
    camera_status,
    goal_arguments,
    goal_in_local,
    image_age_scale,
)
from planner.planners.frame_history import FrameHistory

FRAME_STEP_S = 0.2  # one model step at stride 1: one data row


@dataclass(frozen=True)
class Situation:
    """The goal of this tick in the local frame and how far it is."""

    goal: tuple[float, float]
    distance: float

    def diagnostics(self) -> dict:
        """The goal fields every learned planner logs."""
        return {"goal_x": self.goal[0], "goal_y": self.goal[1], "distance_to_goal": self.distance}


@dataclass(frozen=True)
class Candidates:
    """One tick's search for a live view: the predicted paths it scored and what the driven plan predicts.

    Positions are in the car's frame at planning time (x forward, y left), one row per model step.
    """

    paths: np.ndarray  # (N, H, 2) predicted positions of every scored sequence
    costs: np.ndarray  # (N,) their costs, lower is better
    chosen: np.ndarray  # (H, 2) predicted positions of the driven plan
    event_probs: np.ndarray  # (H, C) its predicted event probabilities
    collision: np.ndarray  # (H,) its predicted collision probability
    uncertainty: np.ndarray  # (H,) its epistemic uncertainty (the terms the planner weighs)


class EnsemblePlanner(Planner):
    """Base of planners that score action sequences with a checkpoint's ensemble.

    With `keep_candidates` set (tools/viz.py sets it), every planned tick leaves its Candidates in
    `last_candidates` (None on a tick without a search); off by default, costing nothing.
    """

    keep_candidates: bool = False
    last_candidates: Candidates | None = None

    def __init__(
        self,
        checkpoint: str | Path,
        goal: GoalPair | None,
        goal_latlon: GoalPair | None,
        taper: ThrottleTaper | Mapping | None,
        threads: int | None,
        device: str = "cpu",
    ) -> None:
        """Load the ensemble (eval mode) onto `device`; `threads` sets torch's intra-op threads (None leaves them).

        One thread is fastest for these small calls next to the sim or a MAVLink link. The
        throttle tapers near the goal and with the camera frame's age (`taper`).
        """
        taper = settings_of(ThrottleTaper, taper, "planner.taper")
        self.goal, self.goal_latlon = goal_arguments(goal, goal_latlon)
        if not Path(checkpoint).is_file():
            raise FileNotFoundError(
                f"checkpoint {checkpoint} not found (train one with python -m tools.train)"
            )
        if threads is not None:
            torch.set_num_threads(int(threads))
        self.ensemble, info = load_checkpoint(checkpoint)
        self.ensemble.eval().to(resolve_device(device, "planner.device"))
        self.trained_camera = info.get(
            "camera"
        )  # the camera settings of its training data, None if not recorded
        self.horizon = self.ensemble.cfg.horizon
        # the model's throttle and speed features are scaled by stride / max stride; driving at 0.2 s steps is stride 1
        self.max_stride = max(info.get("strides", [1]))
        gap_s = FRAME_STEP_S * self.ensemble.cfg.frame_gap_steps  # the planner drives stride-1 steps
        self.frames = FrameHistory(gap_s, keep_s=gap_s + 0.8) if self.ensemble.cfg.frames == 2 else None
        self.goal_tolerance_m, self.slow_radius_m = float(taper.goal_tolerance_m), float(taper.slow_radius_m)
        self.image_slow_after_s, self.image_stop_after_s = (
            float(taper.image_slow_after_s),
            float(taper.image_stop_after_s),
        )

    def reset(self) -> None:
        """Forget the kept camera frames."""
        if self.frames is not None:
            self.frames.reset()

    def situation(self, observation: Observation) -> Situation | tuple[Command, dict]:
        """The goal and its distance, or the neutral command and why there is nothing to plan."""
        goal = goal_in_local(observation, self.goal, self.goal_latlon)
        if goal is None:
            return NEUTRAL, {"status": "no_goal"}
        if observation.image is None:
            return NEUTRAL, {"status": "no_image"}
        here = Situation(goal, math.hypot(goal[0] - observation.x, goal[1] - observation.y))
        if here.distance <= self.goal_tolerance_m:
            return NEUTRAL, {"status": "at_goal", **here.diagnostics()}
        return here

    def earlier_image(self, observation: Observation) -> np.ndarray | None:
        """The partner frame of a two-frame model (None for a one-frame model)."""
        if self.frames is None:
            return None
        return self.frames.previous(observation.image, observation.timestamp - observation.image_age)

    def shaped_throttle(
        self, throttle: float, observation: Observation, here: Situation
    ) -> tuple[float, str]:
        """The planned throttle tapered near the goal, cut in time to stop at it (planner/control/stopping.py),
        and tapered for a stale camera frame; the status says which camera case it is."""
        scale = image_age_scale(observation.image_age, self.image_slow_after_s, self.image_stop_after_s)
        near = min(1.0, here.distance / self.slow_radius_m) if self.slow_radius_m > 0 else 1.0
        stop = CAR_STOPPING.throttle_scale(observation.speed, here.distance)
        return float(throttle) * scale * near * stop, camera_status(scale)
