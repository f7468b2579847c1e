"""Score closed-loop runs of tools.drive from their drive.jsonl logs; table and top-down figure of several runs.

One run's score: how it ended (goal, collision and what was hit, or another reason), the distance to the
goal at the start and at the end, the share of that start distance covered, the path
length, the simulated time (ticks x control period), and how it drove (tools.driving.metrics:
return, speed, uncertainty, planning time per stage). For a collision, where the hit
obstacle was a second before (`hit_approach`): could the camera have seen it coming?
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import matplotlib
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from offroad_types import wrap_angle  # noqa: E402
from sim.layout import Layout  # noqa: E402
from tools.driving.metrics import mean_uncertainty, proportion_interval, run_return, speed_stats, timing_stats  # noqa: E402

GOAL_REASONS = ("goal", "episode_goal")
COLLISION_REASONS = ("episode_collision",)


def outcome(end_reason: str) -> str:
    """'goal', 'collision' or the end reason itself (step limit, flip, duration, ...)."""
    if end_reason in GOAL_REASONS:
        return "goal"
    if end_reason in COLLISION_REASONS:
        return "collision"
    return end_reason


def read_records(drive_log: Path) -> list[dict]:
    """Every tick's record of a drive.jsonl."""
    return [json.loads(line) for line in drive_log.read_text().splitlines()]


def path_of(records: list[dict]) -> tuple[np.ndarray, tuple[float, float] | None]:
    """Car positions (N, 2) of every tick and the goal (x, y) the planner reported."""
    xy, goal = [], None
    for record in records:
        obs, diag = record["observation"], record["diagnostics"]
        xy.append((obs["x"], obs["y"]))
        if "goal_x" in diag:
            goal = (diag["goal_x"], diag["goal_y"])
    return np.asarray(xy, dtype=np.float64).reshape(-1, 2), goal


def speeds_of(records: list[dict]) -> np.ndarray:
    """Measured speed (m/s) of every tick."""
    return np.array([record["observation"].get("speed", 0.0) for record in records])


@dataclass(frozen=True)
class ReturnWeights:
    """How `tools.driving.metrics.run_return` scores a run: the episode's length and the reward's weights."""

    episode_steps: int
    position_weight: float = 1.0
    bumpiness_weight: float = 0.5


def score_run(run_dir: Path, control_dt: float, weights: ReturnWeights) -> dict:
    """Score of the run whose drive.jsonl and summary.json are in `run_dir` (see module doc)."""
    summary = json.loads((run_dir / "summary.json").read_text())
    records = read_records(run_dir / "drive.jsonl")
    xy, goal = path_of(records)
    if goal is None or len(xy) == 0:
        raise ValueError(f"{run_dir}: the run logged no goal or no tick (end reason {summary['end_reason']})")
    start = math.dist(xy[0], goal)
    end = math.dist(xy[-1], goal)
    reason = (summary.get("final_status") or {}).get("reason") or ""
    contact = (summary.get("final_status") or {}).get("contact")
    result = outcome(summary["end_reason"])
    return {
        "end_reason": summary["end_reason"],
        "outcome": result,
        "hit": reason.removeprefix("hit ") if reason.startswith("hit ") else None,
        "contact": contact if result == "collision" else None,
        "recoveries": max((r["diagnostics"].get("recoveries") or 0 for r in records), default=0),
        "ticks": summary["ticks"],
        "sim_time_s": round(summary["ticks"] * control_dt, 3),
        "start_distance_m": round(start, 3),
        "final_distance_m": round(end, 3),
        "progress": round((start - end) / start, 4) if start > 0 else 1.0,
        "path_length_m": round(float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()), 3),
        "return": round(
            run_return(
                records, result, weights.episode_steps, weights.position_weight, weights.bumpiness_weight
            ),
            3,
        ),
        **speed_stats(records),
        "mean_uncertainty": mean_uncertainty(records),
        "planning_ms": timing_stats(records),
    }


