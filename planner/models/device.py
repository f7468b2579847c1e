"""Which torch device a model runs on: `auto`, `cpu`, `cuda` or `cuda:N`, checked against what torch sees.

Checkpoints stay device-free whatever runs them (planner.models.checkpoint saves CPU tensors), so
a model trained on a GPU drives on a CPU and the other way round.
"""

from __future__ import annotations

import torch

CHOICES = ("auto", "cpu", "cuda", "cuda:N")


def resolve_device(name: str, key: str = "device") -> torch.device:
    """`auto`: the first CUDA device when torch sees one, else the CPU; `cpu`; `cuda` / `cuda:N`: that GPU,
    or a ValueError naming `key` when torch sees none (or fewer)."""
    text = str(name).strip().lower()
    if text == "auto":
        return torch.device("cuda:0" if torch.cuda.is_available() else "cpu")
    if text == "cpu":
        return torch.device("cpu")
    if text == "cuda" or (text.startswith("cuda:") and text[5:].isdigit()):
        index = int(text[5:]) if ":" in text else 0
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if index >= count:
            seen = f"{count} CUDA device(s)" if count else _no_cuda_reason()
            raise ValueError(f"{key}={name}: torch sees {seen}; use {key}=cpu or {key}=auto")
        return torch.device(f"cuda:{index}")
    raise ValueError(f"{key} must be one of {', '.join(CHOICES)}, got {name!r}")


def _no_cuda_reason() -> str:
    """Why torch sees no GPU: a build without CUDA, or no device on this machine."""
    if torch.version.cuda is None:
        return f"no CUDA device (torch {torch.__version__} is a CPU-only build)"
    return f"no CUDA device (torch {torch.__version__} with CUDA {torch.version.cuda}, but no GPU or driver)"


def local_device(device: torch.device, local_rank: int) -> torch.device:
    """A torchrun process's own GPU (cuda:<local rank>) when training on CUDA; the CPU stays the CPU."""
    return torch.device(f"cuda:{local_rank}") if device.type == "cuda" else device


def process_group_backend(device: torch.device) -> str:
    """nccl reduces CUDA tensors, gloo CPU ones."""
    return "nccl" if device.type == "cuda" else "gloo"
