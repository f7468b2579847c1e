"""Steering optimizers: each beats its warm start on known costs, repeats itself for a seed, stops on its
budget, keeps x0 and the arcs in its first population, stays in [-1, 1] and calls cost_fn once per iteration."""

import itertools
import math
import time
import types
from pathlib import Path

import cma
import hydra.utils
import numpy as np
import pytest
import yaml

from planner.control.optimizers import CEM, CMAES, MPPI, RandomShooting, _BatchedCMA, anchor_sequences

ROOT = Path(__file__).resolve().parents[1]
H = 10
ITERATIVE = {"cmaes": CMAES, "cem": CEM, "mppi": MPPI}
ALL = {**ITERATIVE, "random_shooting": RandomShooting}
TARGET = np.linspace(-0.8, 0.6, H)  # a smooth steering sequence none of the anchors is


def distance_to_target(population: np.ndarray) -> np.ndarray:
    return np.sum((population - TARGET) ** 2, axis=1)


class Recorder:
    """A cost function that keeps a copy of every population it is given."""

    def __init__(self, cost_fn=distance_to_target, sleep_s: float = 0.0) -> None:
        self.cost_fn, self.sleep_s, self.populations = cost_fn, sleep_s, []

    def __call__(self, population: np.ndarray) -> np.ndarray:
        self.populations.append(population.copy())
        time.sleep(self.sleep_s)
        return self.cost_fn(population)


@pytest.mark.parametrize("name", ALL)
def test_each_optimizer_beats_its_warm_start_on_a_target_sequence(name):
    x0 = np.zeros(H)
    result = ALL[name](seed=1).optimize(distance_to_target, x0)
    assert result.best_cost < 0.6 * distance_to_target(x0[None])[0]
    assert result.best_cost == pytest.approx(distance_to_target(result.best[None])[0])
    assert result.best_cost == min(result.best_cost_per_iteration)


@pytest.mark.parametrize("name", ITERATIVE)
def test_later_iterations_find_cheaper_sequences(name):
    result = ITERATIVE[name](iterations=10, seed=2).optimize(distance_to_target, np.zeros(H))
    assert result.iterations == 10 and result.stopped_by == "iterations"
    assert result.best_cost_per_iteration[-1] < 0.5 * result.best_cost_per_iteration[0]


@pytest.mark.parametrize("name", ALL)
def test_a_sharp_turn_is_found_from_a_straight_warm_start(name):
    """Only a hard left turn pays; the optimizer starts from straight ahead."""

    def hard_left(population):
        return np.where(population.mean(1) > 0.95, -population.mean(1), 1.0)

    result = ALL[name](seed=0).optimize(hard_left, np.zeros(H))
    assert result.best_cost == pytest.approx(-1.0) and np.allclose(result.best, 1.0)


@pytest.mark.parametrize("name", ALL)
def test_the_warm_start_is_never_lost(name):
    x0 = np.random.default_rng(3).uniform(-0.7, 0.7, H)
    result = ALL[name](seed=0).optimize(lambda p: np.abs(p - x0).sum(1), x0)
    assert result.best_cost == 0.0 and np.array_equal(result.best, x0)


@pytest.mark.parametrize("name", ALL)
def test_populations_hold_the_anchors_stay_in_bounds_and_cost_one_call_each(name):
    optimizer = ALL[name](seed=4)
    recorder = Recorder()
    x0 = np.clip(np.linspace(0.5, 1.2, H), -1.0, 1.0)  # touches the bound
    result = optimizer.optimize(recorder, x0)
    assert len(recorder.populations) == result.iterations == optimizer.iterations
    for population in recorder.populations:
        assert population.shape == (optimizer.population, H) and population.dtype == np.float64
        assert population.min() >= -1.0 and population.max() <= 1.0
    first = recorder.populations[0]
    for anchor in anchor_sequences(x0, optimizer.arcs):
        assert np.any(np.all(np.abs(first - anchor) < 1e-12, axis=1)), anchor
    assert result.evaluations == optimizer.population * result.iterations
    assert np.array_equal(result.population, recorder.populations[-1])
    assert np.array_equal(result.costs, distance_to_target(recorder.populations[-1]))


