"""The loop that drives every vehicle (tools.drive, tools.evaluate_drive, a study's drive stage) and what it needs.

`DriveLoop`, `drive_once` (start, run, always stop and close, summary.json), the planner and the
vehicle built from the config, and every check before the car moves.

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
import logging
import math
import signal
import time
from pathlib import Path

from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from offroad_types import Command, Observation
from planner.models.checkpoint import check_camera
from planner.planners.base import Planner
from sim import randomization
from sim.config import load_group_config
from sim.sensors import camera_record
from tools.driving.goal import check_goal
from tools.driving.video import check_video, open_video
from tools.driving.viz import check_viz, open_viz
from tools.recorder.recorder import Recorder
from vehicle_link import watchdog as wd
from vehicle_link.errors import ArmingError, LinkError

log = logging.getLogger(__name__)


def _json_value(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if hasattr(value, "tolist"):
        return _json_value(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    return value


def observation_record(obs: Observation) -> dict:
    """Everything of an observation but the pixels (shape and mean brightness stand in for them)."""
    return _json_value(
        {
            "timestamp": obs.timestamp,
            "x": obs.x,
            "y": obs.y,
            "yaw": obs.yaw,
            "speed": obs.speed,
            "accel": obs.accel,
            "gyro": obs.gyro,
            "pitch": obs.pitch,
            "lat": obs.lat,
            "lon": obs.lon,
            "goal_xy": obs.goal_xy,
            "image_age": obs.image_age,
            "image_shape": list(obs.image.shape),
            "image_mean": float(obs.image.mean()),
            "extras": obs.extras,
        }
    )


VEHICLE_ERRORS = (
    LinkError,
    ArmingError,
    ValueError,
    FileNotFoundError,
)  # a bad URL, key, world, ...: one line
GOAL_REASONS = ("goal", "episode_goal")


def clock_of(vehicle) -> str:
    """'sim' for a lockstep vehicle (the in-process sim: its own clock), 'wall' for anything that runs in real time."""
    return "sim" if getattr(vehicle, "lockstep", False) else "wall"


class DriveLoop:
    """The control loop: fixed rate, safe on every way out, logging as it goes."""

    def __init__(
        self, vehicle, planner, cfg: DictConfig, out_dir: Path, recorder: Recorder | None = None
    ) -> None:
        self.vehicle, self.planner, self.cfg, self.out_dir = vehicle, planner, cfg, out_dir
        self.recorder = recorder  # record=true: every tick journalled (tools/recorder/recorder.py)
        self.clock = clock_of(vehicle)
        self.ticks = 0
        self.running = False
        self.stop_requested = False
        self.last_diag: dict = {}
        self.started = time.monotonic()
        self.sim_start = 0.0
        self.viz = open_viz(cfg, planner, out_dir)  # viz=rerun: a live view of every tick; None for viz=none
        self.video = open_video(cfg, planner, out_dir, self.clock)  # video=true: drive.mp4; None otherwise

    def elapsed(self) -> float:
        """Time since the loop started on its clock: simulated seconds on the sim, wall-clock seconds otherwise."""
        if self.clock == "sim":
            return self.vehicle.observe().timestamp - self.sim_start
        return time.monotonic() - self.started

    def run(self) -> str:
        """Drive until the time limit, the goal, the end of the episode or a link loss; returns the end reason."""
        period = 1.0 / float(self.cfg.rate_hz)
        next_print = 0.0 if float(self.cfg.print_every_s) > 0 else math.inf  # 0 = no per-tick lines
        with open(
            self.out_dir / "drive.jsonl", "w", buffering=1
        ) as log_file:  # line by line: a killed run keeps its ticks
            self.started = next_tick = time.monotonic()
            if self.clock == "sim":
                self.sim_start = self.vehicle.observe().timestamp
            self.running = True
            while True:
                if self.stop_requested:
                    return "interrupted"
                elapsed = self.elapsed()
                if elapsed >= float(self.cfg.duration_s):
                    return "duration"
                status = self.vehicle.status()
                if status.done:
                    return f"episode_{status.end_reason}"
                if status.watchdog in (wd.LINK_LOST, wd.AWAITING_RESUME):
                    if not self.cfg.resume_after_link_loss:
                        return f"link_lost ({status.reason})"
                    if status.can_resume:
                        self.vehicle.resume()
                obs = self.vehicle.observe()
                planning = time.perf_counter()
                cmd, diag = self.planner.plan(obs)
                diag = {**diag, "plan_time_s": time.perf_counter() - planning}
                accepted = self.vehicle.command(cmd.steer, cmd.throttle)
                self.ticks += 1
                self.last_diag = diag
                if self.recorder is not None:
                    self.recorder.add(obs, cmd, self.sim_start if self.clock == "sim" else self.started)
                log_file.write(json.dumps(self._record(elapsed, obs, cmd, accepted, diag, status)) + "\n")
                if self.viz is not None:
                    self.viz.tick(elapsed, obs, cmd, diag)
                if self.video is not None:
                    self.video.tick(elapsed, obs, cmd, accepted, diag)
                if elapsed >= next_print:
                    rec = f" rec={self.recorder.frames} frames" if self.recorder is not None else ""
                    print(self._line(elapsed, self.clock, status, cmd, diag) + rec, flush=True)
                    next_print = elapsed + float(self.cfg.print_every_s)
                if self.cfg.stop_at_goal and diag.get("status") == "at_goal":
                    return "goal"
                next_tick += period
                if self.cfg.pace:
                    time.sleep(max(0.0, next_tick - time.monotonic()))

    @staticmethod
    def _record(elapsed: float, obs: Observation, cmd: Command, accepted: bool, diag: dict, status) -> dict:
        return {
            "t": round(elapsed, 4),
            "observation": observation_record(obs),
            "command": {"steer": cmd.steer, "throttle": cmd.throttle, "accepted": accepted},
            "diagnostics": _json_value(diag),
            "status": _json_value(status.as_dict()),
        }

    @staticmethod
    def _line(elapsed: float, clock: str, status, cmd: Command, diag: dict) -> str:
        link = "ok" if status.link_healthy else "LOST"
        dist = diag.get("distance_to_goal")
        dist_text = f"{dist:6.1f} m" if isinstance(dist, (int, float)) else "   n/a"
        return (
            f"{clock}_t={elapsed:6.1f}s link={link:4s} mode={status.mode:7s} "
            f"armed={'yes' if status.armed else 'no ':3s} "
            f"watchdog={status.watchdog:15s} goal_dist={dist_text} steer={cmd.steer:+.2f} throttle={cmd.throttle:.2f}"
        )


def build_planner(cfg: DictConfig) -> Planner:
    """The configured planner; a bad setting (ValueError, a TypeError such as a stage of the wrong kind or an unknown
    key, a missing file) is re-raised as ValueError with its own message.

    Hydra wraps constructor errors in an InstantiationException whose text is a traceback-like
    block; the user needs the one line the planner wrote.
    """
    try:
        return instantiate(cfg.planner)
    except InstantiationException as exc:
        cause = exc.__cause__
        if isinstance(cause, (ValueError, TypeError, FileNotFoundError)):
            raise ValueError(f"planner: {cause}") from None
        if (
            isinstance(cause, (ImportError, AttributeError)) or cause is None
        ):  # a _target_ that does not exist
            raise ValueError(f"planner: {str(exc).splitlines()[0].split(', set env var')[0]}") from None
        raise


def build_vehicle(cfg: DictConfig):
    """The configured vehicle; a constructor's error (a bad key or value) is re-raised as 'vehicle: <its message>'."""
    try:
        return instantiate(cfg.vehicle)
    except InstantiationException as exc:
        cause = exc.__cause__
        raise ValueError(f"vehicle: {cause if cause is not None else str(exc).splitlines()[0]}") from None


