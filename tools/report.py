"""`python -m tools.report [DIR ...] [--out FILE]`: finished studies as one static HTML page.

Each DIR is a multirun dir (of tools.study, or any dir tools.aggregate reads); without DIRs, every
study under multirun/study/<name>/<time>/. Each is aggregated first (tools.aggregate, into the dir),
so the page and the dir's tables show the same numbers. Per study the page shows what it swept and
fixed, its question (the experiment file's opening comment), the rates with Wilson intervals, the
settings paired by world and seed against the reference (--reference, else the experiment's), the
seed-to-seed spread, its figures with captions (embedded, tools/studies/html.py says why), the
trajectory sheets linked, the jobs, the command that reruns it into the same dir and its source tables.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from tools.common.cli import check_folder, fail
from tools.studies.aggregation import add_reference_options
from tools.studies.html import page
from tools.studies.report import MULTIRUN_FILE, is_multirun_dir, load_study

TOOL = "tools.report"
STUDIES = Path("multirun/study")  # tools.study's sweep dirs: multirun/study/<name>/<time>
DEFAULT_OUT = STUDIES / "report.html"


def study_dirs(given: list[Path]) -> list[Path]:
    """The dirs to report, each checked: those given (duplicates dropped), else every study under multirun/study."""
    dirs = list(dict.fromkeys(given)) or sorted(p.parent for p in STUDIES.glob(f"*/*/{MULTIRUN_FILE}"))
    if not dirs:
        fail(
            TOOL,
            f"no studies: no DIR given and no {STUDIES}/<name>/<time>/{MULTIRUN_FILE}; run tools.study first",
        )
    for path in dirs:
        problem = is_multirun_dir(path)
        if problem:
            fail(TOOL, problem)
    return dirs


def build(
    dirs: list[Path],
    out: Path,
    command: str,
    reference: str | None = None,
    pairs: dict[str, str] | None = None,
) -> Path:
    """Aggregate every dir (refused in one line when the reference is not one of its settings), then write the page."""
    from tools.studies.aggregation import aggregate

    studies = []
    for path in dirs:
        try:
            aggregate(path, path, reference, pairs)
        except ValueError as exc:
            fail(TOOL, f"DIR={path}: {exc}")
        studies.append(load_study(path))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page(studies, out.parent.resolve(), command), encoding="utf-8")
    return out


def main(argv: list[str] | None = None) -> None:
    """Write the page of the given studies (or of every study under multirun/study)."""
    parser = argparse.ArgumentParser(prog=f"python -m {TOOL}", description=__doc__.splitlines()[0])
    parser.add_argument(
        "dirs", type=Path, nargs="*", metavar="DIR", help="a multirun dir (default: multirun/study/*/*)"
    )
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"the page to write (default: {DEFAULT_OUT})"
    )
    add_reference_options(parser)
    args = parser.parse_args(argv)
    if args.out.is_dir():
        fail(TOOL, f"--out={args.out} is a directory; give the page's file name")
    try:
        check_folder("--out", args.out.parent)
    except ValueError as exc:
        fail(TOOL, str(exc))
    dirs = study_dirs(args.dirs)
    given = ([f"--reference={args.reference}"] if args.reference else []) + [
        f"--pair={a}:{b}" for a, b in args.pair or []
    ]
    command = shlex.join(["python", "-m", TOOL, *map(str, args.dirs), "--out", str(args.out), *given])
    out = build(dirs, args.out, command, args.reference, dict(args.pair) if args.pair else None)
    print(f"{len(dirs)} {'study' if len(dirs) == 1 else 'studies'}: {out}")


if __name__ == "__main__":
    main()
