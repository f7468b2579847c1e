"""Figures of a closed-loop study over every run (matplotlib, Agg), each returned with its one-line caption.

rates.png: goal and collision rate per setting with 95% Wilson intervals; hits.png: what was hit, per
class, stacked; outcomes.png: the end of every (setting, seed) on every world; paired.png: the paired
difference of return and time to goal against the reference with 95% bootstrap intervals;
speed_uncertainty.png: speed against uncertainty, binned, per setting (per tick when the worlds' drive
logs are there, else per-run means).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from tools.studies.compare import BOOTSTRAP, Run, by_setting  # noqa: E402

GOAL, OTHER = "#3a923a", "#c8c8c8"
HIT_COLOURS = {"tree": "#8c564b", "human": "#d62728", "other_obstacle": "#ff7f0e", "unknown": "#7f7f7f"}
SPARE = ("#9467bd", "#e377c2", "#17becf", "#bcbd22", "#1f77b4")
BINS = 8
MIN_PER_BIN = 5


def hit_colours(classes: list[str]) -> dict[str, str]:
    """A fixed colour per hit class (the classes seen first take the spare colours)."""
    spare = iter(SPARE * 4)
    return {c: HIT_COLOURS.get(c) or next(spare) for c in classes}


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_rates(rows: list[dict], out: Path) -> tuple[Path, str]:
    """Goal and collision rate per setting, bars with 95% Wilson intervals."""
    names = [r["setting"] for r in rows]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(5.0, 1.1 * len(rows) + 2), 3.4), constrained_layout=True)
    for offset, key, colour in ((-0.2, "goal", GOAL), (0.2, "collision", HIT_COLOURS["human"])):
        rate = np.array([r[f"{key}_rate"] for r in rows])
        err = np.array(
            [[r[f"{key}_rate"] - r[f"{key}_low"], r[f"{key}_high"] - r[f"{key}_rate"]] for r in rows]
        ).T
        ax.bar(x + offset, rate, 0.38, yerr=err, capsize=3, color=colour, label=f"{key} rate")
    ax.set_xticks(x, names, rotation=15, ha="right")
    ax.set_ylim(0, 1)
    ax.set_ylabel("fraction of runs")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    runs = ", ".join(sorted({str(r["runs"]) for r in rows}))
    return _save(fig, out / "rates.png"), (
        f"Goal and collision rate per setting over all its runs ({runs} runs: "
        "worlds x seeds), bars 95% Wilson intervals."
    )


def plot_hits(rows: list[dict], out: Path) -> tuple[Path, str]:
    """What was hit, per class, stacked: the share of a setting's runs that ended hitting each class."""
    classes = sorted({c for r in rows for c in r["hits"]})
    colours = hit_colours(classes)
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(5.0, 1.1 * len(rows) + 2), 3.4), constrained_layout=True)
    bottom = np.zeros(len(rows))
    for cls in classes:
        share = np.array([r["hits"].get(cls, 0) / r["runs"] for r in rows])
        ax.bar(x, share, 0.6, bottom=bottom, color=colours[cls], label=cls)
        bottom += share
    ax.set_xticks(x, [r["setting"] for r in rows], rotation=15, ha="right")
    ax.set_ylabel("fraction of runs ending in a collision")
    ax.set_ylim(0, max(0.05, float(bottom.max()) * 1.15))
    if classes:
        ax.legend(fontsize=8, title="hit", title_fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, out / "hits.png"), (
        "What was hit: the share of each setting's runs that ended in a collision, "
        "stacked by the class of what the car hit."
    )


def _world_key(world: str):
    return (0, int(world)) if world.lstrip("-").isdigit() else (1, world)


