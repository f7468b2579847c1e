"""One table of a multirun dir, whatever launcher ran it (tools.aggregate, tools.report, a study's end).

Finds every Hydra job under DIR (its `.hydra/overrides.yaml`) of tools.study, tools.train,
tools.evaluate_model or tools.evaluate_drive and reads its metrics: the study's metrics.json,
evaluate_model's metrics.json, evaluate_drive's closed_loop.json, the history in train's
ensemble.pt. A job without metrics is `failed`, with the error its log recorded (tools.study logs
it) or, under submitit, the last line of the job's .err file or the error in its result .pkl.
Writes aggregate.csv (a row per job: status, error, every override, every scalar), aggregate.md (the
rows, then for a closed-loop study the rates of every setting over all its runs with Wilson intervals,
the settings paired by (world, seed) against a reference (`reference`, else the one the experiment
names) and the seed-to-seed spread; for other studies means with 95% t-intervals over seed replicates),
for a closed-loop study runs.csv, settings.csv, paired.csv and seeds.csv (the same numbers unrounded),
figures where they apply and study.json (what was swept and fixed, unfinished jobs, figure captions).
"""

from __future__ import annotations

import csv
import json
import math
import pickle
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from tools.studies.compare import (
    Run,
    by_setting,
    closed_loop_file,
    comparisons,
    reference_plan,
    runs_of,
    seed_rows,
    setting_rows,
    short_names,
)
from tools.studies.metrics import drive_scalars, model_per_step, model_scalars, t_interval, train_scalars
from tools.studies.tables import drive_markdown, write_drive_csvs

TOOL = "tools.aggregate"
SEED_KEY = re.compile(
    r"(^|[._/])(planner_)?seed$"
)  # seed, planner_seed, collect.seed, planner.seed: replicates
MAIN_METRICS = (
    "goal_rate",
    "collision_rate",
    "mean_return",
    "mean_progress",
    "mean_speed_m_s",
    "mean_uncertainty",
    "macro_f1@0",
    "macro_f1@last",
    "collision_auroc@0",
    "displacement_error_m@last",
    "uncertainty/event_mi",
    "ood_auroc/event_mi",
    "val/total",
)  # the columns of aggregate.md when present (the csv has all)
LOG_ERROR = re.compile(r"\]\[ERROR\] - (.*)$")


@dataclass
class Job:
    """One Hydra job dir: its overrides, whether it finished, its scalars and per-step curves, or its error."""

    path: Path
    overrides: dict[str, str]
    status: str = "ok"
    error: str = ""
    scalars: dict[str, float] = field(default_factory=dict)
    per_step: dict[str, list] = field(default_factory=dict)


def parse_overrides(path: Path) -> dict[str, str]:
    """.hydra/overrides.yaml as key -> value text (a leading + or ~ dropped from the key)."""
    pairs = yaml.safe_load(path.read_text()) or []
    return dict((key.lstrip("+~"), value) for key, _, value in (str(p).partition("=") for p in pairs))


def read_metrics(job_dir: Path) -> tuple[dict, dict]:
    """(scalars, per-step curves) of whichever tool's output the job dir holds; both empty when none."""
    scalars, per_step = {}, {}
    metrics = job_dir / "metrics.json"
    if metrics.is_file():
        data = json.loads(metrics.read_text())
        if "scalars" in data:  # tools.study
            return data["scalars"], data.get("per_step", {})
        models = data.get("models", {})  # tools.evaluate_model: one entry per checkpoint
        for label, run in models.items():
            prefix = "" if len(models) == 1 else f"{label}: "
            scalars.update({prefix + k: v for k, v in model_scalars(run).items()})
            per_step.update({prefix + k: v for k, v in model_per_step(run).items()})
    closed_loop = job_dir / "closed_loop.json"
    if closed_loop.is_file():
        scalars.update(drive_scalars(json.loads(closed_loop.read_text())))
    checkpoint = job_dir / "ensemble.pt"
    if checkpoint.is_file():
        import torch  # only a train job needs it

        info = torch.load(checkpoint, map_location="cpu", weights_only=True).get("info", {})
        scalars.update(train_scalars(info.get("history", [])))
    return scalars, per_step


def log_error(job_dir: Path) -> str:
    """The last ERROR line of the job's Hydra log files, if any."""
    found = ""
    for log_file in sorted(job_dir.glob("*.log")):
        for line in log_file.read_text(errors="replace").splitlines():
            match = LOG_ERROR.search(line)
            if match:
                found = match.group(1).strip()
    return found


