"""ArduPilot Rover constants the link and its test peer share (Rover/mode.h; the GCS system id SYSID_MYGCS,
MAV_GCS_SYSID from 4.7, default 255)."""

from __future__ import annotations

# Rover flight modes by number (ArduPilot Rover/mode.h, enum Mode::Number).
ROVER_MODES: dict[str, int] = {
    "MANUAL": 0,
    "ACRO": 1,
    "STEERING": 3,
    "HOLD": 4,
    "LOITER": 5,
    "FOLLOW": 6,
    "SIMPLE": 7,
    "DOCK": 8,
    "CIRCLE": 9,
    "AUTO": 10,
    "RTL": 11,
    "SMART_RTL": 12,
    "GUIDED": 15,
    "INITIALISING": 16,
}
ROVER_MODE_NAMES: dict[int, str] = {number: name for name, number in ROVER_MODES.items()}

DEFAULT_GCS_SYSID = 255  # SYSID_MYGCS (MAV_GCS_SYSID from 4.7) default
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_COMP_ID_MISSIONPLANNER = 190  # component id ground stations use


def mode_number(mode: str | int) -> int:
    """Rover mode number for a name ("MANUAL") or a number; ValueError for unknown modes."""
    if isinstance(mode, int):
        if mode not in ROVER_MODE_NAMES:
            raise ValueError(f"unknown Rover mode number {mode}; known: {ROVER_MODES}")
        return mode
    key = str(mode).upper()
    if key not in ROVER_MODES:
        raise ValueError(f"unknown Rover mode {mode!r}; known: {sorted(ROVER_MODES)}")
    return ROVER_MODES[key]


def mode_name(number: int) -> str:
    """Rover mode name for a HEARTBEAT custom_mode, or 'MODE<n>' when unknown."""
    return ROVER_MODE_NAMES.get(number, f"MODE{number}")
