"""Throttle NMPC: along the chosen steering, the throttle plan that trades speed against uncertainty.

Over D_0..D_{H-1} in [0, 1], subject to the vehicle model (RK4 at the planned step dt) and the
speed limit V_t <= v_max, it maximises

    J = beta_sigma * mean_t (sigma_ref / sigma_t)^2 + beta_v * mean_t (V_t / v_max)^2
        - risk_weight * mean_t risk_t(V_t) - penalty,

the paper's sum_t beta_sigma / sigma_t^2 + beta_V V_t^2 rescaled, less the expected cost of what
the ensemble predicts along the plan at the speed it chooses (risk_t(V_t): the probability of
meeting an obstacle at step t, the steering's collision cost per step). sigma_t is the ensemble's
epistemic uncertainty at model step t (t = 1..H) and V_t the planned speed at the end of planned
step t, the speed that answer was asked at. Scaling: sigma_ref is the smallest sigma among the
sequences queried this tick, so the uncertainty term is about 1 at the least uncertain queried
speed and falls toward 0 as sigma grows, and V / v_max puts the speed term in [0, 1]. Both terms
live in [0, 1] whatever the units of sigma, so beta_sigma and beta_v weigh comparable numbers;
one scale per tick (not per step) keeps the paper's relative weighting of the steps, and the
mean over steps keeps J and the penalty weight independent of the horizon. beta_sigma = 0 leaves
the speed term alone: the plan drives as fast as the limit and the motor allow.

With a fixed `sigma_ref` (nats) the uncertainty term saturates instead:
beta_sigma * mean_t sigma_ref^2 / (sigma_ref^2 + sigma_t^2). Above sigma_ref it is the paper's
beta_sigma sigma_ref^2 / sigma_t^2; well below it (the ensemble agrees) it is flat at beta_sigma,
so small differences in a low uncertainty no longer outweigh the speed. The per-tick reference
makes any rise of sigma with speed count, however small sigma is; near zero throttle the model's
uncertainty is lowest (a standing car looks safe), so with the paper's beta_sigma = 10 that
reference keeps the car standing.

The speed limit is max(min(v_max, the tick's `speed_limit`), speed at zero throttle) per step, so
a car already above it is asked to slow as fast as it can, never for the impossible; the planner
lowers the tick's limit where the ensemble is unsure or a person was seen. The optional chance constraint
`risk_limit` caps the predicted per-step obstacle/collision probability: logit risk_t(V_t) <=
logit(risk_limit) + s_t with slack s_t >= 0 costing `constraint_penalty` x mean_t s_t, so the
problem stays feasible and, where even a standstill is too risky, the plan takes the least risky
speed it can reach.

Solvers, one class each (`_target_` in conf/planner/nmpc/), all subclasses of `ThrottleNMPC`:
- `IpoptNMPC` / `SqpNMPC` (planner/control/nmpc_surrogate.py; casadi ipopt or sqpmethod with
  qrqp, built once): one query at the constant `throttle_levels`, a per-step surrogate
  log sigma_t(V), logit risk_t(V) fitted to the speeds they imply
  (planner.control.speed_surrogate), and the NLP on that surrogate. The start is the best, by
  the surrogate, of the warm start (default: the previous solution shifted by one step) and the
  constant levels: J is not concave (V^2 is convex, and so is 1/sigma^2 for a sigma growing
  exponentially with speed), its maxima often sit on the throttle bounds, and a local solver
  needs a start in the right basin.
- `CMAESNMPC` (planner/control/nmpc_cmaes.py): CMA-ES (ask/tell) on the exact answers of
  `query`, one call per generation after the one at the levels (which sets sigma_ref and the
  start); the speed limit is then a penalty too.
"""

from __future__ import annotations

import math
import numbers
import time
from abc import abstractmethod

import numpy as np
from numpy.typing import ArrayLike

from planner.control.dynamics import VehicleParams, rollout
from planner.control.speed_surrogate import logit
from planner.control.throttle import NMPCResult, Query, ThrottlePlanner

__all__ = ["NMPCResult", "Query", "ThrottleNMPC"]


