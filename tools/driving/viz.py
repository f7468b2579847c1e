"""`viz=rerun`: a live view of the control loop recorded as a rerun-sdk .rrd file in the run's output dir.

One tick observer per drive (tools.drive builds it, gives it every tick, closes it). Each tick
lands on the `loop_time` timeline (the loop's clock: simulated seconds on the sim) with
  camera/image                       the frame the planner saw
  world/car, world/goal              the car's and the goal's position (local ENU metres, top-down)
  world/candidates, world/chosen     the predicted paths the planner scored and the one it drove
  plan/collision, plan/uncertainty   the driven plan's predicted collision probability, epistemic
  plan/events                        uncertainty and event probabilities (one series per class),
                                     each averaged over the plan's steps
  car/speed, command                 the measured speed; the command sent (series steer, throttle)
Paths and plan predictions come from learned planners (planner.keep_candidates); the pursuit
planner gives only the rest. rerun-sdk is an optional extra (`pip install -e ".[viz]"`);
viz=none, the default, never imports it. Open a recording with `rerun <out_dir>/drive.rrd`.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from offroad_types import EVENT_CLASSES, Command, Observation

CHOICES = ("none", "rerun")
RECORDING = "drive.rrd"
TIMELINE = "loop_time"
APPLICATION = "offroad_testbed"
CANDIDATE_COLOR = (160, 160, 160, 90)
CHOSEN_COLOR = (40, 200, 60, 255)


def check_viz(cfg: DictConfig) -> None:
    """ValueError naming `viz` for an unknown choice, or for viz=rerun without rerun-sdk installed."""
    choice = cfg.get("viz", "none")
    if choice not in CHOICES:
        raise ValueError(f"viz must be one of {', '.join(CHOICES)}, got {choice!r}")
    if choice == "rerun" and importlib.util.find_spec("rerun") is None:
        raise ValueError('viz=rerun needs rerun-sdk: pip install -e ".[viz]"')


def open_viz(cfg: DictConfig, planner, out_dir: Path) -> RerunView | None:
    """The configured tick observer writing into out_dir, or None for viz=none."""
    if cfg.get("viz", "none") == "none":
        return None
    return RerunView(out_dir / RECORDING, planner)


def to_world(points: np.ndarray, obs: Observation) -> np.ndarray:
    """(..., 2) car-frame positions (x forward, y left) to the local ENU frame of the observation's pose."""
    c, s = np.cos(obs.yaw), np.sin(obs.yaw)
    x, y = points[..., 0], points[..., 1]
    return np.stack([obs.x + c * x - s * y, obs.y + s * x + c * y], axis=-1)


class RerunView:
    """Logs every tick of one drive to a rerun recording saved at `path`."""

    def __init__(self, path: Path, planner) -> None:
        """Start the recording and ask the planner to keep its candidates (an attribute only the view reads)."""
        import rerun as rr

        self.rr, self.planner = rr, planner
        planner.keep_candidates = True
        self.rec = rr.RecordingStream(APPLICATION)
        self.rec.set_log_time_enabled(False)  # the loop's own clock is the one timeline
        self.rec.send_recording_name(path.parent.name)
        self.rec.save(path)
        self.rec.log("plan/events", rr.SeriesLines(names=list(EVENT_CLASSES)), static=True)
        self.rec.log("command", rr.SeriesLines(names=["steer", "throttle"]), static=True)

    def tick(self, t: float, obs: Observation, cmd: Command, diag: dict) -> None:
        """Log one tick at loop time `t` s: image, positions, the planner's candidates and predictions, the command."""
        rr, rec = self.rr, self.rec
        rec.set_time(TIMELINE, duration=t)
        rec.log("camera/image", rr.Image(obs.image, color_model="RGB"))
        rec.log("world/car", rr.Points2D([[obs.x, obs.y]], radii=0.15))
        if "goal_x" in diag and "goal_y" in diag:
            rec.log("world/goal", rr.Points2D([[diag["goal_x"], diag["goal_y"]]], radii=0.3))
        rec.log("car/speed", rr.Scalars(obs.speed))
        rec.log("command", rr.Scalars([cmd.steer, cmd.throttle]))
        found = getattr(self.planner, "last_candidates", None)
        if found is None:
            return
        paths = to_world(
            np.concatenate([np.zeros((len(found.paths), 1, 2)), found.paths], axis=1), obs
        )  # from the car
        chosen = to_world(np.r_[np.zeros((1, 2)), found.chosen], obs)
        rec.log("world/candidates", rr.LineStrips2D(paths, colors=CANDIDATE_COLOR, radii=0.02))
        rec.log("world/chosen", rr.LineStrips2D(chosen[None], colors=CHOSEN_COLOR, radii=0.05))
        rec.log("plan/collision", rr.Scalars(float(found.collision.mean())))
        rec.log("plan/uncertainty", rr.Scalars(float(found.uncertainty.mean())))
        rec.log("plan/events", rr.Scalars(found.event_probs.mean(0)))

    def close(self) -> None:
        """Flush and finish the .rrd file."""
        self.rec.flush()
        self.rec.disconnect()
