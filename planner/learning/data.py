"""torch Dataset of prediction windows over the HDF5 shards of one split.

Each item is the image at a window's start (with `frames=2` stacked with the image
`frame_gap` strides earlier, or the first row's near an episode start) plus its H actions,
the start speed and per-step targets (`planner.learning.windows`). The stride (1, 2 or 3 frames) and
the augmentation are drawn from a generator seeded by (seed, epoch, item), so a sample is the same
whatever the number of DataLoader workers, and a resumed run sees the same data as an uninterrupted one.
Each worker opens the HDF5 files itself, lazily; handles are never pickled.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from planner.learning.shards import DataError, Episode
from planner.learning.windows import LABEL_RULES, make_window, valid_strides
from planner.models.images import colour_jitter, flip_sample, to_model_input

_MAX_OPEN_FILES = 32


@dataclass(frozen=True)
class WindowSpec:
    """How windows are cut and served: horizon, strides, model image size, augmentation."""

    horizon: int
    strides: tuple[int, ...] = (1, 2, 3)
    image_size: tuple[int, int] = (48, 80)
    frames: int = 1
    frame_gap: int = 1  # steps between the stacked frames (rows = gap x stride)
    flip: bool = False
    jitter: float = 0.0
    seed: int = 0
    label_rule: str = "stride_priority"  # planner.learning.windows.LABEL_RULES


class WindowDataset(Dataset):
    """Windows of the given episodes; `epoch` (set before each pass) reseeds strides and augmentation."""

    def __init__(self, episodes: list[Episode], spec: WindowSpec) -> None:
        """Index every valid window start of `episodes`; DataError if none fits the horizon."""
        if spec.label_rule not in LABEL_RULES:
            raise ValueError(f"label_rule must be one of {list(LABEL_RULES)}, got {spec.label_rule!r}")
        self.episodes = episodes
        self.spec = WindowSpec(**{**spec.__dict__, "strides": tuple(sorted(spec.strides))})
        self.epoch = 0
        parts = []
        for pos, ep in enumerate(episodes):
            starts, counts = valid_strides(ep, spec.horizon, self.spec.strides)
            parts.append(np.stack([np.full_like(starts, pos), starts, counts], axis=1))
        self.index = np.concatenate(parts) if parts else np.zeros((0, 3), dtype=np.int64)
        if len(self.index) == 0:
            longest = max((ep.length for ep in episodes), default=0)
            raise DataError(
                f"no window of horizon {spec.horizon} fits in {len(episodes)} episodes (longest has {longest} rows)"
            )
        self._files: OrderedDict[str, h5py.File] = OrderedDict()

    def __len__(self) -> int:
        """Number of windows (one per valid start row)."""
        return len(self.index)

    def __getstate__(self) -> dict:
        """Pickle without open HDF5 handles (each DataLoader worker opens its own)."""
        state = dict(self.__dict__)
        state["_files"] = OrderedDict()
        return state

    def _rng(self, item: int, epoch: int) -> np.random.Generator:
        return np.random.default_rng([self.spec.seed, epoch, int(item)])

    def _image(self, episode: Episode, row: int) -> np.ndarray:
        key = str(episode.path)
        handle = self._files.get(key)
        if handle is None:
            if len(self._files) >= _MAX_OPEN_FILES:
                self._files.popitem(last=False)[1].close()
            handle = self._files[key] = h5py.File(key, "r")
        else:
            self._files.move_to_end(key)
        return handle["images"][row]

    def __getitem__(self, item: int) -> dict[str, torch.Tensor]:
        """Image (3 x frames, h, w) in [0, 1], actions (H, 2), speed (), event/collision/bumpy (H,),
        displacement (H, 2)."""
        pos, start, count = (int(v) for v in self.index[item])
        episode = self.episodes[pos]
        rng = self._rng(item, self.epoch)
        stride = self.spec.strides[rng.integers(count)]
        window = make_window(
            episode, start, stride, self.spec.horizon, self.spec.strides[-1], self.spec.label_rule
        )
        sample = {name: torch.from_numpy(value) for name, value in window.items()}
        rows = [start, max(start - self.spec.frame_gap * stride, 0)][: self.spec.frames]
        sample["image"] = torch.cat(
            [to_model_input(self._image(episode, row), self.spec.image_size) for row in rows]
        )
        sample["episode"] = torch.tensor(pos)
        sample["stride"] = torch.tensor(stride)
        if self.spec.flip and rng.random() < 0.5:
            sample = flip_sample(sample)
        if self.spec.jitter > 0:
            sample["image"] = colour_jitter(sample["image"], self.spec.jitter, rng)
        return sample