def submitit_error(job_dir: Path, root: Path) -> str:
    """Under submitit: the error in the job's result .pkl, else the last line of its .err file."""
    hydra_file = job_dir / ".hydra" / "hydra.yaml"
    if not hydra_file.is_file():
        return ""
    job_id = str((yaml.safe_load(hydra_file.read_text()) or {}).get("hydra", {}).get("job", {}).get("id", ""))
    if not job_id:
        return ""
    for result in sorted(root.rglob(f".submitit/**/{job_id}_*_result.pkl")):
        try:
            outcome, value = pickle.loads(result.read_bytes())
        except Exception:  # a result pickled by another version: fall back to the .err file
            break
        if outcome == "error":
            return str(value).strip().splitlines()[-1]
        error = getattr(value, "_return_value", None)
        if isinstance(error, BaseException):
            return f"{type(error).__name__}: {error}"
    for err in sorted(root.rglob(f".submitit/**/{job_id}_*_log.err")):
        lines = [line for line in err.read_text(errors="replace").splitlines() if line.strip()]
        if lines:
            return lines[-1].strip()
    return ""


def find_jobs(root: Path) -> list[Job]:
    """Every Hydra job dir under root (not submitit's own folders), in path order, with its metrics or error."""
    jobs = []
    for overrides in sorted(root.rglob(".hydra/overrides.yaml")):
        job_dir = overrides.parent.parent
        if ".submitit" in job_dir.relative_to(root).parts:
            continue
        job = Job(job_dir, parse_overrides(overrides))
        job.scalars, job.per_step = read_metrics(job_dir)
        if not job.scalars:
            job.status = "failed"
            job.error = (
                log_error(job_dir)
                or submitit_error(job_dir, root)
                or "no metrics and no error recorded (still running, killed, or see the launcher's output)"
            )
        jobs.append(job)
    return sorted(jobs, key=lambda j: _natural(str(j.path.relative_to(root))))


def _natural(text: str) -> list:
    """Sort key that orders job 10 after job 9."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", text)]


def varying_keys(jobs: list[Job]) -> list[str]:
    """Override keys whose value differs between jobs (or is missing in some), in first-seen order."""
    keys = list(dict.fromkeys(k for job in jobs for k in job.overrides))
    return [k for k in keys if len({job.overrides.get(k) for job in jobs}) > 1]


def group_label(job: Job, keys: list[str]) -> str:
    """The job's varying overrides other than seeds: jobs with the same label are replicates."""
    return (
        " ".join(f"{k}={job.overrides[k]}" for k in keys if k in job.overrides and not SEED_KEY.search(k))
        or "all"
    )


def groups(jobs: list[Job], keys: list[str]) -> dict[str, list[Job]]:
    """The finished jobs by group label, in first-seen order."""
    out: dict[str, list[Job]] = {}
    for job in jobs:
        if job.status == "ok":
            out.setdefault(group_label(job, keys), []).append(job)
    return out


def metric_columns(jobs: list[Job]) -> list[str]:
    """Every scalar of the finished jobs, in first-seen order."""
    return list(dict.fromkeys(k for job in jobs for k in job.scalars))


def _fmt(value) -> str:
    """A scalar to three significant digits (what a study's runs carry); '-' for NaN."""
    if isinstance(value, float):
        return "-" if math.isnan(value) else f"{value:.3g}"
    return str(value)


def write_csv(jobs: list[Job], root: Path, path: Path) -> None:
    """A row per job: its dir, status, error, every override key and every scalar."""
    keys = list(dict.fromkeys(k for job in jobs for k in job.overrides))
    metrics = metric_columns(jobs)
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["job", "status", "error", *keys, *metrics])
        for job in jobs:
            writer.writerow(
                [
                    str(job.path.relative_to(root)) or ".",
                    job.status,
                    job.error,
                    *(job.overrides.get(k, "") for k in keys),
                    *(job.scalars.get(m, "") for m in metrics),
                ]
            )


def seed_of(job: Job) -> str:
    """The job's seed replicate (its first seed override), or "" without one."""
    return next((v for k, v in job.overrides.items() if SEED_KEY.search(k)), "")


@dataclass
class Drive:
    """A closed-loop study's runs with the statistics of them, and what the per-world folders hold besides."""

    runs: list[Run]
    rows: list[dict]
    compared: list[dict]
    seeds: list[dict]
    reference: str | None
    extra: dict[str, str]
    points: dict[str, tuple[np.ndarray, np.ndarray]]
    per_tick: bool
    trajectories: list[dict]
    world_kinds: list[str]


