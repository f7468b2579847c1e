"""The throttle NMPC on a fitted speed surrogate, solved by casadi: ipopt or sqpmethod (qrqp).

One query at the constant `throttle_levels`, a per-step surrogate log sigma_t(V), logit risk_t(V)
fitted to the speeds they imply (planner.control.speed_surrogate), and the NLP on that surrogate,
built once. The start is the best, by the surrogate, of the warm start and the constant levels
(planner/control/nmpc.py's module doc: the objective, and why the start matters).
`IpoptNMPC` and `SqpNMPC` differ in the casadi plugin and its options only.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi
import numpy as np

from config_settings import settings_of
from planner.control.dynamics import VehicleParams, casadi_step
from planner.control.nmpc import (
    NMPCResult,
    ThrottleNMPC,
    _integer,
    _objective,
    _positive,
    _require,
    _result,
    _TimedQuery,
)
from planner.control.speed_surrogate import SpeedSurrogate, logit

# nlpsol return statuses that hold a solution; sqpmethod's second one is a vanishing QP step,
# which for its convexified QP means a KKT point (typically a start already at throttle bounds)
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Search_Direction_Becomes_Too_Small")


class _SurrogateNLP:
    """The throttle NLP on the fitted surrogates, built once, by multiple shooting in the speed.

    Only V enters J, and V's equation involves neither X, Y nor psi, so the shooting state is the
    speed alone: variables D (H) in [0, 1], V_1..V_H (bounded by the speed limit) and, with a risk
    limit, slacks s (H) >= 0; constraints V_{t+1} = step(V_t, D_t) and the risk limits.
    Parameters: x0, theta, steering and the surrogate's coefficients (log sigma over sigma_ref).
    Each step couples only neighbours, so the Hessian is banded and cheap at any horizon.
    """

    def __init__(
        self,
        constants: VehicleParams,
        horizon: int,
        dt: float,
        beta_sigma: float,
        beta_v: float,
        v_max: float,
        risk_weight: float,
        risk_limit: float | None,
        constraint_penalty: float,
        plugin: str,
        options: dict,
        saturating: bool,
    ) -> None:
        """Build the casadi rollout of the planned speeds and the NLP solver."""
        h = horizon
        step = casadi_step(dt, constants)
        x0, theta = casadi.SX.sym("x0", 5), casadi.SX.sym("theta", 6)
        steer, duty, speed = casadi.SX.sym("steer", h), casadi.SX.sym("D", h), casadi.SX.sym("V", h)

        def speed_step(v: casadi.SX, t: int) -> casadi.SX:
            """V after planned step t from V = v (X, Y, psi do not enter V's equation: zeros)."""
            return step(casadi.vertcat(0.0, 0.0, 0.0, v, x0[4]), casadi.vertcat(steer[t], duty[t]), theta)[3]

        speeds = [x0[3]]
        for t in range(h):
            speeds.append(speed_step(speeds[-1], t))
        self.speeds = casadi.Function("planned_speeds", [x0, theta, steer, duty], [casadi.vertcat(*speeds)])
        previous = casadi.vertcat(x0[3], speed[:-1])
        dynamics = [speed[t] - speed_step(previous[t], t) for t in range(h)]
        u = speed / v_max
        log_sigma = casadi.SX.sym("log_sigma", h, 3)
        z = _quadratic(log_sigma, u)  # log(sigma / sigma_ref)
        confidence = 1.0 / (1.0 + casadi.exp(2.0 * z)) if saturating else casadi.exp(-2.0 * z)
        uncertainty = beta_sigma * casadi.sum1(confidence) / h
        risk_logit = casadi.SX.sym("risk_logit", h, 3)
        expected_cost = risk_weight * casadi.sum1(1.0 / (1.0 + casadi.exp(-_quadratic(risk_logit, u)))) / h
        objective = -(uncertainty + beta_v * casadi.sum1(u * u) / h) + expected_cost
        variables, constraints = [duty, speed], dynamics
        params = [x0, theta, steer, casadi.vec(log_sigma), casadi.vec(risk_logit)]
        if risk_limit is not None:
            slack = casadi.SX.sym("s", h)
            variables.append(slack)
            constraints.append(_quadratic(risk_logit, u) - slack)
            objective += constraint_penalty * casadi.sum1(slack) / h
        nlp = {
            "x": casadi.vertcat(*variables),
            "p": casadi.vertcat(*params),
            "f": objective,
            "g": casadi.vertcat(*constraints),
        }
        self.solver = casadi.nlpsol("throttle_nmpc", plugin, nlp, options)
        self.horizon, self.risk_limit = horizon, risk_limit

    def solve(
        self,
        guess: np.ndarray,
        guess_speed: np.ndarray,
        x0: np.ndarray,
        theta: np.ndarray,
        steering: np.ndarray,
        surrogate: SpeedSurrogate,
        log_sigma_ref: float,
        speed_bound: np.ndarray,
        slack_guess: np.ndarray,
    ) -> tuple[np.ndarray | None, int]:
        """(throttle (H,) or None when the solver did not succeed, iterations) from D, V_1..V_H guesses."""
        h = self.horizon
        log_sigma = surrogate.log_sigma - np.array([log_sigma_ref, 0.0, 0.0])
        params = [x0, theta, steering, log_sigma.ravel(order="F"), surrogate.risk_logit.ravel(order="F")]
        start = [guess, np.minimum(guess_speed, speed_bound)]
        lbx, ubx = [np.zeros(h), np.full(h, -np.inf)], [np.ones(h), speed_bound]
        lbg, ubg = [np.zeros(h)], [np.zeros(h)]
        if self.risk_limit is not None:
            start.append(slack_guess)
            lbx.append(np.zeros(h))
            ubx.append(np.full(h, np.inf))
            lbg.append(np.full(h, -np.inf))
            ubg.append(np.full(h, float(logit(np.array(self.risk_limit)))))
        try:
            solution = self.solver(
                x0=np.concatenate(start),
                p=np.concatenate(params),
                lbx=np.concatenate(lbx),
                ubx=np.concatenate(ubx),
                lbg=np.concatenate(lbg),
                ubg=np.concatenate(ubg),
            )
        except RuntimeError:
            return None, 0
        stats = self.solver.stats()
        throttle = np.asarray(solution["x"], dtype=np.float64).ravel()[:h]
        iterations = int(stats.get("iter_count", 0))
        if stats.get("return_status") not in SUCCESS or not np.all(np.isfinite(throttle)):
            return None, iterations
        return np.clip(throttle, 0.0, 1.0), iterations


def _quadratic(coefficients: casadi.SX, u: casadi.SX) -> casadi.SX:
    """c0 + c1 u + c2 u^2 per step for casadi coefficients (H, 3) and speeds u (H, 1)."""
    return coefficients[:, 0] + coefficients[:, 1] * u + coefficients[:, 2] * u * u


def _plain(options: Mapping) -> dict:
    """Config options as plain dicts for casadi, a nested `ipopt:` mapping as flat `ipopt.<key>` names.

    The flat names are the ones the defaults use; casadi would let them win over a nested mapping.
    """
    plain = {}
    for key, value in options.items():
        if key == "ipopt" and isinstance(value, Mapping):
            plain.update({f"ipopt.{name}": item for name, item in _plain(value).items()})
        else:
            plain[key] = _plain(value) if isinstance(value, Mapping) else value
    return plain


@dataclass(frozen=True)
class NLPSettings:
    """`planner.nmpc.nlp`: the casadi solve. A solve that does not converge within `max_iter` gives
    solver_failed and zero throttle; `options` adds or overrides casadi nlpsol options, e.g.
    {"ipopt.hessian_approximation": "limited-memory"}."""

    max_iter: int = 100
    tol: float = 1e-6
    options: Mapping = field(default_factory=dict)


class SurrogateNMPC(ThrottleNMPC):
    """The NLP on the fitted surrogate, by the casadi nlpsol plugin a subclass names."""

    plugin: str  # the casadi nlpsol plugin

    def __init__(
        self,
        constants: VehicleParams,
        horizon: int,
        ridge: float = 1e-3,
        nlp: NLPSettings | Mapping | None = None,
        **objective: Any,
    ) -> None:
        """Check the configuration (ValueError naming the key) and build the NLP.

        `ridge` regularises the surrogate fits, `nlp` (`NLPSettings`) the casadi solve;
        `objective` is `ThrottleNMPC`'s keywords.
        """
        super().__init__(constants, horizon, **objective)
        nlp = settings_of(NLPSettings, nlp, "nmpc nlp")
        for key, value in (("nlp.tol", nlp.tol), ("ridge", ridge)):
            _positive(key, value)
        _require(_integer(nlp.max_iter, 0), "nlp.max_iter", f"must be an integer >= 0, got {nlp.max_iter!r}")
        self.ridge = float(ridge)
        self._nlp = _SurrogateNLP(
            constants,
            horizon,
            self.dt,
            self.beta_sigma,
            self.beta_v,
            self.v_max,
            self.risk_weight,
            self.risk_limit,
            self.constraint_penalty,
            self.plugin,
            {**self.options(int(nlp.max_iter), float(nlp.tol)), **_plain(nlp.options or {})},
            self.sigma_ref is not None,
        )
        self._candidate_speeds = self._nlp.speeds.map(len(self.levels) + 2)
        self.reset()

    @abstractmethod
    def options(self, max_iter: int, tol: float) -> dict:
        """The plugin's quiet nlpsol options with these limits."""

    def _plan(
        self,
        x0: np.ndarray,
        theta: np.ndarray,
        steering: np.ndarray,
        timed: _TimedQuery,
        guess: np.ndarray | None,
        v_limit: float,
    ) -> NMPCResult:
        """Query the levels, fit the surrogate, solve the NLP from the best candidate start."""
        h = self.horizon
        levels = np.repeat(self.levels[:, None], h, axis=1)
        # one rollout call for zero throttle (the safe plan, the speed limit), the levels and the guess
        rows = np.vstack([np.zeros(h), levels, np.zeros(h) if guess is None else guess])
        speeds = np.asarray(self._candidate_speeds(x0, theta, steering, rows.T), dtype=np.float64).T
        zero_speed = speeds[0]
        speed_bound = np.maximum(v_limit, zero_speed[1:] + 1e-6)
        answers = timed(levels)
        if answers is None:
            return self._failed(zero_speed, 0)
        sigma, risk = answers
        surrogate = SpeedSurrogate.fit(speeds[1 : len(levels) + 1, 1:], sigma, risk, self.v_max, self.ridge)
        sigma_ref = self._sigma_ref(sigma)
        end = len(rows) - (guess is None)
        rows, speeds = rows[1:end], speeds[1:end]
        terms = self._terms(
            speeds[:, 1:],
            surrogate.sigma(speeds[:, 1:]),
            surrogate.logit_risk(speeds[:, 1:]),
            sigma_ref,
            speed_bound,
        )
        best = int(np.argmax(_objective(terms)))
        slack_guess = self._excess_risk(surrogate.logit_risk(speeds[best, 1:]))
        throttle, iterations = self._nlp.solve(
            rows[best],
            speeds[best, 1:],
            x0,
            theta,
            steering,
            surrogate,
            math.log(sigma_ref),
            speed_bound,
            slack_guess,
        )
        if throttle is None:
            return self._failed(zero_speed, iterations)
        speed = np.asarray(self._nlp.speeds(x0, theta, steering, throttle), dtype=np.float64).ravel()
        plan_sigma, plan_logit = surrogate.sigma(speed[1:]), surrogate.logit_risk(speed[1:])
        terms = self._terms(speed[None, 1:], plan_sigma[None], plan_logit[None], sigma_ref, speed_bound)
        return _result(throttle, speed, plan_sigma, surrogate.risk(speed[1:]), terms, iterations)


class IpoptNMPC(SurrogateNMPC):
    """The surrogate NLP by ipopt (`planner/nmpc=ipopt`, the default)."""

    plugin = "ipopt"

    def options(self, max_iter: int, tol: float) -> dict:
        """Quiet ipopt with a small starting barrier (mu_init 1e-2).

        The start is already a good plan, often on the throttle bounds, and the default 0.1
        pushes it into the interior first.
        """
        return {
            "print_time": False,
            "error_on_fail": False,
            "calc_lam_p": False,
            "show_eval_warnings": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter,
            "ipopt.tol": tol,
            "ipopt.mu_init": 1e-2,
        }


class SqpNMPC(SurrogateNMPC):
    """The surrogate NLP by casadi's sqpmethod with qrqp (`planner/nmpc=sqpmethod`): about 2x faster
    than ipopt, rarely stops at a worse local optimum."""

    plugin = "sqpmethod"

    def options(self, max_iter: int, tol: float) -> dict:
        """Quiet sqpmethod: qrqp on the Hessian with its negative eigenvalues clipped (J is not concave)."""
        return {
            "print_time": False,
            "error_on_fail": False,
            "calc_lam_p": False,
            "show_eval_warnings": False,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "max_iter": max_iter,
            "tol_pr": tol,
            "tol_du": tol,
            "convexify_strategy": "eigen-clip",
            "qpsol": "qrqp",
            "qpsol_options": {
                "print_iter": False,
                "print_header": False,
                "print_info": False,
                "error_on_fail": False,
            },
        }
