"""`python -m tools.bench suites=[sim,...]`: run benchmark suites, print a table, write JSON.

Benchmarks (not timed tests) are how the project shows its speed targets; every row of a
run is measured on the same machine in the same process, so ratios between rows are fair.
Each suite runs `repeats` times: a row's number is the median, with its min, the load average,
CPU time against wall time, and the CPU other processes took meanwhile; a warning says when
they took more than `busy_cores` cores (tools/bench_suites/conditions.py).
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from tools.bench_suites.conditions import (
    busy_warning,
    conditions_record,
    format_table,
    machine_info,
    measure,
    merge_runs,
)
from tools.common.cli import fail, tool_main

SUITES = (
    "sim",
    "link",
    "sitl",
    "models",
    "planning",
    "sweep",
    "record",
)  # the modules of tools/bench_suites with a run(cfg)


@tool_main("bench")
def main(cfg: DictConfig) -> None:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    repeats, busy_cores = int(cfg.get("repeats", 3)), float(cfg.get("busy_cores", 0.25))
    if repeats < 1:
        fail("tools.bench", f"repeats must be at least 1, got {repeats}")
    results = {
        "machine": machine_info(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "repeats": repeats,
        "suites": {},
        "conditions": {},
        "warnings": [],
    }
    unknown = [str(s) for s in cfg.suites if str(s) not in SUITES]
    if unknown:
        fail("tools.bench", f"suites: unknown {', '.join(unknown)}; available: {', '.join(SUITES)}")
    for suite in cfg.suites:
        module = importlib.import_module(f"tools.bench_suites.{suite}")
        suite_cfg = cfg.get(suite, OmegaConf.create({}))
        runs = [measure(lambda: module.run(suite_cfg)) for _ in range(repeats)]  # noqa: B023 (run at once)
        results["suites"][suite] = merge_runs(runs)
        results["conditions"][suite] = conditions_record([cond for _, cond in runs])
        print(f"\n## {suite}\n\n{format_table(results['suites'][suite])}")
        warning = busy_warning(suite, [cond for _, cond in runs], busy_cores)
        if warning:
            results["warnings"].append(warning)
            print(f"tools.bench: {warning}", file=sys.stderr, flush=True)
    path = out_dir / "bench.json"
    path.write_text(json.dumps(results, indent=2))
    print(f"\nmachine: {results['machine']}\nresults written to {path}")


if __name__ == "__main__":
    main()
