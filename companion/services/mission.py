"""Mission microservice: download a plan (mission or geofence) and turn it into the law's world.

:class:`MissionDownload` runs the MAVLink mission download for one ``mission_type``::

    → MISSION_REQUEST_LIST(type)      ← MISSION_COUNT(count)
    → MISSION_REQUEST_INT(seq) …      ← MISSION_ITEM_INT(seq) …
    → MISSION_ACK(ACCEPTED)

The last request is resent after ``timeout_s`` of silence (a lost request or a lost answer look
the same), up to ``max_tries`` sends per step. Items that are not the one asked for (duplicates,
stray late answers) are ignored. A MISSION_ACK with an error from the autopilot aborts. Pure: time
comes in as ``now_s``.

:func:`mission_path` and :func:`fence_obstacles` convert the downloaded items to ENU about the
autopilot's home (:mod:`companion.geo`): NAV_WAYPOINT items are the path, the first NAV_LOITER_*
item ends it (it is the goal, and the circle the formation then orbits, :mod:`companion.loiter`);
exclusion circles become vertical cylinders standing on the ground.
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

__all__ = [
    "MissionDownload",
    "MissionItem",
    "MissionRetry",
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
_AMSL_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT})
_RELATIVE_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        # Terrain frames: the world is flat at home altitude, so terrain height = height above home.
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One downloaded MISSION_ITEM_INT (x/y already in degrees).

    Attributes
    ----------
    seq, frame, command : int
        Position in the plan, MAV_FRAME, MAV_CMD.
    param1, param2, param3, param4 : float
        Command parameters (for a fence circle ``param1`` is the radius in metres).
    lat_deg, lon_deg : float
        Position (``x``/``y`` × 1e-7).
    z : float
        Altitude in the item's frame, metres.
    mission_type : int
        MAV_MISSION_TYPE.
    """

    seq: int
    frame: int
    command: int
    param1: float
    param2: float
    param3: float
    param4: float
    lat_deg: float
    lon_deg: float
    z: float
    mission_type: int

    @classmethod
    def from_message(cls, msg: mavlink.MAVLink_message) -> MissionItem:
        """Build from a MISSION_ITEM_INT."""
        return cls(
            seq=int(msg.seq),
            frame=int(msg.frame),
            command=int(msg.command),
            param1=float(msg.param1),
            param2=float(msg.param2),
            param3=float(msg.param3),
            param4=float(msg.param4),
            lat_deg=msg.x * 1e-7,
            lon_deg=msg.y * 1e-7,
            z=float(msg.z),
            mission_type=int(msg.mission_type),
        )

    def height_above_home_m(self, home: Home) -> float:
        """Altitude relative to home, resolving the item's altitude frame."""
        if self.frame in _AMSL_FRAMES:
            return self.z - home.alt_amsl_m
        if self.frame in _RELATIVE_FRAMES:
            return self.z
        raise ValueError(f"item {self.seq} (command {self.command}) has no usable altitude frame")


@dataclass(frozen=True, slots=True)
class MissionRetry:
    """Retry policy of a download (the mission protocol suggests 1.5 s × 5; PX4 answers in ms).

    Attributes
    ----------
    timeout_s : float
        Wall-clock seconds of silence before the last request is resent.
    max_tries : int
        Sends per step before the download fails.
    """

    timeout_s: float = 0.5
    max_tries: int = 5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0):
            raise ValueError(f"timeout_s must be > 0, got {self.timeout_s!r}")
        if self.max_tries < 1:
            raise ValueError(f"max_tries must be ≥ 1, got {self.max_tries!r}")


