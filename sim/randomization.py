"""Domain randomisation of what the camera sees, drawn per episode from the episode's seed.

`conf/sim/randomization/<name>.yaml` (`sim/randomization=none|default`) lists the factors to draw
(`factors`) and each factor's range. Every factor has its own generator seeded from
(world seed, episode seed, factor), so the same seed gives the same data, and an episode's draw of
one factor is the same whichever other factors are on. Nothing here touches physics or the sim's
own noise generator: with any factors on, an episode drives, and is labelled, as without them.

Factors:
- appearance: the ground texture is generated again from the world's palette with the episode's
  generator (new colour draws from each surface's family, new noise), and every object's colour is
  scaled by one factor and jittered per channel;
- light: light direction (elevation, azimuth) and strength (TinyRenderer's diffuse and ambient
  coefficients);
- exposure: a gain on every pixel; white_balance: a gain per colour channel;
- blur: a Gaussian blur of the rendered image;
- noise: Gaussian pixel noise on top of the camera's own `noise_std`;
- jpeg: with a probability per episode, every frame goes through cv2.imencode at a drawn quality.
"""

from __future__ import annotations

import math
import uuid
from dataclasses import dataclass, field

import cv2
import numpy as np
import pybullet as p
from omegaconf import DictConfig, OmegaConf

from sim.appearance import ground_texture, jitter_colour
from sim.config import scratch_dir

KEY = "sim.randomization"
FACTORS = ("appearance", "light", "exposure", "white_balance", "blur", "noise", "jpeg")
# range key -> (lowest allowed, highest allowed); every range is [low, high] drawn uniformly
RANGES = {
    "appearance.colour_scale": (0.0, math.inf),
    "light.elevation_deg": (1.0, 90.0),
    "light.azimuth_deg": (-180.0, 180.0),
    "light.diffuse": (0.0, 2.0),
    "light.ambient": (0.0, 2.0),
    "exposure.gain": (0.0, math.inf),
    "white_balance.gain": (0.0, math.inf),
    "blur.sigma_px": (0.0, 20.0),
    "noise.std": (0.0, 255.0),
    "jpeg.quality": (1.0, 100.0),
}
SCALARS = {"appearance.colour_jitter": (0.0, 1.0), "jpeg.probability": (0.0, 1.0)}
_SEED_TAG = 0xD0A1


def _value(cfg: DictConfig, key: str):
    value = OmegaConf.select(cfg, key)
    if value is None:
        raise ValueError(f"{KEY}.{key} is missing")
    return value


