"""The vehicle's own settings the link drives by, read with PARAM_REQUEST_READ at connect and checked.

A ground station does not guess the RC mapping: steering and throttle go out through the vehicle's
RCn_MIN/TRIM/MAX/REVERSED/DZ on the channels its RCMAP_ROLL/RCMAP_THROTTLE name, and RC overrides
only work when the vehicle's GCS system id (SYSID_MYGCS, MAV_GCS_SYSID from ArduPilot 4.7) is this
link's and RC_OVERRIDE_TIME is not 0. Parameters are keyed by the link's own names: a renamed one
("GCS_SYSID") is read under either generation's name (vehicle_link/firmware.py). Every problem is a
LinkError that says what to change.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from vehicle_link.errors import LinkError
from vehicle_link.firmware import PARAM_NAMES, FirmwareVersion, describe_firmware, param_candidates
from vehicle_link.pwm import ChannelMap

CHANNEL_FIELDS = {"MIN": "min", "TRIM": "trim", "MAX": "max", "REVERSED": "reversed", "DZ": "dz"}
LINK_PARAMS = ("GCS_SYSID", "RC_OVERRIDE_TIME")
INFO_PARAMS = (
    "SYSID",
    "RCMAP_ROLL",
    "RCMAP_THROTTLE",
    "FS_GCS_ENABLE",
    "FS_ACTION",
    "FS_TIMEOUT",
    "FS_GCS_TIMEOUT",
    "FS_THR_ENABLE",
)


def channel_param_names(channel: int) -> list[str]:
    """RCn_MIN, RCn_TRIM, RCn_MAX, RCn_REVERSED, RCn_DZ of one channel."""
    return [f"RC{channel}_{suffix}" for suffix in CHANNEL_FIELDS]


def wanted_params(steer: ChannelMap, throttle: ChannelMap) -> tuple[list[str], list[str]]:
    """(required, informational) parameter keys for these two channels (a renamed one by the link's key, e.g.
    GCS_SYSID)."""
    required = channel_param_names(steer.channel) + channel_param_names(throttle.channel) + list(LINK_PARAMS)
    return required, list(INFO_PARAMS)


def lookup(values: dict[str, float], key: str) -> tuple[str, float] | None:
    """(the vehicle's name, value) of a parameter key under whichever generation's name the vehicle answered."""
    for name in param_candidates(key, None):
        if name in values:
            return name, values[name]
    return None


def shown(key: str, name: str) -> str:
    """A parameter as messages show it: the vehicle's name, with the other generation's in parentheses."""
    if key not in PARAM_NAMES:
        return name
    old, new = PARAM_NAMES[key]
    return f"{new} ({old} before 4.7)" if name == new else f"{old} ({new} from 4.7)"


@dataclass(frozen=True)
class DriveSettings:
    """The channel maps to drive with and where they came from ("vehicle" or "config")."""

    steer: ChannelMap
    throttle: ChannelMap
    source: str
    values: dict[str, float]

    def describe(self) -> str:
        """One log line: the mapping and the link-relevant parameters (under the vehicle's names)."""

        def channel(name: str, c: ChannelMap) -> str:
            return (
                f"{name} RC{c.channel} {c.min}/{c.trim}/{c.max} dz {c.dz}{' reversed' if c.reversed else ''}"
            )

        found = [lookup(self.values, key) for key in LINK_PARAMS + INFO_PARAMS]
        others = ", ".join(f"{name}={_number(value)}" for name, value in filter(None, found))
        return (
            f"RC mapping from the {self.source}: {channel('steering', self.steer)}, "
            f"{channel('throttle', self.throttle)}" + (f"; {others}" if others else "")
        )


def advisories(values: dict[str, float]) -> list[str]:
    """Settings that let the car drive but weaken its own failsafes, one warning each."""
    notes = []
    if values.get("RC_OVERRIDE_TIME", 0) < 0:
        notes.append(
            "RC_OVERRIDE_TIME < 0: overrides never time out, the car keeps the last command if this computer "
            "dies; set 3"
        )
    if values.get("FS_GCS_ENABLE") == 0:
        notes.append(
            "FS_GCS_ENABLE=0: the vehicle does not act on losing this ground station; set 1 (with FS_ACTION 2, Hold)"
        )
    return notes


def missing_error(missing: list[str], firmware: FirmwareVersion | None, where: str) -> LinkError:
    """The LinkError for required keys the vehicle did not answer: a renamed one names both names and the
    version seen."""
    renamed = [key for key in missing if key in PARAM_NAMES]
    fix = (
        "set vehicle.rc.read_params=false to drive with the configured channels "
        "(vehicle.rc.steer / rc.throttle, vehicle.link.gcs_sysid)"
    )
    if renamed:
        names = "; ".join(" nor ".join(param_candidates(key, firmware)) for key in renamed)
        return LinkError(
            f"the vehicle on {where} ({describe_firmware(firmware)}) answered other parameter reads but has neither "
            f"{names}: the link knows ArduPilot Rover 4.5-4.6 (SYSID_*) and 4.7 (MAV_*) names; {fix}"
        )
    return LinkError(
        f"could not read {', '.join(missing)} from the vehicle on {where} ({describe_firmware(firmware)}) within "
        f"vehicle.rc.param_timeout_s, asked twice: lost replies (radio losses: retry) or a firmware without them; {fix}"
    )


def _number(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def _channel_from(values: dict[str, float], configured: ChannelMap, where: str) -> ChannelMap:
    fields = {
        attr: int(round(values[f"RC{configured.channel}_{suffix}"]))
        for suffix, attr in CHANNEL_FIELDS.items()
    }
    reversed_ = bool(fields.pop("reversed"))
    try:
        return replace(configured, **fields, reversed=reversed_)
    except ValueError as err:
        raise LinkError(
            f"the vehicle on {where} has unusable RC{configured.channel} settings ({err}): "
            f"calibrate the radio or set RC{configured.channel}_MIN/TRIM/MAX/DZ on the vehicle"
        ) from None


def settings_from_vehicle(
    values: dict[str, float],
    steer: ChannelMap,
    throttle: ChannelMap,
    gcs_sysid: int,
    where: str,
    firmware: FirmwareVersion | None = None,
) -> DriveSettings:
    """The mapping from the parameters read (under the vehicle's names); LinkError for anything that would make the car
    not drive as commanded."""
    required, _ = wanted_params(steer, throttle)
    missing = [key for key in required if lookup(values, key) is None]
    if missing:
        raise missing_error(missing, firmware, where)
    for name, channel in (("RCMAP_ROLL", steer.channel), ("RCMAP_THROTTLE", throttle.channel)):
        if name in values and int(values[name]) != channel:
            raise LinkError(
                f"the vehicle on {where} has {name}={int(values[name])} but the link drives channel {channel}: "
                f"set vehicle.rc.{'steer' if name == 'RCMAP_ROLL' else 'throttle'}.channel={int(values[name])}"
            )
    found = lookup(values, "GCS_SYSID")
    if found is None:  # a required parameter: refused as missing above
        raise missing_error(["GCS_SYSID"], firmware, where)
    name, value = found
    if int(value) != gcs_sysid:
        raise LinkError(
            f"the vehicle on {where} has {shown('GCS_SYSID', name)}={int(value)} and ignores RC overrides from "
            f"system {gcs_sysid}: set vehicle.link.gcs_sysid={int(value)} or {name}={gcs_sysid} on the vehicle"
        )
    if values["RC_OVERRIDE_TIME"] == 0:
        raise LinkError(
            f"the vehicle on {where} has RC_OVERRIDE_TIME=0, which disables RC overrides: set it to 3 (seconds)"
        )
    return DriveSettings(
        _channel_from(values, steer, where), _channel_from(values, throttle, where), "vehicle", dict(values)
    )
