"""A camera model from an OpenCV calibration file: intrinsics, the OpenGL projection they give, and lens distortion.

The file is what OpenCV's calibration tools write: `image_width`, `image_height`, `camera_matrix`
(3x3) and `distortion_coefficients` (k1 k2 p1 p2 [k3]), either cv2.FileStorage YAML (`%YAML:1.0`,
`!!opencv-matrix`), plain YAML with `{rows, cols, data}` matrices (ROS camera_info), or JSON with
the same keys (matrices as nested lists, a flat list or `{rows, cols, data}`).

Distortion is rendered exactly rather than approximated: every pixel centre of the distorted image
is undistorted (cv2.undistortPoints iterated to convergence, checked by re-projecting with
cv2.projectPoints), the pinhole image is rendered on a canvas with the same focal lengths that covers
all those points, and cv2.remap samples it there (bilinear). So a world point lands where cv2.projectPoints puts it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

KEY = "sim.sensors.camera.calibration"
DIST_LENGTHS = (4, 5)  # k1 k2 p1 p2 [k3]
MAX_CANVAS_SCALE = 4.0  # a distortion whose pinhole canvas is wider than this many images is refused
INVERSE_TOLERANCE_PX = 0.01


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in OpenCV's pixel convention (pixel centres at integers) and distortion."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = ()

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fov_h_deg(self) -> float:
        """Horizontal field of view of the pinhole (edge to edge of the image), degrees."""
        left, right = self.cx + 0.5, self.width - 0.5 - self.cx
        return math.degrees(math.atan(left / self.fx) + math.atan(right / self.fx))

    def record(self) -> dict[str, Any]:
        """The `intrinsics` entry of a dataset's `camera` record."""
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "dist": list(self.dist)}


def _fail(path: Path | str, what: str) -> ValueError:
    return ValueError(f"{KEY}={path}: {what}")


def _matrix(value: Any, name: str, path: Path) -> np.ndarray:
    """A matrix from a FileStorage node's array, nested/flat list or {rows, cols, data} mapping."""
    if isinstance(value, dict):
        if "data" not in value:
            raise _fail(path, f"{name} has no data")
        data = np.asarray(value["data"], dtype=float).ravel()
        rows, cols = int(value.get("rows", 1)), int(value.get("cols", data.size))
        if rows * cols != data.size:
            raise _fail(path, f"{name} says {rows}x{cols} but holds {data.size} numbers")
        return data.reshape(rows, cols)
    try:
        return np.atleast_2d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise _fail(path, f"{name} is not a matrix of numbers") from None


def _read_filestorage(path: Path) -> dict[str, Any]:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        out: dict[str, Any] = {}
        for key in ("image_width", "image_height", "camera_matrix", "distortion_coefficients"):
            node = fs.getNode(key)
            if node.empty() or node.isNone():
                continue
            out[key] = (
                node.mat()
                if node.isMap()
                else (node.real() if node.isReal() or node.isInt() else node.string())
            )
        return out
    finally:
        fs.release()


def _read(path: Path) -> dict[str, Any]:
    """The calibration file's keys, from whichever of the accepted formats it is."""
    text = path.read_text()
    try:
        if text.lstrip().startswith("%YAML"):
            raw = _read_filestorage(path)
        elif path.suffix.lower() == ".json":
            raw = json.loads(text)
        else:
            raw = yaml.safe_load(text)
    except (cv2.error, json.JSONDecodeError, yaml.YAMLError) as exc:
        raise _fail(
            path, f"cannot be read as an OpenCV calibration (YAML or JSON): {str(exc).splitlines()[0]}"
        ) from None
    if not isinstance(raw, dict):
        raise _fail(
            path, "is not a mapping with image_width, image_height, camera_matrix, distortion_coefficients"
        )
    return raw


def _size(raw: dict, key: str, path: Path) -> int:
    value = raw.get(key)
    if value is None:
        raise _fail(path, f"has no {key}")
    try:
        whole = not isinstance(value, bool) and float(value).is_integer() and int(value) > 0
    except (TypeError, ValueError):
        whole = False
    if not whole:
        raise _fail(path, f"{key} must be a positive integer, got {value!r}")
    return int(value)


