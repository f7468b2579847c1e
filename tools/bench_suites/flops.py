"""Counting the matmul FLOPs of a call with torch's FlopCounterMode, leaving nothing behind.

Entering FlopCounterMode makes torch create its inductor cache folder (/tmp/torchinductor_<user>
by default); pointing TORCHINDUCTOR_CACHE_DIR at a temporary folder for the count keeps /tmp clean.
"""

from __future__ import annotations

import os
import tempfile
from typing import Callable

from torch.utils.flop_counter import FlopCounterMode

CACHE_VARIABLE = "TORCHINDUCTOR_CACHE_DIR"


def count_flops(call: Callable[[], object]) -> int:
    """FLOPs torch counts for one `call()` (matmuls and convolutions)."""
    before = os.environ.get(CACHE_VARIABLE)
    with tempfile.TemporaryDirectory(prefix="flop_count_") as folder:
        os.environ[CACHE_VARIABLE] = folder
        try:
            with FlopCounterMode(display=False) as counter:
                call()
        finally:
            if before is None:
                del os.environ[CACHE_VARIABLE]
            else:
                os.environ[CACHE_VARIABLE] = before
    return counter.get_total_flops()
