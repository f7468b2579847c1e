"""A real ensemble of independently initialised members, evaluated together in one call.

Member weights are stacked along a leading axis (torch.func.stack_module_state) and run
as grouped weights: the image encoder as grouped convolutions, the action decoder as a
member module whose parameters are the stacked weights themselves, every linear layer one
batched matmul over members (`planner.models.members.Linear`). For planning, `encode` runs
everything that depends only on the image once per member (the embedding and, for a causal
transformer, the image tokens' keys and values in every layer) and `predict_encoded` runs
only the action part for the candidate sequences.
"""

from __future__ import annotations

import copy
import ctypes
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import torch
import torch.nn as nn
from torch.func import stack_module_state

from planner.models.calibration import Calibration
from planner.models.config import ModelConfig
from planner.models.images import to_model_input
from planner.models.members import Member
from planner.models.uncertainty import bernoulli_mi, bhattacharyya_paide, categorical_mi, kl_paide

# glibc mallopt parameters: serve allocations up to 32 MiB (glibc's largest) from the heap, and keep
# up to 256 MiB of freed heap instead of handing it back to the kernel
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD_BYTES, TRIM_THRESHOLD_BYTES = 32 << 20, 256 << 20
_memory_kept: bool | None = None  # None: not tried yet


def keep_freed_memory() -> bool:
    """Make glibc reuse freed memory instead of returning it to the kernel (once per process; False off glibc).

    A planning tick allocates and frees the same few-MB tensors in every ensemble call; returned to
    the kernel, each reuse page-faults every 4 kB anew (about 10,000 faults, a third of a loaded
    H20 tick). Only where memory lives changes, never a number computed in it.
    """
    global _memory_kept
    if _memory_kept is None:
        _memory_kept = False
        if sys.platform.startswith("linux"):
            try:
                libc = ctypes.CDLL("libc.so.6")
                _memory_kept = bool(
                    libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
                    and libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
                )
            except (OSError, AttributeError):  # not glibc (musl, another libc): its allocator as it is
                pass
    return _memory_kept


def softmax(x: torch.Tensor, dim: int) -> torch.Tensor:
    """Softmax along `dim`, computed with that axis moved outermost: on CPU the kernel is many
    times slower along a short innermost axis (such as the 9 event classes) than along an outer one."""
    return x.movedim(dim, 0).softmax(0).movedim(0, dim)


@dataclass(frozen=True)
class Normalization:
    """Data normalisation stored with the weights: image channel stats, per-step displacement scale."""

    image_mean: tuple[float, float, float] = (0.5, 0.5, 0.5)
    image_std: tuple[float, float, float] = (0.25, 0.25, 0.25)
    disp_scale: torch.Tensor | None = None  # (H, 2) metres; None = 1 m everywhere

    def to_dict(self, horizon: int) -> dict:
        """Plain dict for the checkpoint."""
        scale = self.disp_scale if self.disp_scale is not None else torch.ones(horizon, 2)
        return {
            "image_mean": list(self.image_mean),
            "image_std": list(self.image_std),
            "disp_scale": scale.float(),
        }


@dataclass
class Prediction:
    """Per-member predictions for N action sequences over H steps (member axis first)."""

    event_probs: torch.Tensor  # (M, N, H, C)
    collision: torch.Tensor  # (M, N, H) probability
    bumpy: torch.Tensor  # (M, N, H) probability
    disp_mean: torch.Tensor  # (M, N, H, 2) metres in the start frame
    disp_var: torch.Tensor  # (M, N, H, 2) m^2

    def mean(self) -> dict[str, torch.Tensor]:
        """Ensemble-averaged event probabilities, collision/bumpy probabilities, displacement, bearing."""
        disp = self.disp_mean.mean(0)
        return {
            "event_probs": self.event_probs.mean(0),
            "collision": self.collision.mean(0),
            "bumpy": self.bumpy.mean(0),
            "displacement": disp,
            "bearing": torch.atan2(disp[..., 1], disp[..., 0]),
        }

    def uncertainty(self, terms: tuple[str, ...] | list[str] | None = None) -> dict[str, torch.Tensor]:
        """Epistemic uncertainty per sequence and step (N, H), in nats: every term of UNCERTAINTY_TERMS,
        or only the named `terms` (a planner computes just those it weighs)."""
        return {
            name: UNCERTAINTY_TERMS[name](self) for name in (UNCERTAINTY_TERMS if terms is None else terms)
        }


