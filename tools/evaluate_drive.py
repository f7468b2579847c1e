"""`python -m tools.evaluate_drive worlds=N first_world=S [planner=...] [checkpoint=FILE]`: closed-loop sim evaluation.

What it drives, writes and resumes: tools/driving/evaluation.py.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from tools.common.cli import tool_main, user_errors
from tools.driving.evaluation import (
    HIT_LOOKBACK_S,
    check_reference,
    check_settings,
    drive_worlds,
    driving_settings,
    score_worlds,
)
from tools.driving.loop import check_inputs


def _interrupt(signum, frame) -> None:
    """Ctrl-C and SIGTERM end the evaluation: the run in progress is dropped, finished ones stay.

    Installed for SIGINT too, since a process started in the background inherits SIGINT ignored.
    """
    raise KeyboardInterrupt


@tool_main("evaluate_drive")
def main(cfg: DictConfig) -> None:
    if int(cfg.worlds) < 1:
        print(f"tools.evaluate_drive: error: worlds must be at least 1, got {cfg.worlds}", file=sys.stderr)
        sys.exit(2)
    if cfg.vehicle._target_ != "vehicle_link.sim.SimVehicle":
        print(
            "tools.evaluate_drive: error: closed-loop evaluation drives world seeds and needs vehicle=sim",
            file=sys.stderr,
        )
        sys.exit(2)
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    with user_errors("tools.evaluate_drive", ValueError):  # CheckpointError is one
        check_reference(cfg)
        check_inputs(cfg)
        check_settings(out_dir, driving_settings(cfg))
    try:
        drive_worlds(cfg, out_dir)
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: finished worlds are kept in {out_dir}; rerun with hydra.run.dir={out_dir} to resume",
            file=sys.stderr,
        )
        sys.exit(130)
    result, table, figure = score_worlds(cfg, out_dir)
    totals = result["totals"]
    print(table)
    plan = totals["planning_ms"].get("plan_time", {})
    print(
        f"{totals['goals']} of {totals['runs']} goals, {totals['collisions']} collisions "
        f"({totals['collisions_car_drove_into']} the car drove into, {totals['collisions_obstacle_reached_car']} "
        f"reached the car; {totals['hits_in_camera_view_before']} in the camera's view {HIT_LOOKBACK_S:g} s before), "
        f"{totals['recoveries']} recoveries, {totals['unheeded_warnings']} warnings not acted on, "
        f"mean progress {totals['mean_progress']:.0%}, mean return {totals['mean_return']:.1f}, "
        f"speed {totals['mean_speed_m_s']:.2f} m/s, planning {plan.get('median_ms', float('nan')):.1f} ms median"
    )
    print(f"results: {out_dir / 'closed_loop.json'}, {out_dir / 'closed_loop.md'}, {figure}")


if __name__ == "__main__":
    main()
