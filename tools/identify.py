"""`python -m tools.identify data_dir=DIR [episodes=N] [seed=S]`: fit the vehicle model to collected episodes.

Writes dynamics.yaml (read by planner.control.dynamics.load_dynamics), fit.json, fit.md and fit.png
into Hydra's output dir: the open-loop errors of the paper's and the fitted parameters on held-out episodes.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import yaml
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from tqdm import tqdm

from planner.control.identification import identify
from tools.common.cli import tool_main, user_errors
from tools.learning.identification import dynamics_document, markdown, plot, settings_from_cfg


@tool_main("identify")
def main(cfg: DictConfig) -> None:
    """Fit, score on held-out episodes, write the dynamics file and the report."""
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    started = time.perf_counter()
    with user_errors("tools.identify", ValueError):
        settings = settings_from_cfg(cfg)
        if not isinstance(cfg.plot_segments, int) or cfg.plot_segments < 0:
            raise ValueError(f"plot_segments: must be a non-negative integer, got {cfg.plot_segments!r}")
        with tqdm(
            desc="fit", unit="iter", disable=not cfg.progress, delay=1.0
        ) as bar:  # no bar before the data is read

            def on_iteration(cost: float) -> None:
                bar.update(1)
                bar.set_postfix(cost=f"{cost:.4g}")

            result = identify(settings, on_iteration=on_iteration)
    runtime = time.perf_counter() - started
    doc = dynamics_document(result, settings, list(HydraConfig.get().overrides.task), runtime)
    (out_dir / "dynamics.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    report = {
        "dynamics": {k: doc[k] for k in ("params", "surfaces")},
        "fit": {**doc["fit"], "metrics": result.metrics},
        "fit_episodes": list(result.fit_episodes),
        "check_episodes": list(result.check_episodes),
    }
    (out_dir / "fit.json").write_text(json.dumps(report, indent=2))
    table = markdown(result, doc)
    (out_dir / "fit.md").write_text(table)
    figure = plot(result, cfg.plot_segments, settings.seed, out_dir / "fit.png")
    print(table)
    print(
        f"fitted in {runtime:.0f} s; dynamics written to {out_dir / 'dynamics.yaml'}; "
        f"report in {out_dir / 'fit.json'}, {out_dir / 'fit.md'}, {figure}"
    )


if __name__ == "__main__":
    main()
