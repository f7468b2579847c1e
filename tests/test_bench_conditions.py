"""tools.bench reports every figure's min and median over repeated runs and the load it was measured under."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tools.bench_suites.conditions import busy_warning, measure, merge_runs

REPO = Path(__file__).resolve().parent.parent


def workload() -> list[dict]:
    """A fixed amount of real work, reported as one throughput row and one stage-timing row."""
    a = np.random.default_rng(0).standard_normal((256, 256))
    for _ in range(200):
        a = np.tanh(a @ a.T / 256)
    return [
        {"name": "matmul", "value": float(a.std()) + 1.0, "unit": "x"},
        {"name": "stage", "median_ms": float(abs(a).mean()), "p95_ms": float(abs(a).max()), "ticks": 4},
    ]


@pytest.mark.slow
def test_rows_carry_min_median_and_the_conditions_of_their_runs():
    runs = [measure(workload) for _ in range(3)]
    rows = {row["name"]: row for row in merge_runs(runs)}
    for row in rows.values():
        assert row["runs"] == 3 and row["min"] <= row["median"] and row["load_1m"] >= 0.0
        assert row["cpu_per_wall"] > 0.0 and row["others_cores"] is not None and row["others_cores"] >= 0.0
    assert rows["stage"]["median_ms"] <= rows["stage"]["p95_ms"] and rows["stage"]["ticks"] == 4
    assert rows["matmul"]["value"] == rows["matmul"]["median"]


@pytest.mark.slow
def test_a_busy_machine_is_warned_about():
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        _, conditions = measure(lambda: workload() + workload())
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    assert conditions.others_cores > 0.5
    warning = busy_warning("sim", [conditions], busy_cores=0.25)
    assert warning is not None and "busy during 1 of 1 runs" in warning and "may read slow" in warning


@pytest.mark.slow
def test_unknown_suite_is_refused_with_the_list(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "tools.bench", "suites=[simm]", f"hydra.run.dir={tmp_path}"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert (
        proc.stderr.strip()
        == "tools.bench: error: suites: unknown simm; available: sim, link, sitl, models, planning, sweep, record"
    )
