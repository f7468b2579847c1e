"""`python -m tools.aggregate DIR [--out DIR]`: one table of a multirun dir, whatever launcher ran it.

Finds every Hydra job under DIR (its `.hydra/overrides.yaml`) of tools.study, tools.train,
tools.evaluate_model or tools.evaluate_drive and reads its metrics: the study's metrics.json,
evaluate_model's metrics.json, evaluate_drive's closed_loop.json, the history in train's
ensemble.pt. A job without metrics is `failed`, with the error its log recorded (tools.study logs
it) or, under submitit, the last line of the job's .err file or the error in its result .pkl.
Writes aggregate.csv (a row per job: status, error, every override, every scalar), aggregate.md (the
rows, then for a closed-loop study the rates of every setting over all its runs with Wilson intervals,
the settings paired by (world, seed) against a reference (--reference, else the one the experiment
names) and the seed-to-seed spread; for other studies means with 95% t-intervals over seed replicates),
for a closed-loop study runs.csv, settings.csv, paired.csv and seeds.csv (the same numbers unrounded),
figures where they apply and study.json (what was swept and fixed, unfinished jobs, figure captions).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tools.common.cli import check_folder, fail
from tools.studies.aggregation import TOOL, add_reference_options, aggregate


def main(argv: list[str] | None = None) -> None:
    """Aggregate DIR into aggregate.csv, aggregate.md and figures (in DIR, or --out)."""
    parser = argparse.ArgumentParser(prog="python -m tools.aggregate", description=__doc__.splitlines()[0])
    parser.add_argument("dir", type=Path, help="a multirun dir (or any dir holding Hydra job dirs)")
    parser.add_argument(
        "--out", type=Path, default=None, help="where to write the table and figures (default: DIR)"
    )
    add_reference_options(parser)
    args = parser.parse_args(argv)
    if not args.dir.is_dir():
        fail(TOOL, f"DIR={args.dir} does not exist or is not a directory")
    if not any(args.dir.rglob(".hydra/overrides.yaml")):
        fail(TOOL, f"DIR={args.dir} holds no Hydra job (no .hydra/overrides.yaml under it)")
    out = args.out or args.dir
    try:
        check_folder("--out", out)
        _, table, figures = aggregate(args.dir, out, args.reference, dict(args.pair) if args.pair else None)
    except ValueError as exc:
        fail(TOOL, f"DIR={args.dir}: {exc}")
    print(table)
    written = [out / name for name in ("aggregate.csv", "aggregate.md", "study.json")] + figures
    print("written: " + ", ".join(map(str, written)))


if __name__ == "__main__":
    main()
