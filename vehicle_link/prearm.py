"""Which of ArduPilot's pre-arm failures clear by themselves while the vehicle boots.

Sensors settling, the EKF and AHRS converging, GPS getting a fix and the home being set all pass
on their own seconds after boot (SITL reports "Accels inconsistent" for ~15 s); a safety switch,
an uncalibrated radio or a fence do not, and waiting longer would not help.
"""

from __future__ import annotations

TRANSIENT_MARKERS = (
    "waiting",
    "inconsistent",
    "settling",
    "ahrs",
    "ekf",
    "gps",
    "not healthy",
    "initialising",
    "variance",
)


def is_transient(text: str) -> bool:
    """True for a pre-arm message that a booting vehicle clears without anyone's help."""
    low = text.lower()
    return any(marker in low for marker in TRANSIENT_MARKERS)
