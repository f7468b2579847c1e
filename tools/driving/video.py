"""`video=true`: the drive as an MP4 in the run's output dir, one frame per tick, and a still of its riskiest tick.

One tick observer per drive (the drive loop builds it, gives it every tick after the command went
out, and releases it on every way out, as it does the recorder and the rerun view). Each frame
is the camera image the planner saw, upscaled `SCALE` times (nearest pixel), with
  the chosen plan                  the driven plan's predicted path (green), and the other
                                   candidates the planner scored (grey), projected onto the ground
                                   through the vehicle's camera geometry (tools/recorder/camera.py)
                                   and the sim camera's mount (height, forward offset, tilt)
  the state                        loop time, measured speed, steer and throttle sent (and
                                   whether the vehicle refused the command)
  what the planner reports         status, distance to the goal, predicted risk (stop_risk or
                                   p_collision), uncertainty, sigma_ratio, the speed limit's cause
Paths come from learned planners (planner.keep_candidates, as for the rerun view); the pursuit
planner gives only text, and so does a camera whose field of view is unknown
(vehicle.camera_fov_h_deg=null without a calibration). The video is written frame by frame with
OpenCV's MPEG-4 Part 2 encoder (`mp4v`, in opencv-python-headless) at the loop's rate, and
`drive_plan.png` is the frame of the tick with the highest predicted risk (the first such tick;
the first planned tick when no risk is reported). Drawing only reads the observation, command and
diagnostics, after the command went out: the commands are those of video=false. What it costs a
tick: about 15 ms here, and for a learned planner the one more ensemble call (before the command)
that predicts the driven plan's path.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
from omegaconf import DictConfig

from offroad_types import Command, Observation
from sim.config import load_group_config
from tools.recorder.camera import camera_geometry

VIDEO = "drive.mp4"
STILL = "drive_plan.png"
FOURCC = "mp4v"
SCALE = 4  # the 128 x 72 camera becomes 512 x 288
CANDIDATES_DRAWN = 64  # at most this many grey candidates per frame (evenly spread over those scored)
CANDIDATE_ALPHA = 0.6  # their opacity
CHOSEN_BGR = (60, 200, 40)
CANDIDATE_BGR = (200, 200, 200)
TEXT_BGR = (255, 255, 255)
FONT = cv2.FONT_HERSHEY_SIMPLEX
MIN_DEPTH_M = 0.2  # ground points closer to the camera than this along its axis are not drawn
SUBSTEPS = 8  # straight-line points per model step of a drawn path
PANEL_ALPHA = 0.6  # darkening of the image behind the text
LINE_PX = 20  # text line height


def check_video(cfg: DictConfig) -> None:
    """ValueError naming `video` unless it is true or false."""
    value = cfg.get("video", False)
    if not isinstance(value, bool):
        raise ValueError(f"video must be true or false, got {value!r}")


def open_video(cfg: DictConfig, planner, out_dir: Path, clock: str) -> DriveVideo | None:
    """The tick observer writing drive.mp4 into out_dir, or None for video=false."""
    if not cfg.get("video", False):
        return None
    return DriveVideo(out_dir, planner, GroundProjection.from_vehicle(cfg.vehicle), float(cfg.rate_hz), clock)


class GroundProjection:
    """Car-frame ground points (x forward, y left, on the ground plane) to pixels of the camera image."""

    def __init__(self, geometry: dict, mount: DictConfig) -> None:
        """`geometry` as camera_geometry gives it; `mount` a sim camera config (height_m, forward_m, tilt_down_deg)."""
        self.width, self.height = int(geometry["width"]), int(geometry["height"])
        intr = geometry.get("intrinsics")
        if intr is not None:
            fx, fy, cx, cy, dist = intr["fx"], intr["fy"], intr["cx"], intr["cy"], intr["dist"]
        elif (
            geometry.get("fov_h_deg") is not None
        ):  # the sim's pinhole (docs/camera.md: cx = W/2, cy = H/2 - 1)
            fx = fy = self.width / 2 / math.tan(math.radians(float(geometry["fov_h_deg"])) / 2)
            cx, cy, dist = self.width / 2, self.height / 2 - 1, []
        else:
            self.matrix = None  # field of view unknown: nothing can be placed in the image
            return
        self.matrix = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        self.dist = np.asarray(dist, dtype=float)
        self.height_m, self.forward_m = float(mount.height_m), float(mount.forward_m)
        self.tilt = math.radians(float(mount.tilt_down_deg))

    @classmethod
    def from_vehicle(cls, vehicle_cfg: DictConfig) -> GroundProjection:
        """The vehicle's camera: the sim's own, or a MAVLink camera's size, FOV, calibration on the sim's mount."""
        sim_cfg = load_group_config("sim", "default", vehicle_cfg.get("sim_overrides"))
        return cls(camera_geometry(vehicle_cfg), sim_cfg.sensors.camera)

    def pixels(self, points: np.ndarray, image_shape: tuple[int, ...]) -> list[np.ndarray]:
        """(N, H, 2) car-frame paths to polylines of (K, 2) pixel positions in an image of `image_shape`.

        Every path starts at the car's origin; the polyline runs from its first point in front of the
        camera to the next one behind or too close to it. Empty when the projection is unknown.
        """
        if self.matrix is None or len(points) == 0:
            return []
        paths = np.concatenate([np.zeros((len(points), 1, 2)), np.asarray(points, dtype=float)], axis=1)
        between = np.linspace(0.0, 1.0, SUBSTEPS, endpoint=False)[None, None, :, None]
        paths = np.concatenate(  # SUBSTEPS points per model step, so the clip at the camera loses little
            [
                (paths[:, :-1, None] + between * np.diff(paths, axis=1)[:, :, None]).reshape(
                    len(paths), -1, 2
                ),
                paths[:, -1:],
            ],
            axis=1,
        )
        ahead, left = paths[..., 0] - self.forward_m, paths[..., 1]
        c, s = math.cos(self.tilt), math.sin(self.tilt)
        depth = c * ahead + s * self.height_m  # along the optical axis (tilted down)
        right = -left
        down = c * self.height_m - s * ahead  # below the optical axis
        camera = np.stack([right, down, depth], axis=-1).reshape(-1, 3)
        camera = np.where(camera[:, 2:] > MIN_DEPTH_M, camera, [0.0, 0.0, 1.0])
        if self.dist.any():  # a calibration's lens distortion: OpenCV's model
            flat, _ = cv2.projectPoints(camera, np.zeros(3), np.zeros(3), self.matrix, self.dist)
        else:  # a pinhole: the same numbers, without projectPoints' cost per point
            flat = camera[:, :2] / camera[:, 2:] * self.matrix[[0, 1], [0, 1]] + self.matrix[:2, 2]
        uv = flat.reshape(*paths.shape[:2], 2)
        uv = (uv + 0.5) * [image_shape[1] / self.width, image_shape[0] / self.height] - 0.5
        lines = []
        for path, ok in zip(uv, depth > MIN_DEPTH_M):
            if not ok.any():
                continue
            # from the first point in front of the camera up to the next one that is not
            first = int(np.argmax(ok))
            last = first + (int(np.argmin(ok[first:])) if not ok[first:].all() else len(ok) - first)
            if last - first >= 2:
                lines.append(path[first:last])
        return lines


class DriveVideo:
    """Writes one frame per tick to drive.mp4 and keeps the riskiest tick's frame for drive_plan.png."""

    def __init__(
        self, out_dir: Path, planner, projection: GroundProjection, rate_hz: float, clock: str
    ) -> None:
        """Ask the planner to keep its candidates (an attribute only the observers read); the writer opens on the first
        frame, when its size is known."""
        self.path, self.still_path = out_dir / VIDEO, out_dir / STILL
        self.planner, self.projection, self.rate_hz, self.clock = planner, projection, rate_hz, clock
        planner.keep_candidates = True
        self.writer: cv2.VideoWriter | None = None
        self.size: tuple[int, int] | None = None
        self.frames = 0
        self.still: np.ndarray | None = None
        self.still_risk = -math.inf

    def tick(self, t: float, obs: Observation, cmd: Command, accepted: bool, diag: dict) -> None:
        """Draw and write the frame of one tick at loop time `t` s."""
        frame = self.frame(t, obs, cmd, accepted, diag)
        if self.writer is None:
            self.size = (frame.shape[1], frame.shape[0])
            self.writer = cv2.VideoWriter(
                str(self.path), cv2.VideoWriter_fourcc(*FOURCC), self.rate_hz, self.size
            )
            if not self.writer.isOpened():
                raise OSError(f"video: OpenCV cannot write {FOURCC} video to {self.path}")
        elif (frame.shape[1], frame.shape[0]) != self.size:  # a camera that changed size mid-run
            frame = cv2.resize(frame, self.size, interpolation=cv2.INTER_NEAREST)
        self.writer.write(frame)
        self.frames += 1
        risk = _number(diag.get("stop_risk", diag.get("p_collision")))
        planned = getattr(self.planner, "last_candidates", None) is not None
        score = (risk if risk is not None else 0.0) if planned else -1.0
        if score > self.still_risk:
            self.still, self.still_risk = frame, score

    def frame(self, t: float, obs: Observation, cmd: Command, accepted: bool, diag: dict) -> np.ndarray:
        """The BGR frame: upscaled camera image, projected paths, text."""
        image = (
            obs.image
            if obs.image is not None
            else np.zeros((self.projection.height, self.projection.width, 3))
        )
        image = np.ascontiguousarray(image[..., ::-1], dtype=np.uint8)  # RGB -> BGR
        frame = cv2.resize(
            image, (image.shape[1] * SCALE, image.shape[0] * SCALE), interpolation=cv2.INTER_NEAREST
        )
        found = getattr(self.planner, "last_candidates", None)
        if found is not None:
            pick = np.unique(
                np.linspace(0, len(found.paths) - 1, min(CANDIDATES_DRAWN, len(found.paths))).astype(int)
            )
            drawn = frame.copy()
            for line in self.projection.pixels(found.paths[pick], frame.shape):
                cv2.polylines(drawn, [_fixed(line)], False, CANDIDATE_BGR, 1, cv2.LINE_AA, shift=4)
            frame = cv2.addWeighted(drawn, CANDIDATE_ALPHA, frame, 1.0 - CANDIDATE_ALPHA, 0.0)
            for line in self.projection.pixels(found.chosen[None], frame.shape):
                cv2.polylines(frame, [_fixed(line)], False, (0, 0, 0), 5, cv2.LINE_AA, shift=4)
                cv2.polylines(frame, [_fixed(line)], False, CHOSEN_BGR, 3, cv2.LINE_AA, shift=4)
        lines = self.lines(t, obs, cmd, accepted, diag)
        width = max(cv2.getTextSize(text, FONT, 0.5, 1)[0][0] for text in lines) + 14
        panel = frame[: LINE_PX * len(lines) + 8, :width]
        panel[:] = (panel * (1.0 - PANEL_ALPHA)).astype(np.uint8)
        for row, text in enumerate(lines):
            _text(frame, text, (7, LINE_PX * (row + 1)))
        return frame

    def lines(self, t: float, obs: Observation, cmd: Command, accepted: bool, diag: dict) -> list[str]:
        """The text of a frame, from what the tick carries (keys a planner does not report are left out)."""
        clock = "sim" if self.clock == "sim" else "wall"
        refused = "" if accepted else "  REFUSED"
        lines = [
            f"{clock} t {t:5.1f} s   speed {obs.speed:4.2f} m/s",
            f"steer {cmd.steer:+.2f}  throttle {cmd.throttle:+.2f}{refused}",
        ]
        status = str(diag.get("status", "?"))
        goal = _number(diag.get("distance_to_goal"))
        lines.append(status + (f"   goal {goal:4.1f} m" if goal is not None else ""))
        risk = [
            f"{name} {value:.2f}"
            for name, value in (
                ("stop risk", _number(diag.get("stop_risk"))),
                ("p_collision", _number(diag.get("p_collision"))),
                ("person", _number(diag.get("person_risk"))),
            )
            if value is not None
        ]
        if risk:
            lines.append("  ".join(risk))
        unc = [
            f"{name} {value:.3g}"
            for name, value in (
                ("uncertainty", _number(diag.get("uncertainty"))),
                ("sigma ratio", _number(diag.get("sigma_ratio"))),
            )
            if value is not None
        ]
        if diag.get("speed_limited_by"):
            unc.append(f"limit: {diag['speed_limited_by']}")
        if unc:
            lines.append("  ".join(unc))
        return lines

    def close(self) -> None:
        """Release the writer (the MP4 is complete and playable) and write the still."""
        if self.writer is not None:
            self.writer.release()
            self.writer = None
        if self.still is not None:
            cv2.imwrite(str(self.still_path), self.still)
            self.still = None


def _number(value) -> float | None:
    """A finite float, or None for a missing or non-numeric value."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def _fixed(line: np.ndarray) -> np.ndarray:
    """Pixel positions as cv2's fixed point (shift=4: 1/16 pixel) int32 points, clipped far outside the frame."""
    return np.round(np.clip(line, -4000, 4000) * 16).astype(np.int32).reshape(-1, 1, 2)


def _text(frame: np.ndarray, text: str, origin: tuple[int, int]) -> None:
    """White text on the darkened panel (a thicker outline would not line up: Hershey glyphs widen with thickness)."""
    cv2.putText(frame, text, origin, FONT, 0.5, TEXT_BGR, 1, cv2.LINE_AA)
