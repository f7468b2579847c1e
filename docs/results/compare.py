"""Hand-run: the comparison table of closed-loop evaluations (docs/results).

python docs/results/compare.py NAME=RUN_DIR [NAME=RUN_DIR ...] > table.md
Each RUN_DIR is a tools.evaluate_drive output dir (its closed_loop.json is read).
"""

import json
import sys
from pathlib import Path


def row(name: str, run_dir: Path) -> str:
    """One Markdown row of a run's totals."""
    t = json.loads((run_dir / "closed_loop.json").read_text())["totals"]
    n = t["runs"]
    goal_lo, goal_hi = t["goal_rate_ci95"]
    coll_lo, coll_hi = t["collision_rate_ci95"]
    hits = ", ".join(f"{k} {v}" for k, v in t["hits"].items()) or "-"
    plan = t["planning_ms"].get("plan_time", {})
    return (
        f"| {name} | {t['goals']} / {n} ({goal_lo:.2f}-{goal_hi:.2f}) | {t['collisions'] / n:.2f} "
        f"({coll_lo:.2f}-{coll_hi:.2f}) | {hits} | {t['mean_return']:.1f} | {t['mean_speed_m_s']:.2f} / "
        f"{t['std_speed_m_s']:.2f} | {t['mean_uncertainty'] if t['mean_uncertainty'] is not None else '-'} | "
        f"{plan.get('median_ms', float('nan')):.0f} / {plan.get('p95_ms', float('nan')):.0f} |"
    )


def main(pairs: list[str]) -> None:
    print(
        "| planner | goals (95% CI of the rate) | collisions per run (95% CI) | hit | mean return "
        "| speed mean / std (m/s) | mean uncertainty (nats) | planning median / p95 (ms) |"
    )
    print("|---|---|---|---|---:|---|---:|---|")
    for pair in pairs:
        name, run_dir = pair.rsplit("=", 1)
        print(row(name, Path(run_dir)))


if __name__ == "__main__":
    main(sys.argv[1:])
