"""Load the sim's YAML configs (conf/world/*, conf/sim/*) outside a Hydra app.

Hydra apps pass their composed `cfg.world` / `cfg.sim` straight to the sim; tests, the
Gymnasium env and the MAVLink test peer use these loaders, which honour the same
`defaults:` list a group config uses to extend another one of its group.
"""

from __future__ import annotations

import atexit
import multiprocessing.util
import tempfile
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def available(group: str) -> list[str]:
    """Names of the configs in a group, e.g. available("world") -> ["default", "ood"]."""
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def load_group_config(group: str, name: str, overrides: Mapping[str, Any] | None = None) -> DictConfig:
    """Load conf/<group>/<name>.yaml, resolving its in-group `defaults`, then apply overrides."""
    path = CONF_DIR / group / f"{name}.yaml"
    if not path.is_file():
        raise ValueError(f"unknown {group} config {name!r}; available: {', '.join(available(group))}")
    raw = OmegaConf.load(path)
    defaults = raw.pop("defaults", [])
    bases = [_default_config(group, d) for d in defaults if d != "_self_"]
    merged = OmegaConf.merge(*bases, raw) if bases else raw
    if overrides:
        merged = OmegaConf.merge(merged, OmegaConf.create(dict(overrides)))
    return merged


def _default_config(group: str, entry: Any) -> DictConfig:
    """One `defaults:` entry: another config of the group, or `{subgroup: name}` placed under its key (as
    Hydra does)."""
    if isinstance(entry, str):
        return load_group_config(group, entry)
    ((subgroup, name),) = entry.items()
    return OmegaConf.create({subgroup: load_group_config(f"{group}/{subgroup}", name)})


def as_config(value: Mapping[str, Any] | DictConfig | str, group: str) -> DictConfig:
    """Accept a config name, a mapping or a DictConfig and return a DictConfig."""
    if isinstance(value, str):
        return load_group_config(group, value)
    if isinstance(value, DictConfig):
        return value
    return OmegaConf.create(dict(value))


@lru_cache(maxsize=1)
def scratch_dir() -> Path:
    """A per-process temporary folder for generated assets (textures, URDF), removed when the process ends.

    Removed explicitly at interpreter exit (no ResourceWarning) and, in a multiprocessing worker,
    which leaves without running atexit, by multiprocessing's own exit hook.
    """
    folder = tempfile.TemporaryDirectory(prefix="offroad_")
    atexit.register(folder.cleanup)
    multiprocessing.util.Finalize(None, folder.cleanup, exitpriority=0)
    return Path(folder.name)
