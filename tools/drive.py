"""`python -m tools.drive vehicle=... planner=... goal=[x,y] duration_s=...`: run the control loop on any vehicle.

Every tick: observe, plan, command, and log observation, command and planner diagnostics as
JSON lines in Hydra's output dir (the MAVLink vehicle writes its .tlog beside it; video=true adds
drive.mp4, every tick's camera frame with the planned paths and the command drawn on it). Ctrl-C,
SIGTERM, errors, the time limit and the goal all end in vehicle.stop() and close(). On the sim
vehicle the time limit and the printed `t` are simulated time (lockstep: pace=false runs faster
than real time); on a real or SITL vehicle they are wall-clock time. Once the
loop runs, the first Ctrl-C or SIGTERM only sets a flag that the loop checks every tick,
so the signal never lands in the middle of a MAVLink exchange; a second one (or one during
start-up) interrupts at once.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from tools.common.cli import DEBUG_ENV, fail, user_errors
from tools.driving.loop import VEHICLE_ERRORS, build_vehicle, check_inputs, drive_once
from tools.recorder.recorder import open_recorder


@hydra.main(version_base=None, config_path="../conf", config_name="drive")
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
