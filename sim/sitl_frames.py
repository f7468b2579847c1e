"""Frame conversions at the ArduPilot boundary: world ENU -> NED, body FLU -> FRD, attitude as
ArduPilot's 3-2-1 Euler angles (roll, pitch, yaw) of the FRD body in NED.

The sim works in ENU with an FLU body (docs/architecture.md); ArduPilot's JSON backend wants NED and FRD
(libraries/SITL/examples/JSON/readme.md). Both swaps are their own inverse.
"""

from __future__ import annotations

import math

import numpy as np

# world: (east, north, up) -> (north, east, down)
ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# body: (forward, left, up) -> (forward, right, down)
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """A world-frame vector (position, velocity) from ENU to NED."""
    return ENU_TO_NED @ np.asarray(v, dtype=float)


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """A body-frame vector (gyro, specific force) from FLU to FRD."""
    return FLU_TO_FRD @ np.asarray(v, dtype=float)


def dcm_ned_frd(rotation_enu_flu: np.ndarray) -> np.ndarray:
    """Body-to-world rotation FRD -> NED from the sim's FLU -> ENU rotation matrix."""
    return ENU_TO_NED @ np.asarray(rotation_enu_flu, dtype=float) @ FLU_TO_FRD


def euler_321(dcm: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad of a body-to-world DCM, as ArduPilot's Matrix3::from_euler builds it."""
    pitch = -math.asin(max(-1.0, min(1.0, float(dcm[2, 0]))))
    roll = math.atan2(float(dcm[2, 1]), float(dcm[2, 2]))
    yaw = math.atan2(float(dcm[1, 0]), float(dcm[0, 0]))
    return roll, pitch, yaw


def quaternion_xyzw_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion given as (x, y, z, w), PyBullet's order."""
    x, y, z, w = (float(c) for c in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def attitude_ned(quaternion_xyzw_enu_flu: np.ndarray) -> tuple[float, float, float]:
    """ArduPilot (roll, pitch, yaw) of the car from its PyBullet orientation (FLU body in ENU)."""
    return euler_321(dcm_ned_frd(quaternion_xyzw_to_matrix(quaternion_xyzw_enu_flu)))
