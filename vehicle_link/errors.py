"""Errors the vehicle link raises; each message names the connection so the operator knows what failed."""

from __future__ import annotations


class LinkError(RuntimeError):
    """The MAVLink connection could not be opened or the vehicle did not answer in time."""


class ArmingError(RuntimeError):
    """The vehicle refused to arm (or to change mode) within the configured time."""
