"""Attitude quaternions as MAVLink carries them (ATTITUDE_QUATERNION, SET_ATTITUDE_TARGET).

Both ends of the offboard link write the same quaternion convention: the companion encodes its
roll and pitch setpoints as ``q`` of SET_ATTITUDE_TARGET, the emulator reports its attitude as
``q`` of ATTITUDE_QUATERNION (and echoes the setpoint in ATTITUDE_TARGET). MAVLink's ``q`` is
(w, x, y, z) of the rotation from the body frame to NED.
"""

from __future__ import annotations

import math

__all__ = ["euler_to_quaternion"]


def euler_to_quaternion(
    roll_rad: float, pitch_rad: float, yaw_rad: float
) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of the ZYX (yaw, pitch, roll) Euler rotation, body to NED."""
    cr, sr = math.cos(roll_rad / 2.0), math.sin(roll_rad / 2.0)
    cp, sp = math.cos(pitch_rad / 2.0), math.sin(pitch_rad / 2.0)
    cy, sy = math.cos(yaw_rad / 2.0), math.sin(yaw_rad / 2.0)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )
