"""A ``struct`` + ``fastcrc`` codec for the companion's per-cycle MAVLink 2 traffic.

Each control cycle the companion receives, per aircraft, one telemetry datagram that carries
LOCAL_POSITION_NED and ATTITUDE (plus ATTITUDE_QUATERNION and GLOBAL_POSITION_INT, streamed at
the same rate) and sends one SET_ATTITUDE_TARGET. For those messages this module replaces
pymavlink's generic packing and parsing with one precompiled ``struct.Struct`` each.

It is exact, not approximate: :func:`encode` returns the bytes ``msg.pack(mav)`` returns (wire
field order, trailing zeros of the payload cut to at least one byte, CRC-16/MCRF4XX with the
message's CRC extra), and :func:`split` returns pymavlink message objects equal, attribute for
attribute, to those pymavlink's parser builds. Any frame it does not take itself (other
messages, signed or MAVLink 1 frames, bad checksums, garbage, a cut-off tail) comes back as raw
bytes, sliced at the frame boundaries pymavlink would find, for pymavlink to judge.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink

__all__ = ["encode", "split"]

_STX_V2, _STX_V1 = 0xFD, 0xFE
_FRAME_HEAD = struct.Struct("<BBBBBBBHB")  # stx, len, incompat, compat, seq, sysid, compid, id
_CHECKSUM = struct.Struct("<H")
_IFLAG_SIGNED = 0x01
_SIGNATURE_BYTES = 13

_SET_ATTITUDE_TARGET = struct.Struct("<I4fffffBBB")
_SET_ATTITUDE_TARGET_ID = mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
_SET_ATTITUDE_TARGET_EXTRA = bytes((mavlink.MAVLink_set_attitude_target_message.crc_extra,))


def encode(msg: mavlink.MAVLink_message, seq: int, sysid: int, compid: int) -> bytes | None:
    """The unsigned MAVLink 2 frame of a SET_ATTITUDE_TARGET, or None for any other message.

    Byte for byte what ``msg.pack(mav)`` gives with these ids and sequence number and signing
    off; a value that does not fit its field raises ``struct``'s error, as in pymavlink.
    """
    if type(msg) is not mavlink.MAVLink_set_attitude_target_message:
        return None
    q = msg.q
    payload = _SET_ATTITUDE_TARGET.pack(
        msg.time_boot_ms, q[0], q[1], q[2], q[3], msg.body_roll_rate, msg.body_pitch_rate,
        msg.body_yaw_rate, msg.thrust, msg.target_system, msg.target_component, msg.type_mask,
    ).rstrip(b"\0") or b"\0"  # fmt: skip
    head = _FRAME_HEAD.pack(
        _STX_V2, len(payload), 0, 0, seq, sysid, compid, _SET_ATTITUDE_TARGET_ID, 0
    )
    frame = head + payload
    crc = mcrf4xx(_SET_ATTITUDE_TARGET_EXTRA, mcrf4xx(frame[1:]))
    return frame + _CHECKSUM.pack(crc)


# Telemetry payloads, fields in wire order; pymavlink's constructors take them in definition
# order, which for these four messages is the same order.
_SEVEN = struct.Struct("<Iffffff")  # LOCAL_POSITION_NED and ATTITUDE
_ATTITUDE_QUATERNION = struct.Struct("<Ifffffff4f")
_GLOBAL_POSITION_INT = struct.Struct("<IiiiihhhH")


def _attitude_quaternion(fields: tuple) -> mavlink.MAVLink_message:
    *head, r0, r1, r2, r3 = fields
    return mavlink.MAVLink_attitude_quaternion_message(*head, [r0, r1, r2, r3])


#: message id → (payload layout, message from the unpacked payload, CRC extra byte)
_DECODERS: dict[int, tuple[struct.Struct, Callable[[tuple], Any], bytes]] = {
    cls.id: (layout, build, bytes((cls.crc_extra,)))
    for cls, layout, build in (
        (
            mavlink.MAVLink_local_position_ned_message,
            _SEVEN,
            lambda f: mavlink.MAVLink_local_position_ned_message(*f),
        ),
        (mavlink.MAVLink_attitude_message, _SEVEN, lambda f: mavlink.MAVLink_attitude_message(*f)),
        (mavlink.MAVLink_attitude_quaternion_message, _ATTITUDE_QUATERNION, _attitude_quaternion),
        (
            mavlink.MAVLink_global_position_int_message,
            _GLOBAL_POSITION_INT,
            lambda f: mavlink.MAVLink_global_position_int_message(*f),
        ),
    )
}


def _decode_frame(data: bytes | bytearray, pos: int, end: int) -> Any:
    """Message of the unsigned MAVLink 2 frame at ``data[pos:end]``, or None (not hot, bad CRC)."""
    _, mlen, _, compat, seq, sysid, compid, id_lo, id_hi = _FRAME_HEAD.unpack_from(data, pos)
    msg_id = id_lo | id_hi << 16
    entry = _DECODERS.get(msg_id)
    if entry is None:
        return None
    layout, build, extra = entry
    crc = mcrf4xx(extra, mcrf4xx(data[pos + 1 : end - 2]))
    if crc != data[end - 2] | data[end - 1] << 8:
        return None
    if mlen < layout.size:  # trailing zeros were cut: put them back
        fields = layout.unpack(data[pos + 10 : end - 2] + bytes(layout.size - mlen))
    else:  # full size, or longer with extension fields this dialect lacks (ignored)
        fields = layout.unpack_from(data, pos + 10)
    msg = build(fields)
    raw = bytearray(data[pos:end])
    msg._msgbuf = raw
    msg._payload = raw[6:-2]  # pymavlink's slice of a received frame
    msg._crc = crc
    msg._header = mavlink.MAVLink_header(msg_id, 0, compat, mlen, seq, sysid, compid)
    return msg


def _frame_end(data: bytes | bytearray, start: int, n: int) -> int:
    """Index just past the frame pymavlink would read at ``start`` (a marker), or -1 if cut."""
    if start + 3 > n:
        return -1
    if data[start] == _STX_V1:
        end = start + data[start + 1] + 8
    else:
        signed = data[start + 2] & _IFLAG_SIGNED
        end = start + data[start + 1] + 12 + (_SIGNATURE_BYTES if signed else 0)
    return end if end <= n else -1


def _next_marker(data: bytes | bytearray, start: int, n: int) -> int:
    found = [j for j in (data.find(b"\xfd", start), data.find(b"\xfe", start)) if j >= 0]
    return min(found) if found else n


def split(data: bytes | bytearray) -> list[Any]:
    """Decode one datagram's hot frames; return the rest as slices for pymavlink.

    Returns
    -------
    list
        In order: a pymavlink message for every unsigned, well-checksummed MAVLink 2 frame of a
        hot message, and a slice of ``data`` for every stretch in between. Slices begin and end
        where pymavlink's parser begins frames, so parsing each on its own yields what parsing
        the whole datagram yields for those bytes.
    """
    out: list[Any] = []
    n = len(data)
    pos = 0
    pending = -1  # where bytes for pymavlink began, -1 when there are none
    while pos < n:
        if data[pos] != _STX_V2 and data[pos] != _STX_V1:
            pending = pos if pending < 0 else pending
            pos = _next_marker(data, pos, n)
            continue
        end = _frame_end(data, pos, n)
        if end < 0:
            break  # cut off: pymavlink keeps it pending and the codec counts it
        msg = _decode_frame(data, pos, end) if data[pos] == _STX_V2 and data[pos + 2] == 0 else None
        if msg is not None:
            if pending >= 0:
                out.append(data[pending:pos])
                pending = -1
            out.append(msg)
            pos = end
            continue
        pending = pos if pending < 0 else pending
        pos = end
    if pending < 0 and pos < n:
        pending = pos
    if pending >= 0:
        out.append(data[pending:])
    return out
