"""Config helpers for vehicles built by hydra.utils.instantiate."""

from __future__ import annotations

from typing import Any


def plain(value: Any) -> Any:
    """Hydra DictConfig/ListConfig to plain Python containers; other values unchanged."""
    from omegaconf import OmegaConf

    return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value
