"""Time-interval event labels imported into recorded runs (tools.label), with a contact sheet per run.

FILE is a CSV `start,end,class` (seconds since the run start; a 4th column `episode` names the
run when DIR holds several). Each run the file names gets new event labels (rows outside every
interval: -1, no label, or `default_class`), its `labels` attribute says `event: imported:<FILE
name>`, and a contact sheet `DIR/labels/episode_NNNNNN.png` shows frames along the run captioned
with time and label. Everything is checked before anything is written; each shard is rewritten
as a copy and renamed over the old one, then the manifest is rebuilt from the shards as the
recorder does (see docs/dataset.md).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import h5py
import matplotlib
import numpy as np

from dataset_format import TMP_SUFFIX
from offroad_types import EVENT_CLASSES, EVENT_INDEX
from planner.learning.shards import DataError, load_dataset
from sim.preview import draw_contact_sheet
from tools.recorder.intervals import NO_LABEL, Run, event_labels, read_intervals
from tools.recorder.recorder import write_manifest

_TAB10_WITHOUT_GREY = (0, 1, 2, 3, 4, 5, 6, 8, 9)  # tab10's grey (7) is the no-label colour
CLASS_COLOURS = {
    name: matplotlib.colormaps["tab10"](i) for i, name in zip(_TAB10_WITHOUT_GREY, EVENT_CLASSES)
}
NO_LABEL_COLOUR = matplotlib.colormaps["tab10"](7)


def runs_of(data_dir: Path) -> dict[int, tuple[Path, Run]]:
    """Episode index -> (shard path, Run) of every shard in a recorded dataset dir; DataError for a sim collection."""
    info = load_dataset(data_dir)
    if info.manifest.get("source") != "recorded":
        raise DataError(
            f"data_dir {data_dir} is a tools.collect dataset (its labels come from the sim); "
            "tools.label imports labels into recorded runs (tools.drive record=true)"
        )
    runs = {}
    for episode in info.episodes:
        with h5py.File(episode.path, "r") as f:
            if "timestamps" not in f:
                raise DataError(f"{episode.path}: no timestamps dataset; labels are matched to rows by time")
            times = f["timestamps"][()].astype(np.float64)
            dt = float(f.attrs.get("dt", np.median(np.diff(times)) if len(times) > 1 else 0.0))
        runs[episode.index] = (episode.path, Run(episode.index, times, float(times[-1]) + dt))
    return runs


def default_event(name: str | None) -> int:
    """Class index of `default_class` (NO_LABEL when None); ValueError naming the key for an unknown class."""
    if name is None:
        return NO_LABEL
    if name not in EVENT_INDEX:
        raise ValueError(f"default_class={name} is not an event class; one of {', '.join(EVENT_CLASSES)}")
    return EVENT_INDEX[name]


def relabelled_copy(shard: Path, event: np.ndarray, source: str) -> Path:
    """A complete copy of `shard` (shard.h5.tmp) with the new event labels and `labels` attribute, ready to rename."""
    tmp = shard.with_name(shard.name + TMP_SUFFIX)
    shutil.copyfile(shard, tmp)
    with h5py.File(tmp, "r+") as f:
        f["event"][...] = event
        labels = json.loads(f.attrs["labels"]) if "labels" in f.attrs else {}
        f.attrs["labels"] = json.dumps({**labels, "event": source})
    with open(tmp, "rb") as handle:
        os.fsync(handle.fileno())
    return tmp


def contact_sheet(shard: Path, out: Path, frames: int, columns: int) -> Path:
    """Frames evenly spaced along a run, each captioned with its time and event label in the class's colour."""
    with h5py.File(shard, "r") as f:
        rows = np.unique(np.linspace(0, len(f["event"]) - 1, frames).round().astype(int))
        times, events = f["timestamps"][()], f["event"][()]
        tiles = []
        for t in rows:
            name = EVENT_CLASSES[events[t]] if events[t] >= 0 else "no label"
            tiles.append(
                (f["images"][t], f"{times[t]:.1f} s\n{name}", CLASS_COLOURS.get(name, NO_LABEL_COLOUR))
            )
    out.parent.mkdir(parents=True, exist_ok=True)
    return draw_contact_sheet(tiles, out, columns, legend={**CLASS_COLOURS, "no label": NO_LABEL_COLOUR})


def import_labels(
    data_dir: str | Path,
    labels: str | Path,
    default_class: str | None = None,
    sheet_frames: int = 24,
    sheet_columns: int = 6,
) -> dict:
    """Import a labels CSV into a dataset dir; returns {episode: rows labelled}, the new class_counts and the sheets."""
    data_dir, labels = Path(data_dir), Path(labels)
    if sheet_frames < 1 or sheet_columns < 1:
        raise ValueError(
            f"sheet_frames and sheet_columns must be positive, got {sheet_frames} and {sheet_columns}"
        )
    default = default_event(default_class)
    runs = runs_of(data_dir)
    new = event_labels(labels, read_intervals(labels), [run for _, run in runs.values()], default)
    source = f"imported:{labels.name}"
    ready: list[tuple[Path, Path]] = []
    try:
        for episode, event in sorted(new.items()):
            ready.append((runs[episode][0], relabelled_copy(runs[episode][0], event, source)))
    except BaseException:
        for _, tmp in ready:
            tmp.unlink(missing_ok=True)
        raise
    for shard, tmp in ready:
        os.replace(tmp, shard)
    counts = write_manifest(data_dir)["class_counts"]
    sheets = [
        contact_sheet(shard, data_dir / "labels" / f"{shard.stem}.png", sheet_frames, sheet_columns)
        for shard, _ in ready
    ]
    return {
        "labelled": {episode: int((event >= 0).sum()) for episode, event in new.items()},
        "class_counts": counts,
        "sheets": sheets,
    }
