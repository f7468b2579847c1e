"""`python -m tools.study -m +experiment=NAME [hydra/launcher=joblib|submitit_local|cluster] [overrides]`.

A study is a Hydra multirun: the experiment file (conf/experiment/) sets `hydra.sweeper.params`, the
launcher runs one job per sweep point, and each job runs the stages of conf/study.yaml in order
(tools/study_stages.py) and writes metrics.json (scalars and per-step curves) into its job dir.
The multirun ends by writing the sweep's table (tools.aggregate). A job whose config is refused
writes its error into its log (`study.log`), the others go on, and the multirun names it and exits
with code 1. Before any job starts, the config of every value of every swept key is composed once
(tools/study_check.py): an unknown experiment or key is one line, exit code 2.
"""

from __future__ import annotations

import json
import logging
import os
import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from hydra.utils import to_absolute_path
from omegaconf import DictConfig

from tools.cli import DEBUG_ENV, fail
from tools.study_check import preflight
from tools.study_metrics import drive_scalars, model_per_step, model_scalars, train_scalars

log = logging.getLogger(__name__)
TOOL = "tools.study"
STAGES = ("collect", "train", "evaluate_model", "evaluate_drive")  # the order a job runs them in
NEEDS = {"train": "collect", "evaluate_model": "train"}
METRICS = "metrics.json"


class StudyReport(Callback):
    """Hydra callback: after a study's multirun, write its aggregate table and name every failed job in one line each."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        """aggregate.csv / aggregate.md in the sweep dir; exit code 1 when a job failed."""
        from tools.aggregate import aggregate

        root = Path(config.hydra.sweep.dir)
        jobs, _, _ = aggregate(root, root)
        failed = [job for job in jobs if job.status != "ok"]
        print(
            f"{len(jobs) - len(failed)} of {len(jobs)} jobs finished; table: {root / 'aggregate.md'}",
            flush=True,
        )
        for job in failed:
            print(
                f"{TOOL}: error: job {job.path.relative_to(root)} failed: {job.error}",
                file=sys.stderr,
                flush=True,
            )
        if failed:
            sys.exit(1)


def check_stages(stages: list[str]) -> list[str]:
    """The stages in the order they run; ValueError for an unknown stage or one whose input no stage makes."""
    unknown = [s for s in stages if s not in STAGES]
    if unknown or not stages:
        raise ValueError(
            f"stages: unknown {', '.join(unknown) or 'empty list'}; available: {', '.join(STAGES)}"
        )
    for stage, needed in NEEDS.items():
        if stage in stages and needed not in stages:
            raise ValueError(f"stages: {stage} needs {needed}")
    return [s for s in STAGES if s in stages]


def run_stages(cfg: DictConfig, out_dir: Path) -> dict:
    """Run the job's stages, reusing complete outputs; write and return metrics.json's content."""
    from tools.study_stages import collect_stage, evaluate_drive_stage, evaluate_model_stage, train_stage

    stages = check_stages(list(cfg.stages))
    store = Path(to_absolute_path(str(cfg.store)))
    checkpoint = to_absolute_path(str(cfg.checkpoint)) if cfg.checkpoint else None
    done, paths, scalars, per_step = {}, {}, {}, {}
    log.info("study %s: stages %s", cfg.name, ", ".join(stages))
    if "collect" in stages:
        data_dir, done["collect"] = collect_stage(
            cfg, store, None, int(cfg.collect.episodes), int(cfg.collect.seed)
        )
        paths["data_dir"], ood_dir = str(data_dir), None
        if int(cfg.ood.episodes) > 0:
            ood_dir, done["collect_ood"] = collect_stage(
                cfg, store, str(cfg.ood.world), int(cfg.ood.episodes), int(cfg.ood.seed)
            )
            paths["ood_dir"] = str(ood_dir)
    if "train" in stages:
        (trained, history), done["train"] = train_stage(cfg, store, data_dir)
        checkpoint = paths["checkpoint"] = str(trained)
        scalars.update(train_scalars(history))
        scalars["stride_mean"] = sum(cfg.strides) / len(cfg.strides)
    if "evaluate_model" in stages:
        run, done["evaluate_model"] = evaluate_model_stage(
            cfg, Path(checkpoint), data_dir, ood_dir, out_dir / "evaluate_model"
        )
        scalars.update(model_scalars(run))
        per_step.update(model_per_step(run))
    if "evaluate_drive" in stages:
        result, done["evaluate_drive"] = evaluate_drive_stage(cfg, checkpoint, out_dir / "evaluate_drive")
        scalars.update(drive_scalars(result))
    metrics = {
        "study": str(cfg.name),
        "overrides": list(HydraConfig.get().overrides.task),
        "stages": done,
        "paths": paths,
        "scalars": scalars,
        "per_step": per_step,
    }
    partial = out_dir / (METRICS + ".tmp")
    partial.write_text(json.dumps(metrics, indent=2))
    partial.replace(out_dir / METRICS)
    return metrics


@hydra.main(version_base=None, config_path="../conf", config_name="study")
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
