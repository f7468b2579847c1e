"""Steering optimizers behind one interface: CMA-ES (the default), CEM, MPPI and random shooting.

Each minimises a batched cost over steering sequences in [-1, 1]: `cost_fn` maps a whole
population (P, H) to costs (P,) in one call (one ensemble call), so an optimizer calls it once
per iteration. The first population always holds constant arcs over [-1, 1] and the warm start
x0, so a warm start is never lost and a sharp turn is always considered. The result is the
cheapest sequence evaluated in the call. A wall-clock budget stops the search before an
iteration that would overrun it, estimated from the previous iteration's duration.
"""

from __future__ import annotations

import io
import math
import pickle
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any

import cma
import numpy as np
from cma import evolution_strategy as cma_es
from cma import sampler as cma_sampler
from cma.boundary_handler import BoundTransform
from cma.logger import CMADataLogger
from cma.transformations import BoxConstraintsLinQuadTransformation, GenoPheno
from cma.utilities import utils as cma_utils

CostFn = Callable[[np.ndarray], np.ndarray]
Search = Generator[np.ndarray, np.ndarray, None]  # yields populations (P, H), is sent their costs (P,)


@dataclass
class OptimizerResult:
    """One `optimize` call: the cheapest sequence found, the search's effort, and its last population for logs."""

    best: np.ndarray  # (H,) cheapest evaluated steering sequence
    best_cost: float
    iterations: int  # populations evaluated
    evaluations: int  # sequences evaluated over all iterations
    elapsed_s: float  # wall clock of the whole call, setup included
    stopped_by: str  # "iterations" (all ran) or "budget" (the next one would have overrun)
    best_cost_per_iteration: list[float]  # cheapest cost within each iteration's population
    population: np.ndarray  # (P, H) the last population
    costs: np.ndarray  # (P,) its costs


def anchor_sequences(x0: np.ndarray, arcs: int) -> np.ndarray:
    """(arcs + 1, H): `arcs` constant steering sequences evenly over [-1, 1], then x0 (the sampling planner's order)."""
    constant = np.repeat(np.linspace(-1.0, 1.0, arcs)[:, None], len(x0), axis=1)
    return np.vstack([constant, x0[None]])


def _warm_start(x0: np.ndarray) -> np.ndarray:
    """x0 as a float64 (H,) sequence; a malformed warm start is a caller's bug, refused by name."""
    x0 = np.array(x0, dtype=np.float64)
    if x0.ndim != 1 or x0.size == 0:
        raise ValueError(f"x0 must be a steering sequence of shape (H,), got shape {x0.shape}")
    if not np.all(np.isfinite(x0)) or np.abs(x0).max() > 1.0:
        raise ValueError(f"x0 must be finite and within [-1, 1], got {x0}")
    return x0


def _evaluate(cost_fn: CostFn, population: np.ndarray) -> np.ndarray:
    """Costs (P,) of a population from one cost_fn call; a wrong shape or a non-finite cost is refused."""
    costs = np.asarray(cost_fn(population), dtype=np.float64)
    if costs.shape != (len(population),):
        raise ValueError(f"cost_fn must return costs of shape ({len(population)},), got shape {costs.shape}")
    if not np.all(np.isfinite(costs)):
        raise ValueError(
            f"cost_fn returned non-finite costs at rows {np.flatnonzero(~np.isfinite(costs)).tolist()}"
        )
    return costs


