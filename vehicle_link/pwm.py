"""RC channel PWM mapping: normalized [-1, 1] values to microseconds and RC_CHANNELS_OVERRIDE fields."""

from __future__ import annotations

import math
from dataclasses import dataclass

UINT16_MAX = 65535
OVERRIDE_CHANNELS = 18  # RC_CHANNELS_OVERRIDE carries chan1_raw .. chan18_raw


@dataclass(frozen=True)
class ChannelMap:
    """One RC channel: 1-based number, PWM min/trim/max and reversal (RCn_MIN/TRIM/MAX/REVERSED)."""

    channel: int
    min: int = 1100
    trim: int = 1500
    max: int = 1900
    reversed: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.channel <= OVERRIDE_CHANNELS:
            raise ValueError(f"RC channel {self.channel} outside 1..{OVERRIDE_CHANNELS}")
        if not 800 <= self.min < self.trim < self.max <= 2200:
            raise ValueError(f"channel {self.channel}: need 800 <= min < trim < max <= 2200, got {self.min}/{self.trim}/{self.max}")

    def to_pwm(self, value: float) -> int:
        """Map value in [-1, 1] (0 = trim) to PWM; out-of-range values are clamped, NaN is refused."""
        if not math.isfinite(value):
            raise ValueError(f"non-finite channel value {value!r}")
        v = min(1.0, max(-1.0, float(value)))
        if self.reversed:
            v = -v
        span = (self.max - self.trim) if v >= 0 else (self.trim - self.min)
        return int(round(self.trim + v * span))

    def to_value(self, pwm: int) -> float:
        """Inverse of to_pwm: PWM to a value in [-1, 1]."""
        span = (self.max - self.trim) if pwm >= self.trim else (self.trim - self.min)
        v = min(1.0, max(-1.0, (pwm - self.trim) / span))
        return -v if self.reversed else v


def override_fields(values: dict[int, int]) -> list[int]:
    """18 RC_CHANNELS_OVERRIDE fields setting `values` {channel: pwm} and leaving every other channel alone."""
    fields = [UINT16_MAX] * OVERRIDE_CHANNELS  # UINT16_MAX = "ignore this field" on every channel
    for channel, pwm in values.items():
        fields[channel - 1] = int(pwm)
    return fields


def release_fields(channels: list[int]) -> list[int]:
    """18 RC_CHANNELS_OVERRIDE fields handing `channels` back to the RC radio (0 on 1-8, UINT16_MAX-1 on 9-18)."""
    fields = [UINT16_MAX] * OVERRIDE_CHANNELS
    for channel in channels:
        fields[channel - 1] = 0 if channel <= 8 else UINT16_MAX - 1
    return fields