class MissionDownload:
    """Download every item of one mission type from one autopilot.

    Parameters
    ----------
    target_system, target_component : int
        The autopilot.
    mission_type : int
        ``MAV_MISSION_TYPE_MISSION`` or ``MAV_MISSION_TYPE_FENCE`` (or RALLY).
    retry : MissionRetry
        Timeout and tries per step.

    Attributes
    ----------
    items : list of MissionItem
        The plan, in order, once :attr:`ok`.
    error : str or None
        Why the download failed.
    refusal : int or None
        The MAV_MISSION_RESULT of the autopilot's MISSION_ACK when it aborted the download
        (e.g. ``MAV_MISSION_UNSUPPORTED`` from an autopilot without geofence support).
    """

    def __init__(
        self,
        target_system: int,
        target_component: int,
        mission_type: int,
        retry: MissionRetry = MissionRetry(),
    ) -> None:
        self.target_system = int(target_system)
        self.target_component = int(target_component)
        self.mission_type = int(mission_type)
        self.retry = retry
        self.items: list[MissionItem] = []
        self.error: str | None = None
        self.refusal: int | None = None
        self._count: int | None = None
        self._done = False
        self._tries = 0
        self._deadline_s = math.inf
        self._last_request: mavlink.MAVLink_message | None = None

    @property
    def finished(self) -> bool:
        """True once every item arrived or the download failed."""
        return self._done or self.error is not None

    @property
    def ok(self) -> bool:
        """True when the whole plan was downloaded."""
        return self._done and self.error is None

    def start(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Ask for the item count."""
        request = mavlink.MAVLink_mission_request_list_message(
            self.target_system, self.target_component, self.mission_type
        )
        return [self._send(request, now_s)]

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[mavlink.MAVLink_message]:
        """Consume MISSION_COUNT / MISSION_ITEM_INT / MISSION_ACK from the autopilot."""
        if self.finished or msg.get_srcSystem() != self.target_system:
            return []
        kind = msg.get_type()
        if kind not in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ACK"):
            return []
        if msg.mission_type != self.mission_type:
            return []
        if kind == "MISSION_ACK":
            if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                self.refusal = int(msg.type)
                self.error = f"autopilot aborted the download: {_mission_result_name(msg.type)}"
            return []
        if kind == "MISSION_COUNT":
            if self._count is not None:
                return []  # a duplicate answer to a resent request
            self._count = int(msg.count)
            return self._next(now_s)
        if self._count is None or msg.seq != len(self.items):
            return []  # not the item asked for
        self.items.append(MissionItem.from_message(msg))
        return self._next(now_s)

    def poll(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Resend the last request after a silence; fail when out of tries."""
        if self.finished or now_s < self._deadline_s or self._last_request is None:
            return []
        if self._tries >= self.retry.max_tries:
            step = "count" if self._count is None else f"item {len(self.items)}"
            self.error = f"no answer for the {step} after {self._tries} requests"
            return []
        self._tries += 1
        self._deadline_s = now_s + self.retry.timeout_s
        return [self._last_request]

    def _next(self, now_s: float) -> list[mavlink.MAVLink_message]:
        assert self._count is not None
        self._tries = 0
        if len(self.items) >= self._count:
            self._done = True
            self._deadline_s = math.inf
            ack = mavlink.MAVLink_mission_ack_message(
                self.target_system,
                self.target_component,
                mavlink.MAV_MISSION_ACCEPTED,
                self.mission_type,
            )
            return [ack]
        request = mavlink.MAVLink_mission_request_int_message(
            self.target_system, self.target_component, len(self.items), self.mission_type
        )
        return [self._send(request, now_s)]

    def _send(self, request: mavlink.MAVLink_message, now_s: float) -> mavlink.MAVLink_message:
        self._tries += 1
        self._deadline_s = now_s + self.retry.timeout_s
        self._last_request = request
        return request


def _mission_result_name(result: int) -> str:
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(int(result))
    return entry.name if entry is not None else f"result {result}"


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
        point = lla_to_enu(item.lat_deg, item.lon_deg, item.height_above_home_m(home), home)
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
            top_m = item.height_above_home_m(home)
        except ValueError:
            top_m = 0.0
        height_m = top_m if top_m > 0 else default_height_m
        center = lla_to_enu(item.lat_deg, item.lon_deg, height_m / 2.0, home)
        obstacles.append(Obstacle(center_m=center, radius_m=radius_m, half_height_m=height_m / 2.0))
    return obstacles
