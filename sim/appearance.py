"""Looks of a world: colour palettes per class and the procedural ground texture.

Every class has its own colour family, and each world and object draws a variation of it
(hue jitter, noise, speckles), so a model must learn classes rather than single colours.
The `arid` palette shares no colour family with `temperate`; it backs `world=ood`. The `autumn`,
`alpine` and `spring` palettes share none with `arid` either; with `temperate` they are the looks
`world=varied` trains on (a world config may list palettes and shapes: `world_look` draws one of each).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from omegaconf import OmegaConf

from offroad_types import EVENT_INDEX

# class or part -> list of base RGB colours (0..1); a world or object picks one and jitters it
PALETTES: dict[str, dict[str, list[tuple[float, float, float]]]] = {
    "temperate": {
        "grass": [(0.27, 0.52, 0.18), (0.33, 0.58, 0.22), (0.22, 0.45, 0.16)],
        "road": [(0.66, 0.60, 0.50), (0.58, 0.56, 0.52), (0.70, 0.64, 0.54)],
        "mud": [(0.30, 0.21, 0.13), (0.26, 0.19, 0.12), (0.35, 0.25, 0.15)],
        "wet_leaves": [(0.62, 0.30, 0.08), (0.72, 0.45, 0.10), (0.50, 0.18, 0.06)],
        "waterhole": [(0.18, 0.32, 0.50), (0.20, 0.38, 0.55)],
        "trunk": [(0.36, 0.25, 0.16), (0.30, 0.22, 0.15)],
        "canopy": [(0.12, 0.38, 0.12), (0.18, 0.45, 0.15), (0.10, 0.32, 0.14)],
        "rock": [(0.50, 0.50, 0.50), (0.42, 0.42, 0.45), (0.58, 0.56, 0.52)],
        "log": [(0.45, 0.32, 0.20), (0.40, 0.28, 0.18)],
        "fence": [(0.85, 0.85, 0.82), (0.60, 0.45, 0.30)],
        "crate": [(0.70, 0.55, 0.30), (0.25, 0.35, 0.65), (0.70, 0.20, 0.18)],
        "clothes": [
            (0.85, 0.15, 0.15),
            (0.15, 0.25, 0.80),
            (0.95, 0.75, 0.10),
            (0.85, 0.85, 0.85),
            (0.10, 0.10, 0.12),
        ],
        "skin": [(0.92, 0.75, 0.62), (0.70, 0.52, 0.38), (0.45, 0.32, 0.24)],
        "ramp": [(0.80, 0.70, 0.45), (0.90, 0.80, 0.20)],
    },
    "arid": {
        "grass": [(0.62, 0.60, 0.30), (0.70, 0.66, 0.36)],
        "road": [(0.78, 0.46, 0.32), (0.72, 0.40, 0.28)],
        "mud": [(0.42, 0.38, 0.46), (0.36, 0.34, 0.42)],
        "wet_leaves": [(0.68, 0.36, 0.55), (0.56, 0.28, 0.50)],
        "waterhole": [(0.10, 0.50, 0.42), (0.14, 0.55, 0.38)],
        "trunk": [(0.55, 0.55, 0.52), (0.62, 0.60, 0.56)],
        "canopy": [(0.08, 0.24, 0.26), (0.10, 0.30, 0.32)],
        "rock": [(0.70, 0.32, 0.22), (0.62, 0.28, 0.20)],
        "log": [(0.20, 0.18, 0.18), (0.26, 0.22, 0.20)],
        "fence": [(0.15, 0.55, 0.20), (0.20, 0.20, 0.60)],
        "crate": [(0.50, 0.10, 0.60), (0.10, 0.60, 0.60)],
        "clothes": [(0.55, 0.95, 0.30), (0.95, 0.45, 0.85), (0.30, 0.90, 0.95)],
        "skin": [(0.80, 0.62, 0.50), (0.55, 0.40, 0.30)],
        "ramp": [(0.30, 0.30, 0.32), (0.45, 0.15, 0.15)],
    },
    "autumn": {  # olive grass, red and golden crowns and leaves, slate and mossy rock
        "grass": [(0.40, 0.48, 0.18), (0.46, 0.50, 0.20), (0.34, 0.42, 0.16)],
        "road": [(0.50, 0.46, 0.42), (0.42, 0.40, 0.38)],
        "mud": [(0.19, 0.14, 0.10), (0.20, 0.12, 0.12)],
        "wet_leaves": [(0.55, 0.12, 0.10), (0.88, 0.70, 0.20), (0.70, 0.22, 0.05)],
        "waterhole": [(0.22, 0.28, 0.36), (0.16, 0.24, 0.34)],
        "trunk": [(0.18, 0.16, 0.16), (0.48, 0.42, 0.36)],
        "canopy": [(0.80, 0.40, 0.10), (0.70, 0.22, 0.10), (0.85, 0.65, 0.15)],
        "rock": [(0.30, 0.31, 0.36), (0.40, 0.45, 0.35)],
        "log": [(0.34, 0.18, 0.10), (0.50, 0.38, 0.25)],
        "fence": [(0.55, 0.30, 0.20), (0.75, 0.75, 0.70)],
        "crate": [(0.20, 0.45, 0.30), (0.80, 0.75, 0.60), (0.30, 0.30, 0.35)],
        "clothes": [(0.95, 0.45, 0.05), (0.15, 0.35, 0.15), (0.10, 0.12, 0.35), (0.50, 0.10, 0.15)],
        "skin": [(0.95, 0.80, 0.70), (0.68, 0.48, 0.34), (0.36, 0.24, 0.18)],
        "ramp": [(0.55, 0.50, 0.42), (0.70, 0.58, 0.30)],
    },
    "alpine": {  # overcast high meadow: cool grass, grey gravel and granite, olive larches
        "grass": [(0.30, 0.45, 0.30), (0.38, 0.50, 0.34), (0.25, 0.40, 0.28)],
        "road": [(0.68, 0.69, 0.70), (0.55, 0.57, 0.60)],
        "mud": [(0.20, 0.19, 0.18), (0.26, 0.24, 0.22)],
        "wet_leaves": [(0.52, 0.36, 0.18), (0.60, 0.46, 0.22), (0.42, 0.28, 0.14)],
        "waterhole": [(0.45, 0.60, 0.65), (0.38, 0.55, 0.62)],
        "trunk": [(0.22, 0.18, 0.15), (0.20, 0.20, 0.20)],
        "canopy": [(0.20, 0.36, 0.10), (0.26, 0.42, 0.12), (0.22, 0.30, 0.08)],
        "rock": [(0.70, 0.70, 0.72), (0.62, 0.63, 0.66)],
        "log": [(0.58, 0.55, 0.50), (0.50, 0.46, 0.40)],
        "fence": [(0.35, 0.25, 0.18), (0.80, 0.20, 0.15)],
        "crate": [(0.90, 0.55, 0.10), (0.40, 0.40, 0.45)],
        "clothes": [
            (0.20, 0.60, 0.85),
            (0.90, 0.10, 0.30),
            (0.95, 0.95, 0.20),
            (0.25, 0.25, 0.28),
            (0.55, 0.15, 0.55),
        ],
        "skin": [(0.90, 0.72, 0.60), (0.72, 0.55, 0.42), (0.42, 0.28, 0.20)],
        "ramp": [(0.45, 0.45, 0.48), (0.75, 0.60, 0.35)],
    },
    "spring": {  # lime grass, pale sandy trails, red clay, birches and blossom, sandstone
        "grass": [(0.55, 0.72, 0.20), (0.48, 0.66, 0.16), (0.60, 0.78, 0.28)],
        "road": [(0.82, 0.78, 0.68), (0.76, 0.72, 0.64)],
        "mud": [(0.45, 0.26, 0.16), (0.48, 0.24, 0.14)],
        "wet_leaves": [(0.55, 0.40, 0.12), (0.42, 0.30, 0.10), (0.85, 0.72, 0.78)],
        "waterhole": [(0.25, 0.45, 0.70), (0.30, 0.52, 0.75)],
        "trunk": [(0.42, 0.34, 0.26), (0.75, 0.72, 0.66)],
        "canopy": [(0.35, 0.62, 0.15), (0.45, 0.70, 0.22), (0.90, 0.78, 0.82)],
        "rock": [(0.72, 0.62, 0.45), (0.64, 0.56, 0.42)],
        "log": [(0.55, 0.42, 0.28), (0.62, 0.50, 0.34)],
        "fence": [(0.30, 0.30, 0.32), (0.70, 0.60, 0.20)],
        "crate": [(0.85, 0.35, 0.10), (0.20, 0.55, 0.35), (0.30, 0.30, 0.80)],
        "clothes": [
            (0.95, 0.95, 0.95),
            (0.95, 0.20, 0.50),
            (0.10, 0.50, 0.30),
            (0.35, 0.20, 0.10),
            (0.20, 0.20, 0.55),
        ],
        "skin": [(0.85, 0.70, 0.58), (0.50, 0.34, 0.24), (0.30, 0.20, 0.15)],
        "ramp": [(0.60, 0.40, 0.25), (0.85, 0.85, 0.80)],
    },
}
# how trees and rocks are built (sim/world.py); `conifer` and `slab` back `world=ood`
TREE_SHAPES = ("round", "conifer", "columnar", "broad")
ROCK_SHAPES = ("boulder", "slab", "angular", "cluster")
_LOOK_TAG = 0x100C


@dataclass(frozen=True)
class Look:
    """What one world looks like: its palette and how its trees and rocks are built."""

    palette: str
    tree_shape: str
    rock_shape: str


def _choices(appearance, key: str, known) -> list[str]:
    """The names `world.appearance.<key>` allows (one name or a list of them); ValueError naming the key."""
    value = appearance.get(key) if appearance is not None else None
    where = f"world.appearance.{key}"
    names = list(value) if OmegaConf.is_list(value) or isinstance(value, (list, tuple)) else [value]
    if not names:
        raise ValueError(f"{where}: empty list; give one name or a list of them, known: {', '.join(known)}")
    for name in names:
        if not isinstance(name, str) or name not in known:
            raise ValueError(f"{where}: unknown {key.replace('_', ' ')} {name!r}; known: {', '.join(known)}")
    return names


def check(appearance) -> dict[str, list[str]]:
    """The palettes and shapes a world config's `appearance` allows, after checking them (ValueError naming the
    key)."""
    return {
        "palette": _choices(appearance, "palette", tuple(PALETTES)),
        "tree_shape": _choices(appearance, "tree_shape", TREE_SHAPES),
        "rock_shape": _choices(appearance, "rock_shape", ROCK_SHAPES),
    }


def world_look(appearance, seed: int) -> Look:
    """The look of world `seed`: a name as given, or one drawn from a list.

    Draws come from a generator of their own (seeded from the world seed and a tag), in the
    order palette, tree shape, rock shape, and only for the keys that are lists: a world of
    single names takes no draw, and no world's layout or build draws change.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, _LOOK_TAG]))
    picked = {}
    for key, names in check(appearance).items():
        value = appearance.get(key)
        listed = OmegaConf.is_list(value) or isinstance(value, (list, tuple))
        picked[key] = names[int(rng.integers(len(names)))] if listed else names[0]
    return Look(**picked)