def load_calibration(path: str | Path) -> Intrinsics:
    """Read and check an OpenCV calibration file; ValueError naming the key and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise _fail(path, "no such file")
    return _checked(path, path.stat().st_mtime_ns)


@lru_cache(maxsize=8)
def _checked(path: Path, _mtime: int) -> Intrinsics:
    raw = _read(path)
    width, height = _size(raw, "image_width", path), _size(raw, "image_height", path)
    for key in ("camera_matrix", "distortion_coefficients"):
        if raw.get(key) is None:
            raise _fail(path, f"has no {key}")
    k = _matrix(raw["camera_matrix"], "camera_matrix", path)
    if k.shape != (3, 3):
        raise _fail(path, f"camera_matrix must be 3x3, got {k.shape[0]}x{k.shape[1]}")
    dist = _matrix(raw["distortion_coefficients"], "distortion_coefficients", path).ravel()
    if dist.size not in DIST_LENGTHS:
        raise _fail(
            path, f"distortion_coefficients must hold 4 or 5 numbers (k1 k2 p1 p2 [k3]), got {dist.size}"
        )
    if not (np.all(np.isfinite(k)) and np.all(np.isfinite(dist))):
        raise _fail(path, "camera_matrix and distortion_coefficients must be finite numbers")
    if k[0, 0] <= 0 or k[1, 1] <= 0:
        raise _fail(path, f"focal lengths must be positive, got fx={k[0, 0]:g} fy={k[1, 1]:g}")
    if k[0, 1] != 0 or k[1, 0] != 0 or not np.allclose(k[2], [0, 0, 1]):
        raise _fail(path, "camera_matrix must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew)")
    intrinsics = Intrinsics(
        width,
        height,
        float(k[0, 0]),
        float(k[1, 1]),
        float(k[0, 2]),
        float(k[1, 2]),
        tuple(float(d) for d in dist),
    )
    if any(intrinsics.dist):
        try:
            lens_for(intrinsics)  # refuses a distortion that cannot be inverted over the image
        except ValueError as exc:
            raise _fail(path, str(exc)) from None
    return intrinsics


def opengl_projection(
    fx: float, fy: float, cx: float, cy: float, width: int, height: int, near: float, far: float
) -> list[float]:
    """PyBullet's (column-major OpenGL) projection matrix of a pinhole with these intrinsics.

    An off-centre principal point gives an asymmetric frustum. TinyRenderer draws OpenCV pixel u
    (column) at NDC x = 2u / W - 1 and pixel v (row) at NDC y = 1 - 2 (v + 1) / H (measured with a
    marker: tests/test_sim_camera_model.py), so the matrix maps a point to those.
    """
    rows = np.array(
        [
            [2 * fx / width, 0.0, 1 - 2 * cx / width, 0.0],
            [0.0, 2 * fy / height, 2 * (cy + 1) / height - 1, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return rows.T.ravel().tolist()


class LensDistortion:
    """The pinhole canvas to render and the map that turns it into the distorted image."""

    def __init__(self, intr: Intrinsics):
        u, v = np.meshgrid(np.arange(intr.width, dtype=np.float64), np.arange(intr.height, dtype=np.float64))
        pixels = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        k, dist = intr.matrix, np.array(intr.dist)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
        ideal = cv2.undistortPoints(pixels, k, dist, R=None, P=k, criteria=criteria).reshape(-1, 2)
        normal = (ideal - [intr.cx, intr.cy]) / [intr.fx, intr.fy]
        back, _ = cv2.projectPoints(np.c_[normal, np.ones(len(normal))], np.zeros(3), np.zeros(3), k, dist)
        if (
            not np.all(np.isfinite(ideal))
            or np.abs(back.reshape(-1, 2) - pixels.reshape(-1, 2)).max() > INVERSE_TOLERANCE_PX
        ):
            raise ValueError(
                "distortion_coefficients cannot be inverted over the image (the lens model folds)"
            )
        lo, hi = np.floor(ideal.min(0)) - 1, np.ceil(ideal.max(0)) + 1
        size = hi - lo + 1
        if size[0] > MAX_CANVAS_SCALE * intr.width or size[1] > MAX_CANVAS_SCALE * intr.height:
            raise ValueError(
                "distortion_coefficients bend the image beyond what can be rendered "
                f"({int(size[0])}x{int(size[1])} pinhole pixels for a {intr.width}x{intr.height} image)"
            )
        self.canvas = (int(size[0]), int(size[1]))  # (width, height) of the pinhole render
        self.canvas_cx, self.canvas_cy = intr.cx - lo[0], intr.cy - lo[1]
        maps = (ideal - lo).astype(np.float32).reshape(intr.height, intr.width, 2)
        self.map_x, self.map_y = np.ascontiguousarray(maps[..., 0]), np.ascontiguousarray(maps[..., 1])

    def apply(self, pinhole: np.ndarray) -> np.ndarray:
        """The distorted image from the pinhole canvas render."""
        return cv2.remap(pinhole, self.map_x, self.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


@lru_cache(maxsize=8)
def lens_for(intr: Intrinsics) -> LensDistortion:
    """The (cached) distortion renderer of a calibration: building its map costs a few ms per reset otherwise."""
    return LensDistortion(intr)
