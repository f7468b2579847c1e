"""MAVLink 2 signing keys: read from a file or an environment variable, never from the repo or the logs."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

REPO_ROOT = Path(__file__).resolve().parent.parent

# ArduPilot accepts these unsigned even with signing on (GCS_Signing.cpp accept_list): radios inject them.
UNSIGNED_ALLOWED = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS, mavlink2.MAVLINK_MSG_ID_RADIO})


class SigningKeyError(ValueError):
    """The signing key is missing, malformed or stored somewhere it must not be."""


def key_from_text(text: str) -> bytes:
    """32-byte key from 64 hex digits, else SHA-256 of the passphrase (as MAVProxy's `signing setup` does)."""
    text = text.strip()
    if not text:
        raise SigningKeyError("signing key is empty")
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode("utf-8")).digest()


def load_key(key_file: str | None = None, key_env: str | None = None) -> bytes | None:
    """Signing key from `key_file` or the variable named `key_env`; None when neither is configured."""
    if key_file:
        path = Path(key_file).expanduser().resolve()
        if path == REPO_ROOT or REPO_ROOT in path.parents:
            raise SigningKeyError(
                f"signing key file {path} is inside the repository {REPO_ROOT}; keep keys outside it"
            )
        if not path.is_file():
            raise SigningKeyError(f"signing key file {path} does not exist")
        return key_from_text(path.read_text())
    if key_env:
        value = os.environ.get(key_env)
        if value is None:
            raise SigningKeyError(f"signing enabled but environment variable {key_env} is not set")
        return key_from_text(value)
    return None


def allow_unsigned(_mav: Any, msg_id: int) -> bool:
    """pymavlink callback: accept only radio status messages unsigned, like ArduPilot."""
    return msg_id in UNSIGNED_ALLOWED
