"""One tools.study job: its stages in order (tools/studies/stages.py), then metrics.json; and the sweep's end.

`StudyReport` is the Hydra callback (conf/study.yaml) that writes the sweep's aggregate table when
the multirun ends and names every failed job. The stages (torch, the sim) are imported only when a
job runs them, so a refused config fails fast.
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from hydra.experimental.callback import Callback
from hydra.utils import to_absolute_path
from omegaconf import DictConfig

from tools.studies.metrics import drive_scalars, model_per_step, model_scalars, train_scalars

log = logging.getLogger(__name__)
TOOL = "tools.study"  # the tool whose jobs these are, in its one-line errors
STAGES = ("collect", "train", "evaluate_model", "evaluate_drive")  # the order a job runs them in
NEEDS = {"train": "collect", "evaluate_model": "train"}
METRICS = "metrics.json"


class StudyReport(Callback):
    """Hydra callback: after a study's multirun, write its aggregate table and name every failed job, one line each."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        """aggregate.csv / aggregate.md in the sweep dir; exit code 1 when a job failed."""
        from tools.studies.aggregation import aggregate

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
    from tools.studies.stages import collect_stage, evaluate_drive_stage, evaluate_model_stage, train_stage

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
