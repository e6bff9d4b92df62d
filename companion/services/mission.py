"""The downloaded plan (mission and geofence) as the law's world.

The transfer itself is :class:`mavwire.mission_client.MissionDownload`, one exchange among the
companion's others; the items are :class:`mavwire.mission_items.MissionItem`.
:func:`mission_path` and :func:`fence_obstacles` convert them to ENU about the autopilot's home
(:mod:`companion.geo`): NAV_WAYPOINT items are the path, the first NAV_LOITER_* item ends it (it
is the goal, and the circle the formation then orbits, :mod:`companion.loiter`); exclusion
circles become vertical cylinders standing on the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.geo import Home, lla_to_enu
from companion.law.obstacles import Obstacle
from companion.loiter import LoiterEnd, LoiterOrbit
from mavwire.codec import mavlink
from mavwire.mission_items import MissionItem

__all__ = [
    "TargetPath",
    "fence_obstacles",
    "mission_path",
]

#: Loiter commands: what ends each, and which param holds the radius (negative: counter-clockwise).
_LOITER_COMMANDS = {
    mavlink.MAV_CMD_NAV_LOITER_UNLIM: (LoiterEnd.UNLIMITED, "param3"),
    mavlink.MAV_CMD_NAV_LOITER_TURNS: (LoiterEnd.TURNS, "param3"),
    mavlink.MAV_CMD_NAV_LOITER_TIME: (LoiterEnd.TIME, "param3"),
    mavlink.MAV_CMD_NAV_LOITER_TO_ALT: (LoiterEnd.UNLIMITED, "param2"),
}


@dataclass(frozen=True, slots=True)
class TargetPath:
    """The virtual leader's target path: the mission's waypoints in ENU about home.

    Attributes
    ----------
    points_m : ndarray, shape (K, 3)
        Waypoint positions, ENU metres; the last one is the goal.
    accept_radius_m : ndarray, shape (K,)
        Acceptance radius each item asks for (NAV_WAYPOINT param2); NaN where it gives none and
        the autopilot's default (NAV_ACC_RAD) applies.
    loiter : LoiterOrbit or None
        The circle around the last point when the path ends in a loiter item.
    """

    points_m: NDArray[np.float64]
    accept_radius_m: NDArray[np.float64]
    loiter: LoiterOrbit | None = None

    def __len__(self) -> int:
        return len(self.points_m)


def mission_path(
    items: list[MissionItem], home: Home, default_loiter_radius_m: float = math.nan
) -> TargetPath:
    """The target path of the virtual leader from the downloaded mission.

    NAV_WAYPOINT items are taken in order; the first NAV_LOITER_* item is the goal and ends the
    path (later items are not flown): its circle becomes ``TargetPath.loiter``, with the item's
    radius (``default_loiter_radius_m``, the autopilot's NAV_LOITER_RAD, where the item gives 0)
    and, for LOITER_TIME/LOITER_TURNS, its ``param1`` seconds/turns. Other commands (takeoff,
    DO_*, RTL…) are skipped: the formation is flown airborne from where it is. An empty result
    means the plan has nothing to fly (the caller refuses to start).

    Raises
    ------
    ValueError
        An item without a usable altitude frame, or a loiter item whose radius, time or turns
        cannot be flown (naming the item).
    """
    points, radii = [], []
    loiter = None
    for item in items:
        loiter_kind = _LOITER_COMMANDS.get(item.command)
        if item.command != mavlink.MAV_CMD_NAV_WAYPOINT and loiter_kind is None:
            continue
        up_m = item.altitude_rel_home_m(home.alt_amsl_m)
        point = lla_to_enu(item.lat_deg, item.lon_deg, up_m, home)
        points.append(point)
        given = item.param2 if item.command == mavlink.MAV_CMD_NAV_WAYPOINT else math.nan
        radii.append(given if math.isfinite(given) and given > 0 else math.nan)
        if loiter_kind is not None:
            loiter = _loiter_orbit(item, point, *loiter_kind, default_loiter_radius_m)
            break
    return TargetPath(
        points_m=np.array(points, dtype=float).reshape(-1, 3),
        accept_radius_m=np.array(radii, dtype=float),
        loiter=loiter,
    )


def _loiter_orbit(
    item: MissionItem,
    center_m: NDArray[np.float64],
    end: LoiterEnd,
    radius_field: str,
    default_radius_m: float,
) -> LoiterOrbit:
    """The orbit a loiter item asks for (see :func:`mission_path`)."""
    signed = float(getattr(item, radius_field))
    if not math.isfinite(signed):
        raise ValueError(f"loiter item {item.seq}: radius ({radius_field}) is {signed!r}")
    if signed == 0.0:  # the autopilot's default circle: clockwise for a positive NAV_LOITER_RAD
        signed = default_radius_m
    radius = abs(signed)
    if not (math.isfinite(radius) and radius > 0.0):
        raise ValueError(
            f"loiter item {item.seq}: radius 0 and no default loiter radius (NAV_LOITER_RAD)"
        )
    amount = 0.0
    if end is not LoiterEnd.UNLIMITED:
        amount = float(item.param1)
        if not (math.isfinite(amount) and amount >= 0.0):
            raise ValueError(f"loiter item {item.seq}: {end.value} (param1) is {amount!r}")
    return LoiterOrbit(
        center_m=(float(center_m[0]), float(center_m[1]), float(center_m[2])),
        radius_m=radius,
        clockwise=signed > 0.0,
        end=end,
        amount=amount,
    )


def fence_obstacles(
    items: list[MissionItem], home: Home, default_height_m: float
) -> list[Obstacle]:
    """Exclusion fence circles (MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION) as vertical cylinders.

    Each cylinder stands on the ground (home altitude) and reaches up to the item's altitude above
    home when that is positive, else to ``default_height_m``. Inclusion fences and polygons are
    not obstacles for the law and are skipped.
    """
    if not (math.isfinite(default_height_m) and default_height_m > 0):
        raise ValueError(f"default obstacle height must be > 0 m, got {default_height_m!r}")
    obstacles = []
    for item in items:
        if item.command != mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION:
            continue
        radius_m = item.param1
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise ValueError(f"fence circle {item.seq} has radius {radius_m!r} m")
        try:
            top_m = item.altitude_rel_home_m(home.alt_amsl_m)
        except ValueError:
            top_m = 0.0
        height_m = top_m if top_m > 0 else default_height_m
        center = lla_to_enu(item.lat_deg, item.lon_deg, height_m / 2.0, home)
        obstacles.append(Obstacle(center_m=center, radius_m=radius_m, half_height_m=height_m / 2.0))
    return obstacles
