"""Training loss of the ensemble and the class-imbalance weights it uses.

Per member and sample: weighted cross-entropy over the 9 event classes, weighted binary
cross-entropy for collision and bumpiness, and the beta-weighted Gaussian negative
log-likelihood of the normalised displacement, each averaged over the H steps. A member's loss averages
its samples weighted by their bootstrap multiplicity, so members see different data.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    w = np.zeros_like(counts)
    w[seen] = counts[seen] ** -power
    w[seen] = np.minimum(w[seen], w[seen].min() * max_weight)
    w[~seen] = w[seen].min() * max_weight if seen.any() else 1.0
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
) -> dict[str, torch.Tensor]:
    """Loss terms per member and sample, (M, B) each, plus their weighted sum under "total"."""
    logits = raw["event_logits"]  # (M, B, H, C)
    m, b, h, c = logits.shape
    target = batch["event"].expand(m, b, h)
    ce = F.cross_entropy(logits.reshape(-1, c), target.reshape(-1), weight=event_weight, reduction="none")
    event = ce.view(m, b, h).mean(-1)
    collision = F.binary_cross_entropy_with_logits(
        raw["collision_logit"], batch["collision"].expand(m, b, h), reduction="none",
        pos_weight=torch.tensor(collision_pos_weight),
    ).mean(-1)
    bumpy = F.binary_cross_entropy_with_logits(
        raw["bumpy_logit"], batch["bumpy"].expand(m, b, h), reduction="none", pos_weight=torch.tensor(bumpy_pos_weight)
    ).mean(-1)
    y = batch["displacement"] / disp_scale
    logvar = raw["disp_logvar"]
    nll = 0.5 * (logvar + (y - raw["disp_mean"]) ** 2 * torch.exp(-logvar))
    if weights.nll_beta > 0:
        # scale by var^beta (no gradient) so a shrinking variance cannot take over the shared trunk
        nll = nll * torch.exp(weights.nll_beta * logvar.detach())
    displacement = nll.sum(-1).mean(-1)
    total = (
        weights.event * event + weights.collision * collision + weights.bumpy * bumpy + weights.displacement * displacement
    )
    return {"total": total, "event": event, "collision": collision, "bumpy": bumpy, "displacement": displacement}


def ensemble_loss(terms: dict[str, torch.Tensor], sample_weights: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
    """Sum over members of each member's bootstrap-weighted mean loss; also the per-term means."""
    norm = sample_weights.sum(1).clamp_min(1.0)
    member = {k: (v * sample_weights).sum(1) / norm for k, v in terms.items()}
    return member["total"].sum(), {k: float(v.detach().mean()) for k, v in member.items()}
