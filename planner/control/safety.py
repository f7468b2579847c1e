"""What the hybrid planner does with what its ensemble predicts, after the optimizers: the last layers.

- `RiskModel`: the per-step risk of meeting an obstacle from the members' answers, risk-averse
  over the ensemble (mean plus kappa times the members' spread: uncertainty-aware collision
  avoidance, Kahn et al. 2017), with people weighted first.
- `StopRule`: brake when the chosen plan's predicted collision within the stopping distance
  (reaction time plus braking at the car's deceleration) passes a threshold, whatever the
  optimizers said. It judges the members' mean (out of distribution, where the members disagree
  about everything, a risk-averse value would keep the car standing in the open) of the collision
  head and of a person's event, and, while the car moves faster than a crawl, of the obstacle
  events too: they warn of a tree or rock a metre ahead earlier than the collision head does, but
  a car standing next to one keeps predicting them whatever it plans.
- `PersonMemory`: a person seen near the path is remembered for the seconds they may take to
  walk into it; the car keeps to a walking-pace speed meanwhile.
- `BackupRecovery`: a car that stopped with no safe plan ahead backs off a short way with the
  steering that turns its nose toward the safest side, then plans again (nav2's backup).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from offroad_types import EVENT_INDEX, OBSTACLE_CLASSES
from planner.control.stopping import StoppingModel

if TYPE_CHECKING:
    from planner.models.ensemble import Prediction

OBSTACLES = [EVENT_INDEX[name] for name in OBSTACLE_CLASSES]
HUMAN = EVENT_INDEX["human"]


def _require(condition: bool, key: str, message: str) -> None:
    """ValueError naming the config key when the condition fails."""
    if not condition:
        raise ValueError(f"planner.safety.{key} {message}")


@dataclass(frozen=True)
class Risk:
    """Per-candidate, per-step risk (P, H) of an obstacle or collision (people weighted) and of a person
    (their plain probability), in [0, 1]."""

    obstacle: np.ndarray
    person: np.ndarray
    collision: (
        np.ndarray
    )  # the members' mean of the larger of collision and a person: the stop rule's, always
    obstacle_mean: np.ndarray  # the members' mean obstacle risk: the stop rule's too while the car moves


class RiskModel:
    """Risk of each candidate's steps from the members' answers: mean + kappa x std over members."""

    def __init__(self, kappa: float = 1.0, person_weight: float = 1.5) -> None:
        """`kappa` >= 0 (0: the ensemble mean); `person_weight` >= 1 scales a predicted person's probability."""
        _require(math.isfinite(kappa) and kappa >= 0, "kappa", f"must be >= 0, got {kappa!r}")
        _require(
            math.isfinite(person_weight) and person_weight >= 1,
            "person_weight",
            f"must be >= 1, got {person_weight!r}",
        )
        self.kappa, self.person_weight = float(kappa), float(person_weight)

    def __call__(self, prediction: Prediction) -> Risk:
        """Risk of a `Prediction` (members first): the larger of collision and the weighted obstacle events."""
        events = prediction.event_probs
        person = events[..., HUMAN]
        weighted = events[..., OBSTACLES].sum(-1) + (self.person_weight - 1.0) * person
        obstacle = torch.maximum(prediction.collision, weighted)
        obstacle_mean = obstacle.mean(0)
        collision = torch.maximum(prediction.collision, person).mean(0)
        return Risk(
            self._averse(obstacle, obstacle_mean),
            self._averse(person, person.mean(0)),
            _probability(collision),
            _probability(obstacle_mean),
        )

    def _averse(self, per_member: torch.Tensor, mean: torch.Tensor) -> np.ndarray:
        """(M, P, H) -> (P, H): the members' mean plus kappa x their population std, as a probability."""
        if self.kappa > 0 and per_member.shape[0] > 1:
            mean = mean + self.kappa * per_member.std(0, unbiased=False)
        return _probability(mean)


def _probability(value: torch.Tensor) -> np.ndarray:
    """A risk clipped to [0, 1], float64 numpy."""
    return value.clamp(0.0, 1.0).numpy().astype(np.float64)


@dataclass(frozen=True)
class StopDecision:
    """This tick's verdict: brake, creep (at most `creep_mps`) or drive; the risk that decided it and
    within how many steps and metres it was looked for."""

    brake: bool
    creep: bool
    risk: float
    steps: int
    distance_m: float


