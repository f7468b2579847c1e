"""Moving horizon estimator: parameter recovery, yaw wrap, warm-up, failures, a PyBullet drive, do-mpc agreement."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from offroad_types import wrap_angle
from planner.control.dynamics import PARAMETERS, VehicleParams, load_dynamics, rk4_step, rollout
from planner.control.estimation import MEASUREMENT_STD, Measurement, MovingHorizonEstimator

ROOT = Path(__file__).resolve().parents[1]
TRUE_CM1, TRUE_CR0 = 10.0, 1.0


def true_theta() -> np.ndarray:
    """Default parameters with the motor gain and rolling resistance the estimator must find."""
    theta = VehicleParams().vector()
    theta[PARAMETERS.index("Cm1")], theta[PARAMETERS.index("Cr0")] = TRUE_CM1, TRUE_CR0
    return theta


def simulated(
    steps: int, seed: int, start_yaw: float = 3.0, slope: float = 0.05
) -> tuple[np.ndarray, list[Measurement]]:
    """True model trajectory (steps + 1, 5) under varying commands and its noisy measurements (yaw wrapped)."""
    rng = np.random.default_rng(seed)
    k = np.arange(steps)
    commands = np.stack([0.6 * np.sin(0.11 * k) + 0.3, 0.55 + 0.4 * np.sin(0.37 * k)], -1)
    trajectory = rollout(
        np.array([0.0, 0.0, start_yaw, 1.0, slope]), commands, true_theta(), 0.2, VehicleParams()
    )
    noisy = trajectory + rng.normal(0.0, 1.0, trajectory.shape) * np.array(MEASUREMENT_STD)
    applied = np.vstack([[0.0, 0.0], commands])  # the command before the first measurement is never used
    return trajectory, [
        Measurement(0.2 * i, *noisy[i, :2], wrap_angle(noisy[i, 2]), *noisy[i, 3:], *applied[i])
        for i in range(steps + 1)
    ]


@pytest.mark.parametrize("solver", ["gauss_newton", "ipopt"])
@pytest.mark.slow
def test_recovers_motor_gain_and_rolling_resistance_within_ten_percent(solver):
    _, measurements = simulated(150, seed=0)
    mhe = MovingHorizonEstimator(VehicleParams(), solver=solver)  # starts from the paper's Cm1 12, Cr0 0.7
    final = [mhe.update(m) for m in measurements][-1]
    assert final.status == "ok"
    assert final.theta[PARAMETERS.index("Cm1")] == pytest.approx(TRUE_CM1, rel=0.1)
    assert final.theta[PARAMETERS.index("Cr0")] == pytest.approx(TRUE_CR0, rel=0.1)
    untouched = [i for i, name in enumerate(PARAMETERS) if name not in ("Cm1", "Cr0")]
    np.testing.assert_array_equal(final.theta[untouched], VehicleParams().vector()[untouched])


@pytest.mark.slow
def test_yaw_is_tracked_through_several_turns_across_the_wrap():
    trajectory, measurements = simulated(150, seed=1)
    assert (
        trajectory[-1, 2] - trajectory[0, 2] > 4 * math.pi
    )  # the car circles left past +-pi again and again
    mhe = MovingHorizonEstimator(VehicleParams())
    estimates = [mhe.update(m) for m in measurements]
    yaw = np.array([e.state[2] for e in estimates])
    assert np.all((yaw >= -math.pi) & (yaw < math.pi))
    errors = [abs(wrap_angle(e.state[2] - x[2])) for e, x in zip(estimates, trajectory)]
    assert max(errors) < 0.06
    position = np.hypot(*(np.array([e.state[:2] for e in estimates]) - trajectory[:, :2]).T)
    gps = np.hypot(*(np.array([[m.x, m.y] for m in measurements]) - trajectory[:, :2]).T)
    assert np.sqrt(np.mean(position**2)) < 0.5 * np.sqrt(np.mean(gps**2))


def test_warm_up_gap_restart_and_reset():
    _, measurements = simulated(14, seed=2)
    mhe = MovingHorizonEstimator(VehicleParams(), window=10)
    estimates = [mhe.update(m) for m in measurements]
    first = estimates[0]
    np.testing.assert_array_equal(first.state, measurements[0].vector())
    assert (first.status, first.iterations) == ("warming_up", 0)
    assert [e.status for e in estimates[1:]] == ["warming_up"] * 9 + ["ok"] * 5
    assert all(e.iterations > 0 for e in estimates[1:])
    late = Measurement(measurements[-1].t + 1.0, 5.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    restarted = mhe.update(late)  # a 1-s gap cannot be bridged by the 0.2-s model: a new window starts
    assert restarted.status == "warming_up"
    np.testing.assert_array_equal(restarted.state, late.vector())
    np.testing.assert_allclose(restarted.theta, estimates[-1].theta)  # parameters survive a restart ...
    mhe.reset()  # ... but not a reset
    again = mhe.update(measurements[0])
    np.testing.assert_array_equal(again.theta, VehicleParams().vector())


@pytest.mark.parametrize("solver", ["gauss_newton", "ipopt"])
def test_solver_trouble_returns_the_previous_estimate_propagated_silently(solver, capfd):
    _, measurements = simulated(12, seed=3)
    mhe = MovingHorizonEstimator(VehicleParams(), solver=solver)
    previous = [mhe.update(m) for m in measurements][-1]
    m = measurements[-1]
    absurd = Measurement(m.t + 0.2, 1e160, m.y, m.yaw, m.speed, m.pitch, 0.2, 0.5)  # squares overflow to inf
    failed = mhe.update(absurd)
    assert failed.status == "solver_failed"
    expected = rk4_step(previous.state, absurd.command(), previous.theta, 0.2, VehicleParams())
    np.testing.assert_allclose(failed.state, expected, atol=1e-9)
    np.testing.assert_array_equal(failed.theta, previous.theta)
    assert capfd.readouterr() == ("", "")  # neither the solves nor the failure print anything


def test_iteration_limit_is_reported():
    _, measurements = simulated(12, seed=4)
    mhe = MovingHorizonEstimator(VehicleParams(), max_iterations=1)
    statuses = {mhe.update(m).status for m in measurements[1:]}
    assert "max_iterations" in statuses


@pytest.mark.slow
def test_estimates_below_gps_error_on_a_pybullet_drive():
    from vehicle_link.sim import SimVehicle

    dynamics = ROOT / "models" / "dynamics.yaml"
    params = load_dynamics(dynamics)[0] if dynamics.is_file() else VehicleParams()
    vehicle = SimVehicle(
        world="default", world_seed=3, episode_seed=0
    )  # the scripted weave hits nothing there
    vehicle.start()
    try:
        mhe = MovingHorizonEstimator(params)
        steer = throttle = 0.0
        errors, gps_errors = [], []
        for k in range(81):
            obs = vehicle.observe()
            measurement = Measurement.from_observation(obs, steer, throttle)  # the sim's noisy GPS fix
            estimate = mhe.update(measurement)
            assert estimate.status in ("ok", "warming_up")
            errors.append(
                np.hypot(estimate.state[0] - obs.x, estimate.state[1] - obs.y)
            )  # obs.x, y: true pose
            gps_errors.append(np.hypot(measurement.x - obs.x, measurement.y - obs.y))
            steer, throttle = 0.5 * math.sin(0.15 * k), 0.5 + 0.3 * math.sin(0.4 * k)
            if k < 80:
                assert vehicle.command(steer, throttle) and not vehicle.status().done
    finally:
        vehicle.close()
    rms, gps_rms = np.sqrt(np.mean(np.square(errors))), np.sqrt(np.mean(np.square(gps_errors)))
    assert gps_rms > 0.2  # the configured GPS noise (0.3 m per axis) is really there
    assert rms < 0.7 * gps_rms


def do_mpc_window_estimate(
    mhe: MovingHorizonEstimator, prior: np.ndarray, measured: np.ndarray, commands: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """do-mpc's MHE on one full window with the same model, weights, bounds and arrival cost:
    (last state, estimated p)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # do-mpc warns at import about its optional ONNX / OPC UA extras
        import do_mpc
    import casadi

    from planner.control.dynamics import STATE, casadi_step

    model = do_mpc.model.Model("discrete", "SX")
    x = [model.set_variable("_x", name) for name in STATE]
    u = [model.set_variable("_u", name) for name in ("steer", "D")]
    theta = [model.set_variable("_p", name) for name in PARAMETERS]
    step = casadi_step(mhe.dt, mhe.params)(casadi.vertcat(*x), casadi.vertcat(*u), casadi.vertcat(*theta))
    for i, name in enumerate(STATE):
        model.set_rhs(name, step[i], process_noise=True)
        model.set_meas(f"y_{name}", x[i], meas_noise=True)
    for i, name in enumerate(("steer", "D")):
        model.set_meas(f"u_{name}", u[i], meas_noise=False)
    model.setup()
    estimator = do_mpc.estimator.MHE(model, list(mhe.estimated))
    estimator.settings.n_horizon, estimator.settings.t_step = mhe.window, mhe.dt
    estimator.settings.supress_ipopt_output()
    estimator.settings.nlpsol_opts.update({"ipopt.tol": 1e-10})
    weight = lambda std: casadi.DM(np.diag(1.0 / std**2))  # noqa: E731  (P = diag(1 / std^2), as ours)
    estimator.set_default_objective(
        P_x=weight(mhe.measurement_std),
        P_v=weight(mhe.measurement_std),
        P_p=weight(mhe.param_prior_std),
        P_w=weight(mhe.process_std),
    )
    fixed = estimator.get_p_template()
    for name in PARAMETERS:
        if name not in mhe.estimated:
            fixed[name] = getattr(mhe.params, name)
    estimator.set_p_fun(lambda t: fixed)
    window = estimator.get_y_template()
    for k in range(mhe.window):
        window["y_meas", k] = np.concatenate([measured[k], commands[k]])
    estimator.set_y_fun(lambda t: window)
    for (low, high), name in zip(mhe.bounds, mhe.estimated):
        estimator.bounds["lower", "_p_est", name], estimator.bounds["upper", "_p_est", name] = low, high
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", category=FutureWarning, module="casadi"
        )  # do-mpc's np.any on a DM (casadi 3.8 note)
        estimator.setup()
    p_prior = mhe.params.vector()[[PARAMETERS.index(name) for name in mhe.estimated]]
    estimator.x0, estimator.p_est0 = prior, p_prior
    estimator.set_initial_guess()
    estimator.opt_p_num["_x_prev"], estimator.opt_p_num["_p_est_prev"] = prior, p_prior
    estimator.opt_p_num["_p_set"], estimator.opt_p_num["_y_meas"] = fixed, window["y_meas"]
    estimator.solve()
    assert estimator.solver_stats["success"]
    return (
        np.array(estimator.opt_x_num["_x", mhe.window, -1]).ravel(),
        np.array(estimator.opt_x_num["_p_est"]).ravel(),
    )


