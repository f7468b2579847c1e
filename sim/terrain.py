"""Terrain from a layout: a surface map (which surface is where) and a heightmap with hills,
waterhole depressions and surface-dependent roughness.

Grids are indexed [row, col] = [y, x], row 0 at the south edge (y = -size/2), which is
how PyBullet lays out heightfield data.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from omegaconf import DictConfig

from offroad_types import EVENT_INDEX
from sim.layout import Layout

GRASS, ROAD = EVENT_INDEX["grass"], EVENT_INDEX["road"]


@dataclass
class Terrain:
    """Heights (m) on a grid of `cell` metres and surface class ids on a finer grid."""

    size: float
    cell: float
    heights: np.ndarray  # (n, n) float32, collision heights incl. roughness
    smooth_heights: np.ndarray  # (n, n) float32, hills and depressions only (for the visual mesh)
    surface_cell: float
    surfaces: np.ndarray  # (m, m) int8 event-class ids of the surface

    def surface_at(self, x: float, y: float) -> int:
        """Surface class id under a point (called every physics step: plain Python arithmetic)."""
        n = self.surfaces.shape[0] - 1
        col = min(n, max(0, int((x + self.size / 2) / self.surface_cell + 0.5)))
        row = min(n, max(0, int((y + self.size / 2) / self.surface_cell + 0.5)))
        return int(self.surfaces[row, col])

    def _cell(self, x: float, y: float) -> tuple[int, int, float, float]:
        n = self.smooth_heights.shape[0]
        fx = min(max((x + self.size / 2) / self.cell, 0.0), n - 1.001)
        fy = min(max((y + self.size / 2) / self.cell, 0.0), n - 1.001)
        return int(fy), int(fx), fx - int(fx), fy - int(fy)

    def height_at(self, x: float, y: float) -> float:
        """Bilinear height of the smooth terrain under a point (m)."""
        r, c, tx, ty = self._cell(x, y)
        h = self.smooth_heights
        top = h[r, c] * (1 - tx) + h[r, c + 1] * tx
        bottom = h[r + 1, c] * (1 - tx) + h[r + 1, c + 1] * tx
        return float(top * (1 - ty) + bottom * ty)

    def ground_top(self, x: float, y: float) -> float:
        """Highest collision-heightfield vertex (roughness included) of the cell under a point (m)."""
        r, c, _, _ = self._cell(x, y)
        return float(self.heights[r : r + 2, c : c + 2].max())


def grid_coords(size: float, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex coordinates X, Y of an (n, n) grid spanning [-size/2, size/2] with spacing cell."""
    n = int(round(size / cell)) + 1
    axis = np.linspace(-size / 2, size / 2, n)
    return np.meshgrid(axis, axis)


def surface_map(layout: Layout, cell: float) -> np.ndarray:
    """Rasterize grass, patches and roads into a grid of surface class ids."""
    X, Y = grid_coords(layout.size, cell)
    surfaces = np.full(X.shape, GRASS, dtype=np.int8)
    n = X.shape[0]
    for patch in layout.patches:  # only the patch's bounding box: patches are small
        reach = patch.radius * 1.5
        c0, c1 = (max(0, int((v + layout.size / 2) / cell)) for v in (patch.x - reach, patch.y - reach))
        c2, c3 = (min(n, int((v + layout.size / 2) / cell) + 2) for v in (patch.x + reach, patch.y + reach))
        dx, dy = X[c1:c3, c0:c2] - patch.x, Y[c1:c3, c0:c2] - patch.y
        inside = np.hypot(dx, dy) < patch.radius_at(np.arctan2(dy, dx))
        surfaces[c1:c3, c0:c2][inside] = EVENT_INDEX[patch.surface]
    road = np.zeros(X.shape, dtype=np.uint8)
    for r in layout.roads:
        pixels = np.round((r.points + layout.size / 2) / cell).astype(np.int32)  # (col, row)
        cv2.polylines(road, [pixels], isClosed=False, color=1, thickness=max(1, int(round(r.width / cell))))
    surfaces[(road > 0) & (surfaces != EVENT_INDEX["waterhole"])] = ROAD
    return surfaces


def hills(
    rng: np.random.Generator, X: np.ndarray, Y: np.ndarray, count: int, max_slope_deg: float
) -> np.ndarray:
    """Smooth rolling hills: Gaussian bumps scaled so the steepest slope is max_slope_deg."""
    h = np.zeros_like(X)
    size = X.max() - X.min()
    for _ in range(count):
        cx, cy = rng.uniform(X.min(), X.max(), size=2)
        sigma = rng.uniform(0.08, 0.2) * size
        h += (
            rng.choice([-1.0, 1.0])
            * rng.uniform(0.5, 1.0)
            * np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * sigma**2))
        )
    cell = X[0, 1] - X[0, 0]
    gy, gx = np.gradient(h, cell)
    steepest = np.hypot(gx, gy).max()
    return h * (np.tan(np.radians(max_slope_deg)) / max(steepest, 1e-9))


def build_terrain(layout: Layout, cfg: DictConfig, seed: int) -> Terrain:
    """Heights (hills, flattened roads, waterhole bowls, roughness) and the surface map of a layout."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7E44]))
    X, Y = grid_coords(layout.size, cfg.height_resolution_m)
    smooth = hills(rng, X, Y, cfg.hill_count, cfg.max_slope_deg)
    for patch in layout.patches:
        if patch.surface == "waterhole":
            r = np.hypot(X - patch.x, Y - patch.y) / patch.radius
            smooth -= cfg.surfaces.waterhole.depth_m * np.clip(1.0 - r**2, 0.0, None) ** 0.5
    surfaces_coarse = surface_map(layout, cfg.height_resolution_m)
    roughness = np.zeros_like(X)
    for name, spec in cfg.surfaces.items():
        roughness[surfaces_coarse == EVENT_INDEX[name]] = spec.roughness_m
    heights = smooth + roughness * rng.standard_normal(X.shape)
    surface_cell = cfg.surface_resolution_m
    return Terrain(
        layout.size,
        cfg.height_resolution_m,
        heights.astype(np.float32),
        smooth.astype(np.float32),
        surface_cell,
        surface_map(layout, surface_cell),
    )
