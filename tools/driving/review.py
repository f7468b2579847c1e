"""What a planner knew before it hit something, and how its speed followed its uncertainty: read from drive.jsonl.

- `warning_of(record)`: the risk a tick's plan predicted for its first steps (the largest of the
  stop rule's, the steering plan's and the NMPC plan's first-step risk; what the planner logged).
- `lookback(records, seconds)`: the tick with the largest predicted risk in the last `seconds`
  of a run, with its sigma, throttle and speed: did the car see the collision coming?
- `unheeded(records, threshold)`: ticks whose plan predicted a risk of `threshold` or more while the
  car kept driving (throttle > 0): warnings not acted on.
- `risk_by_throttle(records)`: how the predicted risk grows with the throttle the NMPC asked about.
- `paired_comparison(scores, reference)`: per-world outcome pairs against another evaluation of
  the same worlds, McNemar's exact test on goals and on collisions, a paired bootstrap of the return.
- `plot_speed_against_sigma`: speed over every tick, binned by the plan's uncertainty.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tools.studies.outcome_stats import mcnemar_exact, pair_runs, paired_bootstrap  # noqa: E402

RISK_KEYS = ("stop_risk",)
PLAN_KEYS = ("steering_risk_plan", "risk_plan")


def _first(value) -> float | None:
    """The first step of a logged plan (a list) or the number itself; None when absent or not finite."""
    if isinstance(value, list):
        value = value[0] if value else None
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else None


def warning_of(record: dict) -> float | None:
    """The largest first-step risk the tick's planner logged, None for planners that log none."""
    diag = record["diagnostics"]
    values = [_first(diag.get(key)) for key in (*RISK_KEYS, *PLAN_KEYS)]
    values = [v for v in values if v is not None]
    return max(values) if values else None


def sigma_of(record: dict) -> float | None:
    """The plan's first-step uncertainty (nats), or its logged mean, None without one."""
    diag = record["diagnostics"]
    return _first(diag.get("sigma_plan")) or _first(diag.get("uncertainty"))


def lookback(records: list[dict], seconds: float, control_dt: float) -> dict | None:
    """The riskiest tick of the last `seconds` of a run: when, its risk, sigma, throttle and speed."""
    window = records[-max(1, round(seconds / control_dt)) :]
    scored = [(warning_of(r), r) for r in window]
    scored = [(risk, r) for risk, r in scored if risk is not None]
    if not scored:
        return None
    risk, record = max(scored, key=lambda item: item[0])
    end = records[-1]["observation"]["timestamp"]
    sigma = sigma_of(record)
    return {
        "seconds_before": round(end - record["observation"]["timestamp"], 2),
        "risk": round(risk, 3),
        "sigma": None if sigma is None else round(sigma, 4),
        "throttle": round(float(record["command"]["throttle"]), 3),
        "speed_m_s": round(float(record["observation"]["speed"]), 3),
        "status": record["diagnostics"].get("status"),
    }


def unheeded(records: list[dict], threshold: float) -> int:
    """Ticks that predicted a risk of at least `threshold` and still drove on (throttle > 0)."""
    return sum(
        1 for r in records if (warning_of(r) or 0.0) >= threshold and float(r["command"]["throttle"]) > 0.0
    )


def risk_by_throttle(records_by_world: dict[int, list[dict]]) -> dict | None:
    """How the ensemble's predicted risk grows with speed: over every tick's NMPC query at constant
    throttles, the median risk per throttle and the share of ticks whose risk at full throttle exceeds
    that at zero (None for planners that log no such query)."""
    rows = [
        np.asarray(r["diagnostics"]["risk_by_throttle"], dtype=np.float64)
        for records in records_by_world.values()
        for r in records
        if r["diagnostics"].get("risk_by_throttle") is not None
    ]
    if not rows:
        return None
    throttles, risks = rows[0][0], np.stack([row[1] for row in rows])
    return {
        "throttles": [round(float(t), 3) for t in throttles],
        "median_risk": [round(float(v), 4) for v in np.median(risks, axis=0)],
        "share_growing": round(float(np.mean(risks[:, -1] > risks[:, 0])), 3),
        "ticks": len(rows),
    }


