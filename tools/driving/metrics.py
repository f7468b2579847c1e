"""How a closed-loop run drove, from its drive.jsonl records: return, speed, uncertainty, planning time.

The return is the BADGR reward (planner/control/reward.py, docs/planning.md) scored on what
happened instead of on predictions, so every planner (learned or not) is scored by the same rule: per tick t,
`r_t = -[e_coll + a_pos R_pos + a_bum R_bum]` with e_coll = 1 on the colliding tick,
R_pos = (1 - e_coll) angle(car's motion over the tick, direction to the goal) / pi + e_coll and
R_bum = (1 - e_coll) bumpy + e_coll (the sim's bumpiness label of the step). Runs end at
different ticks, so the sum runs over the episode's full length T: after a collision or a flip
every remaining tick costs as a collision (BADGR pads collisions the same way), after the goal
nothing. Higher is better; 0 would be a run that heads straight at the goal, never bumps and
arrives at once.
"""

from __future__ import annotations

import math

import numpy as np

from offroad_types import wrap_angle

FAILURES = ("collision", "episode_flip")  # outcomes whose remaining ticks cost as collisions
STILL_M = 1e-3  # a tick moving less than this is scored by the car's heading instead


def run_return(
    records: list[dict], outcome: str, episode_steps: int, position_weight: float, bumpiness_weight: float
) -> float:
    """The run's return (module doc) over `episode_steps` ticks."""
    obs = [r["observation"] for r in records]
    goal = next(
        (r["diagnostics"]["goal_x"], r["diagnostics"]["goal_y"])
        for r in records
        if "goal_x" in r.get("diagnostics", {})
    )
    total = 0.0
    for t in range(len(obs) - 1):
        here, there = obs[t], obs[t + 1]
        dx, dy = there["x"] - here["x"], there["y"] - here["y"]
        motion = math.atan2(dy, dx) if math.hypot(dx, dy) > STILL_M else here.get("yaw", 0.0)
        angle = abs(wrap_angle(math.atan2(goal[1] - here["y"], goal[0] - here["x"]) - motion)) / math.pi
        bumpy = float(bool((there.get("extras") or {}).get("bumpy", False)))
        total -= position_weight * angle + bumpiness_weight * bumpy
    collision_cost = 1.0 + position_weight + bumpiness_weight
    if outcome in FAILURES:
        total -= collision_cost * max(1, episode_steps - (len(obs) - 1))
    return total


def speed_stats(records: list[dict]) -> dict:
    """Mean and standard deviation of the measured speed over the run's ticks."""
    speeds = np.array([r["observation"].get("speed", 0.0) for r in records], dtype=float)
    return {"mean_speed_m_s": round(float(speeds.mean()), 4), "std_speed_m_s": round(float(speeds.std()), 4)}


def mean_uncertainty(records: list[dict]) -> float | None:
    """Mean of the planner's logged `uncertainty` (nats) over the ticks that logged one; None for none."""
    values = [
        r["diagnostics"]["uncertainty"]
        for r in records
        if isinstance(r.get("diagnostics", {}).get("uncertainty"), (int, float))
    ]
    return round(float(np.mean(values)), 5) if values else None


def timing_stats(records: list[dict]) -> dict:
    """Median and p95 (ms) of the planning time and of every `time_<stage>_s` the planner logged."""
    stages: dict[str, list[float]] = {}
    for record in records:
        diag = record.get("diagnostics", {})
        for key, value in diag.items():
            if (key == "plan_time_s" or (key.startswith("time_") and key.endswith("_s"))) and isinstance(
                value, (int, float)
            ):
                stages.setdefault(key.removesuffix("_s"), []).append(1000.0 * value)
    return {
        name: {"median_ms": round(float(np.median(v)), 3), "p95_ms": round(float(np.percentile(v, 95)), 3)}
        for name, v in sorted(stages.items())
    }


def proportion_interval(successes: int, trials: int, z: float = 1.96) -> list[float] | None:
    """Wilson 95% interval of a rate (goals or collisions per run); None without trials."""
    if trials == 0:
        return None
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return [round(max(0.0, centre - half), 4), round(min(1.0, centre + half), 4)]
