"""Heartbeat microservice: who is on the link, which flight mode it is in, whether it is alive.

Pure helpers and a small state record, no I/O. The companion identifies itself as an onboard
controller (``MAV_TYPE_ONBOARD_CONTROLLER``, ``MAV_AUTOPILOT_INVALID``) so ground stations and
pymavlink do not mistake it for a vehicle. Autopilot flight modes are decoded with PX4's
custom_mode layout (``main_mode << 16 | sub_mode << 24``).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from mavwire.codec import mavlink

__all__ = [
    "HeartbeatState",
    "Px4Mode",
    "companion_heartbeat",
    "is_autopilot_heartbeat",
    "mode_name",
    "observe_heartbeat",
]


class Px4Mode(enum.Enum):
    """PX4 (main_mode, sub_mode) pairs the companion commands or reports."""

    MANUAL = (1, 0)
    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    AUTO_TAKEOFF = (4, 2)
    AUTO_LOITER = (4, 3)
    AUTO_MISSION = (4, 4)
    AUTO_RTL = (4, 5)
    AUTO_LAND = (4, 6)
    ACRO = (5, 0)
    OFFBOARD = (6, 0)
    STABILIZED = (7, 0)

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode value of this mode."""
        main, sub = self.value
        return (main << 16) | (sub << 24)


_BY_CUSTOM_MODE = {mode.custom_mode: mode for mode in Px4Mode}


def mode_name(custom_mode: int) -> str:
    """Readable name of a PX4 custom_mode (e.g. ``"OFFBOARD"``, ``"AUTO_LOITER"``)."""
    mode = _BY_CUSTOM_MODE.get(int(custom_mode) & 0xFFFF0000)
    return mode.name if mode is not None else f"UNKNOWN(0x{int(custom_mode):08x})"


def companion_heartbeat() -> mavlink.MAVLink_heartbeat_message:
    """The companion's own 1 Hz HEARTBEAT (onboard controller, no autopilot, active)."""
    return mavlink.MAVLink_heartbeat_message(
        type=mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot=mavlink.MAV_AUTOPILOT_INVALID,
        base_mode=0,
        custom_mode=0,
        system_status=mavlink.MAV_STATE_ACTIVE,
        mavlink_version=3,
    )


def is_autopilot_heartbeat(msg: mavlink.MAVLink_message) -> bool:
    """True for a HEARTBEAT sent by an autopilot (compid 1, a real autopilot type)."""
    return (
        msg.get_type() == "HEARTBEAT"
        and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
        and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
        and msg.type not in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER)
    )


@dataclass(frozen=True, slots=True)
class HeartbeatState:
    """What the last autopilot HEARTBEAT said and when (wall clock) it arrived.

    Attributes
    ----------
    last_seen_s : float
        Wall-clock time of the last autopilot HEARTBEAT.
    custom_mode : int
        PX4 custom_mode of that HEARTBEAT.
    armed : bool
        ``base_mode`` bit ``MAV_MODE_FLAG_SAFETY_ARMED``.
    """

    last_seen_s: float
    custom_mode: int
    armed: bool

    @property
    def mode(self) -> str:
        """Readable flight mode."""
        return mode_name(self.custom_mode)

    def in_mode(self, mode: Px4Mode) -> bool:
        """True when the autopilot reports ``mode``."""
        return (self.custom_mode & 0xFFFF0000) == mode.custom_mode

    def is_lost(self, now_s: float, timeout_s: float) -> bool:
        """True when no HEARTBEAT arrived for more than ``timeout_s`` seconds of wall time."""
        return now_s - self.last_seen_s > timeout_s


def observe_heartbeat(
    previous: HeartbeatState | None, msg: mavlink.MAVLink_message, now_s: float
) -> tuple[HeartbeatState, bool]:
    """Fold one autopilot HEARTBEAT into the state.

    Returns
    -------
    (HeartbeatState, bool)
        The new state and whether the flight mode changed (True for the first HEARTBEAT).
    """
    state = HeartbeatState(
        last_seen_s=now_s,
        custom_mode=int(msg.custom_mode),
        armed=bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
    )
    changed = previous is None or previous.custom_mode != state.custom_mode
    return state, changed