# The terms of Prediction.uncertainty(), each a function of the prediction
UNCERTAINTY_TERMS = {
    "event_mi": lambda p: categorical_mi(p.event_probs),
    "collision_mi": lambda p: bernoulli_mi(p.collision),
    "bumpy_mi": lambda p: bernoulli_mi(p.bumpy),
    "kl_paide": lambda p: kl_paide(p.disp_mean, p.disp_var),
    "bhattacharyya_paide": lambda p: bhattacharyya_paide(p.disp_mean, p.disp_var),
}


@dataclass(frozen=True)
class EncodedImage:
    """One camera input encoded by every member: all of the model that does not depend on the actions."""

    embedding: torch.Tensor  # (M, 1, state_tokens * embed_dim)
    prepared: tuple[torch.Tensor, ...]  # the decoder's image-only part (ActionDecoder.prepare)


ModuleT = TypeVar("ModuleT", bound=nn.Module)


def with_parameters(module: ModuleT, parameters: dict[str, nn.Parameter]) -> ModuleT:
    """A copy of `module` whose named parameters are the given objects (shared, not copied)."""
    out = copy.deepcopy(module)
    for name, parameter in parameters.items():
        owner, _, leaf = name.rpartition(".")
        setattr(out.get_submodule(owner), leaf, parameter)
    return out