class _TimedQuery:
    """The caller's ensemble query, checked and timed: None for answers no plan can use."""

    def __init__(self, query: Query) -> None:
        """Wrap `query`; counts the sequences asked and the seconds spent inside it."""
        self.query = query
        self.seconds, self.count = 0.0, 0

    def __call__(self, throttles: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(sigma, risk) each (P, H) for throttles (P, H); None if not finite, sigma <= 0 or risk off [0, 1]."""
        start = time.perf_counter()
        sigma, risk = self.query(throttles)
        self.seconds += time.perf_counter() - start
        self.count += len(throttles)
        sigma, risk = np.asarray(sigma, dtype=np.float64), np.asarray(risk, dtype=np.float64)
        if sigma.shape != throttles.shape or risk.shape != throttles.shape:
            raise ValueError(
                f"query must return sigma and risk of shape {throttles.shape}, "
                f"got {sigma.shape} and {risk.shape}"
            )
        usable = (
            np.all(np.isfinite(sigma))
            and np.all(np.isfinite(risk))
            and np.all(sigma > 0)
            and np.all((risk >= 0) & (risk <= 1))
        )
        return (sigma, risk) if usable else None


class ThrottleNMPC(ThrottlePlanner):
    """The throttle sequence along a fixed steering plan that maximises J (module docstring).

    The objective, the speed limit, the risk limit and the starts are shared here; a subclass
    is one solver: it checks its own settings and implements `_plan`.
    """

    def __init__(
        self,
        constants: VehicleParams,
        horizon: int,
        dt: float = 0.2,
        beta_sigma: float = 10.0,
        beta_v: float = 1.0,
        v_max: float = 3.0,
        risk_weight: float = 0.0,
        throttle_levels: tuple[float, ...] | list[float] = (0.0, 0.25, 0.5, 0.75, 1.0),
        risk_limit: float | None = None,
        constraint_penalty: float = 1000.0,
        seed: int = 0,
        sigma_ref: float | None = None,
    ) -> None:
        """Check the objective's configuration (ValueError naming the key).

        `constraint_penalty` weighs the mean slack of the risk limit (logit units) and, for
        CMA-ES, the mean excess over the speed limit (in v_max). `sigma_ref` (nats) picks the
        saturating uncertainty term of the module doc; None keeps the per-tick reference.
        `risk_weight` weighs the mean predicted risk along the plan against the speed term (0:
        the paper's objective). `seed` seeds a solver that samples.
        """
        levels = tuple(float(level) for level in throttle_levels)
        _require(_integer(horizon, 1), "horizon", f"must be an integer >= 1, got {horizon!r}")
        for key, value in (("dt", dt), ("v_max", v_max), ("constraint_penalty", constraint_penalty)):
            _positive(key, value)
        for key, value in (("beta_sigma", beta_sigma), ("beta_v", beta_v), ("risk_weight", risk_weight)):
            _require(math.isfinite(value) and value >= 0, key, f"must be >= 0, got {value!r}")
        _require(beta_sigma + beta_v > 0, "beta_sigma", "and beta_v are both 0: nothing to optimise")
        _require(
            sigma_ref is None or (math.isfinite(sigma_ref) and sigma_ref > 0),
            "sigma_ref",
            f"must be null or a positive number of nats, got {sigma_ref!r}",
        )
        _require(
            len(set(levels)) == len(levels) >= 3 and all(0.0 <= level <= 1.0 for level in levels),
            "throttle_levels",
            f"must be at least 3 distinct values in [0, 1], got {list(levels)}",
        )
        _require(
            risk_limit is None or 0.0 < risk_limit < 1.0,
            "risk_limit",
            f"must be null or in (0, 1), got {risk_limit!r}",
        )
        self.constants, self.horizon, self.dt = constants, horizon, float(dt)
        self.beta_sigma, self.beta_v, self.v_max = float(beta_sigma), float(beta_v), float(v_max)
        self.risk_weight = float(risk_weight)
        self.levels = np.array(levels)
        self.risk_limit = risk_limit
        self.sigma_ref = None if sigma_ref is None else float(sigma_ref)
        self.constraint_penalty = float(constraint_penalty)
        self.seed = seed

    def reset(self) -> None:
        """Forget the previous solution (the default warm start)."""
        self._previous: np.ndarray | None = None

    def solve(
        self,
        x0: np.ndarray,
        theta: np.ndarray,
        steering: np.ndarray,
        query: Query,
        warm_start: np.ndarray | None = None,
        speed_limit: float = math.inf,
    ) -> NMPCResult:
        """Plan the throttle along `steering` (H,) from state x0 (5,) with parameters theta (6,).

        `speed_limit` (m/s) lowers v_max for this tick.

        `query(throttles (P, H)) -> (sigma (P, H), risk (P, H))` is one batched ensemble call
        along this steering. A solver failure or unusable answers give status "solver_failed"
        and the zero-throttle plan; non-finite or misshapen inputs raise ValueError.
        """
        start = time.perf_counter()
        x0, theta, steering = (
            _finite(name, value, shape)
            for name, value, shape in (
                ("x0", x0, (5,)),
                ("theta", theta, (6,)),
                ("steering", steering, (self.horizon,)),
            )
        )
        if warm_start is not None:
            guess = np.clip(_finite("warm_start", warm_start, (self.horizon,)), 0.0, 1.0)
        elif self._previous is not None:
            guess = np.append(self._previous[1:], self._previous[-1])
        else:
            guess = None
        timed = _TimedQuery(query)
        if not speed_limit > 0:
            raise ValueError(f"speed_limit must be positive, got {speed_limit}")
        v_limit = min(self.v_max, float(speed_limit))
        result = self._plan(x0, theta, steering, timed, guess, v_limit)
        self._previous = result.throttle if result.status == "ok" else None
        result.solve_time_s = time.perf_counter() - start - timed.seconds
        result.queried = timed.count
        return result

    @abstractmethod
    def _plan(
        self,
        x0: np.ndarray,
        theta: np.ndarray,
        steering: np.ndarray,
        timed: _TimedQuery,
        guess: np.ndarray | None,
        v_limit: float,
    ) -> NMPCResult:
        """The solver's plan from checked inputs, the warm start (None: none) and this tick's v_max."""

    def _terms(
        self,
        speed: np.ndarray,
        sigma: np.ndarray,
        logit_risk: np.ndarray,
        sigma_ref: float,
        speed_bound: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(uncertainty, speed, risk, penalty) terms (P,) of J for speeds V_1..V_H, sigma and logit risk (P, H)."""
        ratio = (sigma / sigma_ref) ** 2
        confidence = 1.0 / (1.0 + ratio) if self.sigma_ref is not None else 1.0 / ratio
        uncertainty = self.beta_sigma * np.mean(confidence, axis=-1)
        speed_term = self.beta_v * np.mean((speed / self.v_max) ** 2, axis=-1)
        risk_term = self.risk_weight * np.mean(1.0 / (1.0 + np.exp(-logit_risk)), axis=-1)
        excess = np.maximum(speed - speed_bound, 0.0) / self.v_max + self._excess_risk(logit_risk)
        return uncertainty, speed_term, risk_term, self.constraint_penalty * np.mean(excess, axis=-1)

    def _sigma_ref(self, sigma: np.ndarray) -> float:
        """The configured reference, or the least uncertain answer at the levels of this tick."""
        return float(sigma.min()) if self.sigma_ref is None else self.sigma_ref

    def _excess_risk(self, logit_risk: np.ndarray) -> np.ndarray:
        """How far (logit units) the risk is above the limit; zero without a limit."""
        if self.risk_limit is None:
            return np.zeros_like(logit_risk)
        return np.maximum(logit_risk - float(logit(np.array(self.risk_limit))), 0.0)

    def _rollout(
        self, x0: np.ndarray, theta: np.ndarray, steering: np.ndarray, throttles: np.ndarray
    ) -> np.ndarray:
        """V_0..V_H (P, H + 1) for throttles (P, H) by the batched numpy rollout."""
        controls = np.stack([np.broadcast_to(steering, throttles.shape), throttles], axis=-1)
        return rollout(np.broadcast_to(x0, (len(throttles), 5)), controls, theta, self.dt, self.constants)[
            ..., 3
        ]

    def _failed(self, zero_speed: np.ndarray, iterations: int) -> NMPCResult:
        """The safe plan: zero throttle, the speeds it implies, nothing known of sigma or risk."""
        unknown = np.full(self.horizon, np.nan)
        return NMPCResult(
            np.zeros(self.horizon),
            zero_speed,
            unknown,
            unknown.copy(),
            math.nan,
            math.nan,
            math.nan,
            math.nan,
            math.nan,
            "solver_failed",
            0.0,
            iterations,
            0,
        )


def _objective(terms: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    """J = uncertainty term + speed term - risk term - penalty."""
    uncertainty, speed, risk, penalty = terms
    return uncertainty + speed - risk - penalty


def _result(
    throttle: np.ndarray,
    speed: np.ndarray,
    sigma: np.ndarray,
    risk: np.ndarray,
    terms: tuple,
    iterations: int,
) -> NMPCResult:
    """A successful plan; solve time and query count are filled in by `solve`."""
    uncertainty, speed_term, risk_term, penalty = (float(np.squeeze(term)) for term in terms)
    return NMPCResult(
        throttle,
        speed,
        sigma,
        risk,
        uncertainty + speed_term - risk_term - penalty,
        uncertainty,
        speed_term,
        risk_term,
        penalty,
        "ok",
        0.0,
        iterations,
        0,
    )


def _require(condition: bool, key: str, message: str) -> None:
    """ValueError naming the config key when the condition fails."""
    if not condition:
        raise ValueError(f"nmpc {key} {message}")


def _integer(value: object, least: int) -> bool:
    """Whether a config value is an integer (not a bool) of at least `least`."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool) and int(value) >= least


def _finite(name: str, value: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    """A float64 copy of a solve input, refused when misshapen or not finite."""
    array = np.array(value, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array}")
    return array


def _positive(key: str, value: float) -> None:
    """ValueError naming the key unless the value is a positive finite number."""
    _require(math.isfinite(value) and value > 0, key, f"must be a positive number, got {value!r}")
