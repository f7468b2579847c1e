"""The vehicle's own settings the link drives by, read with PARAM_REQUEST_READ at connect and checked.

A ground station does not guess the RC mapping: steering and throttle go out through the vehicle's
RCn_MIN/TRIM/MAX/REVERSED/DZ on the channels its RCMAP_ROLL/RCMAP_THROTTLE name, and RC overrides
only work when SYSID_MYGCS is this link's system id and RC_OVERRIDE_TIME is not 0. Every problem
is a LinkError that says what to change.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from vehicle_link.errors import LinkError
from vehicle_link.pwm import ChannelMap

CHANNEL_FIELDS = {"MIN": "min", "TRIM": "trim", "MAX": "max", "REVERSED": "reversed", "DZ": "dz"}
LINK_PARAMS = ("SYSID_MYGCS", "RC_OVERRIDE_TIME")
INFO_PARAMS = ("RCMAP_ROLL", "RCMAP_THROTTLE", "FS_GCS_ENABLE", "FS_ACTION", "FS_TIMEOUT", "FS_THR_ENABLE")


def channel_param_names(channel: int) -> list[str]:
    """RCn_MIN, RCn_TRIM, RCn_MAX, RCn_REVERSED, RCn_DZ of one channel."""
    return [f"RC{channel}_{suffix}" for suffix in CHANNEL_FIELDS]


def wanted_params(steer: ChannelMap, throttle: ChannelMap) -> tuple[list[str], list[str]]:
    """(required, informational) parameter names for these two channels."""
    required = channel_param_names(steer.channel) + channel_param_names(throttle.channel) + list(LINK_PARAMS)
    return required, list(INFO_PARAMS)


@dataclass(frozen=True)
class DriveSettings:
    """The channel maps to drive with and where they came from ("vehicle" or "config")."""

    steer: ChannelMap
    throttle: ChannelMap
    source: str
    values: dict[str, float]

    def describe(self) -> str:
        """One log line: the mapping and the link-relevant parameters."""
        def channel(name: str, c: ChannelMap) -> str:
            return f"{name} RC{c.channel} {c.min}/{c.trim}/{c.max} dz {c.dz}{' reversed' if c.reversed else ''}"
        others = ", ".join(f"{k}={_number(self.values[k])}" for k in LINK_PARAMS + INFO_PARAMS if k in self.values)
        return f"RC mapping from the {self.source}: {channel('steering', self.steer)}, {channel('throttle', self.throttle)}" + (f"; {others}" if others else "")


def advisories(values: dict[str, float]) -> list[str]:
    """Settings that let the car drive but weaken its own failsafes, one warning each."""
    notes = []
    if values.get("RC_OVERRIDE_TIME", 0) < 0:
        notes.append("RC_OVERRIDE_TIME < 0: overrides never time out, the car keeps the last command if this computer dies; set 3")
    if values.get("FS_GCS_ENABLE") == 0:
        notes.append("FS_GCS_ENABLE=0: the vehicle does not act on losing this ground station; set 1 (with FS_ACTION 2, Hold)")
    return notes


def _number(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def _channel_from(values: dict[str, float], configured: ChannelMap, where: str) -> ChannelMap:
    fields = {attr: int(round(values[f"RC{configured.channel}_{suffix}"])) for suffix, attr in CHANNEL_FIELDS.items()}
    fields["reversed"] = bool(fields["reversed"])
    try:
        return replace(configured, **fields)
    except ValueError as err:
        raise LinkError(f"the vehicle on {where} has unusable RC{configured.channel} settings ({err}): "
                        f"calibrate the radio or set RC{configured.channel}_MIN/TRIM/MAX/DZ on the vehicle") from None


def settings_from_vehicle(values: dict[str, float], steer: ChannelMap, throttle: ChannelMap, gcs_sysid: int, where: str) -> DriveSettings:
    """The mapping from the parameters read; LinkError for anything that would make the car not drive as commanded."""
    required, _ = wanted_params(steer, throttle)
    missing = [name for name in required if name not in values]
    if missing:
        raise LinkError(f"could not read {', '.join(missing)} from the vehicle on {where}: the link drops parameter replies "
                        f"(radio losses?); retry, or set vehicle.read_params=false to drive with the configured channels")
    for name, channel in (("RCMAP_ROLL", steer.channel), ("RCMAP_THROTTLE", throttle.channel)):
        if name in values and int(values[name]) != channel:
            raise LinkError(f"the vehicle on {where} has {name}={int(values[name])} but the link drives channel {channel}: "
                            f"set vehicle.{'steer' if name == 'RCMAP_ROLL' else 'throttle'}_channel.channel={int(values[name])}")
    if int(values["SYSID_MYGCS"]) != gcs_sysid:
        raise LinkError(f"the vehicle on {where} has SYSID_MYGCS={int(values['SYSID_MYGCS'])} and ignores RC overrides from "
                        f"system {gcs_sysid}: set vehicle.gcs_sysid={int(values['SYSID_MYGCS'])} or SYSID_MYGCS={gcs_sysid} on the vehicle")
    if values["RC_OVERRIDE_TIME"] == 0:
        raise LinkError(f"the vehicle on {where} has RC_OVERRIDE_TIME=0, which disables RC overrides: set it to 3 (seconds)")
    return DriveSettings(_channel_from(values, steer, where), _channel_from(values, throttle, where), "vehicle", dict(values))
