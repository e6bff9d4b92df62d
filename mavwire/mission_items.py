"""One mission item, as MISSION_ITEM_INT carries it, for missions, geofences and rally points.

:class:`MissionItem` is the one item type of the project: the autopilot emulator stores uploaded
plans as these, the companion downloads them, the ground station reads mission files into them
and uploads them. The fields are those of MISSION_ITEM_INT on the wire: ``x``/``y`` are integers,
latitude/longitude in degrees × 1e7 for positional commands (waypoints, loiters, fence and rally
points…), plain parameters 5 and 6 otherwise; ``z`` is metres in ``frame`` for positional
commands, parameter 7 otherwise; NaN in a parameter means "the autopilot's default".

Frames: 0≡5 (AMSL), 3≡6 (relative to home), 10≡11 (terrain), 2 (MISSION) for non-positional
commands; :meth:`MissionItem.altitude_rel_home_m` resolves them (terrain is taken as flat at the
home elevation: neither program has a terrain model).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from enum import Enum, IntEnum

from pymavlink.dialects.v20 import common as mavlink

__all__ = [
    "FRAME_REFERENCE",
    "POSITIONAL_COMMANDS",
    "AltitudeReference",
    "MissionItem",
    "MissionType",
    "deg_e7",
]


class MissionType(IntEnum):
    """MAV_MISSION_TYPE."""

    MISSION = 0
    FENCE = 1
    RALLY = 2
    ALL = 255


class AltitudeReference(Enum):
    """What an item's ``z`` is measured from."""

    AMSL = "amsl"
    RELATIVE = "relative"
    TERRAIN = "terrain"
    NONE = "none"


#: MAV_FRAME of a global position → what its altitude is measured from.
FRAME_REFERENCE: dict[int, AltitudeReference] = {
    mavlink.MAV_FRAME_GLOBAL: AltitudeReference.AMSL,
    mavlink.MAV_FRAME_GLOBAL_INT: AltitudeReference.AMSL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: AltitudeReference.RELATIVE,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: AltitudeReference.RELATIVE,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT: AltitudeReference.TERRAIN,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: AltitudeReference.TERRAIN,
}

#: Commands whose x/y/z are a position (latitude, longitude × 1e7 and altitude).
POSITIONAL_COMMANDS = frozenset(
    {
        mavlink.MAV_CMD_NAV_WAYPOINT,
        mavlink.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink.MAV_CMD_NAV_LOITER_TURNS,
        mavlink.MAV_CMD_NAV_LOITER_TIME,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_NAV_LOITER_TO_ALT,
        mavlink.MAV_CMD_DO_SET_ROI_LOCATION,
        mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
        mavlink.MAV_CMD_NAV_RALLY_POINT,
    }
)


def deg_e7(deg: float) -> int:
    """Degrees as MISSION_ITEM_INT carries them (degrees × 1e7, rounded)."""
    return round(deg * 1e7)


_AS_TYPE = {"int": int, "float": float}
"""The type a field of :class:`MissionItem` declares (its annotation), as a converter."""


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One plan item, with the fields of MISSION_ITEM_INT.

    Attributes
    ----------
    seq : int
        Position in its plan (0-based).
    frame : int
        MAV_FRAME (0/5 AMSL, 3/6 relative to home, 10/11 terrain, 2 mission).
    command : int
        MAV_CMD.
    current, autocontinue : int
        Flags (0 or 1).
    param1, param2, param3, param4 : float
        Command parameters (NaN = default where the command allows it; for a fence circle
        ``param1`` is the radius in metres).
    x, y : int
        Latitude and longitude in degrees × 1e7 for positional commands, else params 5 and 6.
    z : float
        Altitude in metres in ``frame`` for positional commands, else param 7.
    mission_type : int
        MAV_MISSION_TYPE of the plan the item belongs to.
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MissionType.MISSION

    @classmethod
    def from_message(cls, msg: mavlink.MAVLink_message) -> MissionItem:
        """The item a MISSION_ITEM_INT carries (taken as it is; the receiver validates it).

        Every field of the item is the message's field of the same name, as the type the item
        declares for it.
        """
        return cls(**{f.name: _AS_TYPE[f.type](getattr(msg, f.name)) for f in fields(cls)})

    def to_message(
        self, target_system: int, target_component: int, current: int | None = None
    ) -> mavlink.MAVLink_mission_item_int_message:
        """This item as MISSION_ITEM_INT for ``target_system/target_component``.

        ``current`` overrides the stored flag (a download flags the autopilot's current item).
        """
        return mavlink.MAVLink_mission_item_int_message(
            *self._fields(target_system, target_component, current, self.x, self.y)
        )

    def to_float_message(
        self, target_system: int, target_component: int, current: int | None = None
    ) -> mavlink.MAVLink_mission_item_message:
        """This item as the legacy MISSION_ITEM (latitude/longitude as float degrees)."""
        scale = 1e-7 if self.is_positional else 1.0
        return mavlink.MAVLink_mission_item_message(
            *self._fields(target_system, target_component, current, self.x * scale, self.y * scale)
        )

    def _fields(
        self, target_system: int, target_component: int, current: int | None, x: float, y: float
    ) -> tuple:
        """The fields of MISSION_ITEM(_INT) in pymavlink's constructor order."""
        flag = self.current if current is None else current
        return (
            target_system, target_component, self.seq, self.frame, self.command, flag,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4, x, y, self.z,
            self.mission_type,
        )  # fmt: skip

    @property
    def is_positional(self) -> bool:
        """True if x/y/z are a position (waypoints, loiters, fence and rally points…)."""
        return self.command in POSITIONAL_COMMANDS

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees (meaningful for positional items)."""
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees (meaningful for positional items)."""
        return self.y * 1e-7

    @property
    def altitude_reference(self) -> AltitudeReference:
        """What ``z`` is measured from; NONE for non-positional items and non-global frames."""
        if not self.is_positional:
            return AltitudeReference.NONE
        return FRAME_REFERENCE.get(self.frame, AltitudeReference.NONE)

    def altitude_rel_home_m(self, home_alt_amsl_m: float) -> float:
        """Altitude above home in metres.

        AMSL frames subtract ``home_alt_amsl_m``; relative frames are already above home;
        terrain frames are above a flat terrain at home elevation, hence also above home.

        Raises
        ------
        ValueError
            For an item without a position or without a global altitude frame.
        """
        reference = self.altitude_reference
        if reference is AltitudeReference.NONE:
            raise ValueError(f"item {self.seq} (command {self.command}) has no altitude")
        if reference is AltitudeReference.AMSL:
            return self.z - home_alt_amsl_m
        return self.z