def check(cfg: DictConfig | None) -> tuple[str, ...]:
    """The factors a randomisation config draws, after checking every key; ValueError naming the key."""
    if cfg is None:
        return ()
    factors = tuple(str(f) for f in cfg.get("factors", []) or [])
    unknown = [f for f in factors if f not in FACTORS]
    if unknown:
        raise ValueError(f"{KEY}.factors: unknown factor {unknown[0]!r}; known: {', '.join(FACTORS)}")
    for key, (lo, hi) in RANGES.items():
        if key.split(".")[0] not in factors:
            continue
        value = _value(cfg, key)
        ok = OmegaConf.is_list(value) and len(value) == 2 and all(isinstance(v, (int, float)) for v in value)
        if not ok or not lo <= value[0] <= value[1] <= hi:
            raise ValueError(
                f"{KEY}.{key} must be [low, high] with {lo:g} <= low <= high <= {hi:g}, got {value}"
            )
    for key, (lo, hi) in SCALARS.items():
        if key.split(".")[0] not in factors:
            continue
        value = _value(cfg, key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
            raise ValueError(f"{KEY}.{key} must be a number in [{lo:g}, {hi:g}], got {value!r}")
    return factors


@dataclass
class EpisodeLook:
    """One episode's draw of the camera-side factors; the Camera renders and post-processes through it."""

    light_direction: list[float] | None = None
    light_coeffs: dict[str, float] = field(default_factory=dict)
    white_balance: np.ndarray | None = None
    exposure: float | None = None
    blur_sigma: float = 0.0
    noise_std: float = 0.0
    jpeg_quality: int | None = None
    noise_rng: np.random.Generator | None = None

    def light(self, world_direction: list[float]) -> tuple[list[float], dict[str, float]]:
        """(light direction, extra getCameraImage light arguments) for this episode."""
        return (self.light_direction or world_direction), self.light_coeffs

    def process(self, image: np.ndarray, base_noise_std: float, rng: np.random.Generator) -> np.ndarray:
        """The camera pipeline on a rendered uint8 image: white balance, exposure, blur, noise, JPEG.

        The camera's own noise is drawn from the sim's generator exactly as without randomisation.
        """
        out = image.astype(np.float64)
        if self.white_balance is not None:
            out *= self.white_balance
        if self.exposure is not None:
            out *= self.exposure
        if self.blur_sigma > 0:
            out = cv2.GaussianBlur(out, (0, 0), self.blur_sigma)
        if base_noise_std > 0:
            out = out + rng.normal(0.0, base_noise_std, out.shape)
        if self.noise_std > 0:
            out = out + self.noise_rng.normal(0.0, self.noise_std, out.shape)
        out = np.clip(out, 0, 255).astype(np.uint8)
        if self.jpeg_quality is not None:
            ok, data = cv2.imencode(
                ".jpg", cv2.cvtColor(out, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality]
            )
            out = cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        return np.ascontiguousarray(out)


class Randomization:
    """Per-episode draws of a randomisation config; one per OffroadSim (it remembers a world's base colours)."""

    def __init__(self, cfg: DictConfig | None):
        self.cfg = cfg
        self.factors = check(cfg)
        self._world = None
        self._base: dict[int, list[float]] = {}  # body -> RGBA as the world built it

    def episode(self, client, world, world_seed: int, episode_seed: int, car_body: int) -> EpisodeLook | None:
        """Apply the episode's appearance draw to the built world and return its camera look (None: no factors)."""
        if not self.factors:
            return None
        rng = {
            name: np.random.default_rng(np.random.SeedSequence([world_seed, episode_seed, _SEED_TAG, i]))
            for i, name in enumerate(FACTORS)
        }
        on, cfg = self.factors, self.cfg
        if "appearance" in on:
            self._appearance(client, world, rng["appearance"], car_body)
        look = EpisodeLook(noise_rng=rng["noise"])
        if "light" in on:
            r, light = rng["light"], cfg.light
            elevation, azimuth = (
                math.radians(r.uniform(*light.elevation_deg)),
                math.radians(r.uniform(*light.azimuth_deg)),
            )
            look.light_direction = [
                math.cos(elevation) * math.cos(azimuth),
                math.cos(elevation) * math.sin(azimuth),
                math.sin(elevation),
            ]
            look.light_coeffs = {
                "lightDiffuseCoeff": float(r.uniform(*light.diffuse)),
                "lightAmbientCoeff": float(r.uniform(*light.ambient)),
            }
        if "white_balance" in on:
            look.white_balance = rng["white_balance"].uniform(*cfg.white_balance.gain, size=3)
        if "exposure" in on:
            look.exposure = float(rng["exposure"].uniform(*cfg.exposure.gain))
        if "blur" in on:
            look.blur_sigma = float(rng["blur"].uniform(*cfg.blur.sigma_px))
        if "noise" in on:
            look.noise_std = float(rng["noise"].uniform(*cfg.noise.std))
        if "jpeg" in on and rng["jpeg"].random() < cfg.jpeg.probability:
            look.jpeg_quality = int(round(rng["jpeg"].uniform(*cfg.jpeg.quality)))
        return look

    def _appearance(self, client, world, rng: np.random.Generator, car_body: int) -> None:
        """New ground texture from the world's palette and a colour variation of every object."""
        if world is not self._world:  # a freshly built world: remember the colours it was built with
            self._world, self._base = world, {}
            for i in range(client.getNumBodies()):
                body = client.getBodyUniqueId(i)
                if body == car_body:
                    continue
                for shape in client.getVisualShapeData(body, flags=p.VISUAL_SHAPE_DATA_TEXTURE_UNIQUE_IDS):
                    if shape[1] == -1 and shape[7][3] > 0:
                        self._base[body] = [*shape[7], shape[8]]  # RGBA, texture id
        upsample = max(1, int(round(world.cfg.texture_px_per_m * world.terrain.surface_cell)))
        texture = ground_texture(world.terrain.surfaces, world.palette, rng, upsample)
        path = scratch_dir() / f"randomized_{uuid.uuid4().hex}.png"
        cv2.imwrite(str(path), cv2.cvtColor(np.flipud(texture), cv2.COLOR_RGB2BGR))
        texture_id = client.loadTexture(str(path))
        path.unlink()  # loadTexture has read it
        scale, jitter = self.cfg.appearance.colour_scale, float(self.cfg.appearance.colour_jitter)
        for body, (*rgba, old_texture) in self._base.items():
            if old_texture >= 0:
                client.changeVisualShape(body, -1, textureUniqueId=texture_id)
            else:
                colour = jitter_colour(rgba[:3], rng, scale, jitter)
                client.changeVisualShape(body, -1, rgbaColor=[*colour, rgba[3]])
