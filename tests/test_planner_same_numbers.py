"""The planner's speed-ups compute the same numbers as the plain code they replace, bit for bit."""

import cma
import numpy as np
import pytest
import torch
from cma.transformations import BoxConstraintsLinQuadTransformation
from hydra import compose, initialize_config_dir

from planner.control import optimizers
from planner.control.optimizers import CMAES, into_bounds
from planner.models.ensemble import keep_freed_memory
from tools.bench_suites.planning import ROOT, _dynamics_file, sim_observations

torch.set_num_threads(1)


def same(a, b) -> bool:
    """Exact equality of commands and diagnostics: arrays by value, dtype and shape, NaN equal to NaN."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return (
            a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
        )
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and a != a:
        return isinstance(b, float) and b != b
    return type(a) is type(b) and a == b


@pytest.mark.slow
def test_into_bounds_maps_every_row_as_cma_does():
    rng = np.random.default_rng(1)
    transform = BoxConstraintsLinQuadTransformation([[-1.0, 1.0]])
    for _ in range(300):
        rows, n = int(rng.integers(1, 70)), int(rng.integers(1, 25))
        population = rng.standard_normal((rows, n)) * rng.choice([0.1, 1.0, 3.0, 30.0]) + rng.choice(
            [0.0, 0.9]
        )
        expected = [np.asarray(transform(x, True)) for x in population]
        got = into_bounds(transform, population)
        assert all(np.array_equal(a, b) and a.dtype == b.dtype for a, b in zip(expected, got))
        # a row cma leaves alone is the population's own row, as in cma
        for i, (a, b) in enumerate(zip(expected, got)):
            assert np.shares_memory(b, population) == np.shares_memory(a, population[i])


@pytest.mark.slow
def test_cmaes_searches_as_with_cmas_own_ask(monkeypatch):
    rng = np.random.default_rng(2)
    targets = rng.uniform(-1.5, 1.5, (40, 10))

    def run() -> list:
        optimizer, x0, results = CMAES(population=32, iterations=5, seed=3), np.zeros(10), []
        for target in targets:
            result = optimizer.optimize(
                lambda p, target=target: ((p - target) ** 2).sum(1) + 0.1 * np.sin(7 * p).sum(1), x0
            )
            results.append((result.best, result.best_cost, result.best_cost_per_iteration, result.population))
            x0 = np.clip(np.r_[result.best[1:], result.best[-1:]], -1.0, 1.0)
        return results

    batched = run()
    monkeypatch.setattr(optimizers, "_BatchedCMA", cma.CMAEvolutionStrategy)
    assert same(batched, run())


def test_planning_keeps_freed_memory_on_glibc():
    import platform

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("glibc only")
    assert keep_freed_memory() and keep_freed_memory()  # set once, then reported


@pytest.mark.slow
def test_hybrid_planner_commands_and_diagnostics_equal_the_plain_paths(monkeypatch):
    """40 ticks on a recorded sim drive: every command and diagnostic equals those of cma's own ask and the
    stacked Bernoulli MI."""
    from hydra.utils import instantiate

    from planner.models import ensemble
    from planner.models.uncertainty import categorical_mi

    observations = sim_observations(0, 40)
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        node = compose(
            "drive",
            [
                f"checkpoint={ROOT / 'models/transformer_h10.pt'}",
                "planner=hybrid",
                "deadline_s=null",
                f"planner.dynamics={_dynamics_file()}",
                "planner.threads=1",
            ],
        ).planner

    def drive() -> list:
        planner = instantiate(node)
        ticks = []
        for observation in observations:
            command, diagnostics = planner.plan(observation)
            ticks.append(
                (
                    (command.steer, command.throttle),
                    {k: v for k, v in diagnostics.items() if not k.startswith("time_")},
                )
            )
        return ticks

    fast = drive()
    assert {d["status"] for _, d in fast} - {"safe_stop"}, (
        "the planner must drive for the comparison to mean anything"
    )
    monkeypatch.setattr(optimizers, "_BatchedCMA", cma.CMAEvolutionStrategy)
    monkeypatch.setitem(
        ensemble.UNCERTAINTY_TERMS,
        "collision_mi",
        lambda p: categorical_mi(torch.stack([p.collision, 1.0 - p.collision], dim=-1)),
    )
    plain = drive()
    assert [i for i, (a, b) in enumerate(zip(fast, plain)) if not same(a, b)] == []


def test_bernoulli_mi_equals_the_categorical_mi_of_both_outcomes():
    from planner.models.uncertainty import bernoulli_mi, categorical_mi

    gen = torch.Generator().manual_seed(5)
    for trial in range(400):
        shape = tuple(int(torch.randint(1, n, (1,), generator=gen)) for n in (7, 70, 25))
        p = torch.sigmoid(torch.randn(shape, generator=gen) * (0.5, 3.0, 10.0, 40.0)[trial % 4])
        p[..., 0] = 0.0 if trial % 3 == 0 else p[..., 0]  # saturated members too
        p[..., -1] = 1.0 if trial % 5 == 0 else p[..., -1]
        assert torch.equal(bernoulli_mi(p), categorical_mi(torch.stack([p, 1.0 - p], dim=-1)))