@pytest.mark.parametrize("name", ALL)
def test_the_same_seed_gives_the_same_search_and_reset_repeats_it(name):
    x0 = np.full(H, 0.2)
    a, b, c = ALL[name](seed=5), ALL[name](seed=5), ALL[name](seed=6)
    first = [a.optimize(distance_to_target, x0) for _ in range(2)]
    np.random.random(11)  # numpy's global state is none of the optimizers' business
    second = [b.optimize(distance_to_target, x0) for _ in range(2)]
    for r, s in zip(first, second):
        assert np.array_equal(r.population, s.population) and np.array_equal(r.best, s.best)
    assert not np.array_equal(first[0].population, first[1].population)  # the generator moved on
    a.reset()
    assert np.array_equal(a.optimize(distance_to_target, x0).population, first[0].population)
    assert not np.array_equal(c.optimize(distance_to_target, x0).population, first[0].population)


def test_cmaes_leaves_numpys_global_generator_alone():
    before = np.random.get_state()[1].copy()
    CMAES(seed=7).optimize(distance_to_target, np.zeros(H))
    assert np.array_equal(np.random.get_state()[1], before)


@pytest.mark.parametrize("name", ITERATIVE)
def test_a_zero_budget_runs_exactly_one_iteration(name):
    recorder = Recorder()
    result = ITERATIVE[name](iterations=5).optimize(recorder, np.zeros(H), budget_s=0.0)
    assert result.iterations == 1 == len(recorder.populations) and result.stopped_by == "budget"


@pytest.mark.parametrize("name", ITERATIVE)
def test_the_budget_stops_before_an_iteration_that_would_overrun(name):
    """Each call sleeps 30 ms, so after two iterations a third cannot fit in 75 ms."""
    recorder = Recorder(sleep_s=0.03)
    result = ITERATIVE[name](iterations=10).optimize(recorder, np.zeros(H), budget_s=0.075)
    assert result.stopped_by == "budget" and 1 <= result.iterations <= 2
    assert len(recorder.populations) == result.iterations


def test_random_shooting_is_one_population_whatever_the_budget():
    result = RandomShooting().optimize(distance_to_target, np.zeros(H), budget_s=0.0)
    assert result.iterations == 1 and result.stopped_by == "iterations"


def test_random_shooting_draws_the_sampling_planners_candidates():
    """Arcs, x0, then x0 plus cumulative N(0, steer_noise) walks from default_rng(seed), clipped."""
    x0 = np.linspace(-0.3, 0.3, H)
    result = RandomShooting(population=20, steer_noise=0.3, arcs=9, seed=8).optimize(distance_to_target, x0)
    walks = np.cumsum(np.random.default_rng(8).normal(0.0, 0.3, (10, H)), axis=1)
    assert np.array_equal(result.population[:9], np.repeat(np.linspace(-1, 1, 9)[:, None], H, axis=1))
    assert np.array_equal(result.population[9], x0)
    assert np.allclose(result.population[10:], np.clip(x0 + walks, -1.0, 1.0))


@pytest.mark.parametrize("name", ALL)
def test_each_config_builds_its_optimizer(name):
    cfg = yaml.safe_load((ROOT / "conf" / "planner" / "optimizer" / f"{name}.yaml").read_text())
    optimizer = hydra.utils.instantiate(cfg)
    assert type(optimizer) is ALL[name] and optimizer.seed == 0
    assert optimizer.optimize(distance_to_target, np.zeros(H)).iterations == optimizer.iterations


@pytest.mark.parametrize(
    "cls, kwargs, key",
    [
        (CMAES, {"population": 6}, "population"),
        (CMAES, {"arcs": 4}, "arcs"),
        (CMAES, {"iterations": 0}, "iterations"),
        (CMAES, {"sigma0": 0.0}, "sigma0"),
        (CEM, {"elite_fraction": 0.0}, "elite_fraction"),
        (CEM, {"alpha": 1.0}, "alpha"),
        (CEM, {"initial_std": -1.0}, "initial_std"),
        (MPPI, {"temperature": 0.0}, "temperature"),
        (MPPI, {"smoothing": 0.0}, "smoothing"),
        (MPPI, {"noise_std": 0.0}, "noise_std"),
        (RandomShooting, {"steer_noise": 0.0}, "steer_noise"),
    ],
)
def test_bad_settings_are_refused_by_name(cls, kwargs, key):
    with pytest.raises(ValueError, match=key):
        cls(**kwargs)


