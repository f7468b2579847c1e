"""ArduPilot Rover's path from an RC input to its servo outputs in MANUAL, for the test peer.

RC in: `RC_Channel::pwm_to_angle_dz_trim` (libraries/RC_Channel/RC_Channel.cpp): the PWM is
constrained to RCn_MIN..MAX, reads 0 within RCn_DZ of trim, and each side beyond the deadzone
spans +-high_in in integer arithmetic (truncated), reversed by RCn_REVERSED. Rover sets steering
to an angle of 4500 and throttle to 100 (Rover/radio.cpp, with a default deadzone of 30 on both).
MANUAL copies them to the motors (Rover/mode_manual.cpp); the throttle is slew-limited by
MOT_SLEWRATE (%/s, AP_MotorsUGV::slew_limit_throttle) and both are written to SERVOn_MIN/TRIM/MAX
(SRV_Channel angle scaling, SERVOn_REVERSED).
"""

from __future__ import annotations

STEER_HIGH, THROTTLE_HIGH = 4500, 100

# What SITL's Rover 4.5/4.6 runs with after Tools/autotest/default_params/rover.parm (RC and SERVO 1000..2000),
# with Rover's own defaults for the rest (dead zones 30, SYSID_MYGCS 255, RC_OVERRIDE_TIME 3 s).
ROVER_SITL_PARAMS: dict[str, float] = {
    "RC1_MIN": 1000,
    "RC1_TRIM": 1500,
    "RC1_MAX": 2000,
    "RC1_REVERSED": 0,
    "RC1_DZ": 30,
    "RC3_MIN": 1000,
    "RC3_TRIM": 1500,
    "RC3_MAX": 2000,
    "RC3_REVERSED": 0,
    "RC3_DZ": 30,
    "RCMAP_ROLL": 1,
    "RCMAP_THROTTLE": 3,
    "SERVO1_MIN": 1000,
    "SERVO1_TRIM": 1500,
    "SERVO1_MAX": 2000,
    "SERVO1_REVERSED": 0,
    "SERVO3_MIN": 1000,
    "SERVO3_TRIM": 1500,
    "SERVO3_MAX": 2000,
    "SERVO3_REVERSED": 0,
    "SYSID_MYGCS": 255,
    "SYSID_THISMAV": 1,
    "SYSID_ENFORCE": 0,
    "RC_OVERRIDE_TIME": 3.0,
    "MOT_SLEWRATE": 100,
    "FS_GCS_ENABLE": 0,
    "FS_ACTION": 2,
    "FS_TIMEOUT": 1.5,
    "FS_THR_ENABLE": 1,
}
# ArduPilot 4.7 (master, 4.7.0-dev) moved the MAVLink ids into MAV_ (SYSID_ENFORCE became a MAV_OPTIONS bit)
# and added FS_GCS_TIMEOUT; the rest is unchanged (measured on a 4.7.0-dev SITL's 1,235 parameters).
RENAMED_47 = {"SYSID_MYGCS": "MAV_GCS_SYSID", "SYSID_THISMAV": "MAV_SYSID"}
ADDED_47 = {"MAV_OPTIONS": 0, "FS_GCS_TIMEOUT": 5.0}
REMOVED_47 = ("SYSID_ENFORCE",)


def rover_params(firmware: tuple[int, int, int, int] | None) -> dict[str, float]:
    """The parameters of SITL's Rover under the names its firmware (major, minor, patch, type) uses;
    None = 4.5/4.6 names."""
    if firmware is None or tuple(firmware[:2]) < (4, 7):
        return dict(ROVER_SITL_PARAMS)
    params = {
        RENAMED_47.get(name, name): value
        for name, value in ROVER_SITL_PARAMS.items()
        if name not in REMOVED_47
    }
    return {**params, **ADDED_47}


def gcs_sysid_name(params: dict[str, float]) -> str:
    """The name this parameter set gives the GCS system id (SYSID_MYGCS, MAV_GCS_SYSID from 4.7)."""
    return "MAV_GCS_SYSID" if "MAV_GCS_SYSID" in params else "SYSID_MYGCS"


def _trunc_div(a: int, b: int) -> int:
    """C integer division (truncates toward zero)."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


def control_in(params: dict[str, float], channel: int, pwm: int, high: int) -> int:
    """RC_Channel::pwm_to_angle_dz_trim for channel `channel` at `pwm`."""
    lo, trim, hi = (int(params[f"RC{channel}_{k}"]) for k in ("MIN", "TRIM", "MAX"))
    dz, rev = int(params[f"RC{channel}_DZ"]), -1 if params[f"RC{channel}_REVERSED"] else 1
    trim_high, trim_low = trim + dz, trim - dz
    r_in = min(hi, max(lo, int(pwm)))
    if r_in > trim_high and hi != trim_high:
        return rev * _trunc_div(high * (r_in - trim_high), hi - trim_high)
    if r_in < trim_low and trim_low != lo:
        return rev * _trunc_div(high * (r_in - trim_low), trim_low - lo)
    return 0


def servo_pwm(params: dict[str, float], servo: int, scaled: float, high: int) -> int:
    """SRV_Channel angle output: `scaled` in [-high, high] to SERVOn_MIN..TRIM..MAX."""
    lo, trim, hi = (int(params[f"SERVO{servo}_{k}"]) for k in ("MIN", "TRIM", "MAX"))
    v = max(-1.0, min(1.0, scaled / high)) * (-1 if params[f"SERVO{servo}_REVERSED"] else 1)
    return int(round(trim + v * ((hi - trim) if v >= 0 else (trim - lo))))


class ManualMode:
    """MANUAL: RC steering and throttle to servo 1 and servo 3, throttle slew-limited."""

    def __init__(self, params: dict[str, float]) -> None:
        self.params = params
        self.throttle = 0.0  # percent, after the slew limit

    def outputs(
        self, steer_pwm: int | None, throttle_pwm: int | None, armed: bool, dt: float
    ) -> tuple[int, int]:
        """(servo 1, servo 3) PWM for these RC inputs (None = no input: trim); disarmed means zero throttle."""
        p = self.params
        steering = control_in(p, int(p["RCMAP_ROLL"]), steer_pwm, STEER_HIGH) if steer_pwm is not None else 0
        wanted = (
            control_in(p, int(p["RCMAP_THROTTLE"]), throttle_pwm, THROTTLE_HIGH)
            if throttle_pwm is not None and armed
            else 0
        )
        slew = float(p["MOT_SLEWRATE"])
        if slew > 0:
            step = max(1.0, slew * dt)
            wanted = min(self.throttle + step, max(self.throttle - step, wanted))
        self.throttle = float(wanted)
        return servo_pwm(p, 1, steering, STEER_HIGH), servo_pwm(p, 3, self.throttle, THROTTLE_HIGH)
