"""The runs of a closed-loop study (settings x seeds x worlds) and the statistics the studies page shows of them.

Each finished tools.evaluate_drive job (its closed_loop.json) gives one run per world: outcome, what was
hit, return, time to goal, mean speed and uncertainty. Rates get Wilson intervals over all runs of a
setting; settings are compared with a reference on the (world, seed) pairs both drove (McNemar's exact
test, a seeded paired bootstrap); the seed-to-seed spread is reported on its own.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tools.studies.outcome_stats import mcnemar_exact, pair_runs, paired_bootstrap, wilson_interval

CLOSED_LOOP = ("closed_loop.json", "evaluate_drive/closed_loop.json")  # tools.evaluate_drive's, tools.study's
BOOTSTRAP = {"n_resamples": 10000, "seed": 0}
REFERENCES = {
    "planner": ("sampling", {"hybrid": "hybrid_no_uncertainty"})
}  # the reference each experiment names


@dataclass(frozen=True)
class Run:
    """One drive of one setting on one world with one seed."""

    setting: str
    seed: str
    world: str
    outcome: str  # goal, collision or the end reason
    hit: str  # the class hit in a collision, else ""
    ret: float
    time_to_goal: float  # sim seconds to the goal; NaN when the goal was not reached
    speed: float
    uncertainty: float
    progress: float

    @property
    def end(self) -> str:
        """goal, collision: <class>, or other."""
        if self.outcome == "goal":
            return "goal"
        return f"collision: {self.hit or 'unknown'}" if self.outcome == "collision" else "other"


def closed_loop_file(job_dir: Path) -> Path | None:
    """The job's closed_loop.json, if it has one."""
    return next((job_dir / name for name in CLOSED_LOOP if (job_dir / name).is_file()), None)


def _num(value) -> float:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan


def runs_of(result: dict, setting: str, seed: str) -> list[Run]:
    """Every world of one closed_loop.json as a Run."""
    runs = []
    for world, score in (result.get("worlds") or {}).items():
        outcome = str(score.get("outcome") or score.get("end_reason") or "unknown")
        runs.append(
            Run(
                setting,
                seed,
                str(world),
                outcome,
                str(score.get("hit") or "") if outcome == "collision" else "",
                _num(score.get("return")),
                _num(score.get("sim_time_s")) if outcome == "goal" else math.nan,
                _num(score.get("mean_speed_m_s")),
                _num(score.get("mean_uncertainty")),
                _num(score.get("progress")),
            )
        )
    return runs


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def short_names(labels: list[str]) -> dict[str, str]:
    """Setting labels (`planner=hybrid drive.worlds=80`) by what differs between them: the value alone when one key
    differs (`hybrid`; `key=value` for a number), else those keys' `key=value`; the label when names would clash."""
    parts = [dict(p.split("=", 1) for p in label.split(" ") if "=" in p) for label in labels]
    keys = [k for k in dict.fromkeys(k for d in parts for k in d) if len({d.get(k) for d in parts}) > 1]
    if len(keys) == 1:
        names = [d.get(keys[0], label) for d, label in zip(parts, labels)]
        if any(_is_number(n) for n in names):  # a bare 0.3 says nothing: planner.throttle=0.3
            names = [f"{keys[0]}={n}" if keys[0] in d else n for d, n in zip(parts, names)]
    else:
        names = [" ".join(f"{k}={d[k]}" for k in keys if k in d) or label for d, label in zip(parts, labels)]
    return dict(zip(labels, names)) if len(set(names)) == len(labels) else {label: label for label in labels}


def reference_plan(
    settings: list[str], experiment: str, reference: str | None, pairs: dict[str, str] | None
) -> tuple[str | None, dict[str, str], str]:
    """(reference, extra pairs {setting: its own reference}, problem): the given reference, else the experiment's."""
    default_ref, default_pairs = REFERENCES.get(experiment, (None, {}))
    ref = reference if reference is not None else default_ref
    extra = dict(pairs) if pairs is not None else ({} if reference is not None else dict(default_pairs))
    wanted = [ref] if ref else []
    wanted += [name for pair in extra.items() for name in pair]
    missing = [name for name in wanted if name not in settings]
    if missing:
        source = (
            "given" if reference is not None or pairs is not None else f"named by experiment {experiment}"
        )
        return (
            None,
            {},
            (
                f"reference setting {missing[0]} ({source}) is not in the study; it holds "
                + ", ".join(settings)
            ),
        )
    return ref, extra, ""


