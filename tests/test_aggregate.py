"""tools.aggregate on multirun dirs laid out as each tool and launcher writes them: rows, statuses and errors,
t-intervals over seed replicates, figures, and bad input refused in one line."""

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
from scipy import stats

from tools.aggregate import aggregate, find_jobs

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
    return {"totals": {"runs": runs, "goals": goals, "collisions": runs - goals, "mean_progress": 0.5,
                       "mean_return": ret, "mean_speed_m_s": speed, "mean_uncertainty": unc,
                       "planning_ms": {"plan_time": {"median_ms": 3.0}}}, "worlds": {}}


def test_study_rows_grouped_over_seeds_with_t_intervals_and_figures(tmp_path):
    returns = {("0", "0"): 1.0, ("0", "1"): 2.0, ("0", "2"): 4.0, ("1", "0"): 5.0, ("1", "1"): 6.0, ("1", "2"): 7.0}
    for i, ((beta, seed), ret) in enumerate(returns.items()):
        path = job(tmp_path, str(i), ["+experiment=sensitivity", f"planner.nmpc.beta_sigma={beta}", f"planner_seed={seed}"])
        scalars = {"goal_rate": ret / 10, "mean_return": ret, "mean_speed_m_s": 1 + float(beta), "mean_uncertainty": 0.1 * ret}
        (path / "metrics.json").write_text(json.dumps({"study": "sensitivity", "scalars": scalars, "per_step": {}}))
    jobs, table, figures = aggregate(tmp_path, tmp_path)
    assert [j.status for j in jobs] == ["ok"] * 6
    mean, sd = 7 / 3, math.sqrt(((1 - 7 / 3) ** 2 + (2 - 7 / 3) ** 2 + (4 - 7 / 3) ** 2) / 2)
    half = stats.t.ppf(0.975, 2) * sd / math.sqrt(3)
    line = next(row for row in table.splitlines() if row.startswith("| planner.nmpc.beta_sigma=0 | 3 |"))
    assert f"{mean:.4g} [{mean - half:.4g}, {mean + half:.4g}]" in line
    assert "Every job: `experiment=sensitivity`" in table
    with open(tmp_path / "aggregate.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["planner.nmpc.beta_sigma"] for r in rows] == ["0", "0", "0", "1", "1", "1"]
    assert [float(r["mean_return"]) for r in rows] == list(returns.values())
    assert {f.name for f in figures} == {"beta_sigma.png", "speed_uncertainty.png"}
    assert all(f.stat().st_size > 10_000 for f in figures)


def test_each_tools_own_outputs_and_failed_jobs_with_their_errors(tmp_path):
    drive = job(tmp_path, "drive", ["planner.collision_weight=4"])
    (drive / "closed_loop.json").write_text(json.dumps(closed_loop(3, 4, 12.5, 1.2, 0.05)))
    model = job(tmp_path, "model", ["checkpoint=a.pt"])
    per_step = {"macro_f1": [0.7, 0.6], "collision_auroc": [0.9, float("nan")], "displacement_error_m": [0.1, 0.3]}
    run = {"per_step": per_step, "uncertainty": {"event_mi": {"mean": [0.1, 0.3]}},
           "ood": {"event_mi": {"auroc": 0.8}}}
    (model / "metrics.json").write_text(json.dumps({"models": {"transformer H2": run}}))
    train = job(tmp_path, "train", ["model=lstm"])
    torch.save({"format": "x", "info": {"history": [{"epoch": 1, "train/total": 3.0}, {"epoch": 2, "train/total": 2.0,
                                                                                    "val/total": 2.5}]}},
               train / "ensemble.pt")
    logged = job(tmp_path, "logged", ["drive.worlds=0"])
    (logged / "study.log").write_text("[2026-01-01 00:00:00,000][__main__][INFO] - study custom\n"
                                      "[2026-01-01 00:00:01,000][__main__][ERROR] - drive.worlds must be at least 1, got 0\n")
    submitted = job(tmp_path, "submitted", ["worlds=0"], job_id="4242")
    err = tmp_path / ".submitit" / "4242"
    err.mkdir(parents=True)
    (err / "4242_0_log.err").write_text("tools.evaluate_drive: error: worlds must be at least 1, got 0\n\n")
    silent = job(tmp_path, "silent", ["x=1"])
    jobs = {j.path.name: j for j in find_jobs(tmp_path)}
    assert set(jobs) == {"drive", "model", "train", "logged", "submitted", "silent"}
    assert jobs["drive"].scalars["goal_rate"] == 0.75 and jobs["drive"].scalars["plan_time_median_ms"] == 3.0
    m = jobs["model"].scalars
    assert m["macro_f1@0"] == 0.7 and m["macro_f1@last"] == 0.6 and m["macro_f1/mean"] == pytest.approx(0.65)
    assert m["collision_auroc@0"] == 0.9 and "collision_auroc@last" not in m  # NaN is no number
    assert m["uncertainty/event_mi"] == pytest.approx(0.2) and m["ood_auroc/event_mi"] == 0.8
    assert jobs["model"].per_step["uncertainty/event_mi"] == [0.1, 0.3]
    assert jobs["train"].scalars == {"epochs": 2.0, "train/total": 2.0, "val/total": 2.5}
    assert (jobs["logged"].status, jobs["logged"].error) == ("failed", "drive.worlds must be at least 1, got 0")
    assert jobs["submitted"].error == "tools.evaluate_drive: error: worlds must be at least 1, got 0"
    assert jobs["silent"].status == "failed" and "no error recorded" in jobs["silent"].error
    assert all(j.status == "ok" for n, j in jobs.items() if n in ("drive", "model", "train"))
    _, table, figures = aggregate(tmp_path, tmp_path / "out")
    assert "| logged | " in table and "failed: drive.worlds must be at least 1, got 0" in table
    assert [f.name for f in figures] == ["per_step.png"]


def test_cli_writes_into_out_and_refuses_a_missing_or_empty_dir(tmp_path):
    path = job(tmp_path / "mr", "0", ["planner=pursuit"])
    (path / "closed_loop.json").write_text(json.dumps(closed_loop(1, 1, 3.0, 1.0, 0.0)))

    def run(*args):
        return subprocess.run([sys.executable, "-m", "tools.aggregate", *args], cwd=ROOT, capture_output=True,
                              text=True, timeout=120)

    ok = run(str(tmp_path / "mr"), "--out", str(tmp_path / "table"))
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "table" / "aggregate.csv").is_file() and "1 of 1 jobs finished" in ok.stdout
    missing = run(str(tmp_path / "nope"))
    assert missing.returncode == 2 and missing.stderr.strip() == \
        f"tools.aggregate: error: DIR={tmp_path / 'nope'} does not exist or is not a directory"
    (tmp_path / "empty").mkdir()
    empty = run(str(tmp_path / "empty"))
    assert empty.returncode == 2 and "holds no Hydra job" in empty.stderr and len(empty.stderr.splitlines()) == 1
