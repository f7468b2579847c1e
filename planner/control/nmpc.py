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

Solvers (`solver`):
- "ipopt" / "sqpmethod" (casadi, built once): one query at the constant `throttle_levels`, a
  per-step surrogate log sigma_t(V), logit risk_t(V) fitted to the speeds they imply
  (planner.control.speed_surrogate), and the NLP on that surrogate. The start is the best, by
  the surrogate, of the warm start (default: the previous solution shifted by one step) and the
  constant levels: J is not concave (V^2 is convex, and so is 1/sigma^2 for a sigma growing
  exponentially with speed), its maxima often sit on the throttle bounds, and a local solver
  needs a start in the right basin.
- "cmaes": CMA-ES (ask/tell) on the exact answers of `query`, one call per generation after the
  one at the levels (which sets sigma_ref and the start); the speed limit is then a penalty too.
"""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import casadi
import cma
import numpy as np

from planner.control.dynamics import VehicleParams, casadi_step, rollout
from planner.control.speed_surrogate import SpeedSurrogate, logit

SOLVERS = ("ipopt", "sqpmethod", "cmaes")
# nlpsol return statuses that hold a solution; sqpmethod's second one is a vanishing QP step,
# which for its convexified QP means a KKT point (typically a start already at throttle bounds)
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Search_Direction_Becomes_Too_Small")
Query = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass
class NMPCResult:
    """One solve: the plan, what it expects, the objective's terms and how the solve went.

    speed holds V_0..V_H; sigma and risk are the surrogate's (ipopt, sqpmethod) or the
    ensemble's (cmaes) values at the plan, NaN when the solve failed. objective =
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
        max_iter: int,
        tol: float,
        solver_options: Mapping,
        saturating: bool,
    ) -> None:
        """Build the casadi rollout of the planned speeds and the NLP solver."""
        h = horizon
        step = casadi_step(dt, constants)
        x0, theta = casadi.SX.sym("x0", 5), casadi.SX.sym("theta", 6)
        steer, duty, speed = casadi.SX.sym("steer", h), casadi.SX.sym("D", h), casadi.SX.sym("V", h)

        def speed_step(v, t):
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
        options = {**_solver_options(plugin, max_iter, tol), **_plain(solver_options)}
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


def _quadratic(coefficients, u):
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


def _solver_options(plugin: str, max_iter: int, tol: float) -> dict:
    """Quiet options for ipopt or sqpmethod.

    ipopt starts with a small barrier (mu_init 1e-2): the start is already a good plan, often on
    the throttle bounds, and the default 0.1 pushes it into the interior first. sqpmethod uses
    qrqp on the Hessian with its negative eigenvalues clipped (J is not concave).
    """
    if plugin == "ipopt":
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