def paired_comparison(scores: dict[int, dict], reference: dict[int, dict], seed: int = 0) -> dict:
    """This evaluation against a reference one on the worlds both drove: outcome pairs and tests."""
    pairs = pair_runs(scores, reference)
    if not pairs:
        return {"worlds": 0}
    goal = mcnemar_exact(
        [a["outcome"] == "goal" for _, a, _ in pairs], [b["outcome"] == "goal" for _, _, b in pairs]
    )
    collision = mcnemar_exact(
        [a["outcome"] == "collision" for _, a, _ in pairs], [b["outcome"] == "collision" for _, _, b in pairs]
    )
    ret = paired_bootstrap([a["return"] for _, a, _ in pairs], [b["return"] for _, _, b in pairs], seed=seed)
    both = [(a["sim_time_s"], b["sim_time_s"]) for _, a, b in pairs if a["outcome"] == b["outcome"] == "goal"]
    return {
        "worlds": len(pairs),
        "goal": goal,
        "collision": collision,
        "return": ret,
        "time_to_goal_both_reached": {
            "worlds": len(both),
            "mean_s": round(float(np.mean([a for a, _ in both])), 2) if both else None,
            "reference_mean_s": round(float(np.mean([b for _, b in both])), 2) if both else None,
        },
        "outcomes": {str(world): [a["outcome"], b["outcome"]] for world, a, b in pairs},
    }


def paired_markdown(paired: dict, reference: str) -> str:
    """A few lines that say how this evaluation compares with the reference on the same worlds."""
    if not paired.get("worlds"):
        return f"No world in common with {reference}."
    g, c, r, t = paired["goal"], paired["collision"], paired["return"], paired["time_to_goal_both_reached"]
    lines = [
        f"Paired against {reference} on {paired['worlds']} worlds (this / reference):",
        "",
        "| | both | only this | only reference | neither | McNemar p |",
        "|---|---:|---:|---:|---:|---:|",
        f"| goal | {g['both']} | {g['only_a']} | {g['only_b']} | {g['neither']} | {g['p_value']:.3g} |",
        f"| collision | {c['both']} | {c['only_a']} | {c['only_b']} | {c['neither']} | {c['p_value']:.3g} |",
        "",
        f"Return, this minus reference: {r['mean_difference']:+.1f} (95% paired bootstrap "
        f"{r['low']:+.1f} to {r['high']:+.1f}).",
    ]
    if t["worlds"]:
        lines.append(
            f"Time to goal on the {t['worlds']} worlds both reached: {t['mean_s']:.1f} s against "
            f"{t['reference_mean_s']:.1f} s."
        )
    return "\n".join(lines)


def plot_speed_against_sigma(records_by_world: dict[int, list[dict]], path: Path) -> Path | None:
    """Median and quartiles of the measured speed per bin of the plan's uncertainty (log bins), all ticks."""
    sigma, speed = [], []
    for records in records_by_world.values():
        for r in records:
            s = sigma_of(r)
            if s is not None and s > 0:
                sigma.append(s)
                speed.append(float(r["observation"]["speed"]))
    if len(sigma) < 10:
        return None
    sigma, speed = np.array(sigma), np.array(speed)
    edges = np.quantile(np.log10(sigma), np.linspace(0, 1, 13))
    which = np.clip(np.searchsorted(edges, np.log10(sigma), side="right") - 1, 0, len(edges) - 2)
    centres, q = [], []
    for b in range(len(edges) - 1):
        inside = speed[which == b]
        if len(inside):
            centres.append(10 ** ((edges[b] + edges[b + 1]) / 2))
            q.append(np.percentile(inside, [25, 50, 75]))
    q = np.array(q)
    fig, ax = plt.subplots(figsize=(5.5, 3.4), dpi=110)
    ax.fill_between(centres, q[:, 0], q[:, 2], alpha=0.3, label="quartiles")
    ax.plot(centres, q[:, 1], "o-", label="median")
    ax.set_xscale("log")
    ax.set_xlabel("plan's uncertainty, first step (nats)")
    ax.set_ylabel("speed (m/s)")
    ax.set_title(f"speed against uncertainty, {len(sigma)} ticks", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