class StopRule:
    """Brake when the plan's risk within the stopping distance reaches `threshold`; creep while it is
    at least `creep_risk`, so a car stopped by a risk just under the threshold edges on instead of
    standing (and brakes again if the risk rises)."""

    def __init__(
        self,
        threshold: float = 0.5,
        creep_risk: float = 0.35,
        creep_mps: float = 0.5,
        reaction_s: float = 0.3,
        brake_decel_mps2: float = 5.0,
        margin_m: float = 0.3,
        min_steps: int = 2,
    ) -> None:
        """`threshold` in (0, 1), `creep_risk` in (0, threshold]; the stopping distance is v reaction_s +
        v^2 / (2 brake_decel) + margin_m, and at least the first `min_steps` predicted steps are always checked."""
        _require(0.0 < threshold < 1.0, "stop_threshold", f"must be in (0, 1), got {threshold!r}")
        _require(
            0.0 < creep_risk <= threshold, "creep_risk", f"must be in (0, threshold], got {creep_risk!r}"
        )
        _require(creep_mps > 0, "creep_mps", f"must be > 0, got {creep_mps!r}")
        _require(
            math.isfinite(brake_decel_mps2) and brake_decel_mps2 > 0,
            "brake_decel_mps2",
            f"must be > 0, got {brake_decel_mps2!r}",
        )
        _require(
            reaction_s >= 0 and margin_m >= 0,
            "reaction_s",
            f"and margin_m must be >= 0, got {reaction_s}, {margin_m}",
        )
        _require(
            isinstance(min_steps, int) and min_steps >= 1,
            "min_steps",
            f"must be an integer >= 1, got {min_steps!r}",
        )
        self.threshold, self.creep_risk, self.creep_mps = (
            float(threshold),
            float(creep_risk),
            float(creep_mps),
        )
        self.braking = StoppingModel(decel_mps2=float(brake_decel_mps2), reaction_s=float(reaction_s))
        self.margin_m, self.min_steps = float(margin_m), min_steps

    def stopping_distance(self, speed: float) -> float:
        """Metres from `speed` to rest when braking now, with the reaction time and the margin."""
        return self.braking.stopping_distance(speed) + self.margin_m

    def decide(self, speed: float, risk: np.ndarray, displacement: np.ndarray) -> StopDecision:
        """Brake, creep or drive for the chosen plan's risk (H,) and predicted displacement (H, 2) from the car."""
        distance = self.stopping_distance(speed)
        travelled = np.hypot(displacement[:, 0], displacement[:, 1])
        within = max(self.min_steps, int(np.searchsorted(travelled, distance, side="right")) + 1)
        within = min(within, len(risk))
        worst = float(np.max(risk[:within]))
        return StopDecision(
            worst >= self.threshold, self.creep_risk <= worst < self.threshold, worst, within, distance
        )


class PersonMemory:
    """The largest person risk seen near the path, held for `hold_s` and then forgotten linearly over as long."""

    def __init__(self, threshold: float = 0.3, hold_s: float = 2.0, speed_mps: float = 1.0) -> None:
        """Above `threshold` the car keeps at most `speed_mps` (walking pace) while the memory lasts."""
        _require(0.0 < threshold < 1.0, "person_threshold", f"must be in (0, 1), got {threshold!r}")
        _require(hold_s >= 0, "person_hold_s", f"must be >= 0, got {hold_s!r}")
        _require(speed_mps > 0, "person_speed_mps", f"must be > 0, got {speed_mps!r}")
        self.threshold, self.hold_s, self.speed_mps = float(threshold), float(hold_s), float(speed_mps)
        self.reset()

    def reset(self) -> None:
        """Forget every person."""
        self.level, self.seen_at = 0.0, -math.inf

    def update(self, now: float, person_risk: float) -> float:
        """Remember this tick's risk if higher than what is remembered; return the remembered level."""
        if person_risk >= self.remembered(now):
            self.level, self.seen_at = float(person_risk), now
        return self.remembered(now)

    def remembered(self, now: float) -> float:
        """The remembered person risk at `now`: held, then fading to 0 over another hold_s."""
        age = now - self.seen_at
        if age <= self.hold_s:
            return self.level
        if self.hold_s <= 0 or age >= 2 * self.hold_s:
            return 0.0
        return self.level * (2 * self.hold_s - age) / self.hold_s

    def speed_limit(self, now: float) -> float:
        """Walking pace while a person is remembered above the threshold, slower the surer the memory
        (down to 40% of it at certainty), else no limit."""
        level = self.remembered(now)
        if level < self.threshold:
            return math.inf
        return self.speed_mps * max(0.4, (1.0 - level) / (1.0 - self.threshold))