@pytest.mark.parametrize(
    "cost_fn, x0, budget_s, message",
    [
        (lambda p: np.zeros(len(p) - 1), np.zeros(H), None, "shape"),
        (lambda p: np.full(len(p), np.nan), np.zeros(H), None, "non-finite"),
        (distance_to_target, np.full(H, 1.5), None, "x0"),
        (distance_to_target, np.zeros((2, H)), None, "x0"),
        (distance_to_target, np.zeros(H), -1.0, "budget_s"),
    ],
)
def test_bad_calls_are_refused(cost_fn, x0, budget_s, message):
    with pytest.raises(ValueError, match=message):
        CEM().optimize(cost_fn, x0, budget_s)


def wavy_cost(target: np.ndarray):
    """A cost with many local minima around `target`, for searches that exercise cma's whole update."""
    return lambda p: ((p - target) ** 2).sum(1) + 0.3 * np.sin(5 * p).sum(1)


def plain_cma_search(x0: np.ndarray, cost_fn, optimizer: CMAES, randn) -> tuple[list[np.ndarray], object]:
    """What `CMAES._search` asks, and the strategy after it, from a plain `cma.CMAEvolutionStrategy` built
    from cma's own options."""
    options = {"bounds": [-1.0, 1.0], "popsize": optimizer.population, "seed": math.nan, "randn": randn}
    es = cma.CMAEvolutionStrategy(
        x0, optimizer.sigma0, {**options, "verbose": -9, "verb_log": 0, "verb_disp": 0}
    )
    es.inject([es.boundary_handler.inverse(a) for a in anchor_sequences(x0, optimizer.arcs)], force=True)
    populations = []
    for _ in range(optimizer.iterations):
        asked = es.ask()
        populations.append(np.array(asked))
        if len(populations) < optimizer.iterations:
            es.tell(asked, cost_fn(populations[-1]).tolist())
    return populations, es


# how the optimizer's strategy may differ from plain cma's: it is handed cma's evaluated options, not the
# few given (`inopts`), and draws from its own generator (equal draws); and the wall clocks
EXPECTED_DIFFERENCES = ("es.inputargs['inopts']", "es.opts['randn']", "es.timer.", "es.logger.timer_")


@pytest.mark.parametrize("iterations", [3, 6])
def test_cmaes_asks_and_finds_exactly_what_plain_cma_does(iterations, monkeypatch):
    """Ticks at population 64, horizon 20 from warm starts inside and on the bounds: every population, the
    result and the strategy's whole state after the search equal plain cma's, bit for bit (same options,
    anchors and random draws)."""
    rng = np.random.default_rng(11)
    optimizer = CMAES(population=64, iterations=iterations, seed=9)
    reference = np.random.default_rng(9)
    template, strategies = optimizer._template(20), []
    restart = template.restarted

    def kept_restart(x0: np.ndarray):
        strategies.append(restart(x0))
        return strategies[-1]

    monkeypatch.setattr(template, "restarted", kept_restart)
    x0 = np.zeros(20)
    for tick in range(8):
        cost_fn = wavy_cost(rng.uniform(-1.5, 1.5, 20))
        recorder = Recorder(cost_fn)
        result = optimizer.optimize(recorder, x0)
        plain, es = plain_cma_search(x0, cost_fn, optimizer, lambda *shape: reference.standard_normal(shape))
        assert len(recorder.populations) == len(plain) == iterations
        for got, expected in zip(recorder.populations, plain):
            assert got.dtype == expected.dtype and np.array_equal(got, expected), tick
        costs = [cost_fn(p) for p in plain]
        i, j = min(((i, int(np.argmin(c))) for i, c in enumerate(costs)), key=lambda ij: costs[ij[0]][ij[1]])
        assert np.array_equal(result.best, plain[i][j]) and result.best_cost == costs[i][j]
        assert result.best_cost_per_iteration == [float(c.min()) for c in costs]
        differences = state_differences(es, strategies[-1])
        assert [d for d in differences if not d.startswith(EXPECTED_DIFFERENCES)] == [], tick
        x0 = np.clip(np.r_[result.best[1:], result.best[-1:]], -1.0, 1.0)
        if tick % 3 == 2:
            x0 = np.clip(2 * x0, -1.0, 1.0)  # some steps on the bounds