@pytest.mark.slow
def test_agrees_with_do_mpc_on_a_full_window():
    _, measurements = simulated(
        10, seed=5, start_yaw=0.5
    )  # yaw stays inside (-pi, pi): no unwrapping to mirror
    mhe = MovingHorizonEstimator(VehicleParams(), window=10)
    estimate = [mhe.update(m) for m in measurements][-1]
    assert estimate.status == "ok"  # first measurement is the prior, the other ten fill the window
    window = measurements[1:]
    state, p_est = do_mpc_window_estimate(
        mhe,
        measurements[0].vector(),
        np.array([m.vector() for m in window]),
        np.array([m.command() for m in window]),
    )
    np.testing.assert_allclose(
        estimate.state, state, rtol=0, atol=1e-6
    )  # both solve the same NLP to tight tolerance
    np.testing.assert_allclose(
        estimate.theta[[PARAMETERS.index(name) for name in mhe.estimated]], p_est, rtol=1e-6
    )


@pytest.mark.parametrize("field", ["t", "x", "yaw", "pitch", "throttle"])
def test_non_finite_measurement_is_refused(field):
    values = dict(t=0.0, x=0.0, y=0.0, yaw=0.0, speed=0.0, pitch=0.0, steer=0.0, throttle=0.0)
    with pytest.raises(ValueError, match=f"measurement {field} must be a finite number"):
        Measurement(**{**values, field: math.nan if field != "x" else math.inf})


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"estimated": ("Cm1", "friction")}, "estimated must name distinct parameters"),
        ({"window": 1}, "window must be an integer of at least 2"),
        ({"process_std": (0.1, 0.1, 0.1, 0.1)}, "process_std must be 5 positive"),
        ({"bounds": {"Cm1": (20.0, 30.0)}}, "bounds.Cm1 must be finite"),
        ({"bounds": {"Cr0": 1.0}}, r"bounds.Cr0 must be two numbers"),
        ({"param_prior_std": {"Cr2": 0.1}}, r"param_prior_std: \['Cr2'\] are not estimated"),
        ({"solver": "snopt"}, "solver must be one of"),
    ],
)
def test_bad_configuration_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MovingHorizonEstimator(VehicleParams(), **kwargs)


def test_out_of_order_and_out_of_range_measurements_are_refused():
    mhe = MovingHorizonEstimator(VehicleParams())
    mhe.update(Measurement(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="does not follow the previous"):
        mhe.update(Measurement(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="steer must be in"):
        Measurement(1.2, 0.0, 0.0, 0.0, 0.0, 0.0, 1.5, 0.0)
    after = mhe.update(
        Measurement(1.2, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    )  # the refusals left the window usable
    assert after.status == "warming_up" and 0.0 < after.state[0] < 0.3  # between the prior and the new fix
