"""Throttle NMPC: speed against uncertainty, the dynamics and the speed limit, the chance constraint,
agreement of the solvers, safe failures and refusals; the sigma(V) surrogate it solves on."""

from pathlib import Path

import numpy as np
import pytest
from hydra.utils import instantiate
from omegaconf import OmegaConf

from planner.control.dynamics import VehicleParams, rk4_step, rollout
from planner.control.nmpc import ThrottleNMPC
from planner.control.nmpc_cmaes import CMAESNMPC
from planner.control.nmpc_surrogate import IpoptNMPC, SqpNMPC
from planner.control.speed_surrogate import SpeedSurrogate

CONSTANTS = VehicleParams()
THETA = CONSTANTS.vector()
H = 10
NLP_SOLVERS = ("ipopt", "sqpmethod")
NMPC = {"ipopt": IpoptNMPC, "sqpmethod": SqpNMPC, "cmaes": CMAESNMPC}
CONF = Path(__file__).resolve().parents[1] / "conf" / "planner" / "nmpc"


def start(speed: float = 0.5) -> np.ndarray:
    """A car at the origin heading east at `speed` on flat ground."""
    return np.array([0.0, 0.0, 0.0, speed, 0.0])


def speeds_of(throttles, x0, steering, theta=THETA, dt=0.2):
    """V_1..V_H (P, H) of throttle sequences (P, H): what an ensemble would be asked about."""
    controls = np.stack([np.broadcast_to(steering, throttles.shape), throttles], axis=-1)
    return rollout(np.broadcast_to(x0, (len(throttles), 5)), controls, theta, dt, CONSTANTS)[..., 1:, 3]


def query_for(x0, steering, sigma_of, risk_of=lambda v, t: np.full(v.shape, 0.01), theta=THETA, dt=0.2):
    """A synthetic ensemble: sigma and risk as functions of the speed (and step) each throttle implies."""

    def query(throttles):
        v = speeds_of(throttles, x0, steering, theta, dt)
        steps = np.broadcast_to(np.arange(v.shape[1]), v.shape)
        return sigma_of(v, steps), risk_of(v, steps)

    return query


def growing(v, t):
    """Uncertainty that grows with speed."""
    return 0.05 * np.exp(v)


def flat(v, t):
    """Uncertainty that does not depend on speed."""
    return np.full(v.shape, 0.1)


@pytest.mark.parametrize("solver", NLP_SOLVERS)
def test_a_large_beta_sigma_plans_slower_and_zero_drives_at_the_limit(solver):
    x0, steering = start(), np.zeros(H)
    query = query_for(x0, steering, growing)
    fast = NMPC[solver](CONSTANTS, H, beta_sigma=0.0).solve(x0, THETA, steering, query)
    slow = NMPC[solver](CONSTANTS, H, beta_sigma=50.0).solve(x0, THETA, steering, query)
    assert fast.status == slow.status == "ok"
    assert fast.throttle[0] == pytest.approx(1.0, abs=1e-4)
    assert fast.speed[-3:] == pytest.approx(np.full(3, 3.0), abs=1e-4)
    assert slow.speed[1:].mean() < fast.speed[1:].mean() - 1.0
    assert fast.uncertainty_term == 0.0 and fast.objective == pytest.approx(fast.speed_term)
    assert fast.speed_term == pytest.approx(np.mean((fast.speed[1:] / 3.0) ** 2))
    assert slow.uncertainty_term > fast.uncertainty_term and fast.queried == slow.queried == 5


def slightly_growing(v, t):
    """Low uncertainty with a small rise with speed, as in distribution (a standing car looks safest)."""
    return 0.02 * (1.0 + 0.1 * v)


@pytest.mark.parametrize("solver", [*NLP_SOLVERS, "cmaes"])
@pytest.mark.slow
def test_a_fixed_reference_ignores_small_low_uncertainty_but_slows_for_a_large_one(solver):
    x0, steering = start(), np.zeros(H)
    per_tick = NMPC[solver](CONSTANTS, H, beta_sigma=10.0).solve(
        x0, THETA, steering, query_for(x0, steering, slightly_growing)
    )
    fixed = NMPC[solver](CONSTANTS, H, beta_sigma=10.0, sigma_ref=0.1)
    confident = fixed.solve(x0, THETA, steering, query_for(x0, steering, slightly_growing))
    fixed.reset()
    unsure = fixed.solve(x0, THETA, steering, query_for(x0, steering, growing))
    assert per_tick.status == confident.status == unsure.status == "ok"
    assert per_tick.speed[1:].mean() < 0.5  # the per-tick reference stops for a 10% rise of a small sigma
    assert confident.speed[1:].mean() > 2.0  # the saturating term lets the speed win there
    assert unsure.speed[1:].mean() < confident.speed[1:].mean() - 1.0  # and slows where sigma >> sigma_ref
    with pytest.raises(ValueError, match="sigma_ref"):
        IpoptNMPC(CONSTANTS, H, sigma_ref=0.0)


