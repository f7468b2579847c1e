"""Figures of tools.aggregate, each drawn only when the jobs hold what it needs (matplotlib, Agg).

Model and sweep studies: per_step.png (metrics per prediction step, a line per group), calibration.png
(the collision head's reliability per group), beta_sigma.png (goal rate and return against a swept
beta_sigma) and speed_uncertainty.png (mean uncertainty against training stride), means over seed
replicates with 95% t-intervals. Closed-loop studies: tools/studies/drive_plots.py, over every run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from tools.studies.metrics import t_interval  # noqa: E402

STEP_METRICS = ("macro_f1", "collision_auroc", "displacement_error_m", "uncertainty/event_mi")
BETA_METRICS = ("goal_rate", "mean_return")
SPEED_PAIRS = (("mean_speed_m_s", "mean_uncertainty"), ("stride_mean", "uncertainty/event_mi"))
CAPTIONS = {
    "per_step.png": "Model metrics per prediction step (macro F1, collision AUROC, displacement error, epistemic "
    "uncertainty): a line per setting, the mean over its seed replicates.",
    "calibration.png": "Reliability of the collision head at the last prediction step: observed collision frequency "
    "against the predicted probability in 10 equal-width bins, a line per job (seed replicate).",
    "beta_sigma.png": "Goal rate and return against the swept beta_sigma: means over seed replicates, bars 95% "
    "t-intervals over the replicates.",
    "speed_uncertainty.png": "Mean uncertainty against speed (or training stride), a point per setting: means over "
    "seed replicates, bars 95% t-intervals over the replicates.",
}


def _mean_ci(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95% t-interval (0 for one value)."""
    mean, low, _ = t_interval(values)
    return mean, 0.0 if math.isnan(low) else mean - low


def plot_per_step(groups: dict, out: Path) -> Path | None:
    """Each per-step metric against the prediction step, a line per group."""
    metrics = [
        m
        for m in STEP_METRICS
        if any(not math.isnan(v) for jobs in groups.values() for j in jobs for v in j.per_step.get(m, []))
    ]  # a curve of only NaN says nothing
    if not metrics:
        return None
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.4), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for label, jobs in groups.items():
            curves = [j.per_step[metric] for j in jobs if j.per_step.get(metric)]
            if not curves:
                continue
            steps = min(map(len, curves))
            means = [sum(c[t] for c in curves) / len(curves) for t in range(steps)]
            ax.plot(range(1, steps + 1), means, marker=".", label=label)
        ax.set_xlabel("prediction step")
        ax.set_title(metric)
    return _save(fig, axes[0][0], out / "per_step.png")


def plot_beta_sigma(groups: dict, keys: list[str], out: Path) -> Path | None:
    """Goal rate and return against a swept beta_sigma: a line per setting of the other overrides."""
    beta = next((k for k in keys if k.endswith("beta_sigma")), None)
    metrics = [m for m in BETA_METRICS if any(m in j.scalars for jobs in groups.values() for j in jobs)]
    if beta is None or not metrics:
        return None
    lines: dict[str, dict[float, list]] = {}
    for label, jobs in groups.items():
        rest = " ".join(part for part in label.split(" ") if not part.startswith(f"{beta}=")) or "all"
        for job in jobs:
            lines.setdefault(rest, {}).setdefault(float(job.overrides[beta]), []).append(job)
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.5 * len(metrics), 3.4), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for rest, points in lines.items():
            xs = sorted(points)
            cis = [_mean_ci([j.scalars[metric] for j in points[x] if metric in j.scalars]) for x in xs]
            ax.errorbar(xs, [c[0] for c in cis], yerr=[c[1] for c in cis], marker="o", capsize=3, label=rest)
        ax.set_xscale("symlog", linthresh=0.1)
        ax.set_xlabel(beta)
        ax.set_title(metric)
    return _save(fig, axes[0][0], out / "beta_sigma.png")


def plot_speed_uncertainty(groups: dict, out: Path) -> Path | None:
    """Mean uncertainty against speed (or training stride), a point per group with its intervals."""
    pair = next(
        (
            (x, y)
            for x, y in SPEED_PAIRS  # the figure needs at least two speeds
            if len(
                {j.scalars[x] for jobs in groups.values() for j in jobs if x in j.scalars and y in j.scalars}
            )
            > 1
        ),
        None,
    )
    if pair is None:
        return None
    x_key, y_key = pair
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for label, jobs in groups.items():
        rows = [j for j in jobs if x_key in j.scalars and y_key in j.scalars]
        if rows:
            (x, dx), (y, dy) = (_mean_ci([j.scalars[k] for j in rows]) for k in (x_key, y_key))
            ax.errorbar([x], [y], xerr=[dx], yerr=[dy], marker="o", capsize=3, label=label)
    ax.set_xlabel(x_key)
    ax.set_ylabel(y_key)
    return _save(fig, ax, out / "speed_uncertainty.png")


def calibration_of(job) -> dict | None:
    """The collision head's reliability at the job's last evaluated step (tools.evaluate_model's metrics.json)."""
    for path in sorted(job.path.rglob("metrics.json")):
        models = json.loads(path.read_text()).get("models") or {}
        for run in models.values():
            steps = run.get("collision_calibration") or {}
            if steps:
                return steps[max(steps, key=int)]
    return None


def plot_calibration(groups: dict, out: Path) -> Path | None:
    """Reliability diagram of the collision head, a line per job coloured by its group."""
    curves = {
        label: [c for c in map(calibration_of, jobs) if c and c.get("mean_prob")]
        for label, jobs in groups.items()
    }
    if not any(curves.values()):
        return None
    fig, ax = plt.subplots(figsize=(5.0, 4.0))
    ax.plot([0, 1], [0, 1], ls=":", color="grey", label="calibrated")
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (label, found) in enumerate(curves.items()):
        for k, cal in enumerate(found):
            ax.plot(
                cal["mean_prob"],
                cal["frequency"],
                marker="o",
                color=cycle[i % len(cycle)],
                label=f"{label} (ECE {cal['ece']:.2g})" if k == 0 else None,
            )
    ax.set_xlim(0, 1), ax.set_ylim(0, 1)
    ax.set_xlabel("predicted collision probability (bin mean)")
    ax.set_ylabel("observed frequency")
    return _save(fig, ax, out / "calibration.png")


def _save(fig, legend_axes, path: Path) -> Path:
    """Legend, layout, write and close: the end every study figure shares."""
    legend_axes.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_all(groups: dict, keys: list[str], out: Path, speed: bool = True) -> list[Path]:
    """Every figure that applies to these groups of finished jobs (speed=False: a closed-loop study draws its own)."""
    figures = [
        plot_per_step(groups, out),
        plot_calibration(groups, out),
        plot_beta_sigma(groups, keys, out),
        plot_speed_uncertainty(groups, out) if speed else None,
    ]
    return [f for f in figures if f is not None]
