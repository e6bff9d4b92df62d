"""TIMESYNC and PING responder (sans-IO).

Both answer at once from the emulator's simulated clock: a TIMESYNC request
(``tc1 == 0``) gets ``tc1 = t_sim`` in nanoseconds, ``ts1`` echoed and, in the MAVLink 2
extension fields, ``target_system/target_component`` = the requester; a PING request (target
0/0) is returned with the same ``seq`` and ``time_usec``, addressed to the requester. Replies to
our own requests never arrive because the emulator sends none.
"""

from __future__ import annotations

import struct

from mavwire.codec import mavlink

Sender = tuple[int, int]


class TimesyncReply(mavlink.MAVLink_timesync_message):
    """TIMESYNC with the MAVLink 2 extension fields ``target_system`` and ``target_component``.

    The pymavlink ``common`` dialect predates these extensions; extension fields do not change
    the CRC extra, so appending them keeps the frame valid for every decoder (old ones ignore
    the two bytes, MAVSDK reads them).
    """

    _with_target = struct.Struct("<qqBB")

    def __init__(self, tc1: int, ts1: int, target_system: int, target_component: int) -> None:
        super().__init__(tc1, ts1)
        self.target_system = target_system
        self.target_component = target_component

    def pack(self, mav: mavlink.MAVLink, force_mavlink1: bool = False) -> bytes:
        """Pack base fields and the two target extension bytes."""
        payload = self._with_target.pack(
            self.tc1, self.ts1, self.target_system, self.target_component
        )
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


class TimesyncService:
    """Answers TIMESYNC and PING requests; keeps no state but a reply counter."""

    handles = frozenset({mavlink.MAVLINK_MSG_ID_TIMESYNC, mavlink.MAVLINK_MSG_ID_PING})

    def __init__(self) -> None:
        self.replies = 0

    def handle(
        self, msg: mavlink.MAVLink_message, sender: Sender, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        """Reply to a TIMESYNC or PING request from ``sender`` (sysid, compid) at ``t_sim``."""
        msg_id = msg.get_msgId()
        if msg_id == mavlink.MAVLINK_MSG_ID_TIMESYNC:
            if msg.tc1 != 0:
                return []  # a reply to somebody else's request
            self.replies += 1
            return [TimesyncReply(round(now_s * 1e9), msg.ts1, sender[0], sender[1])]
        if msg_id == mavlink.MAVLINK_MSG_ID_PING:
            if msg.target_system != 0 or msg.target_component != 0:
                return []  # a reply, not a request
            self.replies += 1
            return [mavlink.MAVLink_ping_message(msg.time_usec, msg.seq, sender[0], sender[1])]
        return []
