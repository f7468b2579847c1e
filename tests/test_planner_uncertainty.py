"""Uncertainty estimators against ground truth: brute force, Monte Carlo, known bounds."""

import math

import numpy as np
import pytest
import torch
from torch.distributions import Independent, Normal, kl_divergence

from planner.models.uncertainty import (
    bernoulli_mi,
    bhattacharyya_diag_gaussian,
    bhattacharyya_paide,
    categorical_mi,
    kl_diag_gaussian,
    kl_paide,
)

torch.set_num_threads(2)


def brute_force_mi(probs: np.ndarray) -> float:
    """I(Y;W) = sum_w p(w) sum_y p(y|w) log p(y|w) / p(y), written out as loops."""
    members, classes = probs.shape
    marginal = [sum(probs[m, c] for m in range(members)) / members for c in range(classes)]
    total = 0.0
    for m in range(members):
        for c in range(classes):
            if probs[m, c] > 0:
                total += probs[m, c] * math.log(probs[m, c] / marginal[c]) / members
    return total


def mc_mixture_mi(
    mu: np.ndarray, var: np.ndarray, samples: int, rng: np.random.Generator
) -> tuple[float, float]:
    """Monte-Carlo MI of an equal-weight diagonal Gaussian mixture, and its standard error."""
    members, dim = mu.shape
    comp = rng.integers(0, members, samples)
    x = mu[comp] + np.sqrt(var[comp]) * rng.standard_normal((samples, dim))
    log_comp = -0.5 * (((x[:, None, :] - mu[None]) ** 2) / var[None] + np.log(2 * np.pi * var[None])).sum(-1)
    log_mix = np.logaddexp.reduce(log_comp, axis=1) - np.log(members)
    entropy_comp = 0.5 * np.log(2 * np.pi * np.e * var).sum(-1).mean()
    values = -log_mix - entropy_comp
    return float(values.mean()), float(values.std() / np.sqrt(samples))


def test_categorical_mi_matches_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(20):
        members, classes = rng.integers(2, 7), rng.integers(2, 10)
        probs = rng.dirichlet(np.full(classes, 0.5), size=members)
        got = categorical_mi(torch.from_numpy(probs)).item()
        assert got == pytest.approx(brute_force_mi(probs), abs=1e-9)


def test_bernoulli_mi_is_two_class_categorical_and_batched():
    p = torch.rand(5, 3, 4, dtype=torch.float64)
    two = torch.stack([p, 1 - p], -1)
    assert torch.allclose(bernoulli_mi(p), categorical_mi(two))
    assert bernoulli_mi(p).shape == (3, 4)


def test_closed_form_divergences():
    g = torch.Generator().manual_seed(1)
    mu_a, mu_b = (
        torch.randn(3, generator=g, dtype=torch.float64),
        torch.randn(3, generator=g, dtype=torch.float64),
    )
    var_a, var_b = (
        torch.rand(3, generator=g, dtype=torch.float64) + 0.1,
        torch.rand(3, generator=g, dtype=torch.float64) + 0.1,
    )
    ref = kl_divergence(
        Independent(Normal(mu_a, var_a.sqrt()), 1), Independent(Normal(mu_b, var_b.sqrt()), 1)
    )
    assert kl_diag_gaussian(mu_a, var_a, mu_b, var_b).item() == pytest.approx(ref.item(), rel=1e-9)
    # Bhattacharyya distance = -log of the integral of sqrt(p q), here on a 1-D grid
    x = np.linspace(-15, 15, 200001)

    def pdf(m, v):
        return np.exp(-0.5 * (x - m) ** 2 / v) / np.sqrt(2 * np.pi * v)

    numeric = -np.log(np.trapezoid(np.sqrt(pdf(0.3, 0.5) * pdf(-1.0, 2.0)), x))
    got = bhattacharyya_diag_gaussian(
        *(torch.tensor([v], dtype=torch.float64) for v in (0.3, 0.5, -1.0, 2.0))
    )
    assert got.item() == pytest.approx(numeric, rel=1e-6)


def test_zero_when_members_agree():
    mu = torch.randn(1, 6, 2).expand(5, 6, 2)
    var = torch.rand(1, 6, 2).expand(5, 6, 2) + 0.1
    probs = torch.softmax(torch.randn(1, 6, 9), -1).expand(5, 6, 9)
    for value in (kl_paide(mu, var), bhattacharyya_paide(mu, var), categorical_mi(probs)):
        assert torch.allclose(value, torch.zeros(6), atol=1e-6)


def test_estimators_grow_with_spread_and_saturate_at_log_m():
    spreads = [0.0, 0.2, 0.5, 1.0, 2.0, 5.0]
    base = torch.tensor([[-2.0], [-1.0], [0.0], [1.0], [2.0]], dtype=torch.float64)
    ones = torch.ones(5, 2, dtype=torch.float64)
    kl = [kl_paide(base * s * ones, ones).item() for s in spreads]
    bd = [bhattacharyya_paide(base * s * ones, ones).item() for s in spreads]
    # member m puts weight `mix` on class m and spreads the rest uniformly
    mixes = [0.0, 0.1, 0.3, 0.6, 0.9, 1.0]
    mi = [
        categorical_mi(
            (1 - w) * torch.full((5, 9), 1 / 9, dtype=torch.float64)
            + w * torch.eye(5, 9, dtype=torch.float64)
        ).item()
        for w in mixes
    ]
    for curve in (kl, bd, mi):
        assert curve[0] == pytest.approx(0.0, abs=1e-9)
        assert all(b > a for a, b in zip(curve, curve[1:]))
    far = base * 100 * ones
    assert kl_paide(far, ones).item() == pytest.approx(math.log(5), rel=1e-9)
    assert bhattacharyya_paide(far, ones).item() == pytest.approx(math.log(5), rel=1e-9)
    assert mi[-1] == pytest.approx(math.log(5), rel=1e-9)


@pytest.mark.parametrize("scale", [0.3, 1.0, 3.0])
@pytest.mark.slow
def test_bhattacharyya_below_and_kl_above_monte_carlo_mi(scale):
    rng = np.random.default_rng(int(scale * 10))
    for _ in range(4):
        mu = rng.normal(0, scale, size=(5, 2))
        var = rng.uniform(0.2, 2.0, size=(5, 2))
        mc, se = mc_mixture_mi(mu, var, 200_000, rng)
        kl = kl_paide(torch.from_numpy(mu), torch.from_numpy(var)).item()
        bd = bhattacharyya_paide(torch.from_numpy(mu), torch.from_numpy(var)).item()
        assert bd <= mc + 4 * se
        assert mc <= kl + 4 * se
        assert bd < kl
