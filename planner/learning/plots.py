"""Figures and a Markdown table for evaluation results (one line per model, like the paper's)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from offroad_types import EVENT_CLASSES  # noqa: E402

CURVES = (
    ("macro_f1", "macro F1"),
    ("accuracy", "accuracy"),
    ("macro_precision", "macro precision"),
    ("macro_recall", "macro recall"),
    ("collision_auroc", "collision AUROC"),
    ("bumpy_auroc", "bumpiness AUROC"),
    ("displacement_error_m", "displacement error (m)"),
    ("bearing_error_deg", "bearing error (deg)"),
)
UNCERTAINTY_TITLES = {
    "event_mi": "event MI",
    "collision_mi": "collision MI",
    "bumpy_mi": "bumpiness MI",
    "kl_paide": "KL-PaiDE (displacement)",
    "bhattacharyya_paide": "Bhattacharyya-PaiDE (displacement)",
}


def plot_metrics(results: dict[str, dict], path: Path) -> Path:
    """Metric vs prediction step, one line per model."""
    fig, axes = plt.subplots(2, 4, figsize=(16, 7), constrained_layout=True)
    for ax, (key, title) in zip(axes.flat, CURVES):
        for label, res in results.items():
            values = res["per_step"][key]
            (line,) = ax.plot(np.arange(len(values)), values, marker=".", label=label)
            reference = res["per_step"].get("persistence_macro_f1") if key == "macro_f1" else None
            if reference is not None:
                ax.plot(np.arange(len(reference)), reference, ls="--", color=line.get_color(), alpha=0.6)
        if key == "macro_f1":
            title += " (dashed: label persistence)"
        ax.set_title(title)
        ax.set_xlabel("prediction step")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_uncertainty(results: dict[str, dict], path: Path) -> Path:
    """Mean uncertainty vs prediction step with its 95% CI band, one line per model."""
    fig, axes = plt.subplots(
        1, len(UNCERTAINTY_TITLES), figsize=(4 * len(UNCERTAINTY_TITLES), 3.6), constrained_layout=True
    )
    for ax, (key, title) in zip(axes, UNCERTAINTY_TITLES.items()):
        for label, res in results.items():
            u = res["uncertainty"][key]
            steps = np.arange(len(u["mean"]))
            (line,) = ax.plot(steps, u["mean"], label=label)
            ax.fill_between(steps, u["low"], u["high"], color=line.get_color(), alpha=0.2)
        ax.set_title(title)
        ax.set_xlabel("prediction step")
        ax.set_ylabel("nats")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_reliability(results: dict[str, dict], path: Path) -> Path:
    """Reliability diagram of the collision head at the first and last prediction step, one line per model."""
    steps = sorted(
        {step for res in results.values() for step in res.get("collision_calibration", {})}, key=int
    )
    fig, axes = plt.subplots(
        1, len(steps), figsize=(4.4 * len(steps), 4.2), constrained_layout=True, squeeze=False
    )
    for ax, step in zip(axes[0], steps):
        ax.plot([0, 1], [0, 1], ls=":", color="grey", label="calibrated")
        for label, res in results.items():
            cal = res.get("collision_calibration", {}).get(step)
            if cal:
                ax.plot(
                    cal["mean_prob"], cal["frequency"], marker="o", label=f"{label} (ECE {cal['ece']:.3f})"
                )
        ax.set_title(f"collision, prediction step {step}")
        ax.set_xlabel("predicted probability (bin mean)")
        ax.set_ylabel("observed frequency")
        ax.set_xlim(0, 1), ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


HEAD_TITLES = {"collision": "collision", "bumpy": "bumpiness", "event": "event (top label)"}


def plot_calibration(calibrated: dict[str, dict], path: Path) -> Path:
    """Reliability diagrams before (dashed) and after (solid) calibration: one row per head, one column per
    step (first and last), one colour per model; ECE before -> after in the legend."""
    steps = sorted(
        {s for cal in calibrated.values() for s in cal["after"]["reliability"]["collision"]}, key=int
    )
    fig, axes = plt.subplots(
        len(HEAD_TITLES),
        len(steps),
        figsize=(4.4 * len(steps), 4.0 * len(HEAD_TITLES)),
        constrained_layout=True,
        squeeze=False,
    )
    for row, (head, title) in zip(axes, HEAD_TITLES.items()):
        for ax, step in zip(row, steps):
            ax.plot([0, 1], [0, 1], ls=":", color="grey")
            for label, cal in calibrated.items():
                before = cal["before"]["reliability"][head].get(step)
                after = cal["after"]["reliability"][head].get(step)
                if not before or not after:
                    continue
                (line,) = ax.plot(
                    after["mean_prob"],
                    after["frequency"],
                    marker="o",
                    label=f"{label}: ECE {before['ece']:.3f} -> {after['ece']:.3f}",
                )
                ax.plot(
                    before["mean_prob"],
                    before["frequency"],
                    marker="x",
                    ls="--",
                    color=line.get_color(),
                    alpha=0.6,
                )
            ax.set_title(f"{title}, step {step} (dashed: uncalibrated)", fontsize=9)
            ax.set_xlabel("predicted probability (bin mean)")
            ax.set_ylabel("observed frequency")
            ax.set_xlim(0, 1), ax.set_ylim(0, 1)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="upper left")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def calibration_table(calibrated: dict[str, dict]) -> str:
    """Markdown: per model and head, the ECE at every step before -> after calibration, and where it was fitted."""
    horizon = max(len(cal["after"]["per_step"]["collision_ece"]) for cal in calibrated.values())
    head = ["model", "head", *[f"ECE step {t}" for t in range(horizon)]]
    rows = [
        "Expected calibration error per step, uncalibrated -> calibrated:\n",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for label, cal in calibrated.items():
        for name, title in HEAD_TITLES.items():
            before, after = cal["before"]["per_step"][f"{name}_ece"], cal["after"]["per_step"][f"{name}_ece"]
            rows.append(
                "| "
                + " | ".join([label, title, *[f"{b:.3f} -> {a:.3f}" for b, a in zip(before, after)]])
                + " |"
            )
    rows.append("")
    for label, cal in calibrated.items():
        fit = cal["fitted_on"]
        rows.append(
            f"- {label}: fitted on {fit.get('samples')} windows of {fit.get('data_dir')} "
            f"(split {fit.get('split')}, {len(fit.get('episodes', []))} episodes); `{fit.get('command')}`"
        )
    return "\n".join(rows) + "\n"


def plot_confusions(label: str, result: dict, path: Path) -> Path:
    """Row-normalised confusion matrices at the evaluated steps for one model."""
    steps = list(result["confusion"])
    fig, axes = plt.subplots(
        1, len(steps), figsize=(5.2 * len(steps), 4.8), constrained_layout=True, squeeze=False
    )
    for ax, step in zip(axes[0], steps):
        cm = np.asarray(result["confusion"][step], dtype=float)
        norm = cm / np.maximum(cm.sum(1, keepdims=True), 1)
        ax.imshow(norm, vmin=0, vmax=1, cmap="Blues")
        for (i, j), v in np.ndenumerate(cm):
            if v:
                ax.text(
                    j,
                    i,
                    int(v),
                    ha="center",
                    va="center",
                    fontsize=6,
                    color="black" if norm[i, j] < 0.6 else "white",
                )
        ax.set_xticks(range(len(EVENT_CLASSES)), EVENT_CLASSES, rotation=60, fontsize=7)
        ax.set_yticks(range(len(EVENT_CLASSES)), EVENT_CLASSES, fontsize=7)
        ax.set_title(f"{label}: step {step}")
        ax.set_xlabel("predicted")
        ax.set_ylabel("true")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def markdown_table(results: dict[str, dict]) -> str:
    """One row per model: step-0 and last-step headline metrics, OOD AUROC when present."""
    head = [
        "model",
        "samples",
        "F1 step 0 (95% CI)",
        "vs first model (95% CI)",
        "F1 step 0 stride 1/2/3",
        "persistence F1 step 0 (by stride)",
        "F1 last",
        "acc step 0",
        "coll. AUROC 0",
        "coll. ECE 0 / last",
        "bump. AUROC 0",
        "disp err last (m)",
        "event MI last",
        "OOD AUROC (event MI)",
        "OOD AUROC (KL-PaiDE)",
    ]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, res in results.items():
        s = res["per_step"]
        ood = res.get("ood", {})
        by_stride = "/".join(f"{s[k][0]:.2f}" for k in sorted(s) if k.startswith("macro_f1_stride")) or "-"
        persistence = f"{s['persistence_macro_f1'][0]:.3f}" if "persistence_macro_f1" in s else "-"
        persistence_by_stride = "/".join(
            f"{s[k][0]:.2f}" for k in sorted(s) if k.startswith("persistence_macro_f1_stride")
        )
        if persistence_by_stride:
            persistence += f" ({persistence_by_stride})"
        cells = [
            label,
            str(res["samples"]),
            _with_interval(s["macro_f1"][0], res.get("f1_step0_ci")),
            _signed_with_interval(res.get("f1_step0_vs_first")),
            by_stride,
            persistence,
            f"{s['macro_f1'][-1]:.3f}",
            f"{s['accuracy'][0]:.3f}",
            f"{s['collision_auroc'][0]:.3f}",
            f"{s['collision_ece'][0]:.3f} / {s['collision_ece'][-1]:.3f}" if "collision_ece" in s else "-",
            f"{s['bumpy_auroc'][0]:.3f}",
            f"{s['displacement_error_m'][-1]:.3f}",
            f"{res['uncertainty']['event_mi']['mean'][-1]:.4f}",
            f"{ood['event_mi']['auroc']:.3f}" if ood else "-",
            f"{ood['kl_paide']['auroc']:.3f}" if ood else "-",
        ]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n" + per_class_table(results)


def _with_interval(value: float, interval: dict | None) -> str:
    return f"{value:.3f}" + (f" ({interval['low']:.3f}-{interval['high']:.3f})" if interval else "")


def _signed_with_interval(comparison: dict | None) -> str:
    if not comparison:
        return "-"
    return f"{comparison['difference']:+.3f} ({comparison['low']:+.3f} to {comparison['high']:+.3f})"


def per_class_table(results: dict[str, dict], step: str = "0") -> str:
    """Per-class F1 at one prediction step, one row per model (empty when no model has it)."""
    scored = {
        label: res["per_class_f1"][step]
        for label, res in results.items()
        if step in res.get("per_class_f1", {})
    }
    if not scored:
        return ""
    classes = list(next(iter(scored.values())))
    rows = [
        f"\nF1 per class at step {step}:\n",
        "| model | " + " | ".join(classes) + " |",
        "|" + "---|" * (len(classes) + 1),
    ]
    rows += [
        "| " + label + " | " + " | ".join(f"{f1[c]:.2f}" for c in classes) + " |"
        for label, f1 in scored.items()
    ]
    return "\n".join(rows) + "\n"