class TrajectoryOptimizer(ABC):
    """Minimise cost_fn over steering sequences in [-1, 1], one batched cost_fn call per iteration.

    Subclasses implement `_search(x0)`: a generator that yields a population, is sent its costs,
    and yields the next one. The base class runs it, keeps the cheapest sequence and applies the budget.
    """

    def __init__(self, population: int, iterations: int, arcs: int, seed: int) -> None:
        """`arcs` odd and >= 3 (so -1, 0 and +1 are among them); `population` leaves room for sampled rows."""
        if not (isinstance(arcs, int) and arcs >= 3 and arcs % 2 == 1):
            raise ValueError(
                f"arcs must be an odd integer >= 3 (so -1, 0 and +1 are among them), got {arcs!r}"
            )
        if not (isinstance(population, int) and population >= arcs + 2):
            raise ValueError(f"population must be an integer >= arcs + 2 = {arcs + 2}, got {population!r}")
        if not (isinstance(iterations, int) and iterations >= 1):
            raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
        self.population, self.iterations, self.arcs, self.seed = population, iterations, arcs, int(seed)
        self.reset()

    def reset(self) -> None:
        """Reseed the generator: the next calls repeat the calls made after construction."""
        self.rng = np.random.default_rng(self.seed)

    def optimize(self, cost_fn: CostFn, x0: np.ndarray, budget_s: float | None = None) -> OptimizerResult:
        """Search from the warm start x0 (H,); with `budget_s`, start no iteration predicted to end past it.

        The first iteration always runs (budget 0 gives exactly one); the prediction for the next
        iteration is the duration of the last one (the first one's includes the setup).
        """
        if budget_s is not None and not budget_s >= 0:
            raise ValueError(f"budget_s must be None or >= 0, got {budget_s}")
        start = time.perf_counter()
        search = self._search(_warm_start(x0))
        population = next(search)
        mark = start
        best, best_cost, per_iteration, evaluations = None, math.inf, [], 0
        stopped_by = "iterations"
        while True:
            costs = _evaluate(cost_fn, population)
            evaluations += len(costs)
            i = int(np.argmin(costs))
            per_iteration.append(float(costs[i]))
            if costs[i] < best_cost:
                best, best_cost = population[i].copy(), float(costs[i])
            now = time.perf_counter()
            last, mark = now - mark, now
            if len(per_iteration) == self.iterations:
                break
            if budget_s is not None and (now - start) + last > budget_s:
                stopped_by = "budget"
                break
            population = search.send(costs)
        search.close()
        assert best is not None  # _evaluate refuses non-finite costs: the first population beat math.inf
        return OptimizerResult(
            best,
            best_cost,
            len(per_iteration),
            evaluations,
            time.perf_counter() - start,
            stopped_by,
            per_iteration,
            population,
            costs,
        )

    @abstractmethod
    def _search(self, x0: np.ndarray) -> Search:
        """Yield populations (P, H) within [-1, 1], the first holding `anchor_sequences(x0, arcs)`; receive costs."""