def pick_colour(
    palette: str, part: str, rng: np.random.Generator, jitter: float = 0.06
) -> tuple[float, float, float]:
    """One colour of the part's family with a small random variation, as RGB in [0, 1]."""
    family = PALETTES[palette][part]
    base = np.array(family[rng.integers(len(family))])
    return tuple(
        float(c) for c in np.clip(base * rng.uniform(0.85, 1.15) + rng.normal(0, jitter / 2, 3), 0, 1)
    )


def value_noise(rng: np.random.Generator, shape: tuple[int, int], scales: tuple[int, ...]) -> np.ndarray:
    """Smooth multi-octave noise in about [-1, 1] (sum of upsampled random grids)."""
    out = np.zeros(shape, np.float32)
    for cells in scales:
        coarse = rng.uniform(-1, 1, size=(cells, cells)).astype(np.float32)
        out += cv2.resize(coarse, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC) / len(scales)
    return out


def ground_texture(surfaces: np.ndarray, palette: str, rng: np.random.Generator, upsample: int) -> np.ndarray:
    """RGB uint8 texture of the ground: per-surface colours with noise, speckles and streaks.

    `surfaces` is the (rows=y, cols=x) surface map; the texture has the same orientation,
    `upsample` times finer.
    """
    surf = np.repeat(np.repeat(surfaces, upsample, axis=0), upsample, axis=1)
    h, w = surf.shape
    tex = np.zeros((h, w, 3), np.float32)
    fine = value_noise(rng, (h, w), (w // 3, w // 9))
    broad = value_noise(rng, (h, w), (8, 24))
    speckle = rng.random((h, w)).astype(np.float32)
    for name in ("grass", "road", "mud", "wet_leaves", "waterhole"):
        mask = surf == EVENT_INDEX[name]
        colour = np.array(pick_colour(palette, name, rng), np.float32)
        shade = 1.0 + 0.18 * fine[mask] + 0.12 * broad[mask]
        tex[mask] = colour * shade[:, None]
        if name == "wet_leaves":  # leaves: dense speckles from the family's other colours
            other = np.array(pick_colour(palette, name, rng, jitter=0.2), np.float32)
            leaf = mask & (speckle > 0.55)
            tex[leaf] = other * (0.8 + 0.4 * speckle[leaf, None])
        if name == "grass":  # blades: fine dark/light speckle
            tex[mask] *= (0.85 + 0.3 * speckle[mask])[:, None]
        if name == "mud":  # wet shine in low spots
            tex[mask] += 0.12 * np.clip(-broad[mask], 0, None)[:, None]
    return (np.clip(tex, 0, 1) * 255).astype(np.uint8)


def jitter_colour(colour, rng: np.random.Generator, scale_range, jitter: float) -> tuple[float, float, float]:
    """A colour scaled by one factor drawn from `scale_range` and jittered per channel (std `jitter`), in [0, 1].

    Domain randomisation's variation of an object's colour (sim/randomization.py).
    """
    scaled = np.asarray(colour, dtype=float) * rng.uniform(*scale_range) * (1 + rng.normal(0, jitter, 3))
    return tuple(float(c) for c in np.clip(scaled, 0, 1))
