"""A PyBullet DIRECT client whose methods are bound once (pybullet_utils' BulletClient binds
on every attribute access, which costs ~2 us per call on the per-physics-step hot path)."""

from __future__ import annotations

import functools
from typing import Any

import pybullet as p


class PhysicsClient:
    """`client.stepSimulation()` etc. for one PyBullet connection of its own."""

    def __init__(self) -> None:
        self._id = p.connect(p.DIRECT)

    def __getattr__(self, name: str) -> Any:
        attr = getattr(p, name)
        if not callable(attr):
            return attr
        bound = functools.partial(attr, physicsClientId=self._id)
        setattr(self, name, bound)  # cached: later lookups skip __getattr__
        return bound

    def disconnect(self) -> None:
        """Close the connection (safe to call twice)."""
        if p.isConnected(physicsClientId=self._id):
            p.disconnect(physicsClientId=self._id)

    def isConnected(self) -> bool:  # noqa: N802 (PyBullet's name)
        """Whether the connection is open."""
        return bool(p.isConnected(physicsClientId=self._id))
