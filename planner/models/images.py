"""Image preprocessing shared by training and inference: resize, label-consistent augmentation."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def to_model_input(image: np.ndarray | torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """uint8 (H, W, 3) or (N, H, W, 3) RGB -> float32 (N?, 3, h, w) in [0, 1], resized with antialiasing."""
    x = torch.as_tensor(image)
    single = x.ndim == 3
    x = x.reshape(-1, *x.shape[-3:]).permute(0, 3, 1, 2).float().div_(255.0)
    if tuple(x.shape[-2:]) != tuple(size):
        x = F.interpolate(x, size=tuple(size), mode="bilinear", antialias=True, align_corners=False)
    return x[0] if single else x


def colour_jitter(image: torch.Tensor, strength: float, rng: np.random.Generator) -> torch.Tensor:
    """Random brightness, contrast and saturation change of a (3 x frames, h, w) input in [0, 1].

    Stacked frames get the same change, each about its own mean, so the jitter adds no motion.
    """
    if strength <= 0:
        return image
    brightness, contrast, saturation = 1.0 + rng.uniform(-strength, strength, size=3)
    x = image.reshape(-1, 3, *image.shape[-2:]) * brightness
    mean = x.mean((1, 2, 3), keepdim=True)
    x = (x - mean) * contrast + mean
    grey = x.mean(1, keepdim=True)
    x = (x - grey) * saturation + grey
    return x.clamp_(0.0, 1.0).reshape(image.shape)


def flip_sample(sample: dict) -> dict:
    """Mirror a sample left-right: image columns, steering and lateral displacement; nothing else."""
    out = dict(sample)
    out["image"] = sample["image"].flip(-1)
    actions = sample["actions"].clone()
    actions[:, 0] = -actions[:, 0]
    out["actions"] = actions
    displacement = sample["displacement"].clone()
    displacement[:, 1] = -displacement[:, 1]
    out["displacement"] = displacement
    return out
