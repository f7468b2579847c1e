"""Counting the FLOPs of a call with torch's FlopCounterMode, with torch's inductor cache kept out of /tmp."""

from __future__ import annotations

from collections.abc import Callable

from torch.utils.flop_counter import FlopCounterMode

from planner.models.inductor_cache import use_private_inductor_cache


def count_flops(call: Callable[[], object]) -> int:
    """FLOPs torch counts for one `call()` (matmuls and convolutions)."""
    use_private_inductor_cache()  # entering the counter creates the cache folder
    with FlopCounterMode(display=False) as counter:
        call()
    return counter.get_total_flops()
