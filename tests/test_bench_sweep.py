"""The `sweep` bench suite runs a small joblib multirun and reports its wall time against the jobs' own work."""

from __future__ import annotations

import math

from omegaconf import OmegaConf

from tools.bench_suites import sweep


def test_sweep_suite_rows():
    rows = {r["name"]: r for r in sweep.run(OmegaConf.create({"jobs": 2, "n_jobs": 2, "work_s": 0.1}))}
    assert all(math.isfinite(r["value"]) and r["unit"] in ("s", "ratio") for r in rows.values())
    work = rows["job work, measured inside the job (mean)"]["value"]
    wall = rows["joblib multirun wall (2 jobs, n_jobs=2)"]["value"]
    ideal = rows["ideal wall: all jobs' work over 2 workers"]["value"]
    assert work > 0 and ideal == work  # two jobs on two workers: one job's work
    assert rows["multirun overhead (wall - ideal)"]["value"] == wall - ideal
    assert rows["one Hydra process without work (start, compose, job dir)"]["value"] > 0
