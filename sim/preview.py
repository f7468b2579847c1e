"""Contact sheet of sampled frames captioned with their labels, to check a dataset by eye."""

from __future__ import annotations

from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from offroad_types import EVENT_CLASSES


def write_preview(
    shard_paths: list[Path], out: Path, frames: int = 48, seed: int = 0, columns: int = 8
) -> Path:
    """Sample frames across shards, stratified by class so rare events show, and save a PNG grid."""
    rng = np.random.default_rng(seed)
    pool: dict[int, list[tuple[Path, int]]] = {}
    for path in shard_paths:
        with h5py.File(path, "r") as f:
            for t, event in enumerate(f["event"][:]):
                pool.setdefault(int(event), []).append((path, t))
    picks: list[tuple[Path, int]] = []
    while len(picks) < frames and any(pool.values()):
        for event in sorted(pool):
            if pool[event] and len(picks) < frames:
                picks.append(pool[event].pop(int(rng.integers(len(pool[event])))))
    tiles = []
    for path, t in sorted(picks, key=lambda p: (str(p[0]), p[1])):
        with h5py.File(path, "r") as f:
            action = f["actions"][t]
            flags = (" COLL" if f["collision"][t] else "") + (" bumpy" if f["bumpy"][t] else "")
            caption = f"{EVENT_CLASSES[f['event'][t]]}{flags}"
            tiles.append(
                (
                    f["images"][t],
                    f"{caption}\nv={f['speed'][t]:.1f} s={action[0]:+.1f} th={action[1]:.1f}",
                    None,
                )
            )
    return draw_contact_sheet(tiles, out, columns)


def draw_contact_sheet(
    tiles: list[tuple[np.ndarray, str, object]],
    out: Path,
    columns: int = 8,
    legend: dict[str, object] | None = None,
) -> Path:
    """Save a PNG grid of (image, caption, caption colour or None) tiles, with an optional legend name -> colour."""
    rows = max(1, -(-len(tiles) // columns))
    fig, axes = plt.subplots(rows, columns, figsize=(2.2 * columns, 1.6 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (image, caption, colour) in zip(axes.ravel(), tiles):
        ax.imshow(image)
        ax.set_title(caption, fontsize=7, color=colour or "black")
    if legend:
        handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in legend.values()]
        fig.legend(
            handles, list(legend), loc="lower center", ncol=min(len(legend), 10), fontsize=7, frameon=False
        )
    fig.tight_layout(rect=(0, 0.06 if legend else 0, 1, 1))
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
