"""Train/validation/test split by episode or by world seed, and per-member bootstrap resamples.

Neighbouring frames are near duplicates, so a split by frame leaks; whole episodes (or
whole worlds) go to one side only.
"""

from __future__ import annotations

import numpy as np

from planner.learning.shards import DataError, Episode

SPLITS = ("train", "val", "test")


def split_episodes(
    episodes: tuple[Episode, ...], by: str, val_fraction: float, test_fraction: float, seed: int
) -> dict[str, list[int]]:
    """Episode indices per split; groups (episodes or world seeds) are shuffled with `seed`.

    Validation and test get at least one group each when there are three or more groups.
    """
    if by == "episode":
        keys = [ep.index for ep in episodes]
    elif by == "world_seed":
        keys = [ep.world_seed for ep in episodes]
    else:
        raise ValueError(f"split_by must be 'episode' or 'world_seed', got {by!r}")
    groups = sorted(set(keys))
    order = np.random.default_rng(seed).permutation(len(groups))
    n_test = _count(len(groups), test_fraction)
    n_val = _count(len(groups), val_fraction)
    if n_test + n_val >= len(groups) and (n_test or n_val):
        raise DataError(
            f"only {len(groups)} {by} groups: too few for val_fraction={val_fraction}, test_fraction={test_fraction}"
        )
    side = {}
    for rank, g in enumerate(order):
        side[groups[g]] = "test" if rank < n_test else "val" if rank < n_test + n_val else "train"
    out: dict[str, list[int]] = {name: [] for name in SPLITS}
    for ep, key in zip(episodes, keys):
        out[side[key]].append(ep.index)
    return out


def _count(groups: int, fraction: float) -> int:
    """Groups for a held-out side: round(fraction * groups), at least 1 if fraction > 0 and groups >= 3."""
    if fraction <= 0:
        return 0
    return max(1 if groups >= 3 else 0, int(round(fraction * groups)))


def bootstrap_counts(num_episodes: int, members: int, seed: int, enabled: bool = True) -> np.ndarray:
    """How often each training episode appears in each member's bootstrap resample, (M, E).

    A member trains on its resample by weighting each sample with its episode's count,
    so one batch serves all members. Without bootstrap every count is 1.
    """
    if not enabled:
        return np.ones((members, num_episodes), dtype=np.float32)
    rng = np.random.default_rng([seed, 7919])
    picks = rng.integers(0, num_episodes, size=(members, num_episodes))
    return np.stack([np.bincount(p, minlength=num_episodes) for p in picks]).astype(np.float32)
