"""How busy the machine was while a benchmark figure was measured, the min / median over repeated runs, the table.

A figure measured while other processes use the CPU reads slow with nothing in it saying so, so
every run records the 1-minute load average, this process's CPU time against wall time, and the
CPU time the rest of the machine used meanwhile (/proc/stat minus ours, in cores).
"""

from __future__ import annotations

import os
import platform
import resource
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

MAIN_KEYS = ("value", "median_ms")  # the number a row reports, whichever it has


def own_cpu_seconds() -> float:
    """User + system CPU time of this process and its waited-for children."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def machine_cpu_seconds() -> float | None:
    """Busy CPU time of the whole machine since boot (all cores; /proc/stat), None where there is none."""
    try:
        with open("/proc/stat") as stat:
            fields = [int(v) for v in stat.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    user, nice, system, _idle, _iowait, irq, softirq, steal = (fields + [0] * 8)[:8]
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


@dataclass(frozen=True)
class RunConditions:
    """What the machine was doing during one run of a suite."""

    load_1m: float  # 1-minute load average at the start
    wall_s: float
    cpu_s: float  # this process and its children
    others_cores: float | None  # CPU the rest of the machine used meanwhile, in cores

    @property
    def cpu_per_wall(self) -> float:
        return self.cpu_s / self.wall_s if self.wall_s > 0 else float("nan")


def measure(run: Callable[[], list[dict]]) -> tuple[list[dict], RunConditions]:
    """Rows of one run of `run` and the conditions it ran under."""
    load = os.getloadavg()[0]
    machine, cpu, wall = machine_cpu_seconds(), own_cpu_seconds(), time.perf_counter()
    rows = run()
    wall, cpu = time.perf_counter() - wall, own_cpu_seconds() - cpu
    after = machine_cpu_seconds()
    others = (
        None if machine is None or after is None or wall <= 0 else max(0.0, (after - machine - cpu) / wall)
    )
    return rows, RunConditions(load, wall, cpu, others)


def merge_runs(runs: list[tuple[list[dict], RunConditions]]) -> list[dict]:
    """One row per figure: every float the median over the runs; the main number also has its `min`; the conditions."""
    merged: dict[str, dict] = {}
    floats: dict[str, dict[str, list[float]]] = {}
    conditions: dict[str, list[RunConditions]] = {}
    for rows, cond in runs:
        for row in rows:
            name = row["name"]
            merged.setdefault(name, dict(row))
            for key, value in row.items():
                if isinstance(value, float):
                    floats.setdefault(name, {}).setdefault(key, []).append(value)
            conditions.setdefault(name, []).append(cond)
    for name, row in merged.items():
        numbers = floats.get(name, {})
        row.update(
            {key: statistics.median(values) for key, values in numbers.items()}
        )  # p95 >= median holds per run and so for medians
        key = next((k for k in MAIN_KEYS if k in numbers), None)
        if key is not None:
            row.update(min=min(numbers[key]), median=statistics.median(numbers[key]))
        conds = conditions[name]
        others = [c.others_cores for c in conds if c.others_cores is not None]
        row.update(
            runs=len(conds),
            load_1m=max(c.load_1m for c in conds),
            cpu_per_wall=statistics.median(c.cpu_per_wall for c in conds),
            others_cores=max(others) if others else None,
        )
    return list(merged.values())


def busy_warning(suite: str, runs: list[RunConditions], busy_cores: float) -> str | None:
    """A warning when other processes used more than `busy_cores` cores during any run of the suite."""
    busy = [c for c in runs if c.others_cores is not None and c.others_cores > busy_cores]
    if not busy:
        return None
    worst = max(busy, key=lambda c: c.others_cores)
    return (
        f"warning: {suite}: the machine was busy during {len(busy)} of {len(runs)} runs (other processes used up "
        f"to {worst.others_cores:.1f} of {os.cpu_count()} cores, load average {worst.load_1m:.1f}); "
        "its figures may read slow"
    )


def conditions_record(runs: list[RunConditions]) -> list[dict]:
    """The runs' conditions for bench.json."""
    return [{**asdict(c), "cpu_per_wall": c.cpu_per_wall} for c in runs]


def machine_info() -> dict:
    """Describe the machine a benchmark ran on (quoted next to every figure)."""
    return {
        "host": platform.node(),
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "load_average": list(os.getloadavg()),
    }


def format_table(rows: list[dict]) -> str:
    """Render rows as a Markdown table with the union of their keys as columns."""
    columns: list[str] = []
    for row in rows:
        columns += [key for key in row if key not in columns]
    cells = [[_fmt(row.get(col, "")) for col in columns] for row in rows]
    widths = [
        max(len(col), *(len(c[i]) for c in cells)) if cells else len(col) for i, col in enumerate(columns)
    ]

    def line(values: list[str]) -> str:
        return "| " + " | ".join(v.ljust(w) for v, w in zip(values, widths)) + " |"

    return "\n".join([line(columns), "|" + "|".join("-" * (w + 2) for w in widths) + "|", *map(line, cells)])


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)
