"""Epistemic uncertainty of an ensemble: mutual information between its output and its members.

Categorical (and Bernoulli) heads use the closed form I = H(mean p) - mean H(p).
The Gaussian displacement head uses the pairwise-distance estimators of Kolchinsky &
Tracey (2017): I_D = -sum_i w_i log sum_j w_j exp(-D(p_i, p_j)), which bounds the true
mutual information from above with D = KL and from below with D = Bhattacharyya.
All functions take the member axis first and reduce it away.
"""

from __future__ import annotations

import math

import torch


def entropy(probs: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """Shannon entropy (nats) of categorical distributions along `dim`, 0 log 0 = 0."""
    return -(probs * torch.log(probs.clamp_min(1e-12))).sum(dim)


def categorical_mi(probs: torch.Tensor) -> torch.Tensor:
    """Mutual information (nats) of members' class probabilities (M, ..., C) -> (...)."""
    return (entropy(probs.mean(0)) - entropy(probs).mean(0)).clamp_min(0.0)


def bernoulli_mi(p: torch.Tensor) -> torch.Tensor:
    """Mutual information (nats) of members' Bernoulli probabilities (M, ...) -> (...).

    `categorical_mi` of [p, 1 - p] with the members' entropies summed over the two outcomes
    directly (a two-element sum is the same number either way) instead of over a stacked axis.
    """
    q = 1.0 - p
    per_member = p * torch.log(p.clamp_min(1e-12)) + q * torch.log(q.clamp_min(1e-12))  # minus the entropy
    return (entropy(torch.stack([p, q], dim=-1).mean(0)) + per_member.mean(0)).clamp_min(0.0)


def kl_diag_gaussian(
    mu_a: torch.Tensor, var_a: torch.Tensor, mu_b: torch.Tensor, var_b: torch.Tensor
) -> torch.Tensor:
    """KL(a || b) for diagonal Gaussians; the last axis is the dimension and is summed."""
    return 0.5 * (torch.log(var_b / var_a) + (var_a + (mu_a - mu_b) ** 2) / var_b - 1.0).sum(-1)


def bhattacharyya_diag_gaussian(
    mu_a: torch.Tensor, var_a: torch.Tensor, mu_b: torch.Tensor, var_b: torch.Tensor
) -> torch.Tensor:
    """Bhattacharyya distance between diagonal Gaussians; the last axis is summed."""
    var = 0.5 * (var_a + var_b)
    return (0.125 * (mu_a - mu_b) ** 2 / var + 0.5 * torch.log(var / torch.sqrt(var_a * var_b))).sum(-1)


def pairwise_distance_mi(mu: torch.Tensor, var: torch.Tensor, distance: str) -> torch.Tensor:
    """Pairwise-distance MI estimate (nats) for an equally weighted mixture of diagonal Gaussians.

    `mu`, `var`: (M, ..., D). `distance`: "kl" (upper bound) or "bhattacharyya" (lower bound).
    """
    members = mu.shape[0]
    mu_i, mu_j = mu.unsqueeze(1), mu.unsqueeze(0)
    var_i, var_j = var.unsqueeze(1), var.unsqueeze(0)
    if distance == "kl":
        d = kl_diag_gaussian(mu_i, var_i, mu_j, var_j)
    elif distance == "bhattacharyya":
        d = bhattacharyya_diag_gaussian(mu_i, var_i, mu_j, var_j)
    else:
        raise ValueError(f"unknown distance {distance!r}; use 'kl' or 'bhattacharyya'")
    # -mean_i log mean_j exp(-D_ij); D_ii = 0 so the inner sum is never below 1/M
    inner = torch.logsumexp(-d, dim=1) - math.log(members)
    return (-inner.mean(0)).clamp_min(0.0)


def kl_paide(mu: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
    """KL pairwise-distance estimate of the MI (an upper bound): (M, ..., D) -> (...)."""
    return pairwise_distance_mi(mu, var, "kl")


def bhattacharyya_paide(mu: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
    """Bhattacharyya pairwise-distance estimate of the MI (a lower bound): (M, ..., D) -> (...)."""
    return pairwise_distance_mi(mu, var, "bhattacharyya")
