"""The throttle NMPC by CMA-ES (ask/tell, the cma package) on the exact ensemble answers.

One query at the constant `throttle_levels` (and the warm start) sets sigma_ref and the start,
then one query per generation; the speed limit is a penalty too (planner/control/nmpc.py's
module doc: the objective).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import cma
import numpy as np

from config_settings import settings_of
from planner.control.dynamics import VehicleParams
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
from planner.control.speed_surrogate import logit


@dataclass(frozen=True)
class CMASettings:
    """`planner.nmpc.cma`: the search (the cma package's ask/tell)."""

    population: int = 24  # sequences per generation: one ensemble call each
    generations: int = 10
    sigma0: float = 0.1  # initial step size, throttle units


class CMAESNMPC(ThrottleNMPC):
    """CMA-ES over throttle sequences in [0, 1] (`planner/nmpc=cmaes`), seeded by the planner's seed."""

    def __init__(
        self,
        constants: VehicleParams,
        horizon: int,
        cma: CMASettings | Mapping | None = None,
        **objective: Any,
    ) -> None:
        """Check the configuration (ValueError naming the key): `cma` (`CMASettings`) drives the
        search; `objective` is `ThrottleNMPC`'s keywords."""
        super().__init__(constants, horizon, **objective)
        cma = settings_of(CMASettings, cma, "nmpc cma")
        _positive("cma.sigma0", cma.sigma0)
        _require(
            _integer(cma.population, 4), "cma.population", f"must be an integer >= 4, got {cma.population!r}"
        )
        _require(
            _integer(cma.generations, 1),
            "cma.generations",
            f"must be an integer >= 1, got {cma.generations!r}",
        )
        self.population, self.generations, self.cma_sigma0 = (
            int(cma.population),
            int(cma.generations),
            float(cma.sigma0),
        )
        self.reset()

    def reset(self) -> None:
        """Forget the previous solution (the default warm start) and reseed CMA-ES."""
        super().reset()
        self.rng = np.random.default_rng(self.seed)

    def _plan(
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
        # (score, throttle, speed, sigma, risk, terms) of the best candidate so far; the search, made at generation 0
        best: tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[float, ...]] | None = None
        strategy: cma.CMAEvolutionStrategy | None = None
        for generation in range(self.generations + 1):
            if generation > 0:
                assert strategy is not None  # made at generation 0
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
                assert strategy is not None  # made at generation 0
                strategy.tell(solutions, list(-scores))
        assert best is not None  # generation 0 always sets it
        _, throttle, speed, plan_sigma, plan_risk, best_terms = best
        return _result(throttle, speed, plan_sigma, plan_risk, best_terms, self.generations)