def drive_study(
    jobs: list[Job], keys: list[str], reference: str | None = None, pairs: dict[str, str] | None = None
) -> Drive | None:
    """The runs of every finished closed-loop job, compared with the reference; None for a study without any.

    ValueError naming the settings the study holds when the reference (given, or named by the experiment) is not one.
    """
    drives = [(job, path) for job in jobs if job.status == "ok" and (path := closed_loop_file(job.path))]
    if not drives:
        return None
    names = short_names(list(dict.fromkeys(group_label(job, keys) for job, _ in drives)))
    runs, trajectories, kinds, ticks = [], [], [], {}
    per_tick = True
    for job, path in drives:
        result = json.loads(path.read_text())
        setting, seed = names[group_label(job, keys)], seed_of(job)
        runs += runs_of(result, setting, seed)
        kinds.append(str(result.get("world", "")))
        if (path.parent / "trajectories.png").is_file():
            trajectories.append({"setting": setting, "seed": seed, "file": path.parent / "trajectories.png"})
        for world in result.get("worlds") or {}:
            log = path.parent / f"world_{world}" / "drive.jsonl"
            if not log.is_file():
                per_tick = False
                continue
            speeds, uncertainties = ticks.setdefault(setting, ([], []))
            for line in log.read_text().splitlines():
                record = json.loads(line)
                speeds.append(float(record.get("observation", {}).get("speed", math.nan)))
                value = record.get("diagnostics", {}).get("uncertainty")
                uncertainties.append(float(value) if isinstance(value, (int, float)) else math.nan)
    if not runs:  # totals without per-world scores: nothing to pair
        return None
    settings = list(dict.fromkeys(r.setting for r in runs))
    experiment = str(drives[0][0].overrides.get("experiment", ""))
    ref, extra, problem = reference_plan(settings, experiment, reference, pairs)
    if problem:
        raise ValueError(problem)
    if per_tick:
        points = {s: (np.asarray(u, float), np.asarray(v, float)) for s, (v, u) in ticks.items()}
    else:
        points = {
            s: (np.array([r.uncertainty for r in members]), np.array([r.speed for r in members]))
            for s, members in by_setting(runs).items()
        }
    return Drive(
        runs,
        setting_rows(runs),
        comparisons(runs, ref, extra),
        seed_rows(runs),
        ref,
        extra,
        points,
        per_tick,
        trajectories,
        sorted(set(kinds) - {""}),
    )


def markdown(jobs: list[Job], root: Path, drive: Drive | None = None) -> str:
    """The rows (varying overrides, status, main metrics), then the closed-loop tables or the grouped means."""
    keys = varying_keys(jobs)
    metrics = [m for m in MAIN_METRICS if any(m in job.scalars for job in jobs)] or metric_columns(jobs)[:12]
    common = {k: v for k, v in jobs[0].overrides.items() if k not in keys} if jobs else {}
    unfinished = [j for j in jobs if j.status != "ok"]
    lines = [f"# {root}", "", f"{len(jobs) - len(unfinished)} of {len(jobs)} jobs finished."]
    if unfinished:
        lines += [
            "",
            f"Not finished ({len(unfinished)} of {len(jobs)}; the tables are built from the rest): "
            + "; ".join(f"job `{j.path.relative_to(root)}` {j.error}" for j in unfinished),
        ]
    if common:
        lines += ["", "Every job: " + " ".join(f"`{k}={v}`" for k, v in common.items())]
    lines += [
        "",
        "| job | " + " | ".join(keys) + " | status | " + " | ".join(metrics) + " |",
        "|---|" + "---|" * len(keys) + "---|" + "---:|" * len(metrics),
    ]
    for job in jobs:
        status = job.status if job.status == "ok" else f"failed: {job.error}".replace("|", "\\|")
        lines.append(
            f"| {job.path.relative_to(root) or '.'} | "
            + " | ".join(job.overrides.get(k, "") for k in keys)
            + f" | {status} | "
            + " | ".join(_fmt(job.scalars.get(m, "")) for m in metrics)
            + " |"
        )
    if drive is not None:
        lines += drive_markdown(drive.rows, drive.compared, drive.seeds, drive.reference, drive.extra)
        return "\n".join(lines) + "\n"
    lines += [
        "",
        "Means over seed replicates, with 95% t-intervals (none for a single replicate):",
        "",
        "| group | n | " + " | ".join(metrics) + " |",
        "|---|---:|" + "---:|" * len(metrics),
    ]
    for label, members in groups(jobs, keys).items():
        cells = []
        for m in metrics:
            values = [j.scalars[m] for j in members if isinstance(j.scalars.get(m), (int, float))]
            if not values:
                cells.append("")
                continue
            mean, low, high = t_interval(values)
            cells.append(_fmt(mean) if math.isnan(low) else f"{_fmt(mean)} [{_fmt(low)}, {_fmt(high)}]")
        lines.append(f"| {label} | {len(members)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def summary(
    jobs: list[Job], root: Path, drive: Drive | None, figures: list[tuple[Path, str]], sources: list[Path]
) -> dict:
    """study.json: what the study swept and fixed, its worlds and seeds, unfinished jobs, figures and sources."""
    keys = varying_keys(jobs)
    swept = {k: list(dict.fromkeys(j.overrides[k] for j in jobs if k in j.overrides)) for k in keys}
    fixed = {k: v for k, v in jobs[0].overrides.items() if k not in keys} if jobs else {}
    out = {
        "jobs": len(jobs),
        "finished": sum(j.status == "ok" for j in jobs),
        "experiment": next((j.overrides["experiment"] for j in jobs if "experiment" in j.overrides), ""),
        "swept": swept,
        "fixed": fixed,
        "unfinished": [
            {"job": str(j.path.relative_to(root)), "error": j.error} for j in jobs if j.status != "ok"
        ],
        "figures": [{"file": p.name, "caption": c} for p, c in figures],
        "sources": [p.name for p in sources],
    }
    if drive is not None:
        out.update(
            {
                "settings": list(dict.fromkeys(r.setting for r in drive.runs)),
                "worlds": len({r.world for r in drive.runs}),
                "seeds": sorted({r.seed for r in drive.runs}, key=lambda v: (len(v), v)),
                "world_kinds": drive.world_kinds,
                "runs": len(drive.runs),
                "reference": drive.reference,
                "pairs": drive.extra,
                "per_tick": drive.per_tick,
                "trajectories": [{**t, "file": str(t["file"].relative_to(root))} for t in drive.trajectories],
            }
        )
    return out


