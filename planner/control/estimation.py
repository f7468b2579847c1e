"""Moving horizon estimation (casadi) of the vehicle state and drifting model parameters.

Over the last N measurements the estimator solves one nonlinear least-squares problem
(multiple shooting over `casadi_step`, process noise as the shooting defects):

    min  |x_0 - x_prior|^2_Px + |p - p_prior|^2_Pp
         + sum_k=1..N  |x_k - f(x_k-1, u_k, p)|^2_Pw + |x_k - y_k|^2_Pv

with P = diag(1 / std^2). x_k = [X, Y, psi, V, phi] is the state at measurement k, u_k its
command (applied since measurement k-1), y_k its measured [x, y, yaw, speed, pitch], p the
estimated parameters (bounded, constant over the window). The slope phi is a state with
dphi = 0 plus process noise, observed through the pitch. When the window slides, the arrival
cost is centred on the previous solution (its state at the new first time, its parameters),
so the parameters follow slow drift. The solver (Gauss-Newton SQP with qrqp, or ipopt) is
built once with every measurement and prior as an NLP parameter and warm-started from the
previous solution shifted by one step.
"""

from __future__ import annotations

import math
import numbers
import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

import casadi
import numpy as np

from offroad_types import Observation, wrap_angle
from planner.control.dynamics import PARAMETERS, STATE, VehicleParams, casadi_step

MEASUREMENT_STD = (0.3, 0.3, 0.02, 0.05, 0.03)  # x, y (GPS m), yaw (rad), speed (m/s), pitch (rad)
PROCESS_STD = (0.05, 0.05, 0.03, 0.1, 0.01)  # per step: X, Y (m), psi (rad), V (m/s), phi (rad)
STATE_PRIOR_STD = (0.1, 0.1, 0.02, 0.1, 0.02)  # arrival cost on the window's first state
PARAM_PRIOR_STD = {
    "C1": 0.05,
    "C2": 0.1,
    "Cm1": 0.5,
    "Cm2": 0.2,
    "Cr2": 0.05,
    "Cr0": 0.1,
}  # per step: drift allowed
PARAM_BOUNDS = {
    "C1": (0.0, 1.0),
    "C2": (0.5, 5.0),
    "Cm1": (1.0, 40.0),
    "Cm2": (0.0, 10.0),
    "Cr2": (0.0, 2.0),
    "Cr0": (0.0, 5.0),
}
SOLVERS = ("gauss_newton", "ipopt")
GAP_STEPS = 1.5  # a measurement later than this many steps after the previous one restarts the window


