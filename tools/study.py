"""`python -m tools.study -m +experiment=NAME [hydra/launcher=joblib|submitit_local|cluster] [overrides]`.

A study is a Hydra multirun: the experiment file (conf/experiment/) sets `hydra.sweeper.params`, the
launcher runs one job per sweep point, and each job runs the stages of conf/study.yaml in order
(tools/studies/job.py, tools/studies/stages.py) and writes metrics.json (scalars and per-step curves) into its job dir.
The multirun ends by writing the sweep's table (tools.aggregate). A job whose config is refused
writes its error into its log (`study.log`), the others go on, and the multirun names it and exits
with code 1. Before any job starts, the config of every value of every swept key is composed once
(tools/studies/check.py): an unknown experiment or key is one line, exit code 2.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from tools.common.cli import DEBUG_ENV, fail, tool_main
from tools.studies.check import preflight
from tools.studies.job import METRICS, TOOL, run_stages

log = logging.getLogger(__name__)


@tool_main("study")
def main(cfg: DictConfig) -> None:
    """One sweep point: its stages, then metrics.json; a refused config is logged and fails this job only."""
    hydra_cfg = HydraConfig.get()
    out_dir = Path(hydra_cfg.runtime.output_dir)
    try:
        run_stages(cfg, out_dir)
    except (ValueError, TypeError) as exc:  # a bad value: a tool's own one-line error
        message = str(exc) or type(exc).__name__
        log.error("%s", message)
        if os.environ.get(DEBUG_ENV) == "1":
            raise
        if hydra_cfg.mode == RunMode.MULTIRUN:
            return  # the job log holds the error; the sweep's other jobs go on and StudyReport lists this one
        fail(TOOL, message)
    except Exception as exc:
        log.error("%s: %s", type(exc).__name__, exc)
        raise
    print(f"metrics written to {out_dir / METRICS}", flush=True)


if __name__ == "__main__":
    sys.argv[1:] = preflight(TOOL, sys.argv[1:])
    main()
