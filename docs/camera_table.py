"""`python docs/camera_table.py outputs/camera_dr`: docs/camera.md's tables of the shipped model on randomised
frames, from the `eval_<name>/metrics.json` (OOD check against the plain frames) and `acc_<name>/metrics.json`
(scores on that data) that tools.evaluate_model wrote under that folder."""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROWS = [
    ("dr_plain", "plain (`sim/randomization=none`)"),
    ("ood_test", "`world=ood` (reference)"),
    ("dr_default", "all factors (`sim/randomization=default`)"),
    ("dr_appearance", "appearance"),
    ("dr_light", "light"),
    ("dr_exposure", "exposure"),
    ("dr_white_balance", "white_balance"),
    ("dr_blur", "blur"),
    ("dr_noise", "noise"),
    ("dr_jpeg", "jpeg (every episode)"),
    ("dr_blur_strong", "blur, `sigma_px=[2,4]`"),
    ("dr_noise_strong", "noise, `std=[10,25]`"),
]
MEASURES = ("event_mi", "collision_mi", "kl_paide")


def table(root: Path) -> str:
    """Markdown rows: per dataset, mean MI on plain and randomised frames and the OOD AUROC, per measure."""
    head = (
        "| frames scored against plain ones | "
        + " | ".join(f"{m} plain | {m} these | {m} AUROC" for m in MEASURES)
        + " |"
    )
    lines = [head, "|---|" + "---:|" * 3 * len(MEASURES)]
    for folder, label in ROWS:
        path = root / f"eval_{folder}" / "metrics.json"
        if not path.is_file():
            continue
        (result,) = json.loads(path.read_text())["models"].values()
        ood = result["ood"]
        cells = [
            f"{ood[m]['in_mean']:.4f} | {ood[m]['ood_mean']:.4f} | {ood[m]['auroc']:.3f}" for m in MEASURES
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def scores(root: Path) -> str:
    """Markdown rows: per dataset, step-0 macro F1 (95% interval over worlds), accuracy, collision AUROC and ECE."""
    lines = [
        "| frames | macro F1 step 0 (95% CI) | accuracy step 0 | collision AUROC step 0 | collision ECE step 0 |",
        "|---|---:|---:|---:|---:|",
    ]
    for folder, label in ROWS:
        path = root / f"acc_{folder}" / "metrics.json"
        if not path.is_file():
            continue
        (result,) = json.loads(path.read_text())["models"].values()
        step0 = {k: v[0] for k, v in result["per_step"].items()}
        ci = result["f1_step0_ci"]
        lines.append(
            f"| {label} | {ci['f1']:.3f} ({ci['low']:.3f}-{ci['high']:.3f}) | {step0['accuracy']:.3f} | "
            f"{step0['collision_auroc']:.3f} | {step0['collision_ece']:.3f} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "outputs/camera_dr")
    print(table(folder) + "\n\n" + scores(folder))
