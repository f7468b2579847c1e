"""Time-interval event labels (a CSV `start,end,class[,episode]`) checked and turned into per-row labels.

Times are seconds since the run's start, as video annotation tools export them. A row t of a run
gets an interval's class when `start <= timestamps[t] < end`. Every check names the CSV line.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from offroad_types import EVENT_CLASSES, EVENT_INDEX

COLUMNS = ("start", "end", "class")
EPISODE_COLUMN = "episode"
NO_LABEL = -1


class LabelError(ValueError):
    """A labels file that cannot be imported; the message names the line and what is wrong."""


@dataclass(frozen=True)
class Interval:
    """One CSV line: [start, end) seconds of one run labelled with an event class index."""

    line: int
    text: str
    start: float
    end: float
    event: int
    episode: int | None


@dataclass(frozen=True)
class Run:
    """What an import needs to know about a recorded run: its episode index, row times and length in s."""

    episode: int
    timestamps: np.ndarray
    duration: float  # the last row's time plus one control period


def _bad(path: Path, interval_or_line: Interval | tuple[int, str], what: str) -> LabelError:
    line, text = (
        (interval_or_line.line, interval_or_line.text)
        if isinstance(interval_or_line, Interval)
        else interval_or_line
    )
    return LabelError(f"labels={path.name} line {line} ({text!r}): {what}")


def read_intervals(path: str | Path) -> list[Interval]:
    """Parse and check each line of a labels CSV (header, numbers, class name, start < end); LabelError otherwise."""
    path = Path(path)
    if not path.is_file():
        raise LabelError(f"labels={path} does not exist or is not a file")
    lines = [(i, line.strip()) for i, line in enumerate(path.read_text().splitlines(), 1)]
    lines = [(i, line) for i, line in lines if line and not line.startswith("#")]
    if not lines:
        raise LabelError(
            f"labels={path.name} is empty; expected a header {','.join(COLUMNS)}[,{EPISODE_COLUMN}]"
        )
    header_line, header = lines[0]
    columns = [c.strip().lower() for c in next(csv.reader([header]))]
    if columns not in (list(COLUMNS), [*COLUMNS, EPISODE_COLUMN]):
        raise _bad(
            path, lines[0], f"the header must be {','.join(COLUMNS)} or {','.join(COLUMNS)},{EPISODE_COLUMN}"
        )
    intervals = []
    for i, text in lines[1:]:
        fields = [f.strip() for f in next(csv.reader([text]))]
        if len(fields) != len(columns):
            raise _bad(path, (i, text), f"has {len(fields)} fields, the header names {len(columns)}")
        try:
            start, end = float(fields[0]), float(fields[1])
        except ValueError:
            raise _bad(
                path, (i, text), "start and end must be numbers (seconds since the run start)"
            ) from None
        if not (np.isfinite(start) and np.isfinite(end)):
            raise _bad(path, (i, text), "start and end must be finite numbers")
        if fields[2] not in EVENT_INDEX:
            raise _bad(path, (i, text), f"unknown class {fields[2]!r}; one of {', '.join(EVENT_CLASSES)}")
        if start >= end:
            raise _bad(path, (i, text), f"start {start:g} s is not before end {end:g} s")
        episode = None
        if len(columns) == 4:
            if not fields[3].isdigit():
                raise _bad(path, (i, text), f"episode must be a shard's episode index, got {fields[3]!r}")
            episode = int(fields[3])
        intervals.append(Interval(i, text, start, end, EVENT_INDEX[fields[2]], episode))
    return intervals


def event_labels(
    path: str | Path, intervals: list[Interval], runs: list[Run], default: int = NO_LABEL
) -> dict[int, np.ndarray]:
    """Per run an interval names: int8 event labels (`default` outside every interval); LabelError for an interval
    of an unknown run, outside its run, or overlapping another."""
    path = Path(path)
    by_episode = {run.episode: run for run in runs}
    grouped: dict[int, list[Interval]] = {}
    for interval in intervals:
        episode = interval.episode
        if episode is None:
            if len(runs) != 1:
                raise _bad(
                    path,
                    interval,
                    f"the data dir holds {len(runs)} runs (episodes "
                    f"{', '.join(str(r.episode) for r in runs)}); add an {EPISODE_COLUMN} column "
                    "naming each interval's run",
                )
            episode = runs[0].episode
        run = by_episode.get(episode)
        if run is None:
            raise _bad(
                path,
                interval,
                f"episode {episode} is not a run of the data dir "
                f"(episodes {', '.join(str(r.episode) for r in runs)})",
            )
        if interval.start < 0 or interval.end > run.duration + 1e-6:
            raise _bad(
                path,
                interval,
                f"[{interval.start:g}, {interval.end:g}) s is outside episode {episode}'s run "
                f"(0 to {run.duration:g} s)",
            )
        grouped.setdefault(episode, []).append(interval)
    labels = {}
    for episode, group in grouped.items():
        group.sort(key=lambda iv: iv.start)
        for before, after in zip(group, group[1:]):
            if after.start < before.end:
                raise _bad(path, after, f"overlaps line {before.line} ({before.text!r}) in episode {episode}")
        times = by_episode[episode].timestamps
        event = np.full(times.shape, default, dtype=np.int8)
        for interval in group:
            event[(times >= interval.start) & (times < interval.end)] = interval.event
        labels[episode] = event
    return labels
