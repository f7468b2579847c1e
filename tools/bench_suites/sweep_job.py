"""A trivial Hydra job for the `sweep` bench suite: a fixed pure-Python loop, its own time written to work.json.

`python -m tools.bench_suites.sweep_job -m +iterations=N +job=0,1,2,3 hydra/launcher=joblib`
"""

from __future__ import annotations

import json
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


@hydra.main(version_base=None, config_path=None, config_name=None)
def main(cfg: DictConfig) -> None:
    """Do the work; write how long it took inside the job."""
    seconds = work(int(cfg.iterations))
    (Path(HydraConfig.get().runtime.output_dir) / "work.json").write_text(json.dumps({"work_s": seconds}))


if __name__ == "__main__":
    main()
