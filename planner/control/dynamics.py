"""The paper's vehicle model (Verschueren et al. 2014, plus slope), written once and run three ways.

State `[X, Y, psi, V, phi]` (local ENU metres, yaw rad, forward speed m/s, pitch rad nose up),
input `[steer, D]` (the Command's steer in [-1, 1] and signed throttle in [-1, 1]); the steering
angle is `delta = steer * max_steer_rad`:

    dX   = V cos(psi + C1 delta)          dY = V sin(psi + C1 delta)
    dpsi = V delta C2
    dV   = motor(V, D) - Cr2 V|V| - Cr0 tanh(V / V_STOP) - V|V| delta^2 C2 C1^2 - g sin(phi)
    dphi = 0

motor(V, D) = (Cm1 - Cm2 V) D for D >= 0, the paper's. A negative D is the ESC's brake while the
car rolls forward, `brake_decel |D|`, and its reverse once it stands, `rf (Cm1 + Cm2 V / rf) D` with
rf = `reverse_fraction` (half the force and top speed backwards); the two blend smoothly around
V_REVERSE, so casadi differentiates it. Both are constants of the car, not identified.

The resistances oppose the motion in both directions: the rolling resistance Cr0 is smoothed
through tanh so that a standing car is not pushed backwards (the paper's constant Cr0 would),
and the quadratic terms take V|V| for the paper's V^2, so a car rolling back down a slope is
braked by them instead of accelerated without bound. `derivative` is the single definition: it takes
any array namespace (numpy, torch, casadi), so the NMPC and MHE (casadi expressions) and the
optimizers' batched rollouts (numpy/torch) integrate the same equations; `rk4_step` integrates
one planned step of 0.2, 0.4 or 0.6 s.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from types import SimpleNamespace
from typing import TypeVar

import casadi
import numpy as np
import torch
import yaml

STATE = ("X", "Y", "psi", "V", "phi")
INPUT = ("steer", "D")
PARAMETERS = ("C1", "C2", "Cm1", "Cm2", "Cr2", "Cr0")
V_STOP = 0.1  # m/s: speed scale of the smoothed rolling resistance
V_REVERSE = 0.15  # m/s: below this forward speed a negative throttle reverses instead of braking
SUBSTEP_S = 0.1  # longest RK4 substep; a 0.6-s planned step takes 6

# what the model computes on: every argument of one call the same kind, and so the result
Array = TypeVar("Array", np.ndarray, torch.Tensor, casadi.SX, casadi.MX, casadi.DM)
Batch = TypeVar("Batch", np.ndarray, torch.Tensor)  # what `rollout` stacks


@dataclass(frozen=True)
class VehicleParams:
    """Model parameters (the paper's initial values) and the two constants of the car."""

    C1: float = 0.5  # slip: share of the steering angle that turns the velocity
    C2: float = 1.69  # 1/m, yaw rate per speed and steering angle (about 1 / wheelbase)
    Cm1: float = 12.0  # m/s^2, motor acceleration at zero speed and full duty
    Cm2: float = 2.5  # 1/s, motor's loss of acceleration with speed
    Cr2: float = 0.15  # 1/m, quadratic drag
    Cr0: float = 0.7  # m/s^2, rolling resistance
    g: float = 9.81
    max_steer_rad: float = 0.55  # steering angle at steer = 1
    brake_decel: float = 5.0  # m/s^2 at full brake (throttle -1) on top of the resistances
    reverse_fraction: float = 0.5  # of the motor's force and top speed, backwards

    def __post_init__(self) -> None:
        """Refuse missing, non-finite or non-positive values by name (a bad dynamics file fails here)."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"vehicle parameter {f.name} must be a finite number, got {value!r}")
        if min(self.max_steer_rad, self.g, self.Cm1, self.C2, self.brake_decel, self.reverse_fraction) <= 0:
            raise ValueError(
                "vehicle parameters Cm1, C2, g, max_steer_rad, brake_decel and reverse_fraction "
                "must be positive"
            )
        if min(self.Cm2, self.Cr2, self.Cr0, self.C1) < 0:
            raise ValueError("vehicle parameters C1, Cm2, Cr2 and Cr0 must not be negative")

    def vector(self) -> np.ndarray:
        """The identified parameters in PARAMETERS order, float64 (6,)."""
        return np.array([getattr(self, name) for name in PARAMETERS], dtype=np.float64)

    def with_vector(self, values: Iterable[float]) -> VehicleParams:
        """A copy with the PARAMETERS replaced by `values` (6,)."""
        return VehicleParams(**{**asdict(self), **{n: float(v) for n, v in zip(PARAMETERS, values)}})

    def to_dict(self) -> dict[str, float]:
        """Plain dict for YAML and logs."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict, where: str = "vehicle parameters") -> VehicleParams:
        """Build from a mapping; unknown or missing identified parameters are named in the error."""
        unknown = sorted(set(data) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(f"{where}: unknown keys {unknown}; known: {[f.name for f in fields(cls)]}")
        missing = [name for name in PARAMETERS if name not in data]
        if missing:
            raise ValueError(f"{where}: missing parameters {missing}")
        try:
            return cls(**{k: float(v) for k, v in data.items()})
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None


def load_dynamics(path: str | Path) -> tuple[VehicleParams, dict[str, VehicleParams]]:
    """Read a dynamics YAML (as `tools.identify` writes): `params:` and optional per-surface `surfaces:`."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"dynamics file {path} not found (make one with python -m tools.identify)")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict) or not isinstance(data.get("params"), dict):
        raise ValueError(f"dynamics file {path}: needs a 'params:' mapping of {list(PARAMETERS)}")
    params = VehicleParams.from_dict(data["params"], f"{path} params")
    surfaces = {
        name: VehicleParams.from_dict({**params.to_dict(), **values}, f"{path} surfaces.{name}")
        for name, values in (data.get("surfaces") or {}).items()
    }
    return params, surfaces


def _namespace(x: object) -> SimpleNamespace:
    """Array operations for numpy arrays, torch tensors or casadi symbols."""
    if isinstance(x, torch.Tensor):
        return SimpleNamespace(
            cos=torch.cos,
            sin=torch.sin,
            tanh=torch.tanh,
            abs=torch.abs,
            split=lambda a: a.unbind(-1),
            stack=lambda parts: torch.stack(parts, -1),
        )
    if isinstance(x, (casadi.SX, casadi.MX, casadi.DM)):
        return SimpleNamespace(
            cos=casadi.cos,
            sin=casadi.sin,
            tanh=casadi.tanh,
            abs=casadi.fabs,
            split=lambda a: [a[i] for i in range(a.shape[0])],
            stack=lambda parts: casadi.vertcat(*parts),
        )
    return SimpleNamespace(
        cos=np.cos,
        sin=np.sin,
        tanh=np.tanh,
        abs=np.abs,
        split=lambda a: [a[..., i] for i in range(a.shape[-1])],
        stack=lambda parts: np.stack(parts, -1),
    )


def motor(
    v: Array, duty: Array, cm1: Array, cm2: Array, constants: VehicleParams, ops: SimpleNamespace
) -> Array:
    """Acceleration from the ESC at a signed throttle: drive, brake while rolling forward, reverse standing."""
    forward, backward = 0.5 * (duty + ops.abs(duty)), 0.5 * (duty - ops.abs(duty))  # D >= 0 and D <= 0 parts
    rolling = 0.5 * (
        1.0 + ops.tanh((v - V_REVERSE) / (0.5 * V_STOP))
    )  # 1 rolling forward, 0 standing or backing
    rf = constants.reverse_fraction
    return (cm1 - cm2 * v) * forward + backward * (
        rolling * constants.brake_decel + (1.0 - rolling) * rf * (cm1 + cm2 * v / rf)
    )


def derivative(state: Array, control: Array, theta: Array, constants: VehicleParams) -> Array:
    """d state / dt for state (..., 5), control (..., 2), parameters theta (..., 6) in PARAMETERS order.

    numpy and torch broadcast over leading axes; casadi takes column vectors (5,1), (2,1), (6,1).
    """
    ops = _namespace(state)
    _, _, psi, v, phi = ops.split(state)
    steer, duty = ops.split(control)
    c1, c2, cm1, cm2, cr2, cr0 = ops.split(theta)
    delta = steer * constants.max_steer_rad
    heading = psi + c1 * delta
    v_abs_v = v * ops.abs(v)
    dv = (
        motor(v, duty, cm1, cm2, constants, ops)
        - cr2 * v_abs_v
        - cr0 * ops.tanh(v / V_STOP)
        - v_abs_v * delta**2 * c2 * c1**2
        - constants.g * ops.sin(phi)
    )
    return ops.stack([v * ops.cos(heading), v * ops.sin(heading), v * delta * c2, dv, 0.0 * phi])


def substeps(dt: float) -> int:
    """RK4 substeps for a planned step of dt seconds (none longer than SUBSTEP_S)."""
    if not dt > 0:
        raise ValueError(f"step length must be positive, got {dt}")
    return max(1, math.ceil(dt / SUBSTEP_S - 1e-9))


def rk4_step(state: Array, control: Array, theta: Array, dt: float, constants: VehicleParams) -> Array:
    """State after dt seconds at a constant control (classic RK4 over `substeps(dt)` substeps)."""
    n = substeps(dt)
    h = dt / n
    for _ in range(n):
        k1 = derivative(state, control, theta, constants)
        k2 = derivative(state + 0.5 * h * k1, control, theta, constants)
        k3 = derivative(state + 0.5 * h * k2, control, theta, constants)
        k4 = derivative(state + h * k3, control, theta, constants)
        state = state + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return state


def rollout(state: Batch, controls: Batch, theta: Batch, dt: float, constants: VehicleParams) -> Batch:
    """States (..., T + 1, 5) from a start (..., 5) under controls (..., T, 2), numpy or torch, batched."""
    states = [state]
    for t in range(controls.shape[-2]):
        states.append(rk4_step(states[-1], controls[..., t, :], theta, dt, constants))
    stack = torch.stack if isinstance(state, torch.Tensor) else np.stack
    return stack(states, -2)


def casadi_step(dt: float, constants: VehicleParams) -> casadi.Function:
    """casadi Function f(x[5], u[2], theta[6]) -> x after one planned step of dt seconds."""
    x, u, theta = casadi.SX.sym("x", 5), casadi.SX.sym("u", 2), casadi.SX.sym("theta", 6)
    return casadi.Function(
        "vehicle_step", [x, u, theta], [rk4_step(x, u, theta, dt, constants)], ["x", "u", "theta"], ["x_next"]
    )