def check_model_camera(cfg: DictConfig, planner: Planner) -> None:
    """Refuse to drive the in-process sim with a model trained on another camera than the sim renders.

    Real and SITL cameras are not checked: their mount is physical or set where the bridge runs.
    """
    if "sim_overrides" not in cfg.vehicle:
        return
    sim_cfg = load_group_config("sim", "default", cfg.vehicle.sim_overrides)
    randomization.check(sim_cfg.get("randomization"))
    camera = {**OmegaConf.to_container(sim_cfg.sensors.camera), **camera_record(sim_cfg.sensors.camera)}
    check_camera(planner.trained_camera, camera, "the sim vehicle")


def drive_once(
    vehicle,
    planner,
    cfg: DictConfig,
    out_dir: Path,
    interactive: bool = True,
    recorder: Recorder | None = None,
) -> dict:
    """Start the vehicle, run the loop, always stop and close it; write and return summary.json's content.

    An error inside the loop is re-raised after the vehicle is safe and the summary written.
    `interactive` installs the Ctrl-C / SIGTERM handlers described above and announces the start.
    A recorder is closed (its run finalised into a shard) once the vehicle is safe.
    """
    loop = DriveLoop(vehicle, planner, cfg, out_dir, recorder)

    def request_stop(_signum, _frame) -> None:
        if loop.running and not loop.stop_requested:
            loop.stop_requested = True  # the loop ends at its next tick
        else:
            raise KeyboardInterrupt  # still starting up, or asked twice: stop now

    if interactive:
        signal.signal(signal.SIGINT, request_stop)
        signal.signal(signal.SIGTERM, request_stop)
    reason, error, run_time = "not_started", None, 0.0
    try:
        vehicle.start()
        if interactive:
            clock = "simulated" if loop.clock == "sim" else "wall-clock"
            print(
                f"vehicle ready: {vehicle.status().mode}, armed={vehicle.status().armed}; "
                f"driving for up to {float(cfg.duration_s):g} s of {clock} time",
                flush=True,
            )
        reason = loop.run()
    except KeyboardInterrupt:
        reason = "interrupted"
    except Exception as exc:  # logged and re-raised after the vehicle is safe
        reason, error = "error", exc
    finally:
        if loop.running:
            run_time = loop.elapsed()
        vehicle.stop()
        final = vehicle.status()
        vehicle.close()
        if recorder is not None:
            recorder.close(reason)
        if loop.viz is not None:
            loop.viz.close()
        if loop.video is not None:
            loop.video.close()
    summary = run_summary(loop, reason, error, run_time, final)
    partial = out_dir / "summary.json.tmp"  # renamed when complete: an interrupt never leaves half a summary
    partial.write_text(json.dumps(summary, indent=2))
    partial.replace(out_dir / "summary.json")
    if error is not None:
        raise error
    return summary