def hit_approach(
    run_dir: Path, layout: Layout, hit: str, seconds_before: float, control_dt: float, camera: DictConfig
) -> dict | None:
    """Range and bearing of the obstacle a run hit, `seconds_before` its last tick, seen from the camera.

    The hit obstacle is the one of class `hit` nearest the car at the last tick (a human where
    its path puts it at that tick's sim time). Range is from the car's centre to the obstacle's
    centre; the bearing is from the camera (`camera.forward_m` ahead of the centre) off the
    heading, and `in_camera_view` compares it with half of `camera.fov_h_deg`. None when the
    layout has no obstacle of that class.
    """
    ticks = [json.loads(line)["observation"] for line in (run_dir / "drive.jsonl").read_text().splitlines()]
    last, then = ticks[-1], ticks[max(0, len(ticks) - 1 - round(seconds_before / control_dt))]

    def positions(t: float) -> np.ndarray:
        if hit == "human":
            return np.array([h.position(t)[:2] for h in layout.humans]).reshape(-1, 2)
        return np.array([(o.x, o.y) for o in layout.obstacles if o.event == hit]).reshape(-1, 2)

    now = positions(last["timestamp"])
    if not len(now):
        return None
    index = int(np.argmin(np.hypot(now[:, 0] - last["x"], now[:, 1] - last["y"])))
    ox, oy = positions(then["timestamp"])[index]
    cam_x = then["x"] + camera.forward_m * math.cos(then["yaw"])
    cam_y = then["y"] + camera.forward_m * math.sin(then["yaw"])
    bearing = math.degrees(wrap_angle(math.atan2(oy - cam_y, ox - cam_x) - then["yaw"]))
    return {
        "seconds_before": round(last["timestamp"] - then["timestamp"], 3),
        "distance_m": round(math.hypot(ox - then["x"], oy - then["y"]), 3),
        "bearing_deg": round(bearing, 1),
        "in_camera_view": abs(bearing) <= camera.fov_h_deg / 2,
    }


def aggregate(scores: dict[int, dict]) -> dict:
    """Goal and collision counts (and what was hit), mean progress and path length over the runs."""
    runs = list(scores.values())
    n = len(runs)
    hits = Counter(r["hit"] for r in runs if r["outcome"] == "collision")
    return {
        "runs": n,
        "goals": sum(r["outcome"] == "goal" for r in runs),
        "collisions": sum(r["outcome"] == "collision" for r in runs),
        "hits": dict(sorted(hits.items(), key=lambda kv: str(kv[0]))),
        "hits_in_camera_view_before": sum(
            bool((r.get("hit_approach") or {}).get("in_camera_view")) for r in runs
        ),
        "collisions_car_drove_into": sum((r.get("contact") or {}).get("struck_by") == "car" for r in runs),
        "collisions_obstacle_reached_car": sum(
            (r.get("contact") or {}).get("struck_by") == "obstacle" for r in runs
        ),
        "recoveries": sum(r.get("recoveries", 0) for r in runs),
        "unheeded_warnings": sum(r.get("unheeded_warnings", 0) for r in runs),
        "mean_progress": round(float(np.mean([r["progress"] for r in runs])), 4) if n else None,
        "mean_path_length_m": round(float(np.mean([r["path_length_m"] for r in runs])), 3) if n else None,
        "goal_rate_ci95": proportion_interval(sum(r["outcome"] == "goal" for r in runs), n),
        "collision_rate_ci95": proportion_interval(sum(r["outcome"] == "collision" for r in runs), n),
        "mean_return": _mean(runs, "return"),
        "mean_speed_m_s": _mean(runs, "mean_speed_m_s"),  # mean over runs of each run's mean and std of speed
        "std_speed_m_s": _mean(runs, "std_speed_m_s"),
        "mean_uncertainty": _mean(runs, "mean_uncertainty"),
    }


def _mean(runs: list[dict], key: str) -> float | None:
    values = [r[key] for r in runs if isinstance(r.get(key), (int, float))]
    return round(float(np.mean(values)), 4) if values else None


