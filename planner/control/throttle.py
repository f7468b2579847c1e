"""The hybrid planner's throttle stage: its contract and the plan it returns.

`ThrottlePlanner.solve` gets the estimated state, the parameters, the chosen steering and a
batched ensemble `query` along it, and returns an `NMPCResult`. The NMPCs (planner/control/nmpc.py
and its solvers) and the fixed throttle of the BADGR baseline (planner/control/baselines.py)
implement it; the planner builds one from `conf/planner/nmpc/` as
`factory(constants=VehicleParams, horizon=H, dt=step, seed=seed)`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Query = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # throttles (P, H) -> sigma, risk (P, H)


@dataclass
class NMPCResult:
    """One solve: the plan, what it expects, the objective's terms and how the solve went.

    speed holds V_0..V_H; sigma and risk are the surrogate's (ipopt, sqpmethod) or the
    ensemble's (cmaes, fixed) values at the plan, NaN when the solve failed. objective =
    uncertainty_term + speed_term - risk_term - penalty_term. solve_time_s excludes the time inside `query`.
    """

    throttle: np.ndarray  # (H,)
    speed: np.ndarray  # (H + 1,)
    sigma: np.ndarray  # (H,)
    risk: np.ndarray  # (H,)
    objective: float
    uncertainty_term: float
    speed_term: float
    risk_term: float
    penalty_term: float
    status: str  # "ok" | "solver_failed"
    solve_time_s: float
    iterations: int
    queried: int


class ThrottlePlanner(ABC):
    """The throttle plan along a fixed steering plan; `reset` forgets what earlier ticks left."""

    @abstractmethod
    def solve(
        self,
        x0: np.ndarray,
        theta: np.ndarray,
        steering: np.ndarray,
        query: Query,
        warm_start: np.ndarray | None = None,
        speed_limit: float = math.inf,
    ) -> NMPCResult:
        """Plan the throttle (H,) along `steering` (H,) from state x0 (5,) with parameters theta (6,).

        `query(throttles (P, H)) -> (sigma (P, H), risk (P, H))` is one batched ensemble call;
        `warm_start` a throttle plan to start from; `speed_limit` (m/s) this tick's limit. A
        failed solve is a result with status "solver_failed", not an exception.
        """

    @abstractmethod
    def reset(self) -> None:
        """Forget the previous plan (a new run)."""
