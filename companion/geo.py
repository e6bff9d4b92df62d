"""Global (lat, lon, AMSL altitude) → local ENU about the autopilot's home position.

The companion flies a formation a few kilometres across, so an equirectangular (local tangent
plane) projection about home on a spherical Earth is enough: north is the latitude difference
times the radius, east the longitude difference times the radius and the cosine of the home
latitude, up the altitude difference. Its scale differs from the WGS-84 ellipsoid's by up to
0.3 % (a few metres at 2 km), far below what matters to the formation; and since PX4 and the
emulator's world use the same projection and radius, positions agree on both sides of the link.

Output is in the law's ENU frame (x east, y north, z up), metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["EARTH_RADIUS_M", "Home", "enu_to_lla", "lla_to_enu"]

EARTH_RADIUS_M = 6_371_000.0
"""Sphere radius of the projection (PX4's CONSTANTS_RADIUS_OF_EARTH, as the emulator uses)."""


@dataclass(frozen=True, slots=True)
class Home:
    """The autopilot's home position (HOME_POSITION): origin of the local frame.

    Attributes
    ----------
    lat_deg, lon_deg : float
        Geodetic latitude/longitude in degrees.
    alt_amsl_m : float
        Altitude above mean sea level in metres; the ground of the flat world.
    """

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.lat_deg, self.lon_deg, self.alt_amsl_m)):
            raise ValueError(f"home must be finite, got {self}")
        if not -89.0 <= self.lat_deg <= 89.0:
            raise ValueError(f"home latitude {self.lat_deg} deg is outside ±89 deg")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"home longitude {self.lon_deg} deg is outside ±180 deg")


def lla_to_enu(lat_deg: float, lon_deg: float, up_m: float, home: Home) -> NDArray[np.float64]:
    """Project a global position to local ENU metres about ``home``.

    Parameters
    ----------
    lat_deg, lon_deg : float
        Position in degrees.
    up_m : float
        Height above home (already relative; the caller resolves the altitude frame).
    home : Home
        Origin.

    Returns
    -------
    ndarray, shape (3,)
        (east_m, north_m, up_m).
    """
    if not all(math.isfinite(v) for v in (lat_deg, lon_deg, up_m)):
        raise ValueError(f"position must be finite, got {(lat_deg, lon_deg, up_m)}")
    dlon_deg = (lon_deg - home.lon_deg + 180.0) % 360.0 - 180.0
    north_m = math.radians(lat_deg - home.lat_deg) * EARTH_RADIUS_M
    east_m = math.radians(dlon_deg) * EARTH_RADIUS_M * math.cos(math.radians(home.lat_deg))
    return np.array([east_m, north_m, float(up_m)])


def enu_to_lla(pos_enu_m: NDArray[np.float64], home: Home) -> tuple[float, float, float]:
    """Inverse of :func:`lla_to_enu`: (lat_deg, lon_deg, up_m) of a local ENU position."""
    east_m, north_m, up_m = (float(v) for v in pos_enu_m)
    lat_deg = home.lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon_deg = home.lon_deg + math.degrees(
        east_m / (EARTH_RADIUS_M * math.cos(math.radians(home.lat_deg)))
    )
    return lat_deg, lon_deg, up_m