def run_summary(loop: DriveLoop, reason: str, error: Exception | None, run_time: float, final) -> dict:
    """summary.json: how the run ended (reached_goal, collision and what was hit), the clocks, the last state."""
    reached = reason in GOAL_REASONS
    collision = bool(final.done and final.end_reason == "collision")
    hit = (
        (final.reason or "").removeprefix("hit ")
        if collision and (final.reason or "").startswith("hit ")
        else None
    )
    diagnostics = {**loop.last_diag, "status": "at_goal"} if reached else loop.last_diag
    return {
        "end_reason": reason,
        "reached_goal": reached,
        "collision": collision,
        "hit": hit,
        "error": None if error is None else f"{type(error).__name__}: {error}",
        "ticks": loop.ticks,
        "clock": loop.clock,
        "run_time_s": round(run_time, 3),
        "elapsed_s": round(time.monotonic() - loop.started, 3),
        "final_diagnostics": _json_value(diagnostics),
        "final_status": _json_value(final.as_dict()),
        "firmware": getattr(
            loop.vehicle, "firmware", None
        ),  # the autopilot's version, as the vehicle read it
    }


def check_inputs(cfg: DictConfig) -> Planner:
    """Everything checkable before the car moves (goal, world, planner, model camera); ValueError naming the key."""
    check_goal(cfg)
    check_viz(cfg)
    check_video(cfg)
    if "world" in cfg.vehicle:
        try:
            load_group_config("world", cfg.vehicle.world)
        except ValueError as exc:
            raise ValueError(f"vehicle.world: {exc}") from None
    planner = build_planner(cfg)
    check_model_camera(cfg, planner)
    return planner
