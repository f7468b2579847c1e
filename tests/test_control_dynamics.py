"""The vehicle model's three forms (numpy, torch, casadi) agree, and the model behaves as a car."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import yaml

from planner.control.dynamics import (
    PARAMETERS,
    VehicleParams,
    casadi_step,
    load_dynamics,
    rk4_step,
    rollout,
    substeps,
)

PARAMS = VehicleParams()


def _random_states(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    states = np.c_[
        rng.normal(0, 5, (n, 2)),
        rng.uniform(-math.pi, math.pi, n),
        rng.uniform(-0.5, 3.5, n),
        rng.uniform(-0.25, 0.25, n),
    ]
    controls = np.c_[rng.uniform(-1, 1, n), rng.uniform(0, 1, n)]
    return states, controls


@pytest.mark.parametrize("dt", [0.2, 0.4, 0.6])
def test_numpy_torch_and_casadi_agree(dt):
    states, controls = _random_states(32)
    theta = PARAMS.vector()
    expected = rk4_step(states, controls, theta, dt, PARAMS)
    with_torch = rk4_step(
        torch.from_numpy(states), torch.from_numpy(controls), torch.from_numpy(theta), dt, PARAMS
    )
    step = casadi_step(dt, PARAMS)
    with_casadi = np.stack([np.asarray(step(s, u, theta)).ravel() for s, u in zip(states, controls)])
    np.testing.assert_allclose(with_torch.numpy(), expected, atol=1e-6, rtol=0)
    np.testing.assert_allclose(with_casadi, expected, atol=1e-6, rtol=0)


def test_longer_steps_are_integrated_not_ignored():
    """One 0.6-s step lands where three 0.2-s steps do (the 3x stride is modelled)."""
    states, controls = _random_states(8, seed=1)
    theta = PARAMS.vector()
    three = states
    for _ in range(3):
        three = rk4_step(three, controls, theta, 0.2, PARAMS)
    np.testing.assert_allclose(rk4_step(states, controls, theta, 0.6, PARAMS), three, atol=1e-9)
    assert substeps(0.6) == 6 and substeps(0.2) == 2


def test_full_throttle_settles_where_drive_balances_drag():
    """On flat ground the speed settles where (Cm1 - Cm2 V) = Cr2 V^2 + Cr0 (straight ahead)."""
    start = np.zeros(5)
    controls = np.tile([0.0, 1.0], (100, 1))
    final_speed = rollout(start, controls, PARAMS.vector(), 0.2, PARAMS)[-1, 3]
    p = PARAMS
    v = (-(p.Cm2) + math.sqrt(p.Cm2**2 + 4 * p.Cr2 * (p.Cm1 - p.Cr0))) / (2 * p.Cr2)
    assert final_speed == pytest.approx(v, rel=1e-3)


def test_steering_left_turns_left_and_uphill_slows():
    states = rollout(
        np.array([0.0, 0.0, 0.0, 2.0, 0.0]), np.tile([1.0, 0.3], (10, 1)), PARAMS.vector(), 0.2, PARAMS
    )
    assert states[-1, 2] > 0.5 and states[-1, 1] > 0.5  # yaw grew counter-clockwise, the car went north
    flat = rollout(
        np.array([0.0, 0.0, 0.0, 2.0, 0.0]), np.tile([0.0, 0.3], (10, 1)), PARAMS.vector(), 0.2, PARAMS
    )
    hill = rollout(
        np.array([0.0, 0.0, 0.0, 2.0, 0.2]), np.tile([0.0, 0.3], (10, 1)), PARAMS.vector(), 0.2, PARAMS
    )
    assert hill[-1, 3] < flat[-1, 3] - 1.0


def test_a_standing_car_on_flat_ground_stays_put():
    states = rollout(np.zeros(5), np.zeros((20, 2)), PARAMS.vector(), 0.2, PARAMS)
    assert np.abs(states[:, :4]).max() < 1e-9


def test_batched_rollout_matches_one_by_one():
    states, _ = _random_states(6, seed=2)
    rng = np.random.default_rng(3)
    controls = np.c_[rng.uniform(-1, 1, (6, 5, 1)), rng.uniform(0, 1, (6, 5, 1))]
    batched = rollout(states, controls, PARAMS.vector(), 0.4, PARAMS)
    for i in range(6):
        np.testing.assert_allclose(batched[i], rollout(states[i], controls[i], PARAMS.vector(), 0.4, PARAMS))
    assert batched.shape == (6, 6, 5)


def test_dynamics_file_round_trip_and_per_surface_overrides(tmp_path):
    path = tmp_path / "dynamics.yaml"
    path.write_text(
        yaml.safe_dump({"params": {**PARAMS.to_dict(), "Cm1": 9.0}, "surfaces": {"mud": {"Cr0": 2.0}}})
    )
    params, surfaces = load_dynamics(path)
    assert params.Cm1 == 9.0 and surfaces["mud"].Cr0 == 2.0 and surfaces["mud"].Cm1 == 9.0
    assert params.with_vector(params.vector()) == params and len(params.vector()) == len(PARAMETERS)


@pytest.mark.parametrize(
    "params, message",
    [
        ({"C1": 0.5}, "missing parameters"),
        ({**PARAMS.to_dict(), "Cm1": float("nan")}, "Cm1 must be a finite number"),
        ({**PARAMS.to_dict(), "Cx": 1.0}, "unknown keys ['Cx']"),
        ({**PARAMS.to_dict(), "Cr0": -1.0}, "must not be negative"),
    ],
)
def test_bad_dynamics_files_name_the_key(tmp_path, params, message):
    path = tmp_path / "dynamics.yaml"
    path.write_text(yaml.safe_dump({"params": params}))
    with pytest.raises(ValueError, match="dynamics.yaml") as info:
        load_dynamics(path)
    assert message in str(info.value)


def test_missing_dynamics_file_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        load_dynamics(tmp_path / "nope.yaml")


def test_a_car_rolling_back_down_a_slope_settles_instead_of_running_away():
    """Drag opposes the motion in reverse too: rolling back on 10 degrees reaches a terminal speed."""
    states = rollout(
        np.array([0.0, 0.0, 0.0, 0.0, math.radians(10.0)]), np.zeros((200, 2)), PARAMS.vector(), 0.2, PARAMS
    )
    speeds = states[:, 3]
    assert np.isfinite(speeds).all() and speeds[-1] < -1.0
    assert abs(speeds[-1] - speeds[-20]) < 1e-3  # settled where drag and rolling resistance balance the slope
