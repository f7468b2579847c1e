"""The `sweep` bench suite runs a small joblib multirun and reports its wall time against the jobs' own work,
and where the rest went: the launching process, a worker's start-up, the gap between jobs, the exit."""

from __future__ import annotations

import math

import pytest
from omegaconf import OmegaConf

from tools.bench_suites import sweep


@pytest.mark.slow
def test_sweep_suite_rows():
    rows = {r["name"]: r for r in sweep.run(OmegaConf.create({"jobs": 3, "n_jobs": 2, "work_s": 0.1}))}
    assert all(math.isfinite(r["value"]) and r["unit"] in ("s", "ratio") for r in rows.values())
    work = rows["job work, measured inside the job (mean)"]["value"]
    wall = rows["joblib multirun wall (3 jobs, n_jobs=2)"]["value"]
    ideal = rows["ideal wall: all jobs' work over 2 workers"]["value"]
    assert work > 0 and math.isclose(ideal, 1.5 * work)  # three jobs' work over two workers
    assert rows["multirun overhead (wall - ideal)"]["value"] == wall - ideal
    assert rows["one Hydra process without work (start, compose, job dir)"]["value"] > 0
    assert (
        rows["worker: start to its first job (mean)"]["workers"] == 2
    )  # loky reuses a worker for the third job
    parts = [
        "launching process: start to first worker",
        "worker: start to its first job (mean)",
        "between two jobs in one worker (mean)",
        "last job's end to the multirun's exit",
    ]
    assert all(rows[p]["value"] > 0 for p in parts)
    # each part lies inside the multirun's wall time; their sum need not: the second worker starts while the first works
    assert all(rows[p]["value"] < wall for p in parts)
