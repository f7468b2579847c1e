"""Low-poly triangle meshes for PyBullet visual shapes.

TinyRenderer's cost grows with triangle count, so every object is drawn with a few dozen
flat-shaded triangles instead of PyBullet's finely tessellated primitives.
"""

from __future__ import annotations

import math

import numpy as np


def flat_shaded(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """Split vertices per face and attach face normals: kwargs for createVisualShape(GEOM_MESH)."""
    tri = vertices[faces]  # (F, 3, 3)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return {
        "vertices": tri.reshape(-1, 3).tolist(),
        "indices": list(range(3 * len(faces))),
        "normals": np.repeat(normals, 3, axis=0).tolist(),
    }


def prism(sides: int, radius: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertical prism with its base at z=0 (trunks, barrels, human limbs, water discs)."""
    ang = np.linspace(0, 2 * math.pi, sides, endpoint=False)
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang)], 1)
    v = np.vstack(
        [np.c_[ring, np.zeros(sides)], np.c_[ring, np.full(sides, height)], [[0, 0, 0], [0, 0, height]]]
    )
    faces = []
    for i in range(sides):
        j = (i + 1) % sides
        faces += [
            [i, j, sides + j],
            [i, sides + j, sides + i],
            [2 * sides, j, i],
            [2 * sides + 1, sides + i, sides + j],
        ]
    return v, np.array(faces)


def cone(sides: int, radius: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Cone with its base at z=0 (conifer canopies)."""
    ang = np.linspace(0, 2 * math.pi, sides, endpoint=False)
    v = np.vstack(
        [np.c_[radius * np.cos(ang), radius * np.sin(ang), np.zeros(sides)], [[0, 0, height], [0, 0, 0]]]
    )
    faces = []
    for i in range(sides):
        j = (i + 1) % sides
        faces += [[i, j, sides], [sides + 1, j, i]]
    return v, np.array(faces)


def blob(
    radius: float,
    rng: np.random.Generator | None = None,
    bumpiness: float = 0.0,
    squash: float = 1.0,
    rings: int = 4,
    segments: int = 8,
) -> tuple[np.ndarray, np.ndarray]:
    """Low-poly sphere centred at the origin; `bumpiness` perturbs radii (rocks, canopies)."""
    verts = [[0, 0, radius * squash]]
    for r in range(1, rings):
        theta = math.pi * r / rings
        for s in range(segments):
            phi = 2 * math.pi * s / segments
            verts.append(
                [
                    radius * math.sin(theta) * math.cos(phi),
                    radius * math.sin(theta) * math.sin(phi),
                    radius * squash * math.cos(theta),
                ]
            )
    verts.append([0, 0, -radius * squash])
    v = np.array(verts, dtype=float)
    if rng is not None and bumpiness > 0:
        v *= rng.uniform(1 - bumpiness, 1 + bumpiness, size=(len(v), 1))
    bottom = len(v) - 1
    faces = [[0, 1 + s, 1 + (s + 1) % segments] for s in range(segments)]
    for r in range(rings - 2):
        a, b = 1 + r * segments, 1 + (r + 1) * segments
        for s in range(segments):
            t = (s + 1) % segments
            faces += [[a + s, b + s, b + t], [a + s, b + t, a + t]]
    last = 1 + (rings - 2) * segments
    faces += [[bottom, last + (s + 1) % segments, last + s] for s in range(segments)]
    return v, np.array(faces)


def mound(length: float, width: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Jump mound centred on its footprint: a frustum the car can climb from any side and fly off."""
    half_l, half_w = length / 2, width / 2
    tl, tw = 0.25 * half_l, 0.25 * half_w
    v = np.array(
        [
            [-half_l, -half_w, 0],
            [half_l, -half_w, 0],
            [half_l, half_w, 0],
            [-half_l, half_w, 0],
            [-tl, -tw, height],
            [tl, -tw, height],
            [tl, tw, height],
            [-tl, tw, height],
        ],
        dtype=float,
    )
    faces = np.array(
        [
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [1, 2, 6],
            [1, 6, 5],
            [2, 3, 7],
            [2, 7, 6],
            [3, 0, 4],
            [3, 4, 7],
        ]
    )
    return v, faces


def grid_mesh(heights: np.ndarray, size: float) -> dict:
    """Smooth-shaded terrain mesh with texture coordinates spanning the whole map once."""
    n = heights.shape[0]
    axis = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(axis, axis)
    verts = np.stack([X, Y, heights], -1).reshape(-1, 3)
    cell = size / (n - 1)
    gy, gx = np.gradient(heights, cell)
    normals = np.stack([-gx, -gy, np.ones_like(gx)], -1).reshape(-1, 3)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    quads = np.stack([a, a + 1, a + n + 1, a, a + n + 1, a + n], 1).ravel()
    uvs = np.stack([(X + size / 2) / size, (Y + size / 2) / size], -1).reshape(-1, 2)
    return {
        "vertices": verts.tolist(),
        "indices": quads.tolist(),
        "normals": normals.tolist(),
        "uvs": uvs.tolist(),
    }


def angular_rock(radius: float, rng: np.random.Generator, squash: float = 1.0, points: int = 14):
    """Random convex polyhedron (angular rocks): the hull of points drawn inside a sphere of `radius`, flattened by
    `squash` vertically and centred at the origin; no vertex is farther than `radius` from the vertical axis."""
    from scipy.spatial import ConvexHull

    directions = rng.normal(size=(points, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    v = directions * rng.uniform(0.8, 1.0, size=(points, 1)) * radius
    v[:, 2] *= squash
    hull = ConvexHull(v)
    used = np.unique(hull.simplices)
    remap = np.full(points, -1)
    remap[used] = np.arange(len(used))
    v, faces = v[used], remap[hull.simplices]
    centre = v.mean(axis=0)
    tri = v[faces]
    outward = np.einsum(
        "ij,ij->i", np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), tri[:, 0] - centre
    )
    faces[outward < 0] = faces[outward < 0][:, ::-1]
    return v, faces


def merged(parts: list[tuple[tuple[np.ndarray, np.ndarray], tuple[float, float, float]]]):
    """One mesh of several (mesh, offset) parts (a tree's several crowns, a cluster of rocks)."""
    vertices, faces, count = [], [], 0
    for (v, f), offset in parts:
        vertices.append(v + np.asarray(offset, dtype=float))
        faces.append(f + count)
        count += len(v)
    return np.vstack(vertices), np.vstack(faces)
