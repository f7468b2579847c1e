"""Uncertainty makes the car careful: a steering cost on the ensemble's uncertainty and a speed limit
that falls with it.

Both are measured against the checkpoint's own in-distribution uncertainty: `sigma_ref`, per
step, is the quantile at `level` of the planner's uncertainty terms on the validation split (the
checkpoint's `uncertainty_quantiles`, written when it was calibrated). A checkpoint without them
falls back to `fallback_sigma` nats and says so (`calibrated` False), so the summary can name it.

- Steering: cost `weight * sum_t min(sigma_t / sigma_ref_t, cap)` per candidate, so among paths of
  equal reward the one over ground the model knows wins (the paper: the trajectory minimises
  uncertainty).
- Speed: with s the largest sigma_t / sigma_ref_t over the first `steps` of the chosen plan, the
  limit is the NMPC's v_max up to s = 1, falling log-linearly to `v_min` at s = `high_ratio`.
"""

from __future__ import annotations

import logging
import math

import numpy as np

log = logging.getLogger(__name__)


class UncertaintyCaution:
    """Steering cost and speed limit from sigma relative to the checkpoint's in-distribution quantile."""

    def __init__(
        self,
        weight: float = 0.3,
        level: float = 0.95,
        cap: float = 10.0,
        speed_limit: bool = True,
        v_max: float = 2.0,
        v_min: float = 1.0,
        high_ratio: float = 8.0,
        steps: int = 3,
        fallback_sigma: float = 0.1,
    ) -> None:
        """`weight` >= 0 of the steering cost; `speed_limit` turns the sigma speed limit on; `level` in (0, 1)."""
        for key, value in (("weight", weight), ("cap", cap)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"planner.caution.{key} must be >= 0, got {value!r}")
        if not 0.0 < level < 1.0:
            raise ValueError(f"planner.caution.level must be in (0, 1), got {level!r}")
        if not 0.0 < v_min <= v_max:
            raise ValueError(f"planner.caution needs 0 < v_min <= v_max, got {v_min!r}, {v_max!r}")
        if not high_ratio > 1.0:
            raise ValueError(f"planner.caution.high_ratio must be > 1, got {high_ratio!r}")
        if not (isinstance(steps, int) and steps >= 1):
            raise ValueError(f"planner.caution.steps must be an integer >= 1, got {steps!r}")
        if not fallback_sigma > 0:
            raise ValueError(f"planner.caution.fallback_sigma must be > 0, got {fallback_sigma!r}")
        self.weight, self.level, self.cap, self.limit_speed = (
            float(weight),
            float(level),
            float(cap),
            bool(speed_limit),
        )
        self.v_max, self.v_min, self.high_ratio, self.steps = (
            float(v_max),
            float(v_min),
            float(high_ratio),
            steps,
        )
        self.fallback_sigma = float(fallback_sigma)
        self.sigma_ref: np.ndarray | None = None
        self.calibrated = False

    @property
    def active(self) -> bool:
        """Whether the uncertainty changes anything (False: `hybrid_no_uncertainty`)."""
        return self.weight > 0 or self.limit_speed

    def bind(self, quantiles: dict | None, terms: tuple[str, ...], horizon: int) -> None:
        """Take sigma_ref per step from the checkpoint's quantiles of the summed `terms`, or fall back."""
        key = "+".join(terms)
        if quantiles and key in quantiles and self.level in [float(v) for v in quantiles["levels"]]:
            column = [float(v) for v in quantiles["levels"]].index(self.level)
            ref = np.asarray(quantiles[key], dtype=np.float64)[:, column]
            if ref.shape == (horizon,) and np.all(np.isfinite(ref)) and np.all(ref > 0):
                self.sigma_ref, self.calibrated = ref, True
                return
        if self.active:
            log.warning(
                "the checkpoint holds no in-distribution quantile %s of %s: the uncertainty rule uses %g nats",
                self.level,
                key,
                self.fallback_sigma,
            )
        self.sigma_ref, self.calibrated = np.full(horizon, self.fallback_sigma), False

    def ratio(self, sigma: np.ndarray) -> np.ndarray:
        """sigma (..., H) over the in-distribution reference of each step."""
        return sigma / self.sigma_ref

    def steering_cost(self, sigma: np.ndarray) -> np.ndarray:
        """(P,) cost of candidates' uncertainty (P, H); zeros when the weight is 0."""
        if self.weight == 0:
            return np.zeros(len(sigma))
        return self.weight * np.minimum(self.ratio(sigma), self.cap).sum(-1)

    def speed_limit(self, sigma: np.ndarray) -> float:
        """Speed limit (m/s) for the chosen plan's sigma (H,); inf when off or within the reference."""
        if not self.limit_speed:
            return math.inf
        worst = float(np.max(self.ratio(sigma)[: self.steps]))
        if worst <= 1.0:
            return math.inf
        fraction = min(1.0, math.log(worst) / math.log(self.high_ratio))
        return self.v_max - fraction * (self.v_max - self.v_min)