def markdown(scores: dict[int, dict], totals: dict) -> str:
    """One row per world and a total row."""
    lines = [
        "| world | outcome | start dist. (m) | final dist. (m) | progress | path (m) | sim time (s) | return | "
        "speed mean / std (m/s) | plan median / p95 (ms) |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for seed, r in sorted(scores.items()):
        what = f"{r['outcome']} ({r['hit']})" if r["hit"] else r["outcome"]
        if r.get("contact"):
            c = r["contact"]
            who = "car drove into it" if c["struck_by"] == "car" else "it reached the car"
            what += f", {who} at {c['bearing_deg']:+.0f} deg"
        if r.get("warning_before"):
            w = r["warning_before"]
            what += (
                f"; risk {w['risk']:.2f} {w['seconds_before']:g} s before at throttle {w['throttle']:.2f}, "
                f"{w['speed_m_s']:.1f} m/s"
            )
        if r.get("hit_approach"):
            a = r["hit_approach"]
            what += (
                f", {a['seconds_before']:g} s before at {a['distance_m']:.1f} m, {a['bearing_deg']:+.0f} deg"
            )
        plan = r["planning_ms"].get("plan_time", {})
        lines.append(
            f"| {seed} | {what} | {r['start_distance_m']:.1f} | {r['final_distance_m']:.1f} | "
            f"{r['progress']:.0%} | {r['path_length_m']:.1f} | {r['sim_time_s']:.1f} | {r['return']:.1f} | "
            f"{r['mean_speed_m_s']:.2f} / {r['std_speed_m_s']:.2f} | "
            f"{plan.get('median_ms', float('nan')):.1f} / {plan.get('p95_ms', float('nan')):.1f} |"
        )
    plan = totals.get("planning_ms", {}).get("plan_time", {})
    lines.append(
        f"| all {totals['runs']} | {totals['goals']} goals, {totals['collisions']} collisions "
        f"({totals['hits_in_camera_view_before']} in view before) | | | "
        f"{totals['mean_progress']:.0%} | {totals['mean_path_length_m']:.1f} | | {totals['mean_return']:.1f} | "
        f"{totals['mean_speed_m_s']:.2f} / {totals['std_speed_m_s']:.2f} | "
        f"{plan.get('median_ms', float('nan')):.1f} / {plan.get('p95_ms', float('nan')):.1f} |"
    )
    return "\n".join(lines)


def legend_handles() -> list[Line2D]:
    """What every mark of the trajectories figure means: map features, start, goal and the three kinds of end."""

    def mark(marker: str, colour: str, label: str, size: float = 7) -> Line2D:
        return Line2D(
            [],
            [],
            ls="none",
            marker=marker,
            color=colour,
            markersize=size,
            label=label,
            markeredgecolor="k" if marker == "*" else colour,
        )

    return [
        Line2D([], [], color="0.8", lw=4, label="road"),
        mark("o", "forestgreen", "tree", 4),
        mark("o", "saddlebrown", "other obstacle", 4),
        Line2D([], [], color="orchid", lw=1, label="human's walking line"),
        mark("o", "tab:blue", "start"),
        mark("*", "gold", "goal", 11),
        mark("o", "tab:green", "end: goal reached"),
        mark("X", "tab:red", "end: collision"),
        mark("s", "tab:orange", "end: other (step limit, flip, ...)"),
    ]


def plot_runs(
    runs: dict[int, tuple[np.ndarray, tuple[float, float], dict, Layout, np.ndarray]],
    out: Path,
    top_speed: float = 3.0,
) -> Path:
    """Top-down view per world: roads, obstacles, humans' paths, the car's path coloured by speed
    (0 to `top_speed` m/s), start, goal and where it ended."""
    n = len(runs)
    cols = min(n, 5)
    rows = math.ceil(n / cols)
    legend_cols = 5 if cols >= 3 else 3  # one or two worlds: a narrower legend, in more rows
    legend_in = 0.55 + 0.2 * (math.ceil(len(legend_handles()) / legend_cols) - 2)  # its height, inches
    width, height = (3.2 * cols, 3.2 * rows) if cols >= 3 else (6.4, 3.8 * rows)  # wide enough for the legend
    fig, axes = plt.subplots(rows, cols, figsize=(width, height + legend_in - 0.55), squeeze=False)
    for ax in axes.flat[n:]:
        ax.axis("off")
    speed_colours = plt.Normalize(0.0, top_speed)
    for ax, (seed, (xy, goal, score, layout, speeds)) in zip(axes.flat, sorted(runs.items())):
        for road in layout.roads:
            ax.plot(road.points[:, 0], road.points[:, 1], color="0.8", lw=4, solid_capstyle="round", zorder=0)
        for kind, colour in (("tree", "forestgreen"), ("other_obstacle", "saddlebrown")):
            pts = np.array([(o.x, o.y) for o in layout.obstacles if o.event == kind]).reshape(-1, 2)
            ax.scatter(pts[:, 0], pts[:, 1], s=6, color=colour, zorder=1)
        for human in layout.humans:
            ax.plot(
                [human.start[0], human.end[0]], [human.start[1], human.end[1]], color="orchid", lw=1, zorder=1
            )
        segments = LineCollection(
            np.stack([xy[:-1], xy[1:]], axis=1), cmap="viridis", norm=speed_colours, lw=1.8, zorder=2
        )
        segments.set_array(speeds[:-1])
        ax.add_collection(segments)
        ax.plot(*xy[0], "o", color="tab:blue", zorder=3)
        ax.plot(*goal, "*", color="gold", markersize=12, markeredgecolor="k", zorder=3)
        end_marker = {"goal": ("o", "tab:green"), "collision": ("X", "tab:red")}.get(
            score["outcome"], ("s", "tab:orange")
        )
        ax.plot(*xy[-1], end_marker[0], color=end_marker[1], markersize=8, zorder=4)
        margin = 6.0
        lo = np.minimum(xy.min(0), goal) - margin
        hi = np.maximum(xy.max(0), goal) + margin
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        what = f"hit {score['hit']}" if score["hit"] else score["outcome"]
        ax.set_title(f"world {seed}: {what}, {score['progress']:.0%}", fontsize=9)
        ax.tick_params(labelsize=7)
    fig.suptitle("closed loop: the car's path coloured by speed", fontsize=9)
    fig.legend(handles=legend_handles(), loc="lower center", ncol=legend_cols, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0.0, legend_in / fig.get_figheight(), 0.92, 1.0 - 0.3 / fig.get_figheight()))
    colour_bar = fig.add_axes((0.94, 0.25, 0.012, 0.5))
    fig.colorbar(
        plt.cm.ScalarMappable(norm=speed_colours, cmap="viridis"), cax=colour_bar, label="speed (m/s)"
    )
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def sweep_rows(sweep_dir: Path) -> list[dict]:
    """Totals of every finished evaluation under a Hydra sweep dir with its overrides, best first."""
    rows = []
    for result in sorted(sweep_dir.glob("*/closed_loop.json")):
        overrides_file = result.parent / ".hydra" / "overrides.yaml"
        overrides = OmegaConf.to_container(OmegaConf.load(overrides_file)) if overrides_file.is_file() else []
        rows.append(
            {"run": result.parent.name, "overrides": overrides, **json.loads(result.read_text())["totals"]}
        )
    return sorted(rows, key=lambda r: (-r["goals"], r["collisions"], -(r["mean_progress"] or 0.0)))


class SweepSummary(Callback):
    """Hydra callback: after a multirun of tools.evaluate_drive, write sweep.json and sweep.md ranking its runs."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        """Collect the sweep's closed_loop.json files into one table."""
        sweep_dir = Path(config.hydra.sweep.dir)
        rows = sweep_rows(sweep_dir)
        (sweep_dir / "sweep.json").write_text(json.dumps(rows, indent=2))
        lines = ["| overrides | goals | collisions | mean progress | hits |", "|---|---:|---:|---:|---|"]
        for r in rows:
            hits = ", ".join(f"{k} {v}" for k, v in r["hits"].items())
            lines.append(
                f"| {' '.join(r['overrides'])} | {r['goals']}/{r['runs']} | {r['collisions']} | "
                f"{r['mean_progress']:.0%} | {hits} |"
            )
        (sweep_dir / "sweep.md").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
        print(f"sweep summary: {sweep_dir / 'sweep.md'}")
