"""HEARTBEAT and STATUSTEXT (sans-IO).

HEARTBEAT carries the PX4 fixed-wing identity: type 1 (FIXED_WING),
autopilot 12 (PX4), ``base_mode`` = CUSTOM_MODE_ENABLED plus SAFETY_ARMED when armed plus the
mode's own flags, ``custom_mode`` from the persona table and ``system_status`` from the vehicle.
It is paced on **wall** time (1 Hz) so that clients' 3–5 s link timeouts hold even while
simulated time stands still (lockstep waiting for a controller, a paused run).

STATUSTEXT holds at most 50 characters; longer texts are split into chunks that share a
non-zero ``id`` and count ``chunk_seq`` from 0, the last chunk NUL-terminated (ML ``common.xml``).
"""

from __future__ import annotations

from dataclasses import dataclass

from mavwire.codec import mavlink

STATUSTEXT_LEN = 50


@dataclass(frozen=True, slots=True)
class HeartbeatFields:
    """What the vehicle tells the HEARTBEAT (the persona table supplies the encodings).

    Attributes
    ----------
    base_mode : int
        MAV_MODE_FLAG bits: CUSTOM_MODE_ENABLED, SAFETY_ARMED when armed, and the mode's own
        flags (``Persona.base_mode(mode, armed)``).
    custom_mode : int
        Persona encoding of the flight mode (PX4: ``main << 16 | sub << 24``).
    system_status : int
        MAV_STATE (3 STANDBY, 4 ACTIVE, 5 CRITICAL, 6 EMERGENCY...).
    vehicle_type : int
        MAV_TYPE (1 FIXED_WING).
    autopilot : int
        MAV_AUTOPILOT (12 PX4).
    """

    base_mode: int
    custom_mode: int
    system_status: int
    vehicle_type: int = mavlink.MAV_TYPE_FIXED_WING
    autopilot: int = mavlink.MAV_AUTOPILOT_PX4


def heartbeat_message(fields: HeartbeatFields) -> mavlink.MAVLink_heartbeat_message:
    """Build the HEARTBEAT for ``fields`` (MAVLink version 3).

    CUSTOM_MODE_ENABLED is always set: clients decode ``custom_mode`` only when it is.
    """
    return mavlink.MAVLink_heartbeat_message(
        fields.vehicle_type,
        fields.autopilot,
        (fields.base_mode | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) & 0xFF,
        fields.custom_mode & 0xFFFFFFFF,
        fields.system_status,
        3,
    )


class HeartbeatService:
    """Paces HEARTBEAT on wall time and numbers chunked STATUSTEXTs.

    Parameters
    ----------
    period_s : float
        Wall-time period of the HEARTBEAT (1 s like PX4).
    """

    def __init__(self, period_s: float = 1.0) -> None:
        if not period_s > 0.0:
            raise ValueError(f"heartbeat period must be positive, got {period_s!r}")
        self.period_s = period_s
        self._next_wall_s: float | None = None
        self._chunk_id = 0

    def poll(
        self, now_wall_s: float, fields: HeartbeatFields
    ) -> list[mavlink.MAVLink_heartbeat_message]:
        """Return a HEARTBEAT when one is due at wall time ``now_wall_s`` (the first at once).

        Deadlines are absolute (``next += period``), so the rate does not drift with the
        caller's wake-up jitter; after a long stall the schedule restarts from now instead of
        bursting the missed beats.
        """
        if self._next_wall_s is not None and now_wall_s < self._next_wall_s:
            return []
        if self._next_wall_s is None or now_wall_s - self._next_wall_s > self.period_s:
            self._next_wall_s = now_wall_s + self.period_s
        else:
            self._next_wall_s += self.period_s
        return [heartbeat_message(fields)]

    def next_due_wall_s(self) -> float | None:
        """Wall time of the next HEARTBEAT (None before the first)."""
        return self._next_wall_s

    def statustext(self, severity: int, text: str) -> list[mavlink.MAVLink_statustext_message]:
        """Encode ``text`` as one STATUSTEXT, or as chunks when it is longer than 50 characters.

        Non-ASCII characters are replaced by ``?`` (the field is a C char array).
        """
        raw = text.encode("ascii", errors="replace")
        if not 0 <= severity <= 7:
            raise ValueError(f"STATUSTEXT severity must be 0..7, got {severity!r}")
        if len(raw) <= STATUSTEXT_LEN:
            return [mavlink.MAVLink_statustext_message(severity, raw, 0, 0)]
        self._chunk_id = self._chunk_id % 0xFFFF + 1
        chunks = [raw[i : i + STATUSTEXT_LEN] for i in range(0, len(raw), STATUSTEXT_LEN)]
        if len(chunks[-1]) == STATUSTEXT_LEN:
            chunks.append(b"")  # the terminating NUL needs a chunk of its own
        return [
            mavlink.MAVLink_statustext_message(severity, chunk, self._chunk_id, seq)
            for seq, chunk in enumerate(chunks)
        ]