def cma_class(obj) -> type:
    """The class of obj, or for a subclass this project defines (overriding methods only), the class it extends."""
    return next(c for c in type(obj).__mro__ if not c.__module__.startswith("planner."))


def same_array(a: np.ndarray, b: np.ndarray, arrays: list | None) -> bool:
    """Equal dtype, shape and values; with `arrays` (collecting the pairs), the same layout too."""
    if (a.dtype, a.shape) != (b.dtype, b.shape) or not np.array_equal(a, b, equal_nan=True):
        return False
    if arrays is None:
        return True
    arrays.append((a, b))
    return (a.strides, a.flags.writeable) == (b.strides, b.flags.writeable)


def state_differences(
    a, b, path: str = "es", seen: dict | None = None, arrays: list | None = None
) -> list[str]:
    """Paths where two object graphs differ: a value, a class, which objects are one object, or (when `arrays`
    collects the array pairs met, to compare which share memory) an array's layout."""
    seen = {} if seen is None else seen  # ("a", id) -> the b met with that a, ("b", id) -> the a
    if isinstance(a, (int, float, str, bytes, type(None), np.generic)):
        return [] if type(a) is type(b) and (a == b or (a != a and b != b)) else [path]
    if ("a", id(a)) in seen or ("b", id(b)) in seen:
        met = seen.get(("a", id(a))) is b and seen.get(("b", id(b))) is a
        return [] if met else [f"{path} (shared differently)"]
    seen["a", id(a)], seen["b", id(b)] = b, a
    if a is b:  # an object outside both strategies, such as the optimizer's randn
        return []
    if cma_class(a) is not cma_class(b):
        return [path]
    if isinstance(a, np.ndarray):
        return [] if same_array(a, b, arrays) else [path]
    if isinstance(a, (types.FunctionType, types.BuiltinFunctionType, types.MethodType, type)):
        return [path]  # distinct functions or classes
    if isinstance(a, (set, frozenset)):
        return [] if a == b else [path]
    if isinstance(a, (list, tuple, dict)) and (
        len(a) != len(b) or isinstance(a, dict) and list(a) != list(b)
    ):
        return [path]
    items = a.items() if isinstance(a, dict) else enumerate(a) if isinstance(a, (list, tuple)) else []
    differences = [d for k, x in items for d in state_differences(x, b[k], f"{path}[{k!r}]", seen, arrays)]
    if hasattr(a, "__dict__"):
        differences += [f"{path} (attributes)"] if vars(a).keys() != vars(b).keys() else []
        differences += [
            d
            for k, x in vars(a).items()
            for d in state_differences(x, vars(b).get(k), f"{path}.{k}", seen, arrays)
        ]
    elif not isinstance(a, (list, tuple, dict)):
        differences.append(path)  # an object this comparison cannot look into
    return differences


def test_a_restarted_template_is_a_fresh_construction():
    """cma's whole state right after construction at x0: the restarted copy has it (its wall clocks aside),
    arrays with the same layout and the same arrays sharing memory."""
    optimizer = CMAES(population=64)
    for x0 in [np.zeros(20), np.linspace(-1.0, 1.0, 20), np.full(20, 0.37)]:
        fresh = _BatchedCMA(x0, optimizer.sigma0, optimizer._cma_options(20))
        arrays: list = []
        differences = state_differences(fresh, optimizer._template(20).restarted(x0), arrays=arrays)
        assert [d for d in differences if ".timer_" not in d] == [] and len(arrays) > 10
        for (a, b), (c, d) in itertools.combinations(arrays, 2):
            assert np.shares_memory(a, c) == np.shares_memory(b, d)
