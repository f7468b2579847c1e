"""Paired statistics for comparing settings run on the same worlds and seeds (numpy and scipy only).

Rates get Wilson score intervals over all runs; two settings are compared on the (world, seed) pairs
both ran: McNemar's exact test for a binary outcome (goal, collision) and a seeded paired bootstrap
for the mean difference of a continuous one (return, time to goal).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from typing import TypeVar

import numpy as np
from scipy import stats

K = TypeVar("K", bound=Hashable)
T = TypeVar("T")


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a rate: stays in [0, 1] and keeps its coverage at 0 or n successes."""
    if trials <= 0:
        return (math.nan, math.nan)
    if not 0 <= successes <= trials:
        raise ValueError(f"successes {successes} not in [0, {trials}]")
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def mcnemar_exact(a: Sequence[bool], b: Sequence[bool]) -> dict:
    """McNemar's exact test on paired binary outcomes: 2x2 counts, the two-sided binomial p of the discordant pairs."""
    if len(a) != len(b):
        raise ValueError(f"paired outcomes differ in length: {len(a)} and {len(b)}")
    xa = np.asarray(a, dtype=bool)
    xb = np.asarray(b, dtype=bool)
    both = int(np.sum(xa & xb))
    only_a = int(np.sum(xa & ~xb))
    only_b = int(np.sum(~xa & xb))
    neither = int(np.sum(~xa & ~xb))
    discordant = only_a + only_b
    p_value = 1.0 if discordant == 0 else float(stats.binomtest(only_a, discordant, 0.5).pvalue)
    return {
        "both": both,
        "only_a": only_a,
        "only_b": only_b,
        "neither": neither,
        "p_value": min(1.0, p_value),
    }


def paired_bootstrap(
    a: Sequence[float], b: Sequence[float], n_resamples: int = 10000, seed: int = 0, level: float = 0.95
) -> dict:
    """Mean of a - b over pairs with its percentile bootstrap interval (pairs resampled together, seeded)."""
    if len(a) != len(b):
        raise ValueError(f"paired values differ in length: {len(a)} and {len(b)}")
    xa = np.asarray(a, dtype=float)
    xb = np.asarray(b, dtype=float)
    keep = ~(np.isnan(xa) | np.isnan(xb))
    diff = xa[keep] - xb[keep]
    n = int(diff.size)
    if n == 0:
        return {"mean_difference": math.nan, "low": math.nan, "high": math.nan, "n": 0}
    rng = np.random.default_rng(seed)
    means = diff[rng.integers(0, n, size=(n_resamples, n))].mean(axis=1)
    tail = (1.0 - level) / 2.0 * 100.0
    low, high = np.percentile(means, [tail, 100.0 - tail])
    return {"mean_difference": float(diff.mean()), "low": float(low), "high": float(high), "n": n}


def pair_runs(runs_a: Mapping[K, T], runs_b: Mapping[K, T]) -> list[tuple[K, T, T]]:
    """The runs both settings hold, matched by key (e.g. (world, seed)) and sorted by it."""
    return [(key, runs_a[key], runs_b[key]) for key in sorted(set(runs_a) & set(runs_b))]


def seed_spread(values_by_seed: Mapping[Hashable, float]) -> dict:
    """Seed-to-seed spread of a per-seed value (min, max, sample std): reported beside, not as, the interval."""
    values = np.asarray([v for v in values_by_seed.values() if not math.isnan(v)], dtype=float)
    if values.size == 0:
        return {"n": 0, "min": math.nan, "max": math.nan, "std": math.nan}
    std = float(values.std(ddof=1)) if values.size > 1 else math.nan
    return {"n": int(values.size), "min": float(values.min()), "max": float(values.max()), "std": std}
