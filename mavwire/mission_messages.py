"""MISSION_COUNT and MISSION_ACK with their MAVLink 2 ``opaque_id`` extension.

The autopilot names each stored plan with an opaque id (PX4: a checksum of the plan) and sends
it in the ACK that ends an upload and in the COUNT that starts a download, so a ground station
can tell whether the plan it holds is the one on board. pymavlink's ``common`` dialect lacks the
field; :class:`MissionAck` and :class:`MissionCount` pack it, :func:`opaque_id` reads it from a
received frame. Extension fields follow the base fields on the wire and do not enter the CRC
extra, so decoders without them simply ignore the four extra bytes.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["MissionAck", "MissionCount", "opaque_id"]

#: Bytes of the base fields before ``opaque_id``, per message id.
_BASE_LEN = {mavlink.MAVLINK_MSG_ID_MISSION_ACK: 4, mavlink.MAVLINK_MSG_ID_MISSION_COUNT: 5}
_HEADER_LEN = 10  # a MAVLink 2 header


class MissionAck(mavlink.MAVLink_mission_ack_message):
    """MISSION_ACK with the ``opaque_id`` extension."""

    _layout = struct.Struct("<BBBBI")

    def __init__(
        self,
        target_system: int,
        target_component: int,
        type: int,
        mission_type: int,
        opaque_id: int,
    ) -> None:
        super().__init__(target_system, target_component, type, mission_type)
        self.opaque_id = opaque_id

    def pack(self, mav: mavlink.MAVLink, force_mavlink1: bool = False) -> bytes:
        """Pack the base fields, ``mission_type`` and ``opaque_id``."""
        payload = self._layout.pack(
            self.target_system, self.target_component, self.type, self.mission_type, self.opaque_id
        )
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


class MissionCount(mavlink.MAVLink_mission_count_message):
    """MISSION_COUNT with the ``opaque_id`` extension."""

    _layout = struct.Struct("<HBBBI")

    def __init__(
        self,
        target_system: int,
        target_component: int,
        count: int,
        mission_type: int,
        opaque_id: int,
    ) -> None:
        super().__init__(target_system, target_component, count, mission_type)
        self.opaque_id = opaque_id

    def pack(self, mav: mavlink.MAVLink, force_mavlink1: bool = False) -> bytes:
        """Pack the base fields, ``mission_type`` and ``opaque_id``."""
        payload = self._layout.pack(
            self.count, self.target_system, self.target_component, self.mission_type, self.opaque_id
        )
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


def opaque_id(msg: mavlink.MAVLink_message) -> int:
    """The ``opaque_id`` of a received MAVLink 2 MISSION_ACK or MISSION_COUNT (0 when absent)."""
    base_len = _BASE_LEN[msg.get_msgId()]
    frame = msg.get_msgbuf()
    payload = bytes(frame[_HEADER_LEN : _HEADER_LEN + frame[1]]).ljust(base_len + 4, b"\0")
    return struct.unpack_from("<I", payload, base_len)[0]