def into_bounds(transform: BoxConstraintsLinQuadTransformation, population: np.ndarray) -> list[np.ndarray]:
    """cma's bound transform (`BoxConstraintsLinQuadTransformation.__call__`) of every row (P, N) in one numpy pass.

    The same elementwise operations in the same order as cma's per-row call, so the same numbers;
    a row it leaves alone is returned as a view of `population`, as cma returns the row itself.
    """
    if len(transform._lb) != population.shape[1]:
        transform.initialize(population.shape[1])
    lb, ub, al, au = transform._lb, transform._ub, transform._al, transform._au
    y, changed = population, np.zeros(len(population), dtype=bool)

    def step(mask: np.ndarray, value: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """y with value(y) where mask (evaluated only when some element needs it)."""
        nonlocal changed
        if not mask.any():
            return y
        changed |= mask.any(axis=1)
        return np.where(mask, value(y), y)

    period, start = (
        2 * (ub - lb + al + au),
        lb - 2 * al - (ub - lb) / 2.0,
    )  # far outside: shifted by whole periods
    y = step(
        (y < start) | (y > ub + 2 * au + (ub - lb) / 2.0), lambda y: y - period * ((y - start) // period)
    )
    y = step(y > ub + au, lambda y: y - 2 * (y - ub - au))
    y = step(y < lb - al, lambda y: y + 2 * (lb - al - y))
    y = step(y < lb + al, lambda y: lb + (y - (lb - al)) ** 2 / 4 / al)
    y = step(y > ub - au, lambda y: ub - (y - (ub + au)) ** 2 / 4 / au)
    return [y[i] if changed[i] else population[i] for i in range(len(population))]


def from_bounds(transform: BoxConstraintsLinQuadTransformation, population: np.ndarray) -> np.ndarray:
    """cma's inverse bound transform (`BoundTransform.inverse`, one `_inverse_i` per element) of every row (P, N).

    cma computes each element in numpy scalars; here the subtractions and products run elementwise on
    arrays (the same IEEE operations in the same order) and only the square roots stay the numpy
    scalars' `** 0.5` cma takes, so the same numbers. An element outside the bounds is refused, as
    cma refuses it.
    """
    index = np.minimum(np.arange(population.shape[1]), len(transform.bounds) - 1)  # cma's `_index`
    lb, ub, al, au = (
        np.asarray(v)[index] for v in (transform._lb, transform._ub, transform._al, transform._au)
    )
    y = population
    if not np.all((lb <= y) & (y <= ub)):
        raise ValueError("argument of inverse must be within the given bounds")
    lower = y < lb + al
    upper = ~lower & ~(y < ub - au)
    x = np.array(y, dtype=np.float64)
    x[lower] = np.broadcast_to(lb - al, y.shape)[lower] + 2 * _roots((al * (y - lb))[lower])
    x[upper] = np.broadcast_to(ub + au, y.shape)[upper] - 2 * _roots((au * (ub - y))[upper])
    return x


def _roots(values: np.ndarray) -> np.ndarray:
    """`value ** 0.5` of each element as a numpy scalar, as cma takes it (an array's `** 0.5` is `np.sqrt`)."""
    return np.array([v**0.5 for v in values], dtype=np.float64)


_IMMUTABLE = (type(None), bool, int, float, str)  # option values pickling copies as they are


class StrategyTemplate:
    """A never-asked cma strategy kept frozen (pickled); `restarted(x0)` equals a fresh construction at x0.

    cma's construction (~2 ms, mostly evaluating its options) depends on x0 only through `x0`, the
    mean (`mean`, `mean0`, `mean_after_tell`, the stagnation tracker's reference to it) and the
    record `inputargs`; the rest is a function of the dimension, sigma0 and the options. So an
    unpickled copy with those set as construction sets them is the fresh strategy, once `dC` is
    again construction's view into the sampler's covariance and the copy has a logger of its own
    (constructed, ~10 us). The options' values stay the very objects the options hold (the
    optimizer's `randn` among them), as in every construction from them; the warnings filter
    construction adds is the template's.
    """

    def __init__(self, es: cma.CMAEvolutionStrategy) -> None:
        """Freeze `es`, which must never have been asked and have no genotype-phenotype transformation."""
        if es.countiter or es.number_of_solutions_asked or not es.gp.isidentity:
            raise ValueError(
                "a template is a never-asked strategy without a genotype-phenotype transformation"
            )
        self.shared = {id(v): v for v in es.inopts.values() if not isinstance(v, _IMMUTABLE)}
        logger, es.logger = es.logger, None  # each copy gets its own, constructed as cma constructs it
        frozen = io.BytesIO()
        _SharingPickler(frozen, self.shared).dump(es)
        es.logger = logger
        self.frozen = frozen.getvalue()

    def restarted(self, x0: np.ndarray) -> cma.CMAEvolutionStrategy:
        """A fresh copy of the template with its mean at x0, set as cma's construction sets it."""
        es = _SharingUnpickler(io.BytesIO(self.frozen), self.shared).load()
        es.inputargs["x0"] = x0
        es._set_x0(x0)
        es.mean = es.gp.geno(np.array(es.x0, copy=True), from_bounds=es.boundary_handler.inverse, copy=False)
        es.mean_after_tell = np.array(es.mean, copy=True)
        es.mean0 = np.array(es.mean, copy=True)
        es._stoptolxstagnation.x = es.mean
        es.dC = es.sm.variances  # construction's view of the covariance diagonal, which pickling copies
        es.logger = CMADataLogger(
            es.opts["verb_filenameprefix"],
            modulo=es.opts["verb_log"],
            expensive_modulo=es.opts["verb_log_expensive"],
        ).register(es)
        cma_utils.global_verbosity = es.opts["verbose"]  # construction's module-level setting
        return es


class _SharingPickler(pickle.Pickler):
    """A pickler that refers to the `shared` objects (by id) instead of copying them."""

    def __init__(self, file: io.BytesIO, shared: dict[int, Any]) -> None:
        """`shared`: the objects by their id."""
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self.shared = shared

    def persistent_id(self, obj: Any) -> int | None:
        """The id of a shared object, None (pickle it) for any other."""
        return id(obj) if id(obj) in self.shared else None


class _SharingUnpickler(pickle.Unpickler):
    """The unpickler of `_SharingPickler`: a shared object's id gives the object itself."""

    def __init__(self, file: io.BytesIO, shared: dict[int, Any]) -> None:
        """`shared`: the objects by their id, as given to the pickler."""
        super().__init__(file)
        self.shared = shared

    def persistent_load(self, pid: Any) -> Any:
        """The shared object of that id."""
        return self.shared[pid]


class _SentSolutions(cma_es._CMASolutionDict_functional):
    """cma's archive of asked solutions (`sent_solutions`) with its per-row Python calls cut, its content the same.

    `tell` reads each told solution's genotype from it and pops it, `ask` inserts every row: these
    do what cma's `key`, `pop` and `insert` do, a solution hashed once per operation.
    """

    def key(self, x: Any) -> Any:
        """cma's key, `hash(x.tobytes())` for an array, without its type dispatch for the array case."""
        return hash(x.tobytes()) if type(x) is np.ndarray else super().key(x)

    def pop(self, key: Any, *default: Any) -> Any:
        """MutableMapping's `pop` (`self[key]`, then `del self[key]`) with the solution hashed once."""
        hashed = self.key(key)
        if hashed not in self.data:
            if default:
                return default[0]
            raise KeyError(key)
        value = self.data[hashed]
        self._delete(hashed)
        return value

    def _delete(self, hashed: int) -> None:
        """`SolutionDict.__delitem__` of a solution's hash: the entry stacked under it comes back, or it goes."""
        same_key = self.data_with_same_key
        if hashed in same_key:
            stack = same_key[hashed]
            self.data[hashed] = same_key.pop(hashed)[0] if len(stack) == 1 else stack.pop(-1)
        elif hashed in self.data:
            self._unhashed_keys.pop(hashed, None)
            del self.data[hashed]

    def __getitem__(self, key: Any) -> Any:
        """cma's `self.data[self.key(key)]`, the array case without a call of `key`."""
        return self.data[hash(key.tobytes()) if type(key) is np.ndarray else self.key(key)]

    def insert_population(self, phenos: list[np.ndarray], genos: np.ndarray, iteration: int) -> None:
        """`insert(pheno, geno=geno, iteration=iteration)` of each row in turn, the rows after the first inlined.

        The first insert does cma's bookkeeping of a new iteration (truncation, counters); for the
        others, of the same iteration, cma's insert only counts the row and stores its entry with
        `SolutionDict.__setitem__` (an equal solution stacked under the same key), as here.
        """
        if self.behave_as_queue:
            raise ValueError("insert_population stores as a stack, as cma's archive of sent solutions does")
        self.insert(phenos[0], geno=genos[0], iteration=iteration)
        data, same_key, unhashed = self.data, self.data_with_same_key, self._unhashed_keys
        for pheno, geno in zip(phenos[1:], genos[1:]):
            self.last_solution_index += 1
            hashed = self.key(pheno)
            unhashed[hashed] = pheno
            if hashed in same_key:
                same_key[hashed] += [data[hashed]]
            elif hashed in data:
                same_key[hashed] = [data[hashed]]
            data[hashed] = {"pheno": pheno, "geno": geno, "iteration": iteration}


class _BatchedGaussFullSampler(cma_sampler.GaussFullSampler):
    """cma's full-covariance sampler whose `update` normalises its negatively weighted vectors all at once."""

    def update(self, vectors: Any, weights: Any, c1_times_delta_hsigma: float = 0) -> None:
        """cma's `update`, its loop over the negative weights batched; the same numbers.

        cma scales each negative weight by dimension / (norm + 1e-9)**2, with the Mahalanobis norm
        `sum((np.dot(B.T, v) / D)**2)**0.5` of its vector: here `np.dot(B.T, v)` is still taken vector
        by vector (a matrix product may round differently), the divisions, squares and the sum's
        left-to-right additions (column by column) run on the stacked vectors, and the powers of
        scalars stay numpy scalars' as in cma. Each weight's scaling depends on its vector alone.
        """
        weights = np.array(weights, copy=True)
        vectors = np.asarray(vectors)
        assert np.isfinite(vectors[0][0])
        assert len(weights) == len(vectors)
        self.C *= 1 + c1_times_delta_hsigma - sum(weights)
        negative = np.nonzero(weights < 0)[0]
        if len(negative):
            squares = (np.array([np.dot(self.B.T, vectors[k]) for k in negative]) / self.D) ** 2
            sums = 0 + squares[:, 0]  # builtin sum's start and additions, one column at a time
            for column in squares.T[1:]:
                sums = sums + column
            norms = _roots(sums)
            assert np.all(np.isfinite(norms))
            weights[negative] *= vectors.shape[1] / np.array([(n + 1e-9) ** 2 for n in norms])
            assert np.all(np.isfinite(weights[negative]))
        self.C += np.dot(weights * vectors.T, vectors)
        self.count_tell += 1


class _ArchivedGenoPheno(GenoPheno):
    """cma's genotype-phenotype map whose `geno` returns an archived genotype without cma's per-call set-up."""

    def geno(
        self,
        y: Any,
        from_bounds: Callable[..., Any] | None = None,
        copy: bool = True,
        repair: Callable[..., Any] | None = None,
        archive: Any = None,
    ) -> Any:
        """cma's `geno`; a genotype a `_SentSolutions` holds for y in the current iteration is returned directly.

        cma looks y up in the archive first and returns the genotype found as it is, unless the entry
        is of an earlier iteration (then repaired); every other case is cma's own call.
        """
        if type(archive) is _SentSolutions:
            entry = archive.data.get(archive.key(y))
            geno = entry.get("geno") if type(entry) is dict else None
            if geno is not None and not entry["iteration"] < archive.last_iteration:
                return geno
        return super().geno(y, from_bounds, copy, repair, archive)


class _BatchedCMA(cma.CMAEvolutionStrategy):
    """cma's strategy with its per-row Python work batched, the numbers the same as cma's own.

    `ask` maps the whole population into the bounds at once (`into_bounds`; cma maps it one row at a
    time, 3-5 ms of a planning tick at population 32-64) and archives it in one call (`_SentSolutions`).
    `tell` is cma's: the archive, the sampler's update and the genotype look-up it calls are batched
    or shortened, and two of its helpers skip work that changes nothing. Options `ask` does not cover
    (a gradient, another transform) take cma's path.
    """

    sent_solutions: Any  # cma's archive of the solutions asked and not yet told

    def __init__(
        self, x0: Any, sigma0: float, inopts: dict | None = None, options: dict | None = None
    ) -> None:
        """cma's construction; its (empty) archive of asked solutions a `_SentSolutions`.

        The sampler and the genotype-phenotype map stay the objects cma built, their classes the
        subclasses that override one method each (`update`, `geno`).
        """
        super().__init__(x0, sigma0, inopts, options)
        if type(self.sent_solutions) is cma_es._CMASolutionDict_functional and not self.sent_solutions:
            self.sent_solutions = _SentSolutions()
        if type(self.sm) is cma_sampler.GaussFullSampler:
            self.sm.__class__ = _BatchedGaussFullSampler
        if type(self.gp) is GenoPheno:
            self.gp.__class__ = _ArchivedGenoPheno

    def ask(
        self,
        number: int | None = None,
        xmean: np.ndarray | None = None,
        sigma_fac: float = 1,
        gradf: Callable[..., Any] | None = None,
        args: tuple = (),
        **kwargs: Any,
    ) -> list[np.ndarray]:
        """cma's `ask`, the bound transform batched; the same solutions, archived as cma archives them."""
        handler = self.boundary_handler
        if not (
            gradf is None
            and self.gp.isidentity
            and self.gp.fixed_values is None
            and type(handler) is BoundTransform
            and handler.bounds is not None
            and not (handler.bounds[0] is None and handler.bounds[1] is None)
            and type(handler.bounds_tf) is BoxConstraintsLinQuadTransformation
            and type(self.sent_solutions) is _SentSolutions
        ):
            return super().ask(number, xmean, sigma_fac, gradf, args, **kwargs)
        assert self.countiter >= 0
        if self.countiter == 0:
            self.timer = cma_utils.ElapsedWCTime()
        else:
            self.timer.tic  # noqa: B018 -- a property of cma's timer that starts the lap, as cma's own ask() reads it
        pop_geno = self.ask_geno(number, xmean, sigma_fac, **kwargs)
        if not (isinstance(pop_geno, np.ndarray) and pop_geno.ndim == 2 and pop_geno.dtype == np.float64):
            pop_pheno = [
                self.gp.pheno(x, copy=True, into_bounds=self.boundary_handler.repair) for x in pop_geno
            ]
        else:
            pop_pheno = into_bounds(self.boundary_handler.bounds_tf, pop_geno)
        self.sent_solutions.insert_population(pop_pheno, pop_geno, self.countiter)
        self._round_integer_variables.round_population(pop_pheno)
        return pop_pheno

    def _clean_injected_solutions_archive(self, pop: np.ndarray) -> list[int]:
        """cma's, offered only the rows its archive of injected solutions holds; indices into `pop` as cma's.

        cma pops every row of `pop` from that archive and passes over those it does not hold (a
        KeyError each): popping never adds an entry, so the rows held beforehand are all it finds.
        """
        archive = self._injected_solutions_archive
        held = [i for i, x in enumerate(pop) if archive.key(x) in archive.data] if archive.data else []
        return [held[j] for j in super()._clean_injected_solutions_archive([pop[i] for i in held])]

    def _stds_into_limits(self, warn: bool = False) -> None:
        """cma's, skipped when it would change nothing: no std outside its limits and no sigma_vec to redistribute.

        cma's loop acts only on a coordinate whose std is below `minstd` or above `maxstd` (times its
        early-iteration factor), tested here with the same comparisons on the whole vector.
        """
        minstd, maxstd = self.opts["minstd"], self.opts["maxstd"]
        is_min, is_max = np.any(minstd > 0), np.any(np.isfinite(maxstd))
        if not is_min and not is_max:
            return
        stds = self.stds
        factor = np.exp(1e-4) if self.countiter <= 2 else 1
        outside = (is_min & (stds < minstd)) | (is_max & (stds > maxstd * factor))
        if outside.any() or np.min(self.sigma_vec) > cma_es._redistribute_sigma_vec_above > 1:
            super()._stds_into_limits(warn)


class CMAES(TrajectoryOptimizer):
    """CMA-ES (the `cma` package, ask/tell) with bounds [-1, 1], mean started at x0.

    The anchors are injected into the first generation (`inject(force=True)`), so cma's own
    update sees them. Sampling draws from this optimizer's Generator (cma's `randn` option), so
    a seed fixes the search and numpy's global random state is never touched. Each call starts
    from a copy of a strategy constructed once per horizon (`StrategyTemplate`), which is what a
    construction at x0 would give.
    """

    def __init__(
        self, population: int = 32, iterations: int = 3, sigma0: float = 0.4, arcs: int = 5, seed: int = 0
    ) -> None:
        """`sigma0`: initial step size in steering units (the bounds span 2)."""
        if not sigma0 > 0:
            raise ValueError(f"sigma0 must be positive, got {sigma0}")
        self.sigma0 = float(sigma0)
        self._options: dict[int, dict] = {}
        self._templates: dict[int, StrategyTemplate] = {}
        super().__init__(population, iterations, arcs, seed)

    def _randn(self, *shape: int) -> np.ndarray:
        """cma's standard normal sampler, drawn from this optimizer's Generator."""
        return self.rng.standard_normal(shape)

    def _cma_options(self, horizon: int) -> dict:
        """cma's options for a horizon, evaluated once (cma would re-evaluate its string defaults per construction)."""
        if horizon not in self._options:
            options = cma.CMAOptions(
                {
                    "bounds": [-1.0, 1.0],
                    "popsize": self.population,
                    "seed": math.nan,
                    "randn": self._randn,  # nan: cma must not seed numpy's global generator
                    "verbose": -9,
                    "verb_log": 0,
                    "verb_disp": 0,  # no output, no outcmaes/ files
                }
            ).complement()
            options.evalall({"N": horizon})
            self._options[horizon] = dict(options)
        return dict(self._options[horizon])

    def _template(self, horizon: int) -> StrategyTemplate:
        """The strategy of a horizon, constructed once (cma's construction costs ~2 ms) and restarted per call."""
        if horizon not in self._templates:
            es = _BatchedCMA(np.zeros(horizon), self.sigma0, self._cma_options(horizon))
            self._templates[horizon] = StrategyTemplate(es)
        return self._templates[horizon]

    def _search(self, x0: np.ndarray) -> Search:
        """cma ask/tell from mean x0; the first generation starts with the injected anchors."""
        es = self._template(len(x0)).restarted(x0)
        es.inject(
            list(from_bounds(es.boundary_handler.bounds_tf, anchor_sequences(x0, self.arcs))), force=True
        )
        while True:
            asked = es.ask()
            costs = yield np.array(asked)
            es.tell(asked, costs.tolist())


class CEM(TrajectoryOptimizer):
    """Cross-entropy method (mbrl-lib style): a diagonal Gaussian refit to the elites with smoothing.

    Samples are clipped to [-1, 1]. Every population after the first holds the current mean as row 0,
    so the distribution's centre is itself a candidate.
    """

    def __init__(
        self,
        population: int = 32,
        iterations: int = 3,
        elite_fraction: float = 0.125,
        alpha: float = 0.1,
        initial_std: float = 0.5,
        min_std: float = 0.05,
        arcs: int = 5,
        seed: int = 0,
    ) -> None:
        """`alpha` is the weight kept on the old mean and std at each refit; `min_std` floors the std."""
        if not 0.0 < elite_fraction <= 1.0:
            raise ValueError(f"elite_fraction must be in (0, 1], got {elite_fraction}")
        if not 0.0 <= alpha < 1.0:
            raise ValueError(f"alpha must be in [0, 1), got {alpha}")
        if not (initial_std > 0 and min_std >= 0):
            raise ValueError(
                f"initial_std must be positive and min_std non-negative, got {initial_std}, {min_std}"
            )
        self.elites = max(1, round(elite_fraction * population))
        self.alpha, self.initial_std, self.min_std = float(alpha), float(initial_std), float(min_std)
        super().__init__(population, iterations, arcs, seed)

    def _search(self, x0: np.ndarray) -> Search:
        """Sample around the mean, refit mean and std to the cheapest `elites` rows."""
        mean, std = x0.copy(), np.full_like(x0, self.initial_std)
        population = np.clip(mean + std * self.rng.standard_normal((self.population, len(x0))), -1.0, 1.0)
        anchors = anchor_sequences(x0, self.arcs)
        population[: len(anchors)] = anchors
        while True:
            costs = yield population
            elites = population[np.argsort(costs, kind="stable")[: self.elites]]
            mean = self.alpha * mean + (1.0 - self.alpha) * elites.mean(0)
            std = np.maximum(self.alpha * std + (1.0 - self.alpha) * elites.std(0), self.min_std)
            population = np.clip(mean + std * self.rng.standard_normal((self.population, len(x0))), -1.0, 1.0)
            population[0] = mean


class MPPI(TrajectoryOptimizer):
    """MPPI (Williams et al.; BADGR's time-smoothed noise): the mean moves to the exp(-cost / temperature) average.

    The noise is low-pass filtered over the horizon, n_t = beta e_t + (1 - beta) n_{t-1}, so
    samples are smooth steering curves; samples are clipped to [-1, 1]. Every population after
    the first holds the current mean as row 0 (the returned best is always an evaluated sequence).
    BADGR weights by exp(50 x reward) on per-step mean costs: temperature 0.02 x H on summed costs.
    """

    def __init__(
        self,
        population: int = 32,
        iterations: int = 3,
        temperature: float = 0.2,
        noise_std: float = 0.5,
        smoothing: float = 0.6,
        arcs: int = 5,
        seed: int = 0,
    ) -> None:
        """`temperature` lambda in cost units; `noise_std` per-step std before smoothing; `smoothing` beta in (0, 1]."""
        if not temperature > 0:
            raise ValueError(f"temperature must be positive, got {temperature}")
        if not noise_std > 0:
            raise ValueError(f"noise_std must be positive, got {noise_std}")
        if not 0.0 < smoothing <= 1.0:
            raise ValueError(f"smoothing must be in (0, 1] (1: unfiltered noise), got {smoothing}")
        self.temperature, self.noise_std, self.smoothing = (
            float(temperature),
            float(noise_std),
            float(smoothing),
        )
        super().__init__(population, iterations, arcs, seed)

    def _noise(self, horizon: int) -> np.ndarray:
        """(P, H) Gaussian noise filtered along the horizon (BADGR's beta)."""
        e = self.rng.normal(0.0, self.noise_std, (self.population, horizon))
        noise = np.empty_like(e)
        noise[:, 0] = self.smoothing * e[:, 0]
        for t in range(1, horizon):
            noise[:, t] = self.smoothing * e[:, t] + (1.0 - self.smoothing) * noise[:, t - 1]
        return noise

    def _search(self, x0: np.ndarray) -> Search:
        """Perturb the mean, then move it to the cost-weighted average of the population."""
        mean = x0.copy()
        population = np.clip(mean + self._noise(len(x0)), -1.0, 1.0)
        anchors = anchor_sequences(x0, self.arcs)
        population[: len(anchors)] = anchors
        while True:
            costs = yield population
            weights = np.exp(-(costs - costs.min()) / self.temperature)
            mean = weights @ population / weights.sum()
            population = np.clip(mean + self._noise(len(x0)), -1.0, 1.0)
            population[0] = mean


class RandomShooting(TrajectoryOptimizer):
    """One population, the sampling planner's candidates: constant arcs, x0, and random walks around x0.

    `shooting_population`, which the sampling planner draws its candidates from too (x0 being its
    shifted last plan): walks are x0 plus the cumulative sum of N(0, steer_noise) steps, clipped.
    """

    def __init__(self, population: int = 64, steer_noise: float = 0.25, arcs: int = 9, seed: int = 0) -> None:
        """`steer_noise`: per-step std of the random walks."""
        if not steer_noise > 0:
            raise ValueError(f"steer_noise must be positive, got {steer_noise}")
        self.steer_noise = float(steer_noise)
        super().__init__(population, 1, arcs, seed)

    def _search(self, x0: np.ndarray) -> Search:
        """Yield the single population."""
        yield shooting_population(x0, self.arcs, self.population, self.steer_noise, self.rng)


def shooting_population(
    x0: np.ndarray, arcs: int, population: int, steer_noise: float, rng: np.random.Generator
) -> np.ndarray:
    """(population, H): `anchor_sequences(x0, arcs)`, then random walks x0 + cumsum(N(0, steer_noise)), clipped."""
    anchors = anchor_sequences(x0, arcs)
    steps = rng.normal(0.0, steer_noise, (population - len(anchors), len(x0)))
    return np.clip(np.vstack([anchors, x0 + np.cumsum(steps, axis=1)]), -1.0, 1.0)
