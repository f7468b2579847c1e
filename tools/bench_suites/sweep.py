"""Sweep benchmark: the cost of running jobs through a Hydra launcher against the jobs' own work.

A joblib multirun of `jobs` trivial jobs (tools/bench_suites/sweep_job.py, `work_s` seconds of a
pure-Python loop each) on `n_jobs` workers: its wall time against the ideal (the work the jobs
measured inside themselves, divided over the workers), and the wall time of one Hydra process
that does no work (interpreter start, Hydra's config composition, job dir and logs). A study
job's own imports (torch, PyBullet) and stages are not in these rows: they are the job's work.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from omegaconf import DictConfig

from tools.bench_suites.sweep_job import work

JOB = [sys.executable, "-m", "tools.bench_suites.sweep_job"]


def iterations_for(seconds: float) -> int:
    """Loop steps that take about `seconds` on this machine now."""
    probe = 200_000
    return max(1, int(probe * seconds / max(work(probe), 1e-6)))


def _timed(args: list[str], cwd: str) -> float:
    """Wall time of one command (run in cwd, its own Hydra dirs there); raises when it fails."""
    started = time.perf_counter()
    subprocess.run(args, cwd=cwd, check=True, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    return time.perf_counter() - started


def run(cfg: DictConfig) -> list[dict]:
    jobs, n_jobs, work_s = int(cfg.get("jobs", 4)), int(cfg.get("n_jobs", 2)), float(cfg.get("work_s", 2.0))
    iterations = iterations_for(work_s)
    with tempfile.TemporaryDirectory() as tmp:
        sweep = Path(tmp) / "multirun"
        wall = _timed([*JOB, "-m", f"+iterations={iterations}", f"+job={','.join(map(str, range(jobs)))}",
                       "hydra/launcher=joblib", f"hydra.launcher.n_jobs={n_jobs}", f"hydra.sweep.dir={sweep}"], tmp)
        inside = [json.loads((sweep / str(i) / "work.json").read_text())["work_s"] for i in range(jobs)]
        single = _timed([*JOB, "+iterations=0", f"hydra.run.dir={Path(tmp) / 'single'}"], tmp)
    ideal = sum(inside) / min(n_jobs, jobs)
    return [
        {"name": "job work, measured inside the job (mean)", "value": sum(inside) / jobs, "unit": "s", "jobs": jobs},
        {"name": f"ideal wall: all jobs' work over {n_jobs} workers", "value": ideal, "unit": "s"},
        {"name": f"joblib multirun wall ({jobs} jobs, n_jobs={n_jobs})", "value": wall, "unit": "s"},
        {"name": "multirun overhead (wall - ideal)", "value": wall - ideal, "unit": "s"},
        {"name": "multirun wall / ideal", "value": wall / ideal, "unit": "ratio"},
        {"name": "one Hydra process without work (start, compose, job dir)", "value": single, "unit": "s"},
    ]
