"""Training loss of the ensemble and the class-imbalance weights it uses.

Per member and sample: weighted cross-entropy over the 9 event classes, weighted binary
cross-entropy for collision and bumpiness, and the beta-weighted Gaussian negative
log-likelihood of the normalised displacement. A member's loss of a head is the mean of that head's
terms over the labelled (sample, step) pairs of the batch, each sample weighted by its bootstrap
multiplicity (so members see different data): a step without that label (event -1, collision or
bumpy NaN; docs/dataset.md "Missing labels") adds nothing to the sum nor to the count, and a batch
without any labelled term of a head contributes 0 for it (never NaN). The displacement (from the
pose) is always labelled.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class LossWeights:
    """Relative weight of each head in the total loss."""

    event: float = 1.0
    collision: float = 1.0
    bumpy: float = 0.5
    displacement: float = 0.5
    nll_beta: float = 0.5  # beta-NLL (Seitzer et al. 2022); 0 = plain Gaussian NLL


HEADS = ("event", "collision", "bumpy", "displacement")  # the loss terms, in the order they are summed


def class_weights(counts: np.ndarray, scheme: str, max_weight: float = 10.0) -> np.ndarray:
    """Per-class loss weights from class counts, normalised so the average sample weight is 1.

    scheme: "none" (all 1), "inverse" (1/n), "sqrt_inverse" (1/sqrt(n), the default: rare
    classes matter more without letting a class of a few dozen samples dominate). Weights
    are capped at `max_weight` times the smallest one; unseen classes get the cap.
    """
    counts = np.asarray(counts, dtype=np.float64)
    if scheme == "none":
        return np.ones_like(counts, dtype=np.float32)
    power = {"inverse": 1.0, "sqrt_inverse": 0.5}.get(scheme)
    if power is None:
        raise ValueError(f"class_weighting must be none, inverse or sqrt_inverse, got {scheme!r}")
    seen = counts > 0
    if not seen.any():  # no labelled sample (recorded data before tools.label): nothing to weight
        return np.ones_like(counts, dtype=np.float32)
    w = np.zeros_like(counts)
    w[seen] = counts[seen] ** -power
    w[seen] = np.minimum(w[seen], w[seen].min() * max_weight)
    w[~seen] = w[seen].min() * max_weight
    w /= (w * counts).sum() / counts.sum() if counts.sum() else 1.0
    return w.astype(np.float32)


def positive_weight(rate: float, max_weight: float = 10.0) -> float:
    """pos_weight for a rare binary label of positive `rate`: sqrt(negatives / positives), in [1, max_weight]."""
    if rate <= 0:
        return 1.0
    return float(np.clip(np.sqrt((1.0 - rate) / rate), 1.0, max_weight))


def per_sample_loss(
    raw: dict[str, torch.Tensor],
    batch: dict[str, torch.Tensor],
    disp_scale: torch.Tensor,
    event_weight: torch.Tensor,
    collision_pos_weight: float,
    bumpy_pos_weight: float,
    weights: LossWeights,
) -> dict[str, Any]:
    """Per head, (M, B): the sample's loss summed over its labelled steps / H; under "labelled", per head,
    (B,): the fraction of the sample's H steps that are labelled (the terms' share of a full sample)."""
    logits = raw["event_logits"]  # (M, B, H, C)
    m, b, h, c = logits.shape
    known = {
        "event": batch["event"] >= 0,
        "collision": ~batch["collision"].isnan(),
        "bumpy": ~batch["bumpy"].isnan(),
    }
    target = batch["event"].expand(m, b, h)
    ce = F.cross_entropy(
        logits.reshape(-1, c), target.reshape(-1), weight=event_weight, reduction="none", ignore_index=-1
    )
    event = ce.view(m, b, h).mean(-1)  # ignored steps are 0
    collision = _masked_bce(
        raw["collision_logit"], batch["collision"], known["collision"], collision_pos_weight
    )
    bumpy = _masked_bce(raw["bumpy_logit"], batch["bumpy"], known["bumpy"], bumpy_pos_weight)
    y = batch["displacement"] / disp_scale
    logvar = raw["disp_logvar"]
    nll = 0.5 * (logvar + (y - raw["disp_mean"]) ** 2 * torch.exp(-logvar))
    if weights.nll_beta > 0:
        # scale by var^beta (no gradient) so a shrinking variance cannot take over the shared trunk
        nll = nll * torch.exp(weights.nll_beta * logvar.detach())
    displacement = nll.sum(-1).mean(-1)
    labelled = {k: v.sum(-1) / h for k, v in known.items()}
    labelled["displacement"] = torch.ones(b, device=logvar.device)
    return {
        "event": event,
        "collision": collision,
        "bumpy": bumpy,
        "displacement": displacement,
        "labelled": labelled,
    }


def _masked_bce(
    logit: torch.Tensor, target: torch.Tensor, known: torch.Tensor, pos_weight: float
) -> torch.Tensor:
    """Binary cross-entropy (M, B, H) of the labelled steps (unlabelled ones 0), averaged over the H steps."""
    m, b, h = logit.shape
    loss = F.binary_cross_entropy_with_logits(
        logit,
        torch.where(known, target, 0.0).expand(m, b, h),
        reduction="none",
        pos_weight=torch.tensor(pos_weight, device=logit.device),
    )
    return (loss * known).mean(-1)


def member_losses(
    terms: dict,
    sample_weights: torch.Tensor,
    weights: LossWeights,
    all_reduce: Callable[[torch.Tensor], object] | None = None,
) -> dict[str, torch.Tensor]:
    """Each member's loss per head (mean over its labelled terms, bootstrap-weighted) and their weighted sum
    "total", (M,) each.

    `all_reduce` (torch.distributed's, under torchrun) sums the weight and label counts over every
    rank first, so each rank returns its share of the global batch's loss.
    """
    sums = torch.stack(
        [sample_weights.sum(1)] + [(sample_weights * terms["labelled"][k]).sum(1) for k in HEADS]
    )
    if all_reduce is not None:
        all_reduce(sums)
    norm = sums[0].clamp_min(1.0)
    # norm / labelled weight: exactly 1 when every step is labelled, 0 for a head without labels in the batch
    share = {
        k: torch.where(den > 0, norm / den.clamp_min(1e-12), torch.zeros_like(den))
        for k, den in zip(HEADS, sums[1:])
    }
    scaled = {k: terms[k] * share[k][:, None] for k in HEADS}
    total = (
        weights.event * scaled["event"]
        + weights.collision * scaled["collision"]
        + weights.bumpy * scaled["bumpy"]
        + weights.displacement * scaled["displacement"]
    )
    return {k: (v * sample_weights).sum(1) / norm for k, v in {"total": total, **scaled}.items()}


def ensemble_loss(
    terms: dict, sample_weights: torch.Tensor, weights: LossWeights
) -> tuple[torch.Tensor, dict[str, float]]:
    """Sum over members of each member's loss (member_losses); also the per-term means over members."""
    member = member_losses(terms, sample_weights, weights)
    return member["total"].sum(), {k: float(v.detach().mean()) for k, v in member.items()}
