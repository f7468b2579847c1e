"""`python -m tools.aggregate dir=DIR [out=DIR] [reference=SETTING] [pairs=[SETTING:REFERENCE,...]]`: one table of a
multirun dir, whatever launcher ran it.

Finds every Hydra job under DIR (its `.hydra/overrides.yaml`) of tools.study, tools.train,
tools.evaluate_model or tools.evaluate_drive and reads its metrics: the study's metrics.json,
evaluate_model's metrics.json, evaluate_drive's closed_loop.json, the history in train's
ensemble.pt. A job without metrics is `failed`, with the error its log recorded (tools.study logs
it) or, under submitit, the last line of the job's .err file or the error in its result .pkl.
Writes into `out` (DIR itself by default) aggregate.csv (a row per job: status, error, every override,
every scalar), aggregate.md (the rows, then for a closed-loop study the rates of every setting over all
its runs with Wilson intervals, the settings paired by (world, seed) against a reference (`reference`,
else the one the experiment names; `pairs` adds a setting's own reference) and the seed-to-seed spread;
for other studies means with 95% t-intervals over seed replicates), for a closed-loop study runs.csv,
settings.csv, paired.csv and seeds.csv (the same numbers unrounded), figures where they apply and
study.json (what was swept and fixed, unfinished jobs, figure captions).
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from tools.common.cli import check_folder, fail, tool_main, user_errors
from tools.studies.aggregation import TOOL, aggregate, reference_settings


@tool_main("aggregate")
def main(cfg: DictConfig) -> None:
    """Aggregate dir into aggregate.csv, aggregate.md and figures (in dir, or out)."""
    if cfg.dir is None:
        fail(TOOL, "dir is required: dir=DIR, a multirun dir (or any dir holding Hydra job dirs)")
    root = Path(str(cfg.dir))
    if not root.is_dir():
        fail(TOOL, f"dir={root} does not exist or is not a directory")
    if not any(root.rglob(".hydra/overrides.yaml")):
        fail(TOOL, f"dir={root} holds no Hydra job (no .hydra/overrides.yaml under it)")
    out = root if cfg.out is None else Path(str(cfg.out))
    with user_errors(TOOL, ValueError):
        reference, pairs = reference_settings(cfg)
    try:
        check_folder("out", out)
        _, table, figures = aggregate(root, out, reference, pairs)
    except ValueError as exc:
        fail(TOOL, f"dir={root}: {exc}")
    print(table)
    written = [out / name for name in ("aggregate.csv", "aggregate.md", "study.json")] + figures
    print("written: " + ", ".join(map(str, written)))


if __name__ == "__main__":
    main()
