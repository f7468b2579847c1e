"""One finished study as tools.report shows it: what it holds, its tables, figures and reproducing command.

Reads a multirun dir (its `multirun.yaml`, aggregate.md, study.json and the figures tools.aggregate
wrote beside them); aggregate.md is the page's source table, parsed rather than recomputed, and
study.json says what was swept and fixed, which jobs did not finish and what each figure shows, so the
page and the tables can never disagree. No planner or torch import.
"""

from __future__ import annotations

import json
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from hydra.core.override_parser.overrides_parser import OverridesParser

MULTIRUN_FILE = "multirun.yaml"
SOURCES = (
    "aggregate.csv",
    "aggregate.md",
    "study.json",
)  # what tools.aggregate writes and the page is built from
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
    figures: list[tuple[Path, str]] = field(default_factory=list)  # each with its caption
    title: str = ""
    lede: str = ""
    sources: list[Path] = field(default_factory=list)
    trajectories: list[dict] = field(default_factory=list)  # setting, seed, file (a path in the study dir)
    drive: bool = False


def _values(values: list[str]) -> str:
    return ", ".join(values)


def describe(name: str, info: dict) -> tuple[str, str]:
    """(title, first line): the experiment, what it swept and fixed, its world kind, worlds and seeds."""
    fixed = dict(info.get("fixed") or {})
    swept = {k: v for k, v in (info.get("swept") or {}).items() if k not in ("experiment",)}
    kinds = info.get("world_kinds") or ([fixed["vehicle.world"]] if "vehicle.world" in fixed else [])
    main = {k: v for k, v in swept.items() if not k.endswith("seed")}
    head = "; ".join(f"{k} = {_values(v)}" for k, v in main.items()) or "no swept setting"
    where = f" on {' and '.join(kinds)} worlds" if kinds else ""
    if "worlds" in info:
        seeds = info.get("seeds") or []
        head += f"; {info['worlds']} worlds x {len(seeds)} seed{'s' if len(seeds) != 1 else ''}"
    title = f"{name}{where}: {head}"
    parts = ["Swept: " + ("; ".join(f"{k} over {_values(v)}" for k, v in swept.items()) or "nothing") + "."]
    shown = {k: v for k, v in fixed.items() if k != "experiment"}
    if shown:
        parts.append("Fixed: " + ", ".join(f"{k}={v}" for k, v in shown.items()) + ".")
    if "runs" in info:
        settings = info.get("settings") or []
        seeds = info.get("seeds") or []
        named = f" ({_values(seeds)})" if any(seeds) else ""
        parts.append(
            f"{info['runs']} runs: {len(settings)} settings x {info['worlds']} worlds x {len(seeds)} "
            f"seed{'s' if len(seeds) != 1 else ''}{named}."
        )
        ref = info.get("reference")
        pairs = info.get("pairs") or {}
        if ref or pairs:
            parts.append(
                "Reference: "
                + (ref or "none")
                + "".join(f"; {a} against {b}" for a, b in pairs.items())
                + "."
            )
    if info.get("unfinished"):
        parts.append(
            f"{len(info['unfinished'])} of {info['jobs']} jobs did not finish (listed below); the numbers are "
            "from the rest."
        )
    return title, " ".join(parts)


def is_multirun_dir(path: Path, key: str = "dirs") -> str:
    """Why path is not a multirun dir of Hydra jobs, or "" when it is one; the message names the config key."""
    if not path.is_dir():
        return f"{key}: {path} does not exist or is not a directory"
    if not (path / MULTIRUN_FILE).is_file():
        return f"{key}: {path} is not a multirun dir (no {MULTIRUN_FILE} in it)"
    if not any(path.rglob(".hydra/overrides.yaml")):
        return f"{key}: {path} holds no Hydra job (no .hydra/overrides.yaml under it)"
    try:
        hydra = yaml.safe_load((path / MULTIRUN_FILE).read_text())["hydra"]
        missing = [key for key in ("runtime", "job", "overrides") if not isinstance(hydra.get(key), dict)]
    except (yaml.YAMLError, TypeError, KeyError, AttributeError):
        missing = ["hydra"]
    if missing:
        return f"{key}: {path}: its {MULTIRUN_FILE} is not Hydra's multirun config (no {', '.join(missing)} section)"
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
    texts = [f"{k}={v}" for k, v in params.items()] + [
        str(o) for o in config["hydra"]["overrides"].get("task") or []
    ]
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
    conf_dirs = [
        Path(s["path"]) for s in hydra["runtime"].get("config_sources") or [] if s.get("provider") == "main"
    ]
    sweep = sweep_of(config)
    question = experiment_question(conf_dirs[0], experiment) if experiment and conf_dirs else ""
    if not question:
        swept = "; ".join(f"{k} over {', '.join(v)}" for k, v in sweep.items()) or "no swept key"
        source = f"experiment {experiment}" if experiment else "no experiment file"
        question = f"How the metrics change with {swept} ({source})."
    notes, tables = parse_tables((path / "aggregate.md").read_text())
    name = str(config.get("name") or experiment or hydra["job"]["name"])
    info = json.loads((path / "study.json").read_text()) if (path / "study.json").is_file() else {}
    if info:
        figures = [
            (path / f["file"], f["caption"]) for f in info.get("figures", []) if (path / f["file"]).is_file()
        ]
        sources = [path / s for s in info.get("sources", []) if (path / s).is_file()] + [path / "study.json"]
    else:
        figures = [(f, f.name) for f in sorted(path.glob("*.png"))]
        sources = [path / s for s in SOURCES if (path / s).is_file()]
    title, lede = describe(name, info)
    return Study(
        path,
        name,
        question,
        sweep,
        notes,
        tables,
        reproduce_command(config, path),
        figures,
        title,
        lede,
        sources,
        info.get("trajectories", []),
        "runs" in info,
    )