def aggregate(
    root: Path, out: Path, reference: str | None = None, pairs: dict[str, str] | None = None
) -> tuple[list[Job], str, list[Path]]:
    """Read every job under root; write aggregate.csv, aggregate.md, the closed-loop tables, figures and study.json.

    ValueError (before anything is written) when the reference is not a setting of the study.
    """
    jobs = find_jobs(root)
    keys = varying_keys(jobs)
    drive = drive_study(jobs, keys, reference, pairs)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(jobs, root, out / "aggregate.csv")
    table = markdown(jobs, root, drive)
    (out / "aggregate.md").write_text(table)
    sources = [out / "aggregate.csv", out / "aggregate.md"]
    from tools.studies.plots import CAPTIONS, plot_all  # matplotlib only when there is something to plot

    figures = [(f, CAPTIONS[f.name]) for f in plot_all(groups(jobs, keys), keys, out, drive is None)]
    if drive is not None:
        from tools.studies.drive_plots import plot_drive

        sources += write_drive_csvs(drive.runs, drive.rows, drive.compared, drive.seeds, out)
        figures = (
            plot_drive(drive.rows, drive.runs, drive.compared, drive.points, drive.per_tick, out) + figures
        )
    (out / "study.json").write_text(
        json.dumps(summary(jobs, root, drive, figures, sources), indent=1, default=_json_default) + "\n"
    )
    return jobs, table, [f for f, _ in figures]


def _json_default(value):
    return str(value)


def reference_settings(cfg) -> tuple[str | None, dict[str, str] | None]:
    """`reference` and `pairs` of a tools.aggregate / tools.report config as (reference, {setting: reference}).

    pairs is a list of SETTING:REFERENCE (`pairs=[hybrid:hybrid_no_uncertainty]`); ValueError naming the key.
    """
    reference = cfg.get("reference")
    pairs = cfg.get("pairs")
    if pairs is None:
        return (None if reference is None else str(reference)), None
    if isinstance(pairs, str):
        pairs = [pairs]
    if not isinstance(pairs, Sequence):
        raise ValueError(
            f"pairs={pairs}: give a list of SETTING:REFERENCE, e.g. pairs=[hybrid:hybrid_no_uncertainty]"
        )
    chosen = {}
    for text in map(str, pairs):
        setting, sep, ref = text.partition(":")
        if not sep or not setting or not ref:
            raise ValueError(
                f"pairs: {text}: give SETTING:REFERENCE, e.g. pairs=[hybrid:hybrid_no_uncertainty]"
            )
        chosen[setting] = ref
    return (None if reference is None else str(reference)), chosen
