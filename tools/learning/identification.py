"""Fitting the vehicle model to collected episodes (tools.identify): settings, dynamics file, report, figure.

Writes dynamics.yaml (read by planner.control.dynamics.load_dynamics), fit.json, fit.md and fit.png
into Hydra's output dir: the open-loop errors of the paper's and the fitted parameters on held-out episodes.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from omegaconf import DictConfig, OmegaConf

from planner.control.dynamics import PARAMETERS
from planner.control.identification import (
    GROUPS,
    MODELS,
    SURFACES,
    Identification,
    IdentifySettings,
    ResidualScales,
    predict,
)

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HEADLINE = ("segments", "diverged", "speed_rel", "speed_rms_mps", "position_m")


def settings_from_cfg(cfg: DictConfig) -> IdentifySettings:
    """Map the Hydra config onto IdentifySettings (which checks every value)."""
    c = OmegaConf.to_container(cfg, resolve=True)
    scale = c["residual_scale"]
    if not isinstance(scale, dict) or set(scale) - set(ResidualScales.__dataclass_fields__):
        raise ValueError(f"residual_scale: must map speed_mps, position_m, yaw_rad to numbers, got {scale!r}")
    listed = {
        k: tuple(c[k]) if isinstance(c[k], list) else c[k] for k in ("surfaces", "per_surface", "horizons_s")
    }
    return IdentifySettings(
        data_dir=c["data_dir"],
        episodes=c["episodes"],
        seed=c["seed"],
        check_fraction=c["check_fraction"],
        segment_steps=c["segment_steps"],
        **listed,
        scales=ResidualScales(**scale),
        loss=c["loss"],
        max_nfev=c["max_nfev"],
    )


def headline(metrics: dict) -> dict:
    """The metrics without the per-step curves, rounded (for dynamics.yaml)."""
    return {
        model: {
            h: {
                g: {k: round(m[k], 4) if isinstance(m[k], float) else m[k] for k in HEADLINE}
                for g, m in groups.items()
            }
            for h, groups in horizons.items()
        }
        for model, horizons in metrics.items()
    }


def dynamics_document(
    result: Identification, settings: IdentifySettings, overrides: list[str], runtime_s: float
) -> dict:
    """The dynamics.yaml content: params, per-surface overrides, and how the fit was made and scores."""
    fit = result.fit
    return {
        "params": {k: round(v, 4) for k, v in fit.params.to_dict().items()},
        "surfaces": {
            name: {k: round(v, 4) for k, v in values.items()} for name, values in fit.overrides().items()
        },
        "fit": {
            "command": " ".join(["python -m tools.identify", *overrides]),
            "data_dir": settings.data_dir,
            "dataset": result.dataset,
            "episodes": settings.episodes,
            "seed": settings.seed,
            "check_fraction": settings.check_fraction,
            "fit_episodes": len(result.fit_episodes),
            "check_episodes": len(result.check_episodes),
            "fit_segments": result.fit_segments,
            "segment_steps": settings.segment_steps,
            "dt": result.dt,
            "surfaces": list(settings.surfaces),
            "per_surface": list(settings.per_surface),
            "too_little_data": list(fit.too_little_data),
            "loss": settings.loss,
            "residual_scale": vars(settings.scales),
            "max_nfev": settings.max_nfev,
            "solver": {"cost": round(fit.cost, 2), "evaluations": fit.evaluations, "message": fit.message},
            "runtime_s": round(runtime_s, 1),
            "metrics_note": "open loop from measured starts on held-out episodes; speed_rel = mean|dV| / mean V "
            "over the horizon's steps, position_m at its end; groups by the start row's surface",
            "metrics": headline(result.metrics),
        },
    }


def markdown(result: Identification, doc: dict) -> str:
    """Parameter table and one error table per horizon (initial / fitted_global / fitted)."""
    surfaces = doc["surfaces"]
    lines = [
        "# Vehicle model fit",
        "",
        f"{len(result.fit_episodes)} episodes fitted ({result.fit_segments} segments of "
        f"{doc['fit']['segment_steps']} steps), {len(result.check_episodes)} held out; "
        f"data {doc['fit']['data_dir']}.",
        *(
            [
                f"Too little data for their own values (global set used): {', '.join(result.fit.too_little_data)}."
            ]
            if result.fit.too_little_data
            else []
        ),
        "",
        "| parameter | initial | fitted | " + " | ".join(surfaces) + " |",
        "|---" * (3 + len(surfaces)) + "|",
    ]
    for k in PARAMETERS:
        lines.append(
            f"| {k} | {getattr(result.initial, k):g} | {doc['params'][k]:g} | "
            + " | ".join(f"{surfaces[s][k]:g}" if k in surfaces[s] else "" for s in surfaces)
            + " |"
        )
    for horizon in next(iter(result.metrics.values())):
        lines += [
            "",
            f"## {horizon} open loop (held-out; initial / fitted_global / fitted)",
            "",
            "| surface | segments | speed error % | speed RMS m/s | position error m |",
            "|---|---|---|---|---|",
        ]
        for group in ("overall", *GROUPS):
            rows = [result.metrics[m][horizon].get(group) for m in MODELS]
            if rows[0] is None:
                continue
            cells = [
                " / ".join(f"{r[key] * scale:.{digits}f}" for r in rows)
                for key, scale, digits in (
                    ("speed_rel", 100, 1),
                    ("speed_rms_mps", 1, 3),
                    ("position_m", 1, 2),
                )
            ]
            lines.append(f"| {group} | {rows[0]['segments']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(result: Identification, count: int, seed: int, path: Path) -> Path:
    """Sim vs model speed on a few held-out segments; speed error by horizon step and by surface."""
    horizon = list(result.check)[-1]
    segments = result.check[horizon]
    columns = max(count, 3)
    fig = plt.figure(figsize=(4 * columns, 7.5), constrained_layout=True)
    grid = fig.add_gridspec(2, columns)
    if len(segments) and count:
        shown = segments.take(_examples(segments.surface[:, 0], count, seed))
        t = np.arange(shown.steps + 1) * result.dt
        initial = predict(shown, result.initial, {}, result.dt)
        fitted = predict(shown, result.fit.params, result.fit.surfaces, result.dt)
        for i in range(len(shown)):
            ax = fig.add_subplot(grid[0, i])
            ax.plot(t, shown.states[i, :, 3], "k.-", label="sim")
            ax.plot(t, initial[i, :, 3], "--", label="initial model")
            ax.plot(t, fitted[i, :, 3], "-", label="fitted model")
            ax.step(
                t[:-1], shown.controls[i, :, 1], where="post", color="0.6", lw=0.8, label="throttle (0-1)"
            )
            surface = shown.surface[i, 0]
            ax.set_title(
                f"held-out episode {shown.episode[i]}, starts on "
                f"{SURFACES[surface] if surface >= 0 else 'near obstacle'}",
                fontsize=9,
            )
            ax.set_xlabel("s")
            ax.set_ylabel("speed m/s")
            ax.grid(alpha=0.3)
        fig.axes[0].legend(fontsize=8)
    for j, model in enumerate(("initial", "fitted")):
        ax = fig.add_subplot(grid[1, j])
        for group, m in result.metrics[model][horizon].items():
            curve = np.array(m["speed_rel_by_step"]) * 100
            ax.plot(
                np.arange(1, curve.size + 1) * result.dt,
                curve,
                marker=".",
                label=f"{group} ({m['segments']})",
            )
        ax.axhline(10, color="r", lw=0.8)
        ax.set_title(f"{model} parameters: speed error by horizon")
        ax.set_xlabel("horizon s")
        ax.set_ylabel("mean |V_model - V_sim| / mean V_sim, %")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    first = list(result.check)[0]
    ax = fig.add_subplot(grid[1, 2])
    groups = list(result.metrics["initial"][first])
    for k, model in enumerate(MODELS):
        values = [result.metrics[model][first][g]["speed_rel"] * 100 for g in groups]
        ax.bar(np.arange(len(groups)) + (k - 1) * 0.27, values, 0.27, label=model)
    ax.axhline(10, color="r", lw=0.8)
    ax.set_xticks(range(len(groups)), groups, rotation=30, fontsize=8)
    ax.set_yscale("log")
    ax.set_title(f"speed error over {first} by start surface (held out)")
    ax.set_ylabel("%")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _examples(start_surface: np.ndarray, count: int, seed: int) -> np.ndarray:
    """`count` segment indices, seeded, spread over the start surfaces present (road first)."""
    rng = np.random.default_rng(seed)
    pools = [np.flatnonzero(start_surface == s) for s in (*range(len(SURFACES)), -1)]
    pools = [rng.permutation(p) for p in pools if p.size]
    picks = [pool[k] for k in range(max(len(p) for p in pools)) for pool in pools if k < len(pool)]
    return np.array(picks[:count])
