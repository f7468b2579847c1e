"""The predictive model's configuration: one frozen dataclass, stored verbatim in checkpoints."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from offroad_types import EVENT_CLASSES


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of one ensemble member (`kind` picks the sequence core)."""

    kind: str = "transformer"  # "transformer" or "lstm"
    horizon: int = 20
    image_size: tuple[int, int] = (48, 80)
    conv_channels: tuple[int, ...] = (16, 32, 48, 64)
    conv_depth: int = (
        0  # residual 3x3 stride-1 convs after each strided one: a deeper image path, few weights
    )
    embed_dim: int = 32
    state_tokens: int = 1  # the image enters the transformer as this many tokens of embed_dim
    frames: int = 1  # 2 = the encoder also sees an earlier frame: motion, and the ground now under the car
    frame_gap_steps: int = 1  # how many steps (strides) earlier that frame is
    speed_input: bool = False  # the car's speed at the start (scaled like the throttle) joins the state
    speed_scale: float = 3.0  # m/s that map to speed feature 1
    num_layers: int = 2
    num_heads: int = 2
    ff_dim: int = 64
    dropout: float = 0.0
    causal: bool = True
    logvar_min: float = -6.0
    logvar_max: float = 3.0
    num_classes: int = len(EVENT_CLASSES)
    action_dim: int = 2

    def __post_init__(self) -> None:
        """Check the values that would otherwise fail deep inside torch."""
        if self.kind not in ("transformer", "lstm"):
            raise ValueError(f"model kind must be 'transformer' or 'lstm', got {self.kind!r}")
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        if self.kind == "transformer" and self.embed_dim % self.num_heads:
            raise ValueError(f"embed_dim {self.embed_dim} is not divisible by num_heads {self.num_heads}")
        if self.frames not in (1, 2):
            raise ValueError(
                f"frames must be 1 (current image) or 2 (plus the previous step's), got {self.frames}"
            )
        if self.frame_gap_steps < 1:
            raise ValueError(f"frame_gap_steps must be >= 1, got {self.frame_gap_steps}")
        if self.speed_scale <= 0:
            raise ValueError(f"speed_scale must be positive, got {self.speed_scale}")
        if self.conv_depth < 0:
            raise ValueError(f"conv_depth must be >= 0, got {self.conv_depth}")
        if self.state_tokens < 1:
            raise ValueError(f"state_tokens must be >= 1, got {self.state_tokens}")
        if not self.logvar_min < self.logvar_max:
            raise ValueError("logvar_min must be below logvar_max")

    def to_dict(self) -> dict:
        """Plain dict (lists, ints, floats, str) for checkpoints and logs."""
        out = asdict(self)
        out["image_size"] = list(self.image_size)
        out["conv_channels"] = list(self.conv_channels)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> ModelConfig:
        """Build from a dict such as `to_dict()` output or a Hydra `model` node plus `horizon`."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown model config keys {unknown}")
        values = dict(data)
        for key in ("image_size", "conv_channels"):
            if key in values:
                values[key] = tuple(int(v) for v in values[key])
        return cls(**values)
