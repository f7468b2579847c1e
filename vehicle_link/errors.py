"""Errors the vehicle link raises; each message names the connection, what failed and what to change."""

from __future__ import annotations


class LinkError(RuntimeError):
    """The vehicle cannot be driven: the connection, its parameters or its world are not usable as they are."""


class ArmingError(LinkError):
    """The vehicle refused to arm (or to change mode) within the configured time."""