def by_setting(runs: list[Run]) -> dict[str, list[Run]]:
    """Runs per setting, in first-seen order."""
    out: dict[str, list[Run]] = {}
    for run in runs:
        out.setdefault(run.setting, []).append(run)
    return out


def _nanmean(values: list[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return float(np.mean(finite)) if finite else math.nan


def setting_rows(runs: list[Run]) -> list[dict]:
    """Per setting: runs, worlds, seeds, goal and collision counts with Wilson intervals, hits per class, means."""
    rows = []
    for setting, members in by_setting(runs).items():
        n = len(members)
        goals = sum(r.outcome == "goal" for r in members)
        collisions = sum(r.outcome == "collision" for r in members)
        times = [r.time_to_goal for r in members if not math.isnan(r.time_to_goal)]
        rows.append(
            {
                "setting": setting,
                "runs": n,
                "worlds": len({r.world for r in members}),
                "seeds": len({r.seed for r in members}),
                "goals": goals,
                "goal_rate": goals / n,
                "goal_low": wilson_interval(goals, n)[0],
                "goal_high": wilson_interval(goals, n)[1],
                "collisions": collisions,
                "collision_rate": collisions / n,
                "collision_low": wilson_interval(collisions, n)[0],
                "collision_high": wilson_interval(collisions, n)[1],
                "hits": dict(sorted(Counter(r.hit for r in members if r.outcome == "collision").items())),
                "other": n - goals - collisions,
                "mean_return": _nanmean([r.ret for r in members]),
                "median_time_to_goal_s": float(np.median(times)) if times else math.nan,
                "mean_speed_m_s": _nanmean([r.speed for r in members]),
                "mean_uncertainty": _nanmean([r.uncertainty for r in members]),
            }
        )
    return rows


def compare(runs: list[Run], setting: str, reference: str) -> dict:
    """setting against reference on the (world, seed) pairs both drove: McNemar on goal and collision, bootstrap on
    the difference of return and of time to goal (setting minus reference; pairs that both reached the goal)."""
    table = by_setting(runs)
    pairs = pair_runs(
        {(r.world, r.seed): r for r in table[setting]}, {(r.world, r.seed): r for r in table[reference]}
    )
    a = [p[1] for p in pairs]
    b = [p[2] for p in pairs]
    goal = mcnemar_exact([r.outcome == "goal" for r in a], [r.outcome == "goal" for r in b])
    collision = mcnemar_exact([r.outcome == "collision" for r in a], [r.outcome == "collision" for r in b])
    ret = paired_bootstrap([r.ret for r in a], [r.ret for r in b], **BOOTSTRAP)
    time = paired_bootstrap([r.time_to_goal for r in a], [r.time_to_goal for r in b], **BOOTSTRAP)
    return {
        "setting": setting,
        "reference": reference,
        "pairs": len(pairs),
        "goal": goal,
        "collision": collision,
        "return": ret,
        "time_to_goal": time,
    }


def comparisons(runs: list[Run], reference: str | None, extra: dict[str, str]) -> list[dict]:
    """Every other setting against the reference, then each extra (setting, its own reference) pair."""
    settings = list(by_setting(runs))
    plan = [(s, reference) for s in settings if reference and s != reference]
    plan += [(s, r) for s, r in extra.items() if (s, r) not in plan and s != r]
    return [compare(runs, s, r) for s, r in plan]


def seed_rows(runs: list[Run]) -> list[dict]:
    """Per setting and seed: runs, goal and collision rate, mean return (the seed-to-seed spread)."""
    rows = []
    for setting, members in by_setting(runs).items():
        for seed in sorted({r.seed for r in members}, key=lambda s: (len(s), s)):
            mine = [r for r in members if r.seed == seed]
            rows.append(
                {
                    "setting": setting,
                    "seed": seed,
                    "runs": len(mine),
                    "goal_rate": sum(r.outcome == "goal" for r in mine) / len(mine),
                    "collision_rate": sum(r.outcome == "collision" for r in mine) / len(mine),
                    "mean_return": _nanmean([r.ret for r in mine]),
                }
            )
    return rows


def read_closed_loop(job_dir: Path) -> dict | None:
    """The job's closed_loop.json as a dict, or None."""
    path = closed_loop_file(job_dir)
    return json.loads(path.read_text()) if path else None
