"""The autopilot's firmware version (AUTOPILOT_VERSION) and the parameter names each ArduPilot generation uses.

AUTOPILOT_VERSION.flight_sw_version packs the version as bytes, most significant first: major, minor,
patch, FIRMWARE_VERSION_TYPE (0 dev, 64 alpha, 128 beta, 192 rc, 255 official). ArduPilot 4.7 moved
the MAVLink system ids into the MAV_ namespace (SYSID_MYGCS -> MAV_GCS_SYSID, SYSID_THISMAV ->
MAV_SYSID; SYSID_ENFORCE became a MAV_OPTIONS bit); 4.5 and 4.6 use the old names.
"""

from __future__ import annotations

from dataclasses import dataclass

VERSION_TYPES = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "official"}
RENAMED_IN = (4, 7)  # the first release with the MAV_ names

# the link's name for a parameter -> (name before 4.7, name from 4.7 on)
PARAM_NAMES: dict[str, tuple[str, str]] = {
    "GCS_SYSID": ("SYSID_MYGCS", "MAV_GCS_SYSID"),
    "SYSID": ("SYSID_THISMAV", "MAV_SYSID"),
}

ADDED_IN_47 = ("FS_GCS_TIMEOUT",)  # parameters only 4.7 and later have (the GCS failsafe's own timeout)


@dataclass(frozen=True)
class FirmwareVersion:
    """An autopilot's version as AUTOPILOT_VERSION reports it."""

    major: int
    minor: int
    patch: int
    type: str

    @classmethod
    def decode(cls, flight_sw_version: int) -> FirmwareVersion:
        """Unpack flight_sw_version (major << 24 | minor << 16 | patch << 8 | type)."""
        v = int(flight_sw_version) & 0xFFFFFFFF
        kind = v & 0xFF
        return cls(v >> 24, (v >> 16) & 0xFF, (v >> 8) & 0xFF, VERSION_TYPES.get(kind, f"type{kind}"))

    def __str__(self) -> str:
        suffix = "" if self.type == "official" else f"-{self.type}"
        return f"{self.major}.{self.minor}.{self.patch}{suffix}"

    @property
    def mav_names(self) -> bool:
        """True for firmware that names its system id parameters MAV_* (4.7 and later)."""
        return (self.major, self.minor) >= RENAMED_IN

    def as_dict(self) -> dict:
        """JSON-ready: the version text and its parts."""
        return {
            "version": str(self),
            "major": self.major,
            "minor": self.minor,
            "patch": self.patch,
            "type": self.type,
        }


def param_candidates(key: str, firmware: FirmwareVersion | None) -> tuple[str, ...]:
    """The names to read a parameter under: the firmware's own name first, then the other generation's."""
    if key not in PARAM_NAMES:
        return (key,)
    old, new = PARAM_NAMES[key]
    if firmware is None:
        return (old, new)
    return (new, old) if firmware.mav_names else (old, new)


def both_names(key: str) -> str:
    """'SYSID_MYGCS (MAV_GCS_SYSID from 4.7)' for a renamed parameter, the name itself otherwise."""
    if key not in PARAM_NAMES:
        return key
    old, new = PARAM_NAMES[key]
    return f"{old} ({new} from 4.7)"


def describe_firmware(firmware: FirmwareVersion | None) -> str:
    """'ArduPilot Rover 4.7.0-dev' or 'an unknown firmware version' for messages."""
    return f"ArduPilot {firmware}" if firmware is not None else "an unknown firmware version"


def expected(key: str, firmware: FirmwareVersion | None) -> bool | None:
    """Whether a firmware has this parameter: True, False (too old for it), None (unknown version, may or may not)."""
    if key not in ADDED_IN_47:
        return True
    return None if firmware is None else firmware.mav_names
