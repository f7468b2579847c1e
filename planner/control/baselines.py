"""The simple boxes that turn the hybrid planner into its baselines (BADGR: fixed throttle, no MHE).

`FixedThrottle` answers the NMPC's `solve` with one constant throttle; `MeasuredState` answers
the estimator's `update` with the measurement itself and the prior parameters. Swapping them in
by config (planner/nmpc=fixed, planner/estimator=measured) changes one box and nothing else.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from planner.control.dynamics import VehicleParams, rollout
from planner.control.estimation import Estimate, Measurement, StateEstimator
from planner.control.throttle import NMPCResult, ThrottlePlanner


class FixedThrottle(ThrottlePlanner):
    """The same throttle at every step, as BADGR drives; `solve` reports its speeds, sigma and risk."""

    def __init__(
        self, constants: VehicleParams, horizon: int, dt: float = 0.2, throttle: float = 0.5, seed: int = 0
    ) -> None:
        """`seed` is accepted for the planner's uniform wiring; nothing here is random."""
        if not 0.0 <= float(throttle) <= 1.0:
            raise ValueError(f"throttle must be in [0, 1], got {throttle}")
        self.constants, self.horizon, self.dt, self.throttle = (
            constants,
            int(horizon),
            float(dt),
            float(throttle),
        )

    def reset(self) -> None:
        """Nothing to forget."""

    def solve(
        self,
        x0: np.ndarray,
        theta: np.ndarray,
        steering: np.ndarray,
        query: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
        warm_start: np.ndarray | None = None,
        speed_limit: float = math.inf,
    ) -> NMPCResult:
        """The constant plan, with the ensemble's sigma and risk along it (one query of one sequence);
        a fixed throttle knows no speed limit."""
        start = time.perf_counter()
        throttle = np.full(self.horizon, self.throttle)
        controls = np.stack([np.asarray(steering, dtype=float), throttle], axis=-1)
        speed = rollout(
            np.asarray(x0, dtype=float), controls, np.asarray(theta, dtype=float), self.dt, self.constants
        )[:, 3]
        sigma, risk = query(throttle[None])
        return NMPCResult(
            throttle,
            speed,
            sigma[0],
            risk[0],
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            "ok",
            time.perf_counter() - start,
            0,
            1,
        )


class MeasuredState(StateEstimator):
    """No estimation: the measured [x, y, yaw, speed, pitch] is the state, the prior parameters stay."""

    def __init__(self, params: VehicleParams, dt: float = 0.2) -> None:
        """`dt` is accepted for the planner's uniform wiring."""
        self.theta = params.vector()

    def reset(self) -> None:
        """Nothing to forget."""

    def update(self, measurement: Measurement) -> Estimate:
        """The measurement as the estimate."""
        return Estimate(measurement.t, measurement.vector(), self.theta.copy(), "measured", 0.0, 0)
