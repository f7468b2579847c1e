"""Scalar and per-step metrics from the outputs of tools.train, tools.evaluate_model and tools.evaluate_drive.

Plain dict in, flat dict out, so tools.study's metrics.json and tools.aggregate's tables name every
metric the same way; and the t-interval of a metric over seed replicates. No planner or torch import:
reading result files needs neither; scipy (1-2 s to import) only once an interval is computed, so that
every study job, which imports this module, does not pay for it.
"""

from __future__ import annotations

import math

MODEL_CURVES = (
    "macro_f1",
    "accuracy",
    "collision_auroc",
    "collision_ece",
    "bumpy_auroc",
    "displacement_error_m",
)
MODEL_UNCERTAINTY = (
    "event_mi",
    "collision_mi",
)  # epistemic terms (planner.learning.evaluation.UNCERTAINTY_MEASURES)
DRIVE_TOTALS = (
    "runs",
    "goals",
    "collisions",
    "mean_progress",
    "mean_return",
    "mean_speed_m_s",
    "mean_uncertainty",
)


def _finite(value) -> float | None:
    """value as a float, or None when it is missing or not a finite number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None


def model_scalars(run: dict) -> dict[str, float]:
    """One evaluate_model result (a value of metrics.json's `models`): step-0, last-step and mean of the main curves."""
    out: dict[str, float] = {}
    curves = run.get("per_step", {})
    for name in MODEL_CURVES:
        values = [v for v in map(_finite, curves.get(name, [])) if v is not None]
        if values:
            out[f"{name}@0"] = _finite(curves[name][0])
            out[f"{name}@last"] = _finite(curves[name][-1])
            out[f"{name}/mean"] = sum(values) / len(values)
    for name in MODEL_UNCERTAINTY:
        means = run.get("uncertainty", {}).get(name, {}).get("mean", [])
        if means:
            out[f"uncertainty/{name}"] = sum(means) / len(means)
        auroc = _finite(run.get("ood", {}).get(name, {}).get("auroc"))
        if auroc is not None:
            out[f"ood_auroc/{name}"] = auroc
    return {k: v for k, v in out.items() if v is not None}


def model_per_step(run: dict) -> dict[str, list]:
    """Every per-step curve of one evaluate_model result, with the mean uncertainty per step as `uncertainty/<name>`."""
    curves = dict(run.get("per_step", {}))
    for name, band in run.get("uncertainty", {}).items():
        curves[f"uncertainty/{name}"] = band.get("mean", [])
    return curves


def drive_scalars(result: dict) -> dict[str, float]:
    """closed_loop.json of tools.evaluate_drive: goal and collision counts and rates, progress, return, speed, plan."""
    totals = result.get("totals", {})
    out = {name: _finite(totals.get(name)) for name in DRIVE_TOTALS}
    runs = totals.get("runs") or 0
    if runs:
        out["goal_rate"] = totals.get("goals", 0) / runs
        out["collision_rate"] = totals.get("collisions", 0) / runs
    out["plan_time_median_ms"] = _finite(totals.get("planning_ms", {}).get("plan_time", {}).get("median_ms"))
    return {k: v for k, v in out.items() if v is not None}


def train_scalars(history: list[dict]) -> dict[str, float]:
    """The last epoch of a training history (the checkpoint's `history`): its losses and the epoch count."""
    if not history:
        return {}
    last = history[-1]
    out = {"epochs": float(len(history))}
    out.update({k: _finite(v) for k, v in last.items() if k != "epoch"})
    return {k: v for k, v in out.items() if v is not None}


def t_interval(values: list[float]) -> tuple[float, float, float]:
    """(mean, low, high): the 95% t-interval of the mean; low = high = nan with fewer than two values."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, math.nan, math.nan
    from scipy import stats

    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    return mean, mean - half, mean + half
