"""`python -m tools.report [dirs=[DIR,...]] [out=FILE] [reference=SETTING] [pairs=[SETTING:REFERENCE,...]]`: finished
studies as one static HTML page.

Each DIR is a multirun dir (of tools.study, or any dir tools.aggregate reads); without dirs, every
study under multirun/study/<name>/<time>/. Each is aggregated first (tools.aggregate, into the dir),
so the page and the dir's tables show the same numbers. Per study the page shows what it swept and
fixed, its question (the experiment file's opening comment), the rates with Wilson intervals, the
settings paired by world and seed against the reference (`reference`, else the experiment's), the
seed-to-seed spread, its figures with captions (embedded, tools/studies/html.py says why), the
trajectory sheets linked, the jobs, the command that reruns it into the same dir and its source tables.
"""

from __future__ import annotations

import shlex
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, ListConfig

from tools.common.cli import check_folder, fail, tool_main, user_errors
from tools.studies.aggregation import aggregate, reference_settings
from tools.studies.html import page
from tools.studies.report import MULTIRUN_FILE, is_multirun_dir, load_study

TOOL = "tools.report"
STUDIES = Path("multirun/study")  # tools.study's sweep dirs: multirun/study/<name>/<time>


def study_dirs(given: list[Path]) -> list[Path]:
    """The dirs to report, each checked: those given (duplicates dropped), else every study under multirun/study."""
    dirs = list(dict.fromkeys(given)) or sorted(p.parent for p in STUDIES.glob(f"*/*/{MULTIRUN_FILE}"))
    if not dirs:
        fail(
            TOOL,
            f"no studies: no dirs given and no {STUDIES}/<name>/<time>/{MULTIRUN_FILE}; run tools.study first",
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
    studies = []
    for path in dirs:
        try:
            aggregate(path, path, reference, pairs)
        except ValueError as exc:
            fail(TOOL, f"dirs: {path}: {exc}")
        studies.append(load_study(path))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page(studies, out.parent.resolve(), command), encoding="utf-8")
    return out


@tool_main("report")
def main(cfg: DictConfig) -> None:
    """Write the page of the given studies (or of every study under multirun/study)."""
    out = Path(str(cfg.out))
    if out.is_dir():
        fail(TOOL, f"out={out} is a directory; give the page's file name")
    given = cfg.dirs if isinstance(cfg.dirs, ListConfig) else [] if cfg.dirs is None else [cfg.dirs]
    with user_errors(TOOL, ValueError):
        check_folder("out", out.parent)
        reference, pairs = reference_settings(cfg)
    dirs = study_dirs([Path(str(d)) for d in given])
    task = [o for o in HydraConfig.get().overrides.task if not o.startswith("out=")]
    command = shlex.join(["python", "-m", TOOL, *task, f"out={out}"])
    out = build(dirs, out, command, reference, pairs)
    print(f"{len(dirs)} {'study' if len(dirs) == 1 else 'studies'}: {out}")


if __name__ == "__main__":
    main()
