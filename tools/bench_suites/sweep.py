"""Sweep benchmark: the cost of running jobs through a Hydra launcher against the jobs' own work.

A joblib multirun of `jobs` trivial jobs (tools/bench_suites/sweep_job.py, `work_s` seconds of a
pure-Python loop each) on `n_jobs` workers: its wall time against the ideal (the work the jobs
measured inside themselves, divided over the workers), and the wall time of one Hydra process
that does no work (interpreter start, Hydra's config composition, job dir and logs). Where the
overhead goes, from the times the jobs record: the launching process until its first worker
exists (start, imports, composing every job's config once to validate the sweep), a worker's
start until its first job runs (interpreter, joblib with numpy, Hydra, the pickled job, composing
its config), the gap between two jobs in one worker (composing, job dir, logs) and the last job's
end until the multirun exits (results, workers shut down). A study job's own imports (torch,
PyBullet) and stages are not in these rows: they are the job's work.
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


def _timed(args: list[str], cwd: str) -> tuple[float, float, float]:
    """(wall time, epoch start, epoch end) of one command (run in cwd, its own Hydra dirs there); raises if it fails."""
    started, clock = time.perf_counter(), time.time()
    subprocess.run(
        args, cwd=cwd, check=True, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"}
    )
    return time.perf_counter() - started, clock, time.time()


def timeline(records: list[dict], started: float, ended: float) -> list[dict]:
    """Where a multirun's time outside the work went, from the jobs' records (epoch seconds) and the run's start/end."""
    workers: dict[int, list[dict]] = {}
    for record in sorted(records, key=lambda r: r["started"]):
        workers.setdefault(record["pid"], []).append(record)
    firsts = [jobs[0] for jobs in workers.values()]
    gaps = [b["started"] - a["ended"] for jobs in workers.values() for a, b in zip(jobs, jobs[1:])]
    rows = []
    if all(r["process_started"] is not None for r in firsts):
        rows += [
            {
                "name": "launching process: start to first worker",
                "value": min(r["process_started"] for r in firsts) - started,
                "unit": "s",
            },
            {
                "name": "worker: start to its first job (mean)",
                "value": sum(r["started"] - r["process_started"] for r in firsts) / len(firsts),
                "unit": "s",
                "workers": len(workers),
            },
        ]
    if gaps:
        rows.append(
            {"name": "between two jobs in one worker (mean)", "value": sum(gaps) / len(gaps), "unit": "s"}
        )
    rows.append(
        {
            "name": "last job's end to the multirun's exit",
            "value": ended - max(r["ended"] for r in records),
            "unit": "s",
        }
    )
    return rows


def run(cfg: DictConfig) -> list[dict]:
    jobs, n_jobs, work_s = int(cfg.get("jobs", 4)), int(cfg.get("n_jobs", 2)), float(cfg.get("work_s", 2.0))
    iterations = iterations_for(work_s)
    with tempfile.TemporaryDirectory() as tmp:
        sweep = Path(tmp) / "multirun"
        wall, started, ended = _timed(
            [
                *JOB,
                "-m",
                f"+iterations={iterations}",
                f"+job={','.join(map(str, range(jobs)))}",
                "hydra/launcher=joblib",
                f"hydra.launcher.n_jobs={n_jobs}",
                f"hydra.sweep.dir={sweep}",
            ],
            tmp,
        )
        records = [json.loads((sweep / str(i) / "work.json").read_text()) for i in range(jobs)]
        single, _, _ = _timed([*JOB, "+iterations=0", f"hydra.run.dir={Path(tmp) / 'single'}"], tmp)
    inside = [r["work_s"] for r in records]
    ideal = sum(inside) / min(n_jobs, jobs)
    return [
        {
            "name": "job work, measured inside the job (mean)",
            "value": sum(inside) / jobs,
            "unit": "s",
            "jobs": jobs,
        },
        {"name": f"ideal wall: all jobs' work over {n_jobs} workers", "value": ideal, "unit": "s"},
        {"name": f"joblib multirun wall ({jobs} jobs, n_jobs={n_jobs})", "value": wall, "unit": "s"},
        {"name": "multirun overhead (wall - ideal)", "value": wall - ideal, "unit": "s"},
        {"name": "multirun wall / ideal", "value": wall / ideal, "unit": "ratio"},
        *timeline(records, started, ended),
        {"name": "one Hydra process without work (start, compose, job dir)", "value": single, "unit": "s"},
    ]
