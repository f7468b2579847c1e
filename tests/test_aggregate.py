"""tools.aggregate on multirun dirs laid out as each tool and launcher writes them: rows, statuses and errors,
t-intervals over seed replicates, a closed-loop study's Wilson rates and paired comparisons against the reference its
experiment names, figures with captions, and bad input refused in one line."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml
from programs import run_tool
from scipy import stats

from tools.studies.aggregation import aggregate, find_jobs
from tools.studies.outcome_stats import paired_bootstrap, wilson_interval

ROOT = Path(__file__).resolve().parents[1]


def job(root: Path, name: str, overrides: list[str], job_id: str = "") -> Path:
    """A Hydra job dir with its .hydra/overrides.yaml and hydra.yaml."""
    path = root / name
    (path / ".hydra").mkdir(parents=True)
    (path / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
    (path / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump({"hydra": {"job": {"id": job_id, "num": 0}}}))
    return path


def closed_loop(goals: int, runs: int, ret: float, speed: float, unc: float) -> dict:
    """closed_loop.json as tools.evaluate_drive writes it (the totals aggregate reads)."""
    return {
        "totals": {
            "runs": runs,
            "goals": goals,
            "collisions": runs - goals,
            "mean_progress": 0.5,
            "mean_return": ret,
            "mean_speed_m_s": speed,
            "mean_uncertainty": unc,
            "planning_ms": {"plan_time": {"median_ms": 3.0}},
        },
        "worlds": {},
    }


@pytest.mark.slow
def test_study_rows_grouped_over_seeds_with_t_intervals_and_figures(tmp_path):
    returns = {
        ("0", "0"): 1.0,
        ("0", "1"): 2.0,
        ("0", "2"): 4.0,
        ("1", "0"): 5.0,
        ("1", "1"): 6.0,
        ("1", "2"): 7.0,
    }
    for i, ((beta, seed), ret) in enumerate(returns.items()):
        path = job(
            tmp_path,
            str(i),
            ["+experiment=sensitivity", f"planner.nmpc.beta_sigma={beta}", f"planner_seed={seed}"],
        )
        scalars = {
            "goal_rate": ret / 10,
            "mean_return": ret,
            "mean_speed_m_s": 1 + float(beta),
            "mean_uncertainty": 0.1 * ret,
        }
        (path / "metrics.json").write_text(
            json.dumps({"study": "sensitivity", "scalars": scalars, "per_step": {}})
        )
    jobs, table, figures = aggregate(tmp_path, tmp_path)
    assert [j.status for j in jobs] == ["ok"] * 6
    mean, sd = 7 / 3, math.sqrt(((1 - 7 / 3) ** 2 + (2 - 7 / 3) ** 2 + (4 - 7 / 3) ** 2) / 2)
    half = stats.t.ppf(0.975, 2) * sd / math.sqrt(3)
    line = next(row for row in table.splitlines() if row.startswith("| planner.nmpc.beta_sigma=0 | 3 |"))
    assert f"{mean:.3g} [{mean - half:.3g}, {mean + half:.3g}]" in line
    assert "Every job: `experiment=sensitivity`" in table
    with open(tmp_path / "aggregate.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["planner.nmpc.beta_sigma"] for r in rows] == ["0", "0", "0", "1", "1", "1"]
    assert [float(r["mean_return"]) for r in rows] == list(returns.values())
    assert {f.name for f in figures} == {"beta_sigma.png", "speed_uncertainty.png"}
    assert all(f.stat().st_size > 10_000 for f in figures)


@pytest.mark.slow
def test_each_tools_own_outputs_and_failed_jobs_with_their_errors(tmp_path):
    drive = job(tmp_path, "drive", ["planner.collision_weight=4"])
    (drive / "closed_loop.json").write_text(json.dumps(closed_loop(3, 4, 12.5, 1.2, 0.05)))
    model = job(tmp_path, "model", ["checkpoint=a.pt"])
    per_step = {
        "macro_f1": [0.7, 0.6],
        "collision_auroc": [0.9, float("nan")],
        "displacement_error_m": [0.1, 0.3],
    }
    run = {
        "per_step": per_step,
        "uncertainty": {"event_mi": {"mean": [0.1, 0.3]}},
        "ood": {"event_mi": {"auroc": 0.8}},
    }
    (model / "metrics.json").write_text(json.dumps({"models": {"transformer H2": run}}))
    train = job(tmp_path, "train", ["model=lstm"])
    torch.save(
        {
            "format": "x",
            "info": {
                "history": [
                    {"epoch": 1, "train/total": 3.0},
                    {"epoch": 2, "train/total": 2.0, "val/total": 2.5},
                ]
            },
        },
        train / "ensemble.pt",
    )
    logged = job(tmp_path, "logged", ["drive.worlds=0"])
    (logged / "study.log").write_text(
        "[2026-01-01 00:00:00,000][__main__][INFO] - study custom\n"
        "[2026-01-01 00:00:01,000][__main__][ERROR] - drive.worlds must be at least 1, got 0\n"
    )
    job(tmp_path, "submitted", ["worlds=0"], job_id="4242")
    err = tmp_path / ".submitit" / "4242"
    err.mkdir(parents=True)
    (err / "4242_0_log.err").write_text("tools.evaluate_drive: error: worlds must be at least 1, got 0\n\n")
    job(tmp_path, "silent", ["x=1"])
    jobs = {j.path.name: j for j in find_jobs(tmp_path)}
    assert set(jobs) == {"drive", "model", "train", "logged", "submitted", "silent"}
    assert jobs["drive"].scalars["goal_rate"] == 0.75 and jobs["drive"].scalars["plan_time_median_ms"] == 3.0
    m = jobs["model"].scalars
    assert m["macro_f1@0"] == 0.7 and m["macro_f1@last"] == 0.6 and m["macro_f1/mean"] == pytest.approx(0.65)
    assert m["collision_auroc@0"] == 0.9 and "collision_auroc@last" not in m  # NaN is no number
    assert m["uncertainty/event_mi"] == pytest.approx(0.2) and m["ood_auroc/event_mi"] == 0.8
    assert jobs["model"].per_step["uncertainty/event_mi"] == [0.1, 0.3]
    assert jobs["train"].scalars == {"epochs": 2.0, "train/total": 2.0, "val/total": 2.5}
    assert (jobs["logged"].status, jobs["logged"].error) == (
        "failed",
        "drive.worlds must be at least 1, got 0",
    )
    assert jobs["submitted"].error == "tools.evaluate_drive: error: worlds must be at least 1, got 0"
    assert jobs["silent"].status == "failed" and "no error recorded" in jobs["silent"].error
    assert all(j.status == "ok" for n, j in jobs.items() if n in ("drive", "model", "train"))
    _, table, figures = aggregate(tmp_path, tmp_path / "out")
    assert "| logged | " in table and "failed: drive.worlds must be at least 1, got 0" in table
    assert [f.name for f in figures] == ["per_step.png"]


@pytest.mark.slow
def test_cli_writes_into_out_and_refuses_a_missing_or_empty_dir(tmp_path):
    path = job(tmp_path / "mr", "0", ["planner=pursuit"])
    (path / "closed_loop.json").write_text(json.dumps(closed_loop(1, 1, 3.0, 1.0, 0.0)))

    def run(*args):
        return run_tool("tools.aggregate", *args, f"hydra.run.dir={tmp_path / 'hydra'}", cwd=ROOT)

    ok = run(f"dir={tmp_path / 'mr'}", f"out={tmp_path / 'table'}")
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "table" / "aggregate.csv").is_file() and "1 of 1 jobs finished" in ok.stdout
    missing = subprocess.run(  # one refusal through a real `python -m`
        [
            sys.executable,
            "-m",
            "tools.aggregate",
            f"dir={tmp_path / 'nope'}",
            f"hydra.run.dir={tmp_path / 'hydra'}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert (
        missing.returncode == 2
        and missing.stderr.strip()
        == f"tools.aggregate: error: dir={tmp_path / 'nope'} does not exist or is not a directory"
    )
    (tmp_path / "empty").mkdir()
    empty = run(f"dir={tmp_path / 'empty'}")
    assert (
        empty.returncode == 2 and "holds no Hydra job" in empty.stderr and len(empty.stderr.splitlines()) == 1
    )


def world_score(outcome: str, ret: float, time_s: float, hit: str | None = None) -> dict:
    """One world of closed_loop.json as tools.evaluate_drive scores it."""
    return {
        "end_reason": f"episode_{outcome}",
        "outcome": outcome,
        "hit": hit,
        "return": ret,
        "sim_time_s": time_s,
        "mean_speed_m_s": 2.0 - ret / 100,
        "mean_uncertainty": 0.03 + ret / 1000,
        "progress": 0.9,
    }


def planner_study(root: Path, outcomes: dict[str, list[str]]) -> None:
    """A planner study of two seeds: per planner and world its outcome (g goal, t tree, h human, s step limit)."""
    names = {"g": "goal", "t": "collision", "h": "collision", "s": "step_limit"}
    for i, (planner, ends) in enumerate(outcomes.items()):
        for seed in (0, 1):
            path = job(
                root, f"{2 * i + seed}", ["+experiment=planner", f"planner={planner}", f"planner_seed={seed}"]
            )
            worlds = {
                str(w): world_score(
                    names[e],
                    -float(w + seed + i),
                    10.0 + w + i if e == "g" else 30.0,
                    {"t": "tree", "h": "human"}.get(e),
                )
                for w, e in enumerate(ends)
            }
            (path / "evaluate_drive").mkdir()
            (path / "evaluate_drive" / "closed_loop.json").write_text(
                json.dumps({"world": "ood", "worlds": worlds})
            )
            scalars = {
                "runs": len(ends),
                "goal_rate": ends.count("g") / len(ends),
            }  # tools.study's metrics.json
            (path / "metrics.json").write_text(
                json.dumps({"study": "planner", "scalars": scalars, "per_step": {}})
            )


@pytest.mark.slow
def test_a_planner_study_gets_wilson_rates_and_pairs_against_the_experiments_reference(tmp_path):
    planner_study(
        tmp_path, {"hybrid": list("ggggt"), "hybrid_no_uncertainty": list("gghst"), "sampling": list("ggtth")}
    )
    failed = job(tmp_path, "6", ["+experiment=planner", "planner=badgr", "planner_seed=0"])
    (failed / "study.log").write_text("[t][__main__][ERROR] - no checkpoint models/lstm_h10.pt\n")
    jobs, table, figures = aggregate(tmp_path, tmp_path)
    assert [j.status for j in jobs] == ["ok"] * 6 + ["failed"]
    assert (
        "Not finished (1 of 7; the tables are built from the rest): job `6` no checkpoint models/lstm_h10.pt"
        in table
    )
    low, high = wilson_interval(8, 10)
    assert f"| hybrid | 10 | 0.80 [{low:.2f}, {high:.2f}] | 0.20 [" in table and "| tree 2 |" in table
    with open(tmp_path / "paired.csv", newline="") as handle:
        paired = {(r["setting"], r["reference"]): r for r in csv.DictReader(handle)}
    assert list(paired) == [
        ("hybrid", "sampling"),
        ("hybrid_no_uncertainty", "sampling"),
        ("hybrid", "hybrid_no_uncertainty"),
    ]  # the experiment's reference, then its own pair
    row = paired[("hybrid", "sampling")]
    assert (row["pairs"], row["goal_only_setting"], row["goal_only_reference"]) == ("10", "4", "0")
    assert float(row["goal_p_value"]) == pytest.approx(stats.binomtest(4, 4).pvalue)  # 0.125
    hybrid = [-float(w + s) for s in (0, 1) for w in range(5)]
    sampling = [-float(w + s + 2) for s in (0, 1) for w in range(5)]
    expected = paired_bootstrap(hybrid, sampling, seed=0)
    assert (
        float(row["return_difference"]) == pytest.approx(2.0) and float(row["return_low"]) == expected["low"]
    )
    assert row["time_to_goal_pairs"] == "4" and float(row["time_to_goal_difference"]) == pytest.approx(-2.0)
    assert "| hybrid | sampling | 10 | 4 / 0 | 0.12 | 0 / 4 |" in table
    info = json.loads((tmp_path / "study.json").read_text())
    assert (info["worlds"], info["seeds"], info["world_kinds"], info["reference"]) == (
        5,
        ["0", "1"],
        ["ood"],
        "sampling",
    )
    captions = {f["file"]: f["caption"] for f in info["figures"]}
    assert [f.name for f in figures] == [
        "rates.png",
        "hits.png",
        "outcomes.png",
        "paired.png",
        "speed_uncertainty.png",
    ]
    assert "per-run means" in captions["speed_uncertainty.png"]  # no drive logs kept: said so
    assert all(f.stat().st_size > 10_000 for f in figures)


@pytest.mark.slow
def test_a_reference_the_study_does_not_hold_is_one_line_exit_2(tmp_path):
    planner_study(tmp_path / "mr", {"hybrid": list("gg"), "pursuit": list("gt")})

    def run(*args):
        return run_tool(
            "tools.aggregate", f"dir={tmp_path / 'mr'}", *args, f"hydra.run.dir={tmp_path / 'h'}", cwd=ROOT
        )

    named = run()
    assert named.returncode == 2 and named.stderr.splitlines() == [
        f"tools.aggregate: error: dir={tmp_path / 'mr'}: reference setting sampling (named by experiment planner) "
        "is not in the study; it holds hybrid, pursuit"
    ]
    given = run("reference=badgr")
    assert given.returncode == 2 and given.stderr.strip().endswith(
        "badgr (given) is not in the study; it holds hybrid, pursuit"
    )
    assert not (tmp_path / "mr" / "aggregate.md").exists()  # refused before anything was written
    ok = run("reference=pursuit")
    assert ok.returncode == 0, ok.stderr
    assert "| hybrid | pursuit | 4 | 2 / 0 | 0.5 | 0 / 2 | 0.5 |" in ok.stdout
