"""A trivial Hydra job for the `sweep` bench suite: a fixed pure-Python loop, its own time written to work.json.

`python -m tools.bench_suites.sweep_job -m +iterations=N +job=0,1,2,3 hydra/launcher=joblib`
Besides the work's duration, work.json holds when the job started and ended and when its process
started (epoch seconds), so the suite can tell worker start-up from the launcher's cost between jobs.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig


def work(iterations: int) -> float:
    """Spin `iterations` steps of a pure-Python loop (no BLAS threads); its wall time in seconds."""
    started = time.perf_counter()
    total = 0
    for i in range(iterations):
        total += i * i
    return time.perf_counter() - started


def process_started() -> float | None:
    """When this process started, in epoch seconds (/proc: its start in 10 ms ticks since boot); None without /proc."""
    try:
        with open("/proc/self/stat") as stat:
            ticks = int(
                stat.read().rsplit(")", 1)[1].split()[19]
            )  # field 22, starttime, after the command name
        with open("/proc/uptime") as uptime:
            age = float(uptime.read().split()[0]) - ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None
    return time.time() - age


@hydra.main(version_base=None, config_path=None, config_name=None)
def main(cfg: DictConfig) -> None:
    """Do the work; write how long it took inside the job, when it ran, and in which process."""
    started = time.time()
    seconds = work(int(cfg.iterations))
    record = {
        "work_s": seconds,
        "started": started,
        "ended": time.time(),
        "pid": os.getpid(),
        "process_started": process_started(),
    }
    (Path(HydraConfig.get().runtime.output_dir) / "work.json").write_text(json.dumps(record))


if __name__ == "__main__":
    main()
