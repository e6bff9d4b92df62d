"""Autopilot persona: how flight modes look on the wire, as a table (pure).

The emulator's vehicle logic speaks only :class:`FlightMode`. A :class:`Persona` translates it to
and from what a firmware puts in HEARTBEAT (``base_mode``, ``custom_mode``) and accepts in
MAV_CMD_DO_SET_MODE, plus the mode names pymavlink and MAVProxy print. Everything is one table of
:class:`ModeSpec` rows, so another firmware (an ArduPlane persona with its mode numbers) is a new
table, not new branches.

PX4: ``custom_mode = main << 16 | sub << 24``; DO_SET_MODE carries
p1 = base_mode (must include MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), p2 = main mode, p3 = sub mode;
HEARTBEAT ``base_mode`` is CUSTOM_MODE_ENABLED, plus SAFETY_ARMED when armed, plus the mode's own
flags (MANUAL_INPUT for manual modes, STABILIZE for attitude-controlled ones, AUTO | GUIDED |
STABILIZE for the autonomous modes and offboard).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from enum import Enum, IntFlag

__all__ = ["PX4", "FlightMode", "ModeFlag", "ModeSpec", "Persona"]


class FlightMode(Enum):
    """Flight modes the emulator knows (firmware-neutral names)."""

    MANUAL = "MANUAL"
    ALTCTL = "ALTCTL"
    POSCTL = "POSCTL"
    ACRO = "ACRO"
    STABILIZED = "STABILIZED"
    OFFBOARD = "OFFBOARD"
    AUTO_TAKEOFF = "AUTO_TAKEOFF"
    AUTO_LOITER = "AUTO_LOITER"
    AUTO_MISSION = "AUTO_MISSION"
    AUTO_RTL = "AUTO_RTL"
    AUTO_LAND = "AUTO_LAND"


class ModeFlag(IntFlag):
    """MAV_MODE_FLAG bits of HEARTBEAT.base_mode (minimal.xml)."""

    CUSTOM_MODE_ENABLED = 1
    TEST_ENABLED = 2
    AUTO_ENABLED = 4
    GUIDED_ENABLED = 8
    STABILIZE_ENABLED = 16
    HIL_ENABLED = 32
    MANUAL_INPUT_ENABLED = 64
    SAFETY_ARMED = 128


_AUTO = ModeFlag.AUTO_ENABLED | ModeFlag.GUIDED_ENABLED | ModeFlag.STABILIZE_ENABLED
_MANUAL = ModeFlag.MANUAL_INPUT_ENABLED
_STAB = ModeFlag.MANUAL_INPUT_ENABLED | ModeFlag.STABILIZE_ENABLED


@dataclass(frozen=True, slots=True)
class ModeSpec:
    """One row of a persona's mode table.

    Attributes
    ----------
    mode : FlightMode
        The emulator's mode.
    custom_mode : int
        HEARTBEAT.custom_mode for it.
    flags : ModeFlag
        base_mode bits this mode sets (besides CUSTOM_MODE_ENABLED and SAFETY_ARMED).
    name : str
        Name as pymavlink/MAVProxy print it (``mavutil.mode_string_v10``) and accept in
        ``set_mode``.
    label : str
        Human name used in STATUSTEXT messages (PX4 wording, e.g. "Hold", "Offboard").
    """

    mode: FlightMode
    custom_mode: int
    flags: ModeFlag
    name: str
    label: str


def _px4(main: int, sub: int = 0) -> int:
    return main << 16 | sub << 24


@dataclass(frozen=True, slots=True)
class Persona:
    """A firmware's mode vocabulary, built from a table of :class:`ModeSpec`.

    Attributes
    ----------
    name : str
        Persona name ("px4").
    autopilot : int
        HEARTBEAT.autopilot (MAV_AUTOPILOT: 12 = PX4).
    vehicle_type : int
        HEARTBEAT.type (MAV_TYPE: 1 = fixed wing).
    modes : tuple[ModeSpec, ...]
        The table; custom_mode values and names are unique.
    """

    name: str
    autopilot: int
    vehicle_type: int
    modes: tuple[ModeSpec, ...]

    def __post_init__(self) -> None:
        for what in ("mode", "custom_mode", "name"):
            values = [getattr(row, what) for row in self.modes]
            if len(set(values)) != len(values):
                raise ValueError(f"persona {self.name}: duplicate {what} in the mode table")

    def __iter__(self) -> Iterator[ModeSpec]:
        return iter(self.modes)

    def spec(self, mode: FlightMode) -> ModeSpec:
        """The table row of ``mode``; KeyError if this persona has no such mode."""
        for row in self.modes:
            if row.mode is mode:
                return row
        raise KeyError(f"persona {self.name} has no mode {mode.name}")

    def custom_mode(self, mode: FlightMode) -> int:
        """HEARTBEAT.custom_mode of ``mode``."""
        return self.spec(mode).custom_mode

    def base_mode(self, mode: FlightMode, armed: bool) -> int:
        """HEARTBEAT.base_mode for ``mode``, with SAFETY_ARMED when ``armed``."""
        flags = ModeFlag.CUSTOM_MODE_ENABLED | self.spec(mode).flags
        if armed:
            flags |= ModeFlag.SAFETY_ARMED
        return int(flags)

    def mode_from_custom_mode(self, custom_mode: int) -> FlightMode | None:
        """The mode a HEARTBEAT/SET_MODE custom_mode stands for, or None if unknown."""
        for row in self.modes:
            if row.custom_mode == custom_mode:
                return row.mode
        return None

    def mode_from_name(self, name: str) -> FlightMode | None:
        """Mode from a pymavlink name ("LOITER") or an enum name ("AUTO_LOITER"), any case."""
        key = name.strip().upper().replace(".", "_")
        for row in self.modes:
            if key in (row.name, row.mode.name):
                return row.mode
        return None

    def decode_do_set_mode(self, param1: float, param2: float, param3: float) -> FlightMode | None:
        """Mode requested by MAV_CMD_DO_SET_MODE (p1 base_mode, p2 main, p3 sub).

        Returns None when p1 lacks CUSTOM_MODE_ENABLED, when p1/p2 are not finite whole numbers,
        or when (main, sub) is not in the table. A NaN p3 counts as sub mode 0 (MAVSDK sends NaN
        in unused parameters).
        """
        if math.isnan(param3):
            param3 = 0.0
        values = (param1, param2, param3)
        if not all(math.isfinite(v) and v == int(v) and 0 <= v <= 255 for v in values):
            return None
        base, main, sub = (int(v) for v in values)
        if not base & ModeFlag.CUSTOM_MODE_ENABLED:
            return None
        return self.mode_from_custom_mode(_px4(main, sub))


PX4 = Persona(
    name="px4",
    autopilot=12,
    vehicle_type=1,
    modes=(
        ModeSpec(FlightMode.MANUAL, _px4(1), _MANUAL, "MANUAL", "Manual"),
        ModeSpec(FlightMode.ALTCTL, _px4(2), _STAB, "ALTCTL", "Altitude"),
        ModeSpec(FlightMode.POSCTL, _px4(3), _STAB, "POSCTL", "Position"),
        ModeSpec(FlightMode.AUTO_TAKEOFF, _px4(4, 2), _AUTO, "TAKEOFF", "Takeoff"),
        ModeSpec(FlightMode.AUTO_LOITER, _px4(4, 3), _AUTO, "LOITER", "Hold"),
        ModeSpec(FlightMode.AUTO_MISSION, _px4(4, 4), _AUTO, "MISSION", "Mission"),
        ModeSpec(FlightMode.AUTO_RTL, _px4(4, 5), _AUTO, "RTL", "Return"),
        ModeSpec(FlightMode.AUTO_LAND, _px4(4, 6), _AUTO, "LAND", "Land"),
        ModeSpec(FlightMode.ACRO, _px4(5), _MANUAL, "ACRO", "Acro"),
        ModeSpec(FlightMode.OFFBOARD, _px4(6), _AUTO, "OFFBOARD", "Offboard"),
        ModeSpec(FlightMode.STABILIZED, _px4(7), _STAB, "STABILIZED", "Stabilized"),
    ),
)
"""The PX4 fixed-wing persona (custom_mode layout of PX4 ``px4_custom_mode.h``)."""