@pytest.mark.parametrize("solver", NLP_SOLVERS)
def test_flat_sigma_gives_full_speed(solver):
    x0, steering = start(0.0), np.linspace(-0.3, 0.3, H)
    plan = NMPC[solver](CONSTANTS, H, beta_sigma=10.0, v_max=2.5).solve(
        x0, THETA, steering, query_for(x0, steering, flat)
    )
    assert plan.status == "ok"
    full_throttle = [
        rk4_step(np.array([0.0, 0.0, 0.0, v, 0.0]), np.array([s, 1.0]), THETA, 0.2, CONSTANTS)[3]
        for v, s in zip(plan.speed[:-1], steering)
    ]
    assert plan.speed[1:] == pytest.approx(
        np.minimum(full_throttle, 2.5), abs=1e-4
    )  # every step as fast as it can
    assert plan.sigma == pytest.approx(np.full(H, 0.1), rel=1e-6)


@pytest.mark.parametrize("solver", NLP_SOLVERS)
def test_planned_speeds_follow_the_dynamics_and_obey_the_limit(solver):
    theta = CONSTANTS.with_vector([0.45, 1.5, 10.0, 2.0, 0.2, 0.5]).vector()
    x0 = np.array([2.0, -1.0, 0.7, 1.0, 0.05])  # heading north-east, nose up on a slope
    steering = np.sin(np.linspace(0.0, 3.0, H))
    dt = 0.4  # stride 2
    plan = NMPC[solver](CONSTANTS, H, dt=dt, beta_sigma=1.0, v_max=2.0).solve(
        x0, theta, steering, query_for(x0, steering, growing, theta=theta, dt=dt)
    )
    assert plan.status == "ok" and plan.throttle.shape == (H,) and plan.speed.shape == (H + 1,)
    assert np.all((plan.throttle >= 0.0) & (plan.throttle <= 1.0))
    expected = rollout(x0, np.stack([steering, plan.throttle], axis=-1), theta, dt, CONSTANTS)[:, 3]
    assert plan.speed == pytest.approx(expected, abs=1e-9)
    assert plan.speed.max() <= 2.0 + 1e-5


@pytest.mark.parametrize("solver", NLP_SOLVERS)
def test_a_car_above_the_limit_slows_as_fast_as_it_can(solver):
    x0, steering = start(3.5), np.zeros(H)
    plan = NMPC[solver](CONSTANTS, H, beta_sigma=0.0, v_max=2.0).solve(
        x0, THETA, steering, query_for(x0, steering, flat)
    )
    coasting = speeds_of(np.zeros((1, H)), x0, steering)[0]
    assert plan.status == "ok"
    reachable = coasting < 2.0
    assert plan.throttle[~reachable] == pytest.approx(np.zeros(np.sum(~reachable)), abs=1e-4)
    assert plan.speed[1:][reachable][-1] == pytest.approx(2.0, abs=1e-4)


@pytest.mark.parametrize("solver", NLP_SOLVERS)
def test_the_chance_constraint_lowers_the_speed_where_risk_is_high(solver):
    x0, steering = start(2.0), np.zeros(H)

    def risk_of(v, t):  # risky from step 6 on, the more the faster: risk 0.2 at 1.5 - ln(4)/4 m/s
        return np.where(t >= 5, 1.0 / (1.0 + np.exp(-4.0 * (v - 1.5))), 0.001)

    query = query_for(x0, steering, flat, risk_of)
    free = NMPC[solver](CONSTANTS, H).solve(x0, THETA, steering, query)
    capped = NMPC[solver](CONSTANTS, H, risk_limit=0.2).solve(x0, THETA, steering, query)
    limit_speed = 1.5 - np.log(4.0) / 4.0
    assert free.status == capped.status == "ok"
    assert free.speed[6:].min() > 2.9
    assert capped.speed[6:].max() <= limit_speed + 1e-3
    assert capped.risk[5:].max() <= 0.2 + 1e-3
    assert capped.speed[1:6].max() > limit_speed + 0.5  # the early, safe steps stay fast
    assert capped.penalty_term == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize("solver", NLP_SOLVERS)
