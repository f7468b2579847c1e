"""RC channel PWM mapping: normalized [-1, 1] values to microseconds and RC_CHANNELS_OVERRIDE fields.

ArduPilot reads an RC input through `RC_Channel::pwm_to_angle_dz_trim` (libraries/RC_Channel):
PWM within `RCn_DZ` of trim reads as 0, and the rest of each half (trim +- dz .. max/min) spans
the full range. `to_pwm` inverts that, so every non-zero value leaves the deadzone and arrives
as itself (rounded away from trim, so integer truncation on the vehicle never loses it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

UINT16_MAX = 65535
OVERRIDE_CHANNELS = 18  # RC_CHANNELS_OVERRIDE carries chan1_raw .. chan18_raw


@dataclass(frozen=True)
class ChannelMap:
    """One RC channel: 1-based number, PWM min/trim/max, reversal and deadzone (RCn_MIN/TRIM/MAX/REVERSED/DZ)."""

    channel: int
    min: int = 1100
    trim: int = 1500
    max: int = 1900
    reversed: bool = False
    dz: int = 0

    def __post_init__(self) -> None:
        if not 1 <= self.channel <= OVERRIDE_CHANNELS:
            raise ValueError(f"RC channel {self.channel} outside 1..{OVERRIDE_CHANNELS}")
        if not 800 <= self.min < self.trim < self.max <= 2200:
            raise ValueError(
                f"channel {self.channel}: need 800 <= min < trim < max <= 2200, got {self.min}/{self.trim}/{self.max}"
            )
        if not 0 <= self.dz < min(self.max - self.trim, self.trim - self.min) // 2:
            raise ValueError(
                f"channel {self.channel}: deadzone {self.dz} must be >= 0 and under half of "
                f"each side of trim ({self.min}/{self.trim}/{self.max})"
            )

    def to_pwm(self, value: float) -> int:
        """Map value in [-1, 1] (0 = trim) to PWM past the deadzone; out-of-range values are clamped, NaN is refused."""
        if not math.isfinite(value):
            raise ValueError(f"non-finite channel value {value!r}")
        v = min(1.0, max(-1.0, float(value)))
        if self.reversed:
            v = -v
        if v == 0.0:
            return self.trim
        span = (self.max - self.trim - self.dz) if v > 0 else (self.trim - self.dz - self.min)
        offset = self.dz + math.ceil(abs(v) * span - 1e-6)
        return self.trim + offset if v > 0 else self.trim - offset

    def to_value(self, pwm: int) -> float:
        """What the vehicle reads from a PWM: [-1, 1], 0 inside the deadzone (inverse of to_pwm)."""
        pwm = min(self.max, max(self.min, int(pwm)))
        if abs(pwm - self.trim) <= self.dz:
            return 0.0
        if pwm > self.trim:
            v = (pwm - self.trim - self.dz) / (self.max - self.trim - self.dz)
        else:
            v = (pwm - self.trim + self.dz) / (self.trim - self.dz - self.min)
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
