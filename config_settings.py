"""Settings objects from config: a group of constructor arguments as one small frozen dataclass.

Hydra passes a config group (`planner.taper: {...}`, `vehicle.link: {...}`) as a mapping;
`settings_of` turns it into the dataclass, so a constructor takes the group whole and a bad key is
one line naming it. Shared by `planner` and `vehicle_link`; imports no project package (stdlib only).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import fields, is_dataclass
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")


def plain(value: Any) -> Any:
    """An OmegaConf DictConfig/ListConfig as plain Python containers (resolved); other values unchanged.

    Without omegaconf imported no value can be one of its containers, so it is not imported here.
    """
    omegaconf = sys.modules.get("omegaconf")
    if omegaconf is not None and omegaconf.OmegaConf.is_config(value):
        return omegaconf.OmegaConf.to_container(value, resolve=True)
    return value


def settings_of(cls: type[T], value: Any, key: str) -> T:
    """A settings dataclass from itself, None (its defaults) or a config mapping; nested settings likewise.

    A field whose default is a settings dataclass takes a mapping of that one's fields. ValueError
    naming `key` (`key.field` when nested) for anything but a mapping of the dataclass' fields.
    """
    if isinstance(value, cls):
        return value
    value = plain(value)
    if value is None:
        return cls()
    names = [f.name for f in fields(cls)]
    if not isinstance(value, Mapping):
        raise ValueError(f"{key} must be a mapping of {', '.join(names)}, got {value!r}")
    unknown = sorted(set(value) - set(names))
    if unknown:
        raise ValueError(f"{key}: unknown key {', '.join(map(str, unknown))} (known: {', '.join(names)})")
    nested = {
        f.name: settings_of(type(f.default), value[f.name], f"{key}.{f.name}")
        for f in fields(cls)
        if f.name in value and is_dataclass(f.default) and not isinstance(f.default, type)
    }
    return cls(**{**value, **nested})