def test_a_standstill_too_risky_for_the_limit_stays_feasible_and_slow(solver):
    x0, steering = start(1.0), np.zeros(H)
    query = query_for(x0, steering, flat, lambda v, t: 1.0 / (1.0 + np.exp(-4.0 * (v + 0.5))))
    plan = NMPC[solver](CONSTANTS, H, risk_limit=0.2).solve(x0, THETA, steering, query)
    coasting = speeds_of(np.zeros((1, H)), x0, steering)[0]
    assert plan.status == "ok" and plan.penalty_term > 0.0
    assert plan.speed[1:] == pytest.approx(coasting, abs=1e-3)


def test_the_solvers_agree_on_a_least_uncertain_speed():
    x0, steering = start(1.0), np.zeros(H)
    query = query_for(x0, steering, lambda v, t: 0.1 * np.exp(2.0 * (v - 1.5) ** 2))
    plans = {
        solver: NMPC[solver](CONSTANTS, H).solve(x0, THETA, steering, query)
        for solver in ("ipopt", "sqpmethod", "cmaes")
    }
    assert all(plan.status == "ok" for plan in plans.values())
    held = {solver: plan.speed[3:].mean() for solver, plan in plans.items()}
    assert held["ipopt"] == pytest.approx(1.5, abs=0.05)
    assert held["sqpmethod"] == pytest.approx(held["ipopt"], abs=1e-3)
    assert held["cmaes"] == pytest.approx(held["ipopt"], abs=0.15)
    assert plans["cmaes"].queried == 5 + 24 * 10


def test_cmaes_is_seeded_and_leaves_the_global_random_state_alone():
    x0, steering = start(1.0), np.zeros(H)
    query = query_for(x0, steering, growing)
    state = np.random.get_state()[1].copy()
    first, second = (
        NMPC["cmaes"](CONSTANTS, H, seed=3, cma={"generations": 3}).solve(x0, THETA, steering, query)
        for _ in range(2)
    )
    assert np.array_equal(first.throttle, second.throttle)
    assert np.array_equal(np.random.get_state()[1], state)
    expected = rollout(x0, np.stack([steering, first.throttle], axis=-1), THETA, 0.2, CONSTANTS)[:, 3]
    assert first.speed == pytest.approx(expected, abs=1e-12)
    assert first.sigma == pytest.approx(growing(expected[1:], None))


@pytest.mark.parametrize("solver", NLP_SOLVERS)
def test_an_unconverged_solve_gives_zero_throttle_not_an_exception(solver):
    x0, steering = start(1.0), np.zeros(H)
    query = query_for(x0, steering, growing)
    nmpc = NMPC[solver](CONSTANTS, H, nlp={"max_iter": 0})
    plan = nmpc.solve(x0, THETA, steering, query)
    assert plan.status == "solver_failed"
    assert np.array_equal(plan.throttle, np.zeros(H))
    assert plan.speed[1:] == pytest.approx(speeds_of(np.zeros((1, H)), x0, steering)[0])
    assert np.all(np.isnan(plan.sigma))


@pytest.mark.parametrize("solver", ("ipopt", "sqpmethod", "cmaes"))
@pytest.mark.parametrize("answer", ("nan", "zero sigma", "risk above one"))
def test_unusable_answers_give_zero_throttle_and_the_next_solve_recovers(solver, answer):
    x0, steering = start(1.0), np.zeros(H)
    good = query_for(x0, steering, growing)

    def bad(throttles):
        sigma, risk = good(throttles)
        if answer == "nan":
            sigma[:, 3] = np.nan
        elif answer == "zero sigma":
            sigma[:, 3] = 0.0
        else:
            risk[:, 3] = 1.5
        return sigma, risk

    nmpc = NMPC[solver](CONSTANTS, H, **({"cma": {"generations": 2}} if solver == "cmaes" else {}))
    failed = nmpc.solve(x0, THETA, steering, bad)
    assert failed.status == "solver_failed" and np.array_equal(failed.throttle, np.zeros(H))
    assert nmpc.solve(x0, THETA, steering, good).status == "ok"


