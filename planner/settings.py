"""Settings objects from config: a group of constructor arguments as one small frozen dataclass.

Hydra passes a config group (`taper: {...}`, `cma: {...}`) as a mapping; `settings_of` turns it
into the dataclass, so a constructor takes the group whole and a bad key is one line naming it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any, TypeVar

T = TypeVar("T")


def settings_of(cls: type[T], value: Any, key: str) -> T:
    """A settings dataclass from itself, None (its defaults) or a config mapping of its fields.

    ValueError naming `key` for anything else (an unknown key, not a mapping).
    """
    if isinstance(value, cls):
        return value
    if value is None:
        return cls()
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]  # cls is a dataclass
    if not isinstance(value, Mapping):
        raise ValueError(f"{key} must be a mapping of {', '.join(names)}, got {value!r}")
    unknown = sorted(set(value) - set(names))
    if unknown:
        raise ValueError(f"{key}: unknown key {', '.join(map(str, unknown))} (known: {', '.join(names)})")
    return cls(**dict(value))