class BackupRecovery:
    """After `stuck_s` standing with the stop rule on (`person_wait_s` when a person blocks the way: they walk
    on), back off for `backup_s` at `throttle`, no faster than `speed_mps`, at most `max_tries` a run."""

    stuck_since: float | None  # when the current blocked standstill began; None while not blocked

    def __init__(
        self,
        stuck_s: float = 1.0,
        person_wait_s: float = 4.0,
        backup_s: float = 1.5,
        throttle: float = -0.6,
        speed_mps: float = 0.5,
        standing_mps: float = 0.15,
        max_tries: int = 4,
        cooldown_s: float = 1.0,
        detour_s: float = 3.0,
        detour_deg: float = 60.0,
    ) -> None:
        """`throttle` < 0 (reverse); after a backup the stop rule gets `cooldown_s` before another may start,
        and for `detour_s` the planner aims `detour_deg` off the goal toward the way out, so it drives
        past what blocked it instead of turning straight back at it."""
        _require(-1.0 <= throttle < 0.0, "backup_throttle", f"must be in [-1, 0), got {throttle!r}")
        _require(
            stuck_s > 0 and backup_s > 0 and person_wait_s > 0 and speed_mps > 0,
            "backup_s",
            f", stuck_s, person_wait_s and speed_mps must be > 0, got {backup_s}, {stuck_s}, {person_wait_s}, "
            f"{speed_mps}",
        )
        _require(
            isinstance(max_tries, int) and max_tries >= 0,
            "max_tries",
            f"must be an integer >= 0, got {max_tries!r}",
        )
        self.stuck_s, self.person_wait_s, self.backup_s = (
            float(stuck_s),
            float(person_wait_s),
            float(backup_s),
        )
        self.throttle, self.speed_mps = float(throttle), float(speed_mps)
        self.standing_mps, self.max_tries, self.cooldown_s = float(standing_mps), max_tries, float(cooldown_s)
        _require(
            detour_s >= 0 and 0 <= detour_deg <= 90,
            "detour_deg",
            f"must be in [0, 90] and detour_s >= 0, got {detour_deg}, {detour_s}",
        )
        self.detour_s, self.detour = float(detour_s), math.radians(detour_deg)
        self.reset()

    def detour_angle(self, now: float) -> float:
        """How far (rad, + left) the planner turns the goal toward the way out at `now`; 0 outside a detour."""
        if self.backing_until <= now < self.backing_until + self.detour_s:
            return -self.steer * self.detour  # backing with the wheel right turned the nose left: the way out
        return 0.0

    def throttle_at(self, speed: float) -> float:
        """The backup's throttle at this forward speed: reverse until backing at speed_mps, then coast."""
        return self.throttle if speed > -self.speed_mps else 0.0

    def reset(self) -> None:
        """A new run: no backups yet."""
        self.tries, self.stuck_since, self.backing_until, self.steer = 0, None, -math.inf, 0.0
        self.ready_at = -math.inf

    def backing(self, now: float) -> bool:
        """Whether a backup is under way at `now`."""
        return now < self.backing_until

    def update(
        self, now: float, speed: float, blocked: bool, safest_steer: float, person: bool = False
    ) -> bool:
        """Track a blocked standstill; start a backup (True) once it lasted stuck_s (person_wait_s with
        `person`) and tries are left.

        `safest_steer` is the steering the car would like to drive off with: backing with the
        opposite wheel turns the nose toward it.
        """
        if not blocked or abs(speed) > self.standing_mps or now < self.ready_at:
            self.stuck_since = None
            return False
        if self.stuck_since is None:
            self.stuck_since = now
        if (
            now - self.stuck_since < (self.person_wait_s if person else self.stuck_s)
            or self.tries >= self.max_tries
        ):
            return False
        self.tries += 1
        self.stuck_since = None
        self.backing_until = now + self.backup_s
        self.ready_at = self.backing_until + self.cooldown_s
        self.steer = -1.0 if safest_steer >= 0 else 1.0
        return True
