"""One finished study as tools.report shows it: its question, sweep, tables, figures and reproducing command.

Reads a multirun dir (its `multirun.yaml`, the jobs' `.hydra/overrides.yaml`, aggregate.md and the
figures tools.aggregate wrote beside it); aggregate.md is the page's source table, parsed rather than
recomputed, so the page and the table can never disagree. No planner or torch import.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from hydra.core.override_parser.overrides_parser import OverridesParser

MULTIRUN_FILE = "multirun.yaml"
SOURCES = ("aggregate.csv", "aggregate.md")  # what tools.aggregate writes and the page is built from
HYDRA_ADDED = ("hydra.mode=",)  # overrides Hydra adds itself: `-m` stands for them
UNESCAPED_BAR = re.compile(r"(?<!\\)\|")
SENTENCE_END = re.compile(r"(?<=[.?!])\s+")


@dataclass
class Table:
    """A table of aggregate.md: the paragraph above it, its header and its rows (cells as text)."""

    caption: str
    header: list[str]
    rows: list[list[str]]


@dataclass
class Study:
    """What the page shows of one multirun dir."""

    path: Path
    name: str
    question: str
    sweep: dict[str, list[str]]
    notes: list[str]
    tables: list[Table]
    command: str
    figures: list[Path] = field(default_factory=list)


def is_multirun_dir(path: Path) -> str:
    """Why path is not a multirun dir of Hydra jobs, or "" when it is one."""
    if not path.is_dir():
        return f"DIR={path} does not exist or is not a directory"
    if not (path / MULTIRUN_FILE).is_file():
        return f"DIR={path} is not a multirun dir (no {MULTIRUN_FILE} in it)"
    if not any(path.rglob(".hydra/overrides.yaml")):
        return f"DIR={path} holds no Hydra job (no .hydra/overrides.yaml under it)"
    try:
        hydra = yaml.safe_load((path / MULTIRUN_FILE).read_text())["hydra"]
        missing = [key for key in ("runtime", "job", "overrides") if not isinstance(hydra.get(key), dict)]
    except (yaml.YAMLError, TypeError, KeyError, AttributeError):
        missing = ["hydra"]
    if missing:
        return f"DIR={path}: its {MULTIRUN_FILE} is not Hydra's multirun config (no {', '.join(missing)} section)"
    return ""


def parse_tables(markdown: str) -> tuple[list[str], list[Table]]:
    """aggregate.md's paragraphs before its first table, and its pipe tables, each with the paragraph above it."""
    notes, tables, paragraphs, block = [], [], [], []
    for line in [*markdown.splitlines(), ""]:
        if line.startswith("|"):
            block.append([cell.strip().replace("\\|", "|") for cell in UNESCAPED_BAR.split(line)[1:-1]])
            continue
        if block:
            rows = [r for r in block[1:] if not all(c and set(c) <= set("-:") for c in r)]  # the |---| line
            table = Table(" ".join(paragraphs) if tables else "", block[0], rows)
            if not tables:
                notes = paragraphs
            tables.append(table)
            block, paragraphs = [], []
        if line.strip() and not line.startswith("# "):
            paragraphs.append(line.strip())
    return notes, tables


def experiment_question(conf_dir: Path, experiment: str) -> str:
    """The experiment file's opening comment up to its first command, without a sentence that leads into one."""
    path = conf_dir / "experiment" / f"{experiment}.yaml"
    if not path.is_file():
        return ""
    lines = []
    for line in path.read_text().splitlines():
        text = line.lstrip("#").strip()
        if not line.startswith("#") or text.startswith("python "):
            break
        if not text.startswith("@package"):
            lines.append(text)
    sentences = SENTENCE_END.split(" ".join(lines))
    return " ".join(s for s in sentences if s and not s.endswith(":"))


def sweep_of(config: dict) -> dict[str, list[str]]:
    """Every swept key with its values: the experiment's sweeper params, replaced or joined by the command line's."""
    params = (config["hydra"].get("sweeper") or {}).get("params") or {}
    texts = [f"{k}={v}" for k, v in params.items()] + [str(o) for o in config["hydra"]["overrides"].get("task") or []]
    sweep: dict[str, list[str]] = {}
    for override in OverridesParser.create().parse_overrides(texts):
        key = override.key_or_group
        sweep.pop(key, None)  # a fixed value on the command line ends the experiment's sweep of that key
        if override.is_sweep_override():
            sweep[key] = list(override.sweep_string_iterator())
    return sweep


def reproduce_command(config: dict, path: Path) -> str:
    """The command line that reruns the study into the same dir (reusing what is complete there)."""
    hydra = config["hydra"]
    cwd = Path(hydra["runtime"]["cwd"])
    module = f"tools.{hydra['job']['name']}"
    overrides = [str(o) for o in hydra["overrides"].get("task") or []]
    launch = [str(o) for o in hydra["overrides"].get("hydra") or [] if not str(o).startswith(HYDRA_ADDED)]
    if not any(o.startswith("hydra.sweep.dir=") for o in launch):
        where = path.resolve()
        launch.append(f"hydra.sweep.dir={where.relative_to(cwd) if where.is_relative_to(cwd) else where}")
    return shlex.join(["python", "-m", module, "--multirun", *overrides, *launch])


def load_study(path: Path) -> Study:
    """Read a multirun dir that tools.aggregate has written its table into."""
    config = yaml.safe_load((path / MULTIRUN_FILE).read_text())
    hydra = config["hydra"]
    experiment = str((hydra["runtime"].get("choices") or {}).get("experiment") or "")
    conf_dirs = [Path(s["path"]) for s in hydra["runtime"].get("config_sources") or [] if s.get("provider") == "main"]
    sweep = sweep_of(config)
    question = experiment_question(conf_dirs[0], experiment) if experiment and conf_dirs else ""
    if not question:
        swept = "; ".join(f"{k} over {', '.join(v)}" for k, v in sweep.items()) or "no swept key"
        source = f"experiment {experiment}" if experiment else "no experiment file"
        question = f"How the metrics change with {swept} ({source})."
    notes, tables = parse_tables((path / "aggregate.md").read_text())
    name = str(config.get("name") or experiment or hydra["job"]["name"])
    figures = sorted(path.glob("*.png"))
    return Study(path, name, question, sweep, notes, tables, reproduce_command(config, path), figures)
