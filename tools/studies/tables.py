"""The closed-loop tables of tools.aggregate: Markdown (what the studies page shows) and CSV (the same rows, unrounded).

Rates are printed to two decimals, other values to three significant digits, p-values to two: what the
runs of a study carry.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from tools.studies.compare import BOOTSTRAP, Run


def sig(value: float, digits: int = 3) -> str:
    """value to `digits` significant digits; '-' for NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, int):
        return str(value)
    return f"{0.0 if abs(value) < 1e-9 else value:.{digits}g}"  # a bootstrap bound at 1e-17 is 0


def rate(value: float, low: float, high: float) -> str:
    """A rate with its interval, two decimals."""
    return f"{value:.2f} [{low:.2f}, {high:.2f}]"


def interval(result: dict) -> str:
    """A bootstrap result as mean [low, high] (n pairs)."""
    if not result["n"]:
        return "- (0 pairs)"
    return f"{sig(result['mean_difference'])} [{sig(result['low'])}, {sig(result['high'])}] (n={result['n']})"


def hits_text(hits: dict[str, int]) -> str:
    return ", ".join(f"{cls} {n}" for cls, n in hits.items()) or "none"


def drive_markdown(
    rows: list[dict], compared: list[dict], seeds: list[dict], reference: str | None, extra: dict[str, str]
) -> list[str]:
    """The rates table, the paired comparisons and the seed-to-seed spread as Markdown lines."""
    lines = [
        "",
        "Rates over all runs of a setting (worlds x seeds), with 95% Wilson intervals; means over its runs:",
        "",
        "| setting | runs | goal rate | collision rate | hits | other ends | mean return "
        "| median time to goal (s) | mean speed (m/s) | mean uncertainty |",
        "|---|---:|---:|---:|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['setting']} | {r['runs']} | {rate(r['goal_rate'], r['goal_low'], r['goal_high'])} | "
            f"{rate(r['collision_rate'], r['collision_low'], r['collision_high'])} | {hits_text(r['hits'])} | "
            f"{r['other']} | {sig(r['mean_return'])} | {sig(r['median_time_to_goal_s'])} | "
            f"{sig(r['mean_speed_m_s'])} | {sig(r['mean_uncertainty'])} |"
        )
    if compared:
        also = "".join(f"; {s} against {r}" for s, r in extra.items())
        lines += [
            "",
            f"Paired by (world, seed) against the reference {reference}{also}, setting minus reference: "
            "goal and collision counted on the pairs where only one of the two had it, McNemar's exact "
            f"p; 95% paired bootstrap intervals ({BOOTSTRAP['n_resamples']} resamples, seed "
            f"{BOOTSTRAP['seed']}); time to goal over the pairs where both reached it:",
            "",
            "| setting | reference | pairs | goal only setting / only reference | goal p "
            "| collision only setting / only reference | collision p | return difference "
            "| time to goal difference (s) |",
            "|---|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for c in compared:
            g, k = c["goal"], c["collision"]
            lines.append(
                f"| {c['setting']} | {c['reference']} | {c['pairs']} | {g['only_a']} / {g['only_b']} | "
                f"{sig(g['p_value'], 2)} | {k['only_a']} / {k['only_b']} | {sig(k['p_value'], 2)} | "
                f"{interval(c['return'])} | {interval(c['time_to_goal'])} |"
            )
    else:
        lines += [
            "",
            "No reference setting: give one (`reference=SETTING`) to compare the settings paired by "
            "world and seed.",
        ]
    lines += [
        "",
        "Seed-to-seed spread: each seed over all worlds:",
        "",
        "| setting | seed | runs | goal rate | collision rate | mean return |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for s in seeds:
        lines.append(
            f"| {s['setting']} | {s['seed']} | {s['runs']} | {s['goal_rate']:.2f} | "
            f"{s['collision_rate']:.2f} | {sig(s['mean_return'])} |"
        )
    return lines


def _write(path: Path, header: list[str], rows: list[list]) -> Path:
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def write_drive_csvs(
    runs: list[Run], rows: list[dict], compared: list[dict], seeds: list[dict], out: Path
) -> list[Path]:
    """runs.csv (every run), settings.csv, paired.csv and seeds.csv: the page's numbers, unrounded."""
    classes = sorted({c for r in rows for c in r["hits"]})
    written = [
        _write(
            out / "runs.csv",
            [
                "setting",
                "seed",
                "world",
                "outcome",
                "hit",
                "return",
                "time_to_goal_s",
                "mean_speed_m_s",
                "mean_uncertainty",
                "progress",
            ],
            [
                [
                    r.setting,
                    r.seed,
                    r.world,
                    r.outcome,
                    r.hit,
                    r.ret,
                    r.time_to_goal,
                    r.speed,
                    r.uncertainty,
                    r.progress,
                ]
                for r in runs
            ],
        )
    ]
    keys = [
        "runs",
        "worlds",
        "seeds",
        "goals",
        "goal_rate",
        "goal_low",
        "goal_high",
        "collisions",
        "collision_rate",
        "collision_low",
        "collision_high",
        "other",
        "mean_return",
        "median_time_to_goal_s",
        "mean_speed_m_s",
        "mean_uncertainty",
    ]
    written.append(
        _write(
            out / "settings.csv",
            ["setting", *keys, *(f"hit_{c}" for c in classes)],
            [[r["setting"], *(r[k] for k in keys), *(r["hits"].get(c, 0) for c in classes)] for r in rows],
        )
    )
    paired = []
    for c in compared:
        row = [c["setting"], c["reference"], c["pairs"]]
        for test in ("goal", "collision"):
            row += [c[test][k] for k in ("both", "only_a", "only_b", "neither", "p_value")]
        for diff in ("return", "time_to_goal"):
            row += [c[diff][k] for k in ("mean_difference", "low", "high", "n")]
        paired.append(row)
    header = ["setting", "reference", "pairs"]
    header += [
        f"{t}_{k}"
        for t in ("goal", "collision")
        for k in ("both", "only_setting", "only_reference", "neither", "p_value")
    ]
    header += [f"{d}_{k}" for d in ("return", "time_to_goal") for k in ("difference", "low", "high", "pairs")]
    written.append(_write(out / "paired.csv", header, paired))
    written.append(
        _write(
            out / "seeds.csv",
            ["setting", "seed", "runs", "goal_rate", "collision_rate", "mean_return"],
            [
                [s[k] for k in ("setting", "seed", "runs", "goal_rate", "collision_rate", "mean_return")]
                for s in seeds
            ],
        )
    )
    return written