class Ensemble(nn.Module):
    """M members of one ModelConfig with stacked weights; `forward` trains, `predict` plans."""

    image_mean: torch.Tensor  # (3, 1, 1) buffers: the normalisation the ensemble applies
    image_std: torch.Tensor  # (3, 1, 1)
    disp_scale: torch.Tensor  # (H, 2) metres per normalised displacement unit

    def __init__(
        self, cfg: ModelConfig, size: int, seed: int = 0, normalization: Normalization | None = None
    ) -> None:
        """Initialise each member from its own seed (seed * 1009 + member) without touching global RNG."""
        super().__init__()
        if size < 1:
            raise ValueError(f"ensemble size must be >= 1, got {size}")
        self.cfg = cfg
        self.size = size
        members = []
        with torch.random.fork_rng(devices=[]):
            for m in range(size):
                torch.manual_seed(seed * 1009 + m)
                members.append(Member(cfg))
        params, _ = stack_module_state(members)
        self.names = list(params)
        self.weights = nn.ParameterList(nn.Parameter(params[n]) for n in self.names)
        self._base = [copy.deepcopy(members[0])]  # structure and buffers only; hidden from parameters()
        # the same structure running on the stacked weights themselves (shared, so training updates it)
        self._stacked = [with_parameters(members[0], dict(zip(self.names, self.weights)))]
        norm = normalization or Normalization()
        stats = norm.to_dict(cfg.horizon)
        self.register_buffer("image_mean", torch.tensor(stats["image_mean"]).view(3, 1, 1))
        self.register_buffer("image_std", torch.tensor(stats["image_std"]).view(3, 1, 1))
        self.register_buffer("disp_scale", stats["disp_scale"].clone())
        self.calibration: Calibration | None = None  # a checkpoint's post-hoc calibration record, if any
        self._calibrated = False  # whether predictions apply it

    @property
    def calibrated(self) -> bool:
        """Whether `predict`, `predict_encoded` and `predict_batch` apply the calibration maps."""
        return self._calibrated

    @calibrated.setter
    def calibrated(self, value: bool) -> None:
        """Turn the calibration on or off; on needs a calibration record."""
        if value and self.calibration is None:
            raise ValueError(
                "this ensemble has no calibration record to apply (fit one: tools.evaluate_model calibrate=true)"
            )
        self._calibrated = bool(value)

    def set_calibration(self, calibration: Calibration | None, apply: bool = True) -> None:
        """Attach (or, with None, remove) a calibration record, applied by predictions when `apply`."""
        if calibration is not None and calibration.horizon != self.cfg.horizon:
            raise ValueError(
                f"the calibration covers {calibration.horizon} steps, the model predicts {self.cfg.horizon}"
            )
        self.calibration = calibration
        self._calibrated = bool(apply and calibration is not None)

    @property
    def uncertainty_quantiles(self) -> dict | None:
        """In-distribution quantiles of `Prediction.uncertainty()` per step, as this ensemble now predicts
        (calibrated or not): {"levels": [0.5, 0.9, 0.95, 0.99], "event_mi": [[q per level] per step], ...,
        "event_mi+collision_mi": [...]}; None without a calibration record."""
        return None if self.calibration is None else self.calibration.uncertainty_quantiles(self._calibrated)

    @property
    def base(self) -> Member:
        """A plain member module: the structure (and buffers) every member shares."""
        return self._base[0]

    @property
    def stacked(self) -> Member:
        """The member module whose parameters are the stacked weights (M, ...): runs all members at once."""
        return self._stacked[0]

    def _apply(self, fn: Callable[[torch.Tensor], torch.Tensor], recurse: bool = True) -> Ensemble:
        """`.to(device)` and the like reach the hidden member modules too (their buffers; the stacked
        one's parameters are this module's own weights)."""
        super()._apply(fn, recurse)
        self.base._apply(fn, recurse)
        self.stacked._apply(fn, recurse)
        return self

    @property
    def device(self) -> torch.device:
        """Where the weights are (and every input is moved to)."""
        return self.weights[0].device

    def train(self, mode: bool = True) -> Ensemble:
        """Switch train/eval mode, including the hidden member modules (dropout)."""
        super().train(mode)
        self.base.train(mode)
        self.stacked.train(mode)
        return self

    def normalization(self) -> Normalization:
        """The normalisation this ensemble applies."""
        return Normalization(
            tuple(self.image_mean.flatten().tolist()),
            tuple(self.image_std.flatten().tolist()),
            self.disp_scale.detach().cpu().clone(),
        )

    def stacked_state(self) -> dict[str, torch.Tensor]:
        """Member weights by parameter name, each stacked to (M, ...), on the ensemble's device."""
        return {n: p.detach() for n, p in zip(self.names, self.weights)}

    def load_stacked_state(self, state: dict[str, torch.Tensor]) -> None:
        """Copy stacked weights in (names and shapes must match; see planner.models.checkpoint)."""
        with torch.no_grad():
            for n, p in zip(self.names, self.weights):
                p.copy_(state[n])

    def forward(
        self, images: torch.Tensor, actions: torch.Tensor, speed: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        """Raw outputs (M, B, H, ...) of every member for images (B or 1, 3 x frames, h, w) in [0, 1],
        actions (B, H, 2) and, for a speed_input model, speeds (B or 1,) in m/s scaled like the throttle.

        A single image is encoded once per member and shared by all B action sequences.
        Displacement outputs are in normalised units (metres divided by `disp_scale`).
        """
        state = self._embed(images, speed).expand(-1, actions.shape[0], -1)
        return self.stacked.decoder(state, actions.expand(self.size, *actions.shape))

    def _embed(self, images: torch.Tensor, speed: torch.Tensor | None) -> torch.Tensor:
        """(B, 3 x frames, h, w) in [0, 1] -> every member's image state (M, B, state_tokens * embed_dim)."""
        params = {
            n[len("encoder.") :]: p for n, p in zip(self.names, self.weights) if n.startswith("encoder.")
        }
        return self.base.encoder.stacked_forward(params, self.normalize(images), speed)

    def normalize(self, images: torch.Tensor) -> torch.Tensor:
        """(..., 3 x frames, h, w) in [0, 1] -> what the encoder takes: every frame by the stored channel stats."""
        frames = self.cfg.frames
        if images.shape[-3] != 3 * frames:
            raise ValueError(
                f"this model takes {frames} frame(s) stacked as {3 * frames} channels, got {images.shape[-3]}"
            )
        return (images - self.image_mean.repeat(frames, 1, 1)) / self.image_std.repeat(frames, 1, 1)

    def to_prediction(self, raw: dict[str, torch.Tensor], calibrated: bool | None = None) -> Prediction:
        """Turn raw outputs into probabilities and metres, through the calibration maps when `calibrated`
        (None: as the ensemble is set); on the CPU, wherever the model ran, for the planners' numpy."""
        if self._calibrated if calibrated is None else calibrated:
            if self.calibration is None:
                raise ValueError("this ensemble has no calibration record to apply")
            raw = self.calibration.apply(raw)
        return Prediction(
            event_probs=softmax(raw["event_logits"], -1).cpu(),
            collision=torch.sigmoid(raw["collision_logit"]).cpu(),
            bumpy=torch.sigmoid(raw["bumpy_logit"]).cpu(),
            disp_mean=(raw["disp_mean"] * self.disp_scale).cpu(),
            disp_var=(raw["disp_logvar"].exp() * self.disp_scale**2).cpu(),
        )

    @torch.inference_mode()
    def predict_batch(
        self, images: torch.Tensor, actions: torch.Tensor, speed: torch.Tensor | None = None
    ) -> Prediction:
        """Evaluation: B inputs (B, 3 x frames, h, w) in [0, 1], each with its own actions (B, H, 2) and speed (B,)."""
        return self.to_prediction(self(images, actions, speed))

    @torch.inference_mode()
    def predict(
        self,
        image: np.ndarray | torch.Tensor,
        actions: torch.Tensor,
        previous_image: np.ndarray | torch.Tensor | None = None,
        speed: float | None = None,
    ) -> Prediction:
        """Planning: one camera image (uint8 HxWx3) and N candidate action sequences (N, H, 2).

        The same as `predict_encoded(encode(image, previous_image, speed), actions)`.
        """
        return self.predict_encoded(self.encode(image, previous_image, speed), actions)

    @torch.inference_mode()
    def encode(
        self,
        image: np.ndarray | torch.Tensor,
        previous_image: np.ndarray | torch.Tensor | None = None,
        speed: float | None = None,
    ) -> EncodedImage:
        """Run the image-only part of every member once, for any number of `predict_encoded` calls.

        The image is resized as in training. A two-frame model also needs the image of one
        step (0.2 s) earlier, a speed_input model the speed feature (m/s, scaled like the throttle).
        Planning from here on keeps freed memory for reuse (`keep_freed_memory`).
        """
        keep_freed_memory()
        frames = [image]
        if self.cfg.frames == 2:
            if previous_image is None:
                raise ValueError("this model also takes the previous step's image (frames=2); none was given")
            frames.append(previous_image)
        images = torch.cat([self._model_input(f) for f in frames], dim=0).unsqueeze(0).to(self.device)
        speeds = None if speed is None else torch.tensor([float(speed)], device=self.device)
        embedding = self._embed(images, speeds)
        return EncodedImage(embedding, self.stacked.decoder.prepare(embedding))

    @torch.inference_mode()
    def predict_encoded(self, encoded: EncodedImage, actions: torch.Tensor) -> Prediction:
        """Predictions for N candidate action sequences (N, H, 2) on an `encode`d image.

        Actions are [steer, throttle feature] as in `planner.learning.windows`.
        """
        actions = torch.as_tensor(actions, dtype=torch.float32, device=self.device)
        if actions.ndim != 3 or actions.shape[1:] != (self.cfg.horizon, self.cfg.action_dim):
            raise ValueError(
                f"actions must be (N, {self.cfg.horizon}, {self.cfg.action_dim}), got {tuple(actions.shape)}"
            )
        return self.to_prediction(
            self.stacked.decoder.decode(encoded.prepared, actions.expand(self.size, *actions.shape))
        )

    def _model_input(self, image: np.ndarray | torch.Tensor) -> torch.Tensor:
        """(3, h, w) float in [0, 1] from a uint8 camera image (or an already converted one)."""
        if isinstance(image, np.ndarray) or image.dtype == torch.uint8:
            image = to_model_input(image, self.cfg.image_size)
        return image.reshape(3, *image.shape[-2:])

    def unstack(self) -> list[Member]:
        """Independent copies of the members as plain modules (for loops, tests and export)."""
        members = []
        for m in range(self.size):
            member = copy.deepcopy(self.base)
            member.load_state_dict(
                {n: p[m].detach().clone() for n, p in zip(self.names, self.weights)}, strict=True
            )
            members.append(member.train(self.training))
        return members