class ThrottleNMPC:
    """The throttle sequence along a fixed steering plan that maximises J (module docstring)."""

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
        solver: str = "ipopt",
        risk_limit: float | None = None,
        constraint_penalty: float = 1000.0,
        ridge: float = 1e-3,
        max_iter: int = 100,
        tol: float = 1e-6,
        population: int = 24,
        generations: int = 10,
        cma_sigma0: float = 0.1,
        seed: int = 0,
        solver_options: Mapping | None = None,
        sigma_ref: float | None = None,
    ) -> None:
        """Check the configuration (ValueError naming the key) and, for ipopt/sqpmethod, build the NLP.

        `constraint_penalty` weighs the mean slack of the risk limit (logit units) and, for
        cmaes, the mean excess over the speed limit (in v_max). `ridge` regularises the
        surrogate fits, `max_iter` and `tol` the NLP solver (`solver_options` adds or overrides
        casadi nlpsol options, e.g. {"ipopt.hessian_approximation": "limited-memory"});
        `population`, `generations`, `cma_sigma0` (initial step size in throttle units) and `seed`
        drive CMA-ES. `sigma_ref` (nats) picks the saturating uncertainty term of the module doc;
        None keeps the per-tick reference. `risk_weight` weighs the mean predicted risk along the plan
        against the speed term (0: the paper's objective).
        """
        levels = tuple(float(level) for level in throttle_levels)
        _require(_integer(horizon, 1), "horizon", f"must be an integer >= 1, got {horizon!r}")
        for key, value in (
            ("dt", dt),
            ("v_max", v_max),
            ("tol", tol),
            ("ridge", ridge),
            ("constraint_penalty", constraint_penalty),
            ("cma_sigma0", cma_sigma0),
        ):
            _require(math.isfinite(value) and value > 0, key, f"must be a positive number, got {value!r}")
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
        _require(solver in SOLVERS, "solver", f"must be one of {list(SOLVERS)}, got {solver!r}")
        _require(
            risk_limit is None or 0.0 < risk_limit < 1.0,
            "risk_limit",
            f"must be null or in (0, 1), got {risk_limit!r}",
        )
        _require(_integer(max_iter, 0), "max_iter", f"must be an integer >= 0, got {max_iter!r}")
        _require(_integer(population, 4), "population", f"must be an integer >= 4, got {population!r}")
        _require(_integer(generations, 1), "generations", f"must be an integer >= 1, got {generations!r}")
        self.constants, self.horizon, self.dt = constants, horizon, float(dt)
        self.beta_sigma, self.beta_v, self.v_max = float(beta_sigma), float(beta_v), float(v_max)
        self.risk_weight = float(risk_weight)
        self.levels = np.array(levels)
        self.solver, self.risk_limit = solver, risk_limit
        self.sigma_ref = None if sigma_ref is None else float(sigma_ref)
        self.constraint_penalty, self.ridge = float(constraint_penalty), float(ridge)
        self.population, self.generations, self.cma_sigma0 = (
            int(population),
            int(generations),
            float(cma_sigma0),
        )
        self.seed = seed
        self._nlp = (
            None
            if solver == "cmaes"
            else _SurrogateNLP(
                constants,
                horizon,
                self.dt,
                self.beta_sigma,
                self.beta_v,
                self.v_max,
                self.risk_weight,
                risk_limit,
                self.constraint_penalty,
                solver,
                int(max_iter),
                float(tol),
                solver_options or {},
                sigma_ref is not None,
            )
        )
        self._candidate_speeds = None if self._nlp is None else self._nlp.speeds.map(len(levels) + 2)
        self.reset()

    def reset(self) -> None:
        """Forget the previous solution (the default warm start) and reseed CMA-ES."""
        self._previous: np.ndarray | None = None
        self.rng = np.random.default_rng(self.seed)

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
        if self._nlp is None:
            result = self._solve_cmaes(x0, theta, steering, timed, guess, v_limit)
        else:
            result = self._solve_nlp(x0, theta, steering, timed, guess, v_limit)
        self._previous = result.throttle if result.status == "ok" else None
        result.solve_time_s = time.perf_counter() - start - timed.seconds
        result.queried = timed.count
        return result

    def _solve_nlp(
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

    def _solve_cmaes(
        self,
        x0: np.ndarray,
        theta: np.ndarray,
        steering: np.ndarray,
        timed: _TimedQuery,
        guess: np.ndarray | None,
        v_limit: float,
    ) -> NMPCResult:
        """CMA-ES over throttle sequences, scored on the exact answers of `query`."""
        h = self.horizon
        candidates = np.repeat(self.levels[:, None], h, axis=1)
        if guess is not None:
            candidates = np.vstack([candidates, guess])
        zero_speed = self._rollout(x0, theta, steering, np.zeros((1, h)))[0]
        speed_bound = np.maximum(v_limit, zero_speed[1:] + 1e-6)
        answers = timed(candidates)
        if answers is None:
            return self._failed(zero_speed, 0)
        sigma_ref = self._sigma_ref(answers[0])
        best, strategy = None, None
        for generation in range(self.generations + 1):
            if generation > 0:
                solutions = strategy.ask()  # inside [0, 1]: cma's bound transform
                candidates = np.array(solutions)
                answers = timed(candidates)
                if answers is None:
                    return self._failed(zero_speed, generation)
            sigma, risk = answers
            speeds = self._rollout(x0, theta, steering, candidates)
            terms = self._terms(speeds[:, 1:], sigma, logit(risk), sigma_ref, speed_bound)
            scores = _objective(terms)
            i = int(np.argmax(scores))
            if best is None or scores[i] > best[0]:
                best = (
                    scores[i],
                    candidates[i],
                    speeds[i],
                    sigma[i],
                    risk[i],
                    tuple(term[i] for term in terms),
                )
            if generation == 0:
                strategy = cma.CMAEvolutionStrategy(
                    candidates[i],
                    self.cma_sigma0,
                    {
                        "popsize": self.population,
                        "bounds": [0.0, 1.0],
                        "verbose": -9,
                        "seed": np.nan,
                        "randn": lambda *shape: self.rng.standard_normal(shape),
                    },
                )
            else:
                strategy.tell(solutions, list(-scores))
        _, throttle, speed, plan_sigma, plan_risk, best_terms = best
        return _result(throttle, speed, plan_sigma, plan_risk, best_terms, self.generations)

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


def _integer(value, least: int) -> bool:
    """Whether a config value is an integer (not a bool) of at least `least`."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool) and value >= least


def _finite(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """A float64 copy of a solve input, refused when misshapen or not finite."""
    array = np.array(value, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array}")
    return array
