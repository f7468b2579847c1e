"""The BADGR reward over ensemble-mean predictions, with per-class event preferences and a discount.

Per candidate (higher is better):

    R = -sum_t gamma^t [ e_coll + a_pos R_pos + a_bum R_bum + sum_c w_c p_c ],   t = 0 .. K-1
    R_pos = (1 - e_coll) angle(e_pos, p_goal) / pi + e_coll
    R_bum = (1 - e_coll) e_bum + e_coll

e_coll, e_bum and p_c are the mean predicted collision, bumpiness and event-class probabilities
of step t; e_pos is the mean predicted displacement at step t and p_goal the goal, both in the
car's frame at planning time (x forward, y left) and both from the car's current position.
angle(e_pos, p_goal) is BADGR's: the unsigned angle between those two vectors, in [0, pi]. A
predicted collision makes the goal and bumpiness terms their worst (1), so colliding never pays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import torch
from numpy.typing import ArrayLike

from offroad_types import EVENT_CLASSES, EVENT_INDEX

STANDING_M = (
    0.05  # a predicted displacement shorter than this has no direction: the car's heading (+x) stands in
)

# Preferences per event class, added to the per-step cost as w_c p_c. The obstacle classes are
# labelled up to 1 m ahead of a contact, so they warn of collisions before the collision head
# does; the human weighs most, as it walks into the car's path (docs/results: the shipped model's
# collisions are with humans). Waterholes slow the car most and soak it; mud slows it
# a little; wet leaves make it slide; jumps are already paid through bumpiness. Road is the
# fastest, smoothest surface and is preferred (negative); grass is neutral. Road < mud < waterhole.
DEFAULT_EVENT_WEIGHTS: dict[str, float] = {
    "tree": 1.0,
    "other_obstacle": 1.0,
    "human": 2.0,
    "waterhole": 0.5,
    "mud": 0.2,
    "jump": 0.1,
    "grass": 0.0,
    "road": -0.2,
    "wet_leaves": 0.1,
}


def _array(value: ArrayLike | torch.Tensor, name: str, shape_text: str, ndim: int) -> np.ndarray:
    """A prediction as float64 numpy (torch tensors detached), refused by name if its rank is wrong."""
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    value = np.asarray(value, dtype=np.float64)
    if value.ndim != ndim:
        raise ValueError(f"mean[{name!r}] must have shape {shape_text}, got shape {value.shape}")
    return value


def goal_angle(displacement: np.ndarray, goal_xy: np.ndarray) -> np.ndarray:
    """Unsigned angle (...) in [0, pi] between predicted displacements (..., 2) and the goal (2,), car frame.

    A displacement shorter than STANDING_M (a standing car) is replaced by the car's heading, +x.
    """
    standing = np.hypot(displacement[..., 0], displacement[..., 1]) < STANDING_M
    direction = np.where(standing[..., None], np.array([1.0, 0.0]), displacement)
    cross = direction[..., 0] * goal_xy[1] - direction[..., 1] * goal_xy[0]
    dot = direction[..., 0] * goal_xy[0] + direction[..., 1] * goal_xy[1]
    return np.abs(np.arctan2(cross, dot))


class BadgrReward:
    """BADGR's reward of candidate action sequences from the ensemble's mean prediction."""

    def __init__(
        self,
        position_weight: float = 1.0,
        bumpiness_weight: float = 0.5,
        discount: float = 1.0,
        event_weights: dict[str, float] | None = None,
        scored_steps: int | None = None,
    ) -> None:
        """a_pos, a_bum, gamma in (0, 1] (1: the paper's undiscounted sum); `event_weights` replaces
        DEFAULT_EVENT_WEIGHTS (classes left out weigh 0); `scored_steps` K counts only the first K steps.
        """
        if not (math.isfinite(position_weight) and math.isfinite(bumpiness_weight)):
            raise ValueError(
                f"position_weight and bumpiness_weight must be finite, "
                f"got {position_weight}, {bumpiness_weight}"
            )
        if not 0.0 < discount <= 1.0:
            raise ValueError(f"discount must be in (0, 1], got {discount}")
        if scored_steps is not None and not (isinstance(scored_steps, int) and scored_steps >= 1):
            raise ValueError(f"scored_steps must be None or an integer >= 1, got {scored_steps!r}")
        weights = DEFAULT_EVENT_WEIGHTS if event_weights is None else dict(event_weights)
        unknown = sorted(set(weights) - set(EVENT_INDEX))
        if unknown:
            raise ValueError(f"event_weights names unknown classes {unknown}; classes: {list(EVENT_CLASSES)}")
        self.event_weights = np.zeros(len(EVENT_CLASSES))
        for name, weight in weights.items():
            self.event_weights[EVENT_INDEX[name]] = float(weight)
        self.position_weight, self.bumpiness_weight = float(position_weight), float(bumpiness_weight)
        self.discount, self.scored_steps = float(discount), scored_steps

    def __call__(self, mean: Mapping[str, torch.Tensor | np.ndarray], goal_xy: np.ndarray) -> np.ndarray:
        """(N,) reward per candidate, higher is better; `mean` as `Prediction.mean()` returns it."""
        return self.terms(mean, goal_xy)["reward"]

    def terms(
        self, mean: Mapping[str, torch.Tensor | np.ndarray], goal_xy: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Per-candidate (N,) discounted sums of each weighted cost term, and `reward` = -(their sum)."""
        collision = _array(mean["collision"], "collision", "(N, H)", 2)
        bumpy = _array(mean["bumpy"], "bumpy", "(N, H)", 2)
        displacement = _array(mean["displacement"], "displacement", "(N, H, 2)", 3)
        events = _array(mean["event_probs"], "event_probs", f"(N, H, {len(EVENT_CLASSES)})", 3)
        goal_xy = np.asarray(goal_xy, dtype=np.float64)
        if goal_xy.shape != (2,):
            raise ValueError(f"goal_xy must be the goal (2,) in the car's frame, got shape {goal_xy.shape}")
        if events.shape[-1] != len(EVENT_CLASSES) or displacement.shape[-1] != 2:
            raise ValueError(
                f"event_probs must have {len(EVENT_CLASSES)} classes and displacement 2 coordinates, "
                f"got shapes {events.shape} and {displacement.shape}"
            )
        if not collision.shape == bumpy.shape == displacement.shape[:2] == events.shape[:2]:
            raise ValueError(
                f"predictions disagree on (N, H): collision {collision.shape}, bumpy {bumpy.shape}, "
                f"displacement {displacement.shape}, event_probs {events.shape}"
            )
        horizon = collision.shape[1]
        k = horizon if self.scored_steps is None else self.scored_steps
        if k > horizon:
            raise ValueError(f"scored_steps {k} exceeds the predictions' horizon {horizon}")
        gamma = self.discount ** np.arange(k)  # (K,)
        e_coll = collision[:, :k]
        position = (1.0 - e_coll) * goal_angle(displacement[:, :k], goal_xy) / math.pi + e_coll
        bumpiness = (1.0 - e_coll) * bumpy[:, :k] + e_coll
        out = {
            "collision": e_coll @ gamma,
            "position": self.position_weight * (position @ gamma),
            "bumpiness": self.bumpiness_weight * (bumpiness @ gamma),
            "events": (events[:, :k] @ self.event_weights) @ gamma,
        }
        out["reward"] = -(out["collision"] + out["position"] + out["bumpiness"] + out["events"])
        return out