@dataclass(frozen=True)
class Measurement:
    """One sample: time t (s), GPS x, y (local ENU m), yaw (rad), wheel speed (m/s), pitch (rad).

    `steer` and `throttle` are the command applied since the previous measurement (over the
    step that ended at this one), in the Command's ranges. Non-finite or out-of-range fields
    raise ValueError naming the field.
    """

    t: float
    x: float
    y: float
    yaw: float
    speed: float
    pitch: float
    steer: float
    throttle: float

    def __post_init__(self) -> None:
        """Refuse non-finite values and commands outside [-1, 1] x [0, 1]."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, numbers.Real) or not math.isfinite(value):
                raise ValueError(f"measurement {f.name} must be a finite number, got {value!r}")
        if not -1.0 <= self.steer <= 1.0:
            raise ValueError(f"measurement steer must be in [-1, 1], got {self.steer}")
        if not -1.0 <= self.throttle <= 1.0:
            raise ValueError(
                f"measurement throttle must be in [-1, 1] (negative: brake or reverse), got {self.throttle}"
            )

    @classmethod
    def from_observation(cls, observation: Observation, steer: float, throttle: float) -> Measurement:
        """From an Observation and the command applied before it.

        The position is the GPS fix in the local frame where the vehicle gives one
        (`extras["gps_xy"]`: the sim, whose x, y are the true pose), else its x, y (a real
        vehicle's come from GPS already).
        """
        x, y = observation.extras.get("gps_xy") or (observation.x, observation.y)
        return cls(
            float(observation.timestamp),
            float(x),
            float(y),
            float(observation.yaw),
            float(observation.speed),
            float(observation.pitch),
            float(steer),
            float(throttle),
        )

    def vector(self) -> np.ndarray:
        """Measured state [x, y, yaw, speed, pitch], float64 (5,)."""
        return np.array([self.x, self.y, self.yaw, self.speed, self.pitch], dtype=np.float64)

    def command(self) -> np.ndarray:
        """Applied input [steer, throttle], float64 (2,)."""
        return np.array([self.steer, self.throttle], dtype=np.float64)


@dataclass(frozen=True)
class Estimate:
    """Estimator output at measurement time t.

    state [X, Y, psi, V, phi] (psi wrapped to [-pi, pi)); theta all PARAMETERS (estimated
    ones replaced); status "ok", "warming_up" (window not yet full: estimated on the
    measurements so far; the very first one is returned as measured), "max_iterations"
    (iterate used) or "solver_failed" (previous estimate propagated by the model).
    """

    t: float
    state: np.ndarray
    theta: np.ndarray
    status: str
    solve_time_s: float
    iterations: int


class StateEstimator(ABC):
    """The hybrid planner's estimator stage: one Estimate per Measurement; `reset` for a new run.

    The planner builds one from `conf/planner/estimator/` as `factory(params=VehicleParams, dt=step)`;
    `MovingHorizonEstimator` and the baseline's `MeasuredState` (planner/control/baselines.py) are two.
    """

    @abstractmethod
    def update(self, measurement: Measurement) -> Estimate:
        """The estimate at this measurement's time; solver trouble is a status, never an exception."""

    @abstractmethod
    def reset(self) -> None:
        """Forget every measurement and estimate (a new run)."""


def _positive_vector(values: Sequence[float], name: str) -> np.ndarray:
    """A (5,) vector of positive finite stds, or ValueError naming the key."""
    array = np.asarray(list(values), dtype=np.float64)
    if array.shape != (len(STATE),) or not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise ValueError(
            f"{name} must be {len(STATE)} positive finite numbers ({', '.join(STATE)}), got {list(values)}"
        )
    return array


class MovingHorizonEstimator(StateEstimator):
    """update(measurement) -> Estimate over a sliding window of `window` measurements; reset() forgets everything.

    Measurements are expected every `dt` seconds with increasing t (ValueError otherwise); one
    that arrives more than GAP_STEPS * dt after the previous restarts the window from itself
    (the parameter estimates are kept). The first measurement of a window is the prior of its
    first state (weighted by measurement_std); the following ones fill it, status "warming_up"
    until `window` of them are in. `process_std` and `param_prior_std` are per step.
    """

    def __init__(
        self,
        params: VehicleParams,
        window: int = 10,
        dt: float = 0.2,
        estimated: Sequence[str] = ("Cm1", "Cr0"),
        measurement_std: Sequence[float] = MEASUREMENT_STD,
        process_std: Sequence[float] = PROCESS_STD,
        state_prior_std: Sequence[float] = STATE_PRIOR_STD,
        param_prior_std: Mapping[str, float] | None = None,
        bounds: Mapping[str, Sequence[float]] | None = None,
        solver: str = "gauss_newton",
        max_iterations: int = 20,
    ) -> None:
        if not isinstance(window, int) or window < 2:
            raise ValueError(f"window must be an integer of at least 2 measurements, got {window!r}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        estimated = tuple(estimated)
        unknown = [name for name in estimated if name not in PARAMETERS]
        if unknown or len(set(estimated)) != len(estimated):
            raise ValueError(
                f"estimated must name distinct parameters of {list(PARAMETERS)}, got {list(estimated)}"
            )
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {list(SOLVERS)}, got {solver!r}")
        if not isinstance(max_iterations, int) or max_iterations < 1:
            raise ValueError(f"max_iterations must be a positive integer, got {max_iterations!r}")
        self.params, self.window, self.dt, self.estimated = params, window, float(dt), estimated
        self.measurement_std = _positive_vector(measurement_std, "measurement_std")
        self.process_std = _positive_vector(process_std, "process_std")
        self.state_prior_std = _positive_vector(state_prior_std, "state_prior_std")
        self.param_prior_std = self._per_parameter(param_prior_std, PARAM_PRIOR_STD, "param_prior_std")
        self.bounds = self._bounds(bounds)
        self.solver_name, self.max_iterations = solver, max_iterations
        self._index = [PARAMETERS.index(name) for name in estimated]
        self._step = casadi_step(self.dt, params)
        self._solver = self._build_solver()
        self.reset()

    def _per_parameter(
        self, given: Mapping[str, float] | None, default: Mapping[str, float], key: str
    ) -> np.ndarray:
        """Positive finite value per estimated parameter (given ones override the defaults)."""
        given = dict(given or {})
        extra = sorted(set(given) - set(self.estimated))
        if extra:
            raise ValueError(f"{key}: {extra} are not estimated parameters {list(self.estimated)}")
        values = np.array(
            [float(given.get(name, default[name])) for name in self.estimated], dtype=np.float64
        )
        if not np.all(np.isfinite(values)) or np.any(values <= 0):
            raise ValueError(
                f"{key} must be positive finite numbers, got {dict(zip(self.estimated, values.tolist()))}"
            )
        return values

    def _bounds(self, given: Mapping[str, Sequence[float]] | None) -> np.ndarray:
        """(n_estimated, 2) lower/upper bounds that contain the initial parameter values."""
        given = dict(given or {})
        extra = sorted(set(given) - set(self.estimated))
        if extra:
            raise ValueError(f"bounds: {extra} are not estimated parameters {list(self.estimated)}")
        rows = []
        for name in self.estimated:
            try:
                low, high = (float(v) for v in given.get(name, PARAM_BOUNDS[name]))
            except (TypeError, ValueError):
                raise ValueError(
                    f"bounds.{name} must be two numbers [low, high], got {given[name]!r}"
                ) from None
            initial = getattr(self.params, name)
            if not (math.isfinite(low) and math.isfinite(high) and low <= initial <= high and low < high):
                raise ValueError(
                    f"bounds.{name} must be finite [low, high] around its initial value {initial}, got [{low}, {high}]"
                )
            rows.append((low, high))
        return np.array(rows, dtype=np.float64).reshape(len(self.estimated), 2)

    def _build_solver(self) -> casadi.Function:
        """The window NLP with all data as parameters.

        x = [x_0..x_N, p], p = [Y, U, active, x_prior, prior_std, p_prior].
        """
        n, n_p = self.window, len(self.estimated)
        states = casadi.SX.sym("x", len(STATE), n + 1)
        p_est = casadi.SX.sym("p", n_p)
        measured = casadi.SX.sym("y", len(STATE), n)
        commands = casadi.SX.sym("u", 2, n)
        active = casadi.SX.sym("active", n)  # 0: slot before the first measurement, state held (random walk)
        x_prior, prior_std = casadi.SX.sym("x_prior", len(STATE)), casadi.SX.sym("prior_std", len(STATE))
        p_prior = casadi.SX.sym("p_prior", n_p)
        nominal = self.params.vector()
        theta = casadi.vertcat(
            *[p_est[self._index.index(i)] if i in self._index else nominal[i] for i in range(len(PARAMETERS))]
        )
        residuals = [(states[:, 0] - x_prior) / prior_std, (p_est - p_prior) / self.param_prior_std]
        for k in range(n):
            previous = states[:, k]
            predicted = previous + active[k] * (self._step(previous, commands[:, k], theta) - previous)
            residuals.append((states[:, k + 1] - predicted) / self.process_std)
            residuals.append(active[k] * (states[:, k + 1] - measured[:, k]) / self.measurement_std)
        r = casadi.vertcat(*residuals)
        z = casadi.vertcat(casadi.vec(states), p_est)
        data = casadi.vertcat(casadi.vec(measured), casadi.vec(commands), active, x_prior, prior_std, p_prior)
        nlp = {"x": z, "p": data, "f": 0.5 * casadi.dot(r, r)}
        if self.solver_name == "ipopt":
            return casadi.nlpsol(
                "mhe",
                "ipopt",
                nlp,
                {
                    "print_time": False,
                    "error_on_fail": False,
                    "show_eval_warnings": False,
                    "calc_lam_p": False,
                    "ipopt": {
                        "print_level": 0,
                        "sb": "yes",
                        "max_iter": self.max_iterations,
                        "tol": 1e-6,
                        "warm_start_init_point": "yes",
                        "mu_init": 1e-5,
                        "warm_start_bound_push": 1e-9,
                        "warm_start_mult_bound_push": 1e-9,
                    },
                },
            )
        # Gauss-Newton: the Hessian of 0.5 |r|^2 without the residuals' curvature, J'J (always PSD)
        jac = casadi.jacobian(r, z)
        lam_f = casadi.SX.sym("lam_f")
        hess = casadi.Function(
            "nlp_hess_l",
            [z, data, lam_f, casadi.SX.sym("lam_g", 0)],
            [lam_f * casadi.mtimes(jac.T, jac)],
            ["x", "p", "lam_f", "lam_g"],
            ["hess_gamma_x_x"],
        )
        return casadi.nlpsol(
            "mhe",
            "sqpmethod",
            nlp,
            {
                "print_time": False,
                "print_header": False,
                "print_iteration": False,
                "print_status": False,
                "error_on_fail": False,
                "show_eval_warnings": False,
                "calc_lam_p": False,
                "max_iter": self.max_iterations,
                "hess_lag": hess,
                "qpsol": "qrqp",
                "qpsol_options": {
                    "print_iter": False,
                    "print_header": False,
                    "print_info": False,
                    "error_on_fail": False,
                },
            },
        )

    def reset(self) -> None:
        """Forget the window, the estimates and the parameter prior (back to `params`)."""
        self._measured: deque[np.ndarray] = deque(maxlen=self.window)
        self._commands: deque[np.ndarray] = deque(maxlen=self.window)
        self._states: np.ndarray | None = None  # (N + 1, 5) last solution, psi unwrapped
        self._p = self.params.vector()[self._index]
        self._x_prior = np.zeros(len(STATE))
        self._prior_std = self.state_prior_std
        self._p_prior = self._p.copy()
        self._lam_x = None
        self._t = -math.inf

    def _theta(self) -> np.ndarray:
        """Full parameter vector (6,) in PARAMETERS order with the latest estimates filled in."""
        theta = self.params.vector()
        theta[self._index] = self._p
        return theta

    def update(self, measurement: Measurement) -> Estimate:
        """Add a measurement, re-solve the window, return the estimate at its time; solver trouble never raises."""
        if not isinstance(measurement, Measurement):
            raise ValueError(f"update takes a Measurement, got {type(measurement).__name__}")
        if measurement.t <= self._t:
            raise ValueError(f"measurement t={measurement.t} does not follow the previous t={self._t}")
        gap = measurement.t - self._t
        self._t = measurement.t
        if self._states is None or gap > GAP_STEPS * self.dt:
            return self._anchor(measurement)
        command = measurement.command()
        predicted = self._propagate(self._states[-1], command)
        y = measurement.vector()
        y[2] = predicted[2] + wrap_angle(y[2] - predicted[2])
        if len(self._measured) == self.window:  # the oldest leaves: the arrival cost moves to the next state
            self._x_prior, self._prior_std, self._p_prior = (
                self._states[1].copy(),
                self.state_prior_std,
                self._p.copy(),
            )
        self._measured.append(y)
        self._commands.append(command)
        guess = np.vstack([self._states[1:], predicted])
        status, iterations, elapsed = self._solve(guess)
        if status == "solver_failed":
            self._states = guess
        self._rewind_yaw()
        return self._estimate(status, iterations, elapsed)

    def _anchor(self, measurement: Measurement) -> Estimate:
        """Start a window at this measurement: the prior of its first state; the parameters keep their estimate."""
        self._measured.clear()
        self._commands.clear()
        self._x_prior, self._prior_std, self._p_prior = (
            measurement.vector(),
            self.measurement_std,
            self._p.copy(),
        )
        self._states = np.tile(self._x_prior, (self.window + 1, 1))
        self._lam_x = None
        return self._estimate("warming_up", 0, 0.0)

    def _propagate(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        """Model prediction one step ahead with the latest parameters."""
        return self._step(state, command, self._theta()).full().ravel()

    def _solve(self, guess: np.ndarray) -> tuple[str, int, float]:
        """Solve the window from `guess`; store the solution and return (status, iterations, seconds)."""
        n, k = self.window, len(self._measured)
        measured, commands = np.zeros((n, len(STATE))), np.zeros((n, 2))
        measured[n - k :], commands[n - k :] = np.array(self._measured), np.array(self._commands)
        active = np.r_[np.zeros(n - k), np.ones(k)]
        data = np.concatenate(
            [measured.ravel(), commands.ravel(), active, self._x_prior, self._prior_std, self._p_prior]
        )
        n_z = (n + 1) * len(STATE) + len(self.estimated)
        lbx, ubx = np.full(n_z, -np.inf), np.full(n_z, np.inf)
        lbx[n_z - len(self.estimated) :], ubx[n_z - len(self.estimated) :] = (
            self.bounds[:, 0],
            self.bounds[:, 1],
        )
        x0 = np.concatenate([guess.ravel(), np.clip(self._p, self.bounds[:, 0], self.bounds[:, 1])])
        args = {"x0": x0, "p": data, "lbx": lbx, "ubx": ubx}
        if self._lam_x is not None:
            args["lam_x0"] = self._lam_x
        start = time.perf_counter()
        try:
            solution = self._solver(**args)
        except RuntimeError:
            return "solver_failed", 0, time.perf_counter() - start
        elapsed = time.perf_counter() - start
        stats = self._solver.stats()
        iterations = int(stats.get("iter_count", 0))
        z = solution["x"].full().ravel()
        if not np.all(np.isfinite(z)):
            return "solver_failed", iterations, elapsed
        if stats.get("success"):
            status = "ok" if k == n else "warming_up"
        elif stats.get("return_status") == "Maximum_Iterations_Exceeded":
            status = "max_iterations"
        else:
            return "solver_failed", iterations, elapsed
        self._states = z[: n_z - len(self.estimated)].reshape(n + 1, len(STATE))
        self._p = z[n_z - len(self.estimated) :]
        self._lam_x = solution["lam_x"].full().ravel()
        return status, iterations, elapsed

    def _window_states(self) -> np.ndarray:
        """The window's states (N + 1, 5); RuntimeError before the first measurement started a window."""
        if self._states is None:
            raise RuntimeError("no estimation window yet: call update() with a measurement first")
        return self._states

    def _rewind_yaw(self) -> None:
        """Keep the window's yaw near [-pi, pi) by shifting it, the measured yaws and the prior by whole turns."""
        states = self._window_states()
        turns = round(states[-1, 2] / (2.0 * math.pi))
        if turns:
            shift = 2.0 * math.pi * turns
            states[:, 2] -= shift
            self._x_prior[2] -= shift
            for y in self._measured:
                y[2] -= shift

    def _estimate(self, status: str, iterations: int, elapsed: float) -> Estimate:
        """Estimate at the latest measurement from the stored window states."""
        state = self._window_states()[-1].copy()
        state[2] = wrap_angle(state[2])
        return Estimate(self._t, state, self._theta(), status, elapsed, iterations)