def plot_outcome_grid(runs: list[Run], out: Path) -> tuple[Path, str]:
    """Settings x worlds: a cell per (setting, seed) row and world, coloured by how the run ended."""
    worlds = sorted({r.world for r in runs}, key=_world_key)
    classes = sorted({r.hit or "unknown" for r in runs if r.outcome == "collision"})
    ends = ["goal", *(f"collision: {c}" for c in classes), "other"]
    colours = [GOAL, *hit_colours(classes).values(), OTHER]
    rows = [
        (s, seed)
        for s, members in by_setting(runs).items()
        for seed in sorted({r.seed for r in members}, key=lambda v: (len(v), v))
    ]
    grid = np.full((len(rows), len(worlds)), np.nan)
    index = {w: i for i, w in enumerate(worlds)}
    where = {row: i for i, row in enumerate(rows)}
    for r in runs:
        grid[where[(r.setting, r.seed)], index[r.world]] = ends.index(r.end)
    fig, ax = plt.subplots(
        figsize=(min(14.0, 4.0 + 0.11 * len(worlds)), 1.8 + 0.28 * len(rows)), constrained_layout=True
    )
    ax.imshow(
        np.ma.masked_invalid(grid),
        cmap=ListedColormap(colours),
        vmin=-0.5,
        vmax=len(ends) - 0.5,
        aspect="auto",
        interpolation="nearest",
    )
    ax.set_yticks(range(len(rows)), [f"{s} seed {seed}" for s, seed in rows], fontsize=8)
    step = max(1, len(worlds) // 20)
    ax.set_xticks(range(0, len(worlds), step), [worlds[i] for i in range(0, len(worlds), step)], fontsize=7)
    ax.set_xlabel("world")
    ax.set_yticks(np.arange(len(rows) + 1) - 0.5, minor=True)
    ax.grid(which="minor", axis="y", color="white", lw=1.5)
    ax.tick_params(which="minor", length=0)
    ax.legend(
        handles=[Patch(color=c, label=e) for e, c in zip(ends, colours)],
        fontsize=7,
        ncol=len(ends),
        loc="lower left",
        bbox_to_anchor=(0, 1.0),
        frameon=False,
    )
    return _save(fig, out / "outcomes.png"), (
        "How every run ended: a row per setting and seed, a column per world "
        "(goal, collision by the class hit, or other ends such as the step limit)."
    )


def plot_paired(compared: list[dict], out: Path) -> tuple[Path, str] | None:
    """Paired differences of return and time to goal (setting minus reference) with their bootstrap intervals."""
    if not compared:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 1.9 + 0.45 * len(compared)), constrained_layout=True)
    labels = [f"{c['setting']} - {c['reference']}" for c in compared]
    y = np.arange(len(compared))[::-1]
    for ax, key, title in ((axes[0], "return", "return"), (axes[1], "time_to_goal", "time to goal (s)")):
        mean = np.array([c[key]["mean_difference"] for c in compared])
        low = np.array([c[key]["low"] for c in compared])
        high = np.array([c[key]["high"] for c in compared])
        ok = ~np.isnan(mean)
        ax.errorbar(
            mean[ok],
            y[ok],
            xerr=[mean[ok] - low[ok], high[ok] - mean[ok]],
            fmt="o",
            capsize=3,
            color="#1f77b4",
        )
        ax.axvline(0.0, color="grey", ls=":")
        ax.set_yticks(y, labels if ax is axes[0] else [f"n={c[key]['n']}" for c in compared], fontsize=8)
        ax.set_xlabel(f"paired difference of {title}")
        ax.grid(axis="x", alpha=0.3)
    return _save(fig, out / "paired.png"), (
        "Paired difference (setting minus reference) on the same worlds and seeds: mean and 95% bootstrap interval "
        f"({BOOTSTRAP['n_resamples']} resamples, seed {BOOTSTRAP['seed']}); time to goal over the pairs where both "
        "reached the goal (n on the right)."
    )


def binned(x: np.ndarray, y: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(median x, mean y, count) of the bins holding at least MIN_PER_BIN points (the median: a runaway x stays put)."""
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    centres, means, counts = [], [], []
    for b in range(len(edges) - 1):
        mask = which == b
        if mask.sum() >= MIN_PER_BIN:
            centres.append(float(np.median(x[mask])))
            means.append(float(np.mean(y[mask])))
            counts.append(int(mask.sum()))
    return np.array(centres), np.array(means), np.array(counts)


def plot_speed_uncertainty(
    points: dict[str, tuple[np.ndarray, np.ndarray]], per_tick: bool, out: Path
) -> tuple[Path, str] | None:
    """Speed against uncertainty per setting: the mean speed in quantile bins of the pooled uncertainty."""
    points = {s: (u, v) for s, (u, v) in points.items() if np.isfinite(u).any()}
    if not points:
        return None
    pooled = np.concatenate([u[np.isfinite(u)] for u, _ in points.values()])
    edges = np.unique(np.quantile(pooled, np.linspace(0, 1, BINS + 1)))
    fig, ax = plt.subplots(figsize=(6.0, 3.8), constrained_layout=True)
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (setting, (u, v)) in enumerate(points.items()):
        colour = cycle[i % len(cycle)]
        keep = np.isfinite(u) & np.isfinite(v)
        if not per_tick:
            ax.scatter(u[keep], v[keep], s=6, alpha=0.25, color=colour)
        if len(edges) > 1:
            centres, means, _ = binned(u[keep], v[keep], edges)
            ax.plot(centres, means, marker="o", label=setting, color=colour)
    top = float(np.quantile(pooled, 0.99))
    beyond = int(np.sum(pooled > 1.5 * top))
    if beyond:  # a few runaway values would squeeze the rest into one corner
        low = float(pooled.min())
        ax.set_xlim(low - 0.05 * (1.5 * top - low), 1.5 * top)
    ax.set_xlabel("uncertainty (mutual information, nats)")
    ax.set_ylabel("speed (m/s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    what = (
        "every control tick"
        if per_tick
        else "per-run means (the study keeps no per-tick drive logs), dots the runs"
    )
    return _save(fig, out / "speed_uncertainty.png"), (
        f"Speed against the planner's uncertainty, {what}: lines the mean speed at the median uncertainty of "
        f"{len(edges) - 1} quantile bins of the "
        f"pooled uncertainty (bins of at least {MIN_PER_BIN} points); settings that log no uncertainty are left out"
        + (
            f"; {beyond} point{'s' if beyond != 1 else ''} beyond {1.5 * top:.2g} nats off the axis (in the bins)."
            if beyond
            else "."
        )
    )


def plot_drive(
    rows: list[dict],
    runs: list[Run],
    compared: list[dict],
    points: dict[str, tuple[np.ndarray, np.ndarray]],
    per_tick: bool,
    out: Path,
) -> list[tuple[Path, str]]:
    """Every closed-loop figure that applies, with its caption."""
    figures = [
        plot_rates(rows, out),
        plot_hits(rows, out),
        plot_outcome_grid(runs, out),
        plot_paired(compared, out),
        plot_speed_uncertainty(points, per_tick, out),
    ]
    return [f for f in figures if f is not None]
