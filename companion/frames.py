"""The one place where MAVLink local NED meets the law's ENU frame.

MAVLink (and the autopilot) use local NED: x north, y east, z down; heading measured from north,
clockwise; roll positive with the right wing down. The formation law is written in the paper's
frame, a right-handed ENU frame: x east, y north, z up; heading ψ measured from +x (east)
counter-clockwise; bank δ positive when it turns ψ positive (a left turn).

Hence, for any vector (position, velocity, acceleration)::

    enu = (east, north, -down)          ned = (north, east, -up)

and for the angles::

    heading_enu = π/2 − heading_ned     (both wrapped to (−π, π])
    bank_enu    = −roll_ned
    flight-path angle γ = atan2(up rate, horizontal speed)   (climb positive in both frames)

A right turn seen from above (heading_ned increasing) is a *decreasing* ψ_enu and needs a
negative bank in ENU, which is a positive (right-wing-down) roll in NED. Pitch is nose-up positive
in both frames and needs no conversion.

Every function accepts scalars or arrays whose last axis holds the vector components and returns
new arrays; nothing is modified in place.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

__all__ = [
    "bank_enu_from_roll_ned",
    "flight_path_angle_rad",
    "heading_enu_from_heading_ned",
    "heading_enu_rad",
    "heading_ned_from_heading_enu",
    "roll_ned_from_bank_enu",
    "vec_enu_from_ned",
    "vec_ned_from_enu",
    "wrap_pi",
]


def wrap_pi(angle_rad: ArrayLike) -> FloatArray:
    """Wrap angles to the half-open interval (−π, π].

    Parameters
    ----------
    angle_rad : array_like
        Angles in radians, any shape.

    Returns
    -------
    ndarray
        Same shape, each angle mapped into (−π, π] (−π itself maps to +π).
    """
    a = np.asarray(angle_rad, dtype=np.float64)
    wrapped = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return wrapped


def vec_enu_from_ned(vec_ned: ArrayLike) -> FloatArray:
    """Convert NED vectors (north, east, down) to ENU (east, north, up).

    Parameters
    ----------
    vec_ned : array_like, [..., 3]
        Positions (m), velocities (m/s) or accelerations (m/s²) in local NED.

    Returns
    -------
    ndarray, [..., 3]
        The same vectors in ENU.
    """
    v = np.asarray(vec_ned, dtype=np.float64)
    if v.shape[-1:] != (3,):
        raise ValueError(f"expected a last axis of length 3, got shape {v.shape}")
    out = np.empty_like(v)
    out[..., 0] = v[..., 1]
    out[..., 1] = v[..., 0]
    out[..., 2] = -v[..., 2]
    return out


def vec_ned_from_enu(vec_enu: ArrayLike) -> FloatArray:
    """Convert ENU vectors (east, north, up) to NED (north, east, down).

    The swap of the first two axes and the sign flip of the third is its own inverse, so this
    is the same map as :func:`vec_enu_from_ned`; it exists so that call sites say which way
    they convert.

    Parameters
    ----------
    vec_enu : array_like, [..., 3]
        Vectors in ENU.

    Returns
    -------
    ndarray, [..., 3]
        The same vectors in local NED.
    """
    return vec_enu_from_ned(vec_enu)


def heading_enu_from_heading_ned(heading_ned_rad: ArrayLike) -> FloatArray:
    """ψ_enu = π/2 − ψ_ned, wrapped to (−π, π].

    Parameters
    ----------
    heading_ned_rad : array_like
        Heading (course) from north, clockwise, radians.

    Returns
    -------
    ndarray
        Heading from east, counter-clockwise, radians in (−π, π].
    """
    return wrap_pi(0.5 * np.pi - np.asarray(heading_ned_rad, dtype=np.float64))


def heading_ned_from_heading_enu(heading_enu_rad: ArrayLike) -> FloatArray:
    """ψ_ned = π/2 − ψ_enu, wrapped to (−π, π].

    Parameters
    ----------
    heading_enu_rad : array_like
        Heading from east, counter-clockwise, radians.

    Returns
    -------
    ndarray
        Heading from north, clockwise, radians in (−π, π].
    """
    return wrap_pi(0.5 * np.pi - np.asarray(heading_enu_rad, dtype=np.float64))


def roll_ned_from_bank_enu(bank_enu_rad: ArrayLike) -> FloatArray | float:
    """roll_ned = −bank_enu (a left turn is a positive ENU bank and a negative NED roll).

    Parameters
    ----------
    bank_enu_rad : array_like
        Bank of the lift vector in the law's convention, radians.

    Returns
    -------
    ndarray or float
        MAVLink roll (right wing down positive), radians; a float for a Python float (the
        law's per-follower float path).
    """
    if isinstance(bank_enu_rad, float):
        return -bank_enu_rad
    return -np.asarray(bank_enu_rad, dtype=np.float64)


def bank_enu_from_roll_ned(roll_ned_rad: ArrayLike) -> FloatArray:
    """bank_enu = −roll_ned.

    Parameters
    ----------
    roll_ned_rad : array_like
        MAVLink roll (right wing down positive), radians.

    Returns
    -------
    ndarray
        Bank in the law's convention (positive turns ψ_enu positive), radians.
    """
    return -np.asarray(roll_ned_rad, dtype=np.float64)


def heading_enu_rad(vel_enu_m_s: ArrayLike) -> FloatArray:
    """Course ψ = atan2(v_north, v_east) of ENU velocities (paper Eq. 22, θ_n).

    Parameters
    ----------
    vel_enu_m_s : array_like, [..., 3]
        Velocities in ENU.

    Returns
    -------
    ndarray, [...]
        Course from east, counter-clockwise, radians in (−π, π]; 0 for a zero horizontal
        velocity.
    """
    v = np.asarray(vel_enu_m_s, dtype=np.float64)
    return np.arctan2(v[..., 1], v[..., 0])


def flight_path_angle_rad(vel_m_s: ArrayLike, *, frame: str = "enu") -> FloatArray:
    """Flight-path angle γ = atan2(climb rate, horizontal speed) (paper Eq. 22, γ_n).

    Parameters
    ----------
    vel_m_s : array_like, [..., 3]
        Velocities in the frame named by ``frame``.
    frame : {"enu", "ned"}
        ``"ned"`` reads the climb rate as −v_down.

    Returns
    -------
    ndarray, [...]
        γ in radians, positive climbing, in [−π/2, π/2].
    """
    v = np.asarray(vel_m_s, dtype=np.float64)
    if frame == "enu":
        climb = v[..., 2]
    elif frame == "ned":
        climb = -v[..., 2]
    else:
        raise ValueError(f"frame must be 'enu' or 'ned', got {frame!r}")
    return np.arctan2(climb, np.hypot(v[..., 0], v[..., 1]))