@pytest.mark.parametrize(
    "settings, key",
    [
        ({"beta_sigma": -1.0}, "beta_sigma"),
        ({"beta_v": -0.5}, "beta_v"),
        ({"beta_sigma": 0.0, "beta_v": 0.0}, "beta_sigma"),
        ({"throttle_levels": (0.0, 1.0)}, "throttle_levels"),
        ({"throttle_levels": (0.0, 0.5, 1.5)}, "throttle_levels"),
        ({"throttle_levels": (0.0, 0.5, 0.5)}, "throttle_levels"),
        ({"risk_limit": 1.0}, "risk_limit"),
        ({"v_max": 0.0}, "v_max"),
        ({"dt": -0.2}, "dt"),
        ({"horizon": 0}, "horizon"),
        ({"nlp": {"max_iter": -1}}, "nlp.max_iter"),
        ({"cma": {"population": 2}}, "cma.population"),
    ],
)
def test_bad_config_is_refused_by_name(settings, key):
    arguments = {"constants": CONSTANTS, "horizon": H, **settings}
    with pytest.raises(ValueError, match=rf"nmpc {key} "):
        (CMAESNMPC if "cma" in settings else IpoptNMPC)(**arguments)


@pytest.mark.parametrize(
    "name, change",
    [
        ("x0", lambda a: {**a, "x0": np.array([0.0, 0.0, np.nan, 1.0, 0.0])}),
        ("theta", lambda a: {**a, "theta": np.r_[THETA[:5], np.inf]}),
        ("steering", lambda a: {**a, "steering": np.zeros(H + 1)}),
        ("warm_start", lambda a: {**a, "warm_start": np.full(H, np.nan)}),
        ("query", lambda a: {**a, "query": lambda throttles: (np.ones((1, H)), np.zeros((1, H)))}),
    ],
)
def test_bad_inputs_raise(name, change):
    x0, steering = start(), np.zeros(H)
    arguments = {"x0": x0, "theta": THETA, "steering": steering, "query": query_for(x0, steering, growing)}
    with pytest.raises(ValueError, match=name):
        IpoptNMPC(CONSTANTS, H).solve(**change(arguments))


def test_a_warm_start_is_one_of_the_starts_and_never_makes_the_plan_worse():
    x0, steering = start(1.0), np.zeros(H)
    query = query_for(x0, steering, lambda v, t: 0.1 * np.exp(2.0 * (v - 1.5) ** 2))
    nmpc = IpoptNMPC(CONSTANTS, H)
    cold = nmpc.solve(x0, THETA, steering, query)
    nmpc.reset()
    warm = nmpc.solve(x0, THETA, steering, query, warm_start=cold.throttle)
    assert warm.objective >= cold.objective - 1e-9
    assert warm.iterations <= cold.iterations


@pytest.mark.parametrize("name", ["ipopt", "cmaes"])
def test_the_configs_build_the_nmpc(name):
    nmpc = instantiate(OmegaConf.load(CONF / f"{name}.yaml"), constants=CONSTANTS, horizon=H, dt=0.2, seed=0)
    assert isinstance(nmpc, ThrottleNMPC) and type(nmpc) is NMPC[name]
    x0, steering = start(), np.zeros(H)
    assert nmpc.solve(x0, THETA, steering, query_for(x0, steering, growing)).status == "ok"


def test_the_surrogate_recovers_a_quadratic_log_sigma_and_a_logistic_risk():
    rng = np.random.default_rng(0)
    speed = np.sort(rng.uniform(0.0, 3.0, (5, H)), axis=0)
    sigma = np.exp(0.3 - 0.8 * speed + 0.5 * speed**2)
    risk = 1.0 / (1.0 + np.exp(-(2.0 * speed - 3.0)))
    surrogate = SpeedSurrogate.fit(speed, sigma, risk, v_scale=3.0, ridge=1e-6)
    grid = np.linspace(0.0, 3.0, 7)[:, None] * np.ones(H)
    assert surrogate.sigma(grid) == pytest.approx(np.exp(0.3 - 0.8 * grid + 0.5 * grid**2), rel=1e-4)
    assert surrogate.risk(grid) == pytest.approx(1.0 / (1.0 + np.exp(-(2.0 * grid - 3.0))), rel=1e-4)


def test_the_surrogate_is_flat_when_every_level_implies_the_same_speed():
    speed = np.full((5, H), 1.2)
    sigma = np.linspace(0.1, 0.2, 5)[:, None] * np.ones(H)
    surrogate = SpeedSurrogate.fit(speed, sigma, np.full((5, H), 0.3), v_scale=3.0)
    assert np.all(np.isfinite(surrogate.log_sigma))
    at = np.array([[0.0] * H, [1.2] * H, [3.0] * H])
    assert surrogate.sigma(at) == pytest.approx(np.full((3, H), np.exp(np.log(sigma[:, 0]).mean())), rel=1e-3)
    assert surrogate.risk(at) == pytest.approx(np.full((3, H), 0.3), rel=1e-3)
