"""`python -m tools.drive vehicle=... planner=... goal=[x,y] duration_s=...`: run the control loop on any vehicle.

What a tick does, what is logged (drive.jsonl; video=true adds drive.mp4) and how a run ends: tools/driving/loop.py.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from tools.common.cli import DEBUG_ENV, fail, tool_main, user_errors
from tools.driving.loop import VEHICLE_ERRORS, build_vehicle, check_inputs, drive_once
from tools.recorder.recorder import open_recorder


@tool_main("drive")
def main(cfg: DictConfig) -> None:
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    with user_errors("tools.drive", ValueError):  # CheckpointError is one
        planner = check_inputs(cfg)
    with user_errors("tools.drive", ValueError):
        vehicle = build_vehicle(cfg)
    with user_errors("tools.drive", ValueError):  # record=true: record_dir checked before the vehicle starts
        recorder = open_recorder(
            cfg, out_dir, HydraConfig.get().runtime.choices.get("vehicle") or cfg.vehicle._target_
        )
    try:
        summary = drive_once(vehicle, planner, cfg, out_dir, recorder=recorder)
    except VEHICLE_ERRORS as exc:
        if os.environ.get(DEBUG_ENV) == "1":
            raise
        if json.loads((out_dir / "summary.json").read_text())["ticks"] == 0:
            print(f"run ended before driving; results written to {out_dir}", flush=True)
        else:
            print(f"run ended: error; vehicle stopped safely. results written to {out_dir}", flush=True)
        fail("tools.drive", str(exc))
    except Exception:
        print(f"run ended: error; vehicle stopped safely. results written to {out_dir}", flush=True)
        raise
    outcome = "goal reached" if summary["reached_goal"] else summary["end_reason"]
    if summary["collision"]:
        outcome += f" (collision{' with ' + summary['hit'] if summary['hit'] else ''})"
    clock = "simulated" if summary["clock"] == "sim" else "wall-clock"
    print(
        f"run ended: {outcome} after {summary['run_time_s']:.1f} s of {clock} time; vehicle stopped safely. "
        f"results written to {out_dir}",
        flush=True,
    )


if __name__ == "__main__":
    main()
