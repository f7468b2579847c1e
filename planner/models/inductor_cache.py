"""Torch's inductor cache kept out of /tmp: building a torch optimizer (AdamW in training, L-BFGS in
calibration) or entering FlopCounterMode makes torch create /tmp/torchinductor_<user>, which nothing removes."""

from __future__ import annotations

import os
import tempfile

_TORCH_CACHE: list[tempfile.TemporaryDirectory] = []  # this process's inductor cache, removed at exit


def use_private_inductor_cache() -> None:
    """Point an unset TORCHINDUCTOR_CACHE_DIR at a folder of this process, removed when it exits."""
    if "TORCHINDUCTOR_CACHE_DIR" not in os.environ:
        _TORCH_CACHE.append(tempfile.TemporaryDirectory(prefix="torch_cache_"))
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = _TORCH_CACHE[-1].name
