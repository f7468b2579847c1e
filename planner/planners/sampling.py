"""`planner=sampling`: BADGR-style random shooting with the learned ensemble.

Every tick it scores candidate steering sequences (constant arcs plus noisy copies of the
last plan) with one batched ensemble call and drives the first step of the cheapest:
cost = goal weight x predicted final distance to the goal (relative to the current one)
     + collision weight x mean (or max) predicted collision probability over the horizon
     + uncertainty weight x mean epistemic uncertainty (collision and event MI)
     + sum over classes c of event_costs[c] x mean predicted probability of event c.
Throttle is fixed, unless `extra_throttles` lists other levels at which every steering
candidate is scored too (so the planner can slow down for what it cannot steer around).
The hybrid CMA-ES / NMPC planner replaces the search; this planner is
the closed-loop check that a shipped checkpoint steers the car at all.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from offroad_types import EVENT_INDEX, Command, Observation
from planner.control.optimizers import shooting_population
from planner.planners.base import ThrottleTaper
from planner.planners.learned import Candidates, EnsemblePlanner, Situation

ARCS = 9  # constant-steering candidates, evenly spaced over [-1, 1]


class SamplingPlanner(EnsemblePlanner):
    """Random-shooting steering over the ensemble's predictions; a fixed throttle or a few levels."""

    def __init__(
        self,
        checkpoint: str | Path,
        goal: list[float] | tuple[float, float] | None = None,
        goal_latlon: list[float] | tuple[float, float] | None = None,
        candidates: int = 64,
        throttle: float = 0.5,
        extra_throttles: list[float] | tuple[float, ...] = (),
        collision_over_steps: str = "mean",
        steer_noise: float = 0.25,
        goal_weight: float = 1.0,
        collision_weight: float = 4.0,
        uncertainty_weight: float = 2.0,
        scored_steps: int | None = None,
        event_costs: dict[str, float] | None = None,
        taper: ThrottleTaper | Mapping | None = None,
        seed: int = 0,
        threads: int | None = 1,
        device: str = "cpu",
    ) -> None:
        """Load the ensemble; `candidates` >= ARCS + 1 sequences are scored per tick.

        `threads` sets torch's intra-op threads for this process (None leaves them); `device`
        where the ensemble runs (planner.models.device: cpu, cuda, cuda:N or auto).
        `scored_steps` K scores only the first K of the model's H steps (None: all): the goal
        term uses the predicted position at step K, the risk terms average steps 1..K. The
        models are causal, so this equals planning with a K-step model of the same weights.
        `event_costs` maps event class names to the weight of their mean predicted probability.
        `extra_throttles` are more throttle levels, each scored with every steering candidate
        (the ensemble call grows by that factor); the cheapest candidate's throttle is driven.
        `collision_over_steps` ("mean" or "max") turns the per-step collision probabilities into
        the collision term: "max" lets one risky step count fully instead of a tenth.
        """
        unknown = sorted(set(event_costs or {}) - set(EVENT_INDEX))
        if unknown:
            raise ValueError(f"event_costs names unknown classes {unknown}; classes: {list(EVENT_INDEX)}")
        self.event_costs = np.zeros(len(EVENT_INDEX), dtype=np.float32)
        for name, weight in (event_costs or {}).items():
            self.event_costs[EVENT_INDEX[name]] = float(weight)
        if collision_over_steps not in ("mean", "max"):
            raise ValueError(f"collision_over_steps must be 'mean' or 'max', got {collision_over_steps!r}")
        self.collision_over_steps = collision_over_steps
        if candidates < ARCS + 1:
            raise ValueError(f"candidates must be at least {ARCS + 1}, got {candidates}")
        levels = [float(throttle), *(float(t) for t in extra_throttles)]
        if not all(0.0 <= t <= 1.0 for t in levels):
            raise ValueError(f"throttle and extra_throttles must be in [0, 1], got {levels}")
        super().__init__(
            checkpoint,
            goal,
            goal_latlon,
            taper,
            threads,
            device,
        )
        self.scored_steps = self.horizon if scored_steps is None else int(scored_steps)
        if not 1 <= self.scored_steps <= self.horizon:
            raise ValueError(
                f"scored_steps must be in [1, {self.horizon}] (the model's horizon), got {scored_steps}"
            )
        self.throttles = np.asarray(levels)
        self.candidates, self.steer_noise = int(candidates), float(steer_noise)
        self.weights = (float(goal_weight), float(collision_weight), float(uncertainty_weight))
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        """Forget the previous plan and the kept camera frames; reseed candidate sampling."""
        super().reset()
        self.rng = np.random.default_rng(self.seed)
        self.previous = np.zeros(self.horizon)

    def candidate_steering(self) -> np.ndarray:
        """(N, H) steering: constant arcs, the last plan shifted by a step, and noisy copies of it."""
        shifted = np.r_[self.previous[1:], self.previous[-1:]]
        return shooting_population(shifted, ARCS, self.candidates, self.steer_noise, self.rng)

    def plan(self, observation: Observation) -> tuple[Command, dict]:
        """Score the candidates on the current image and drive the first step of the best one."""
        self.last_candidates = None
        here = self.situation(observation)
        if not isinstance(here, Situation):
            return here
        goal, distance = here.goal, here.distance
        steering = np.tile(self.candidate_steering(), (len(self.throttles), 1))
        throttles = np.repeat(
            self.throttles, self.candidates
        )  # candidate i drives throttles[i // candidates]
        actions = np.stack(
            [steering, np.broadcast_to(throttles[:, None] / self.max_stride, steering.shape)], axis=-1
        )
        pred = self.ensemble.predict(
            observation.image,
            torch.from_numpy(actions).float(),
            self.earlier_image(observation),
            observation.speed / self.max_stride,
        )  # inference mode
        mean, unc = pred.mean(), pred.uncertainty()
        k = self.scored_steps
        final = mean["displacement"][:, k - 1].numpy()  # (N, 2) in the car's frame at planning time
        c, s = math.cos(observation.yaw), math.sin(observation.yaw)
        end_x = observation.x + c * final[:, 0] - s * final[:, 1]
        end_y = observation.y + s * final[:, 0] + c * final[:, 1]
        goal_cost = np.hypot(goal[0] - end_x, goal[1] - end_y) / max(distance, 1.0)
        per_step = mean["collision"][:, :k]
        collision = (per_step.amax(-1) if self.collision_over_steps == "max" else per_step.mean(-1)).numpy()
        uncertainty = (unc["collision_mi"] + unc["event_mi"])[:, :k].mean(-1).numpy()
        events = mean["event_probs"][:, :k].mean(1).numpy() @ self.event_costs  # (N,)
        w_goal, w_collision, w_uncertainty = self.weights
        cost = w_goal * goal_cost + w_collision * collision + w_uncertainty * uncertainty + events
        best = int(np.argmin(cost))
        self.previous = steering[best]
        if self.keep_candidates:
            paths = mean["displacement"].numpy()
            self.last_candidates = Candidates(
                paths,
                cost,
                paths[best],
                mean["event_probs"][best].numpy(),
                mean["collision"][best].numpy(),
                (unc["collision_mi"] + unc["event_mi"])[best].numpy(),
            )
        throttle, status = self.shaped_throttle(throttles[best], observation, here)
        diagnostics = {
            "status": status,
            **here.diagnostics(),
            "cost": float(cost[best]),
            "p_collision": float(collision[best]),
            "uncertainty": float(uncertainty[best]),
            "candidates": int(len(cost)),
        }
        return Command(float(steering[best, 0]), throttle), diagnostics
