"""`python -m tools.bench suites=[sim,...]`: run benchmark suites, print a table, write JSON.

Benchmarks (not timed tests) are how the project shows its speed targets; every row of a
run is measured on the same machine in the same process, so ratios between rows are fair.
"""

from __future__ import annotations

import importlib
import json
import platform
import time
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf


def machine_info() -> dict:
    """Describe the machine a benchmark ran on (quoted next to every figure)."""
    import os

    return {
        "host": platform.node(),
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
    }


def format_table(rows: list[dict]) -> str:
    """Render rows as a Markdown table with the union of their keys as columns."""
    columns: list[str] = []
    for row in rows:
        columns += [key for key in row if key not in columns]
    cells = [[_fmt(row.get(col, "")) for col in columns] for row in rows]
    widths = [max(len(col), *(len(c[i]) for c in cells)) if cells else len(col) for i, col in enumerate(columns)]

    def line(values: list[str]) -> str:
        return "| " + " | ".join(v.ljust(w) for v, w in zip(values, widths)) + " |"

    return "\n".join([line(columns), "|" + "|".join("-" * (w + 2) for w in widths) + "|", *map(line, cells)])


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


@hydra.main(version_base=None, config_path="../conf", config_name="bench")
def main(cfg: DictConfig) -> None:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    results = {"machine": machine_info(), "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "suites": {}}
    for suite in cfg.suites:
        module = importlib.import_module(f"tools.bench_suites.{suite}")
        rows = module.run(cfg.get(suite, OmegaConf.create({})))
        results["suites"][suite] = rows
        print(f"\n## {suite}\n\n{format_table(rows)}")
    path = out_dir / "bench.json"
    path.write_text(json.dumps(results, indent=2))
    print(f"\nmachine: {results['machine']}\nresults written to {path}")


if __name__ == "__main__":
    main()
