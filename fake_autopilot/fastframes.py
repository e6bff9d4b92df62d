"""Hand-written MAVLink 2 framing for the emulator's hot messages of a lockstep cycle.

Every control period the emulator packs LOCAL_POSITION_NED, ATTITUDE, ATTITUDE_QUATERNION and
GLOBAL_POSITION_INT for every aircraft and unpacks one SET_ATTITUDE_TARGET per aircraft.
pymavlink spends most of its time on generic bookkeeping around those few bytes; here each of
them is one precompiled ``struct.Struct`` and two ``fastcrc`` calls.

The frames are byte-identical to pymavlink's MAVLink 2 output (the same wire order of fields,
trailing zero bytes of the payload cut, CRC-16/MCRF4XX over header and payload with the
message's CRC extra), and the messages decoded here are real pymavlink message objects equal to
what ``MAVLink.decode`` builds (same fields, header, raw frame and CRC). Everything else, and
every frame this module does not decode itself (signed frames, MAVLink 1, bad CRC, unknown ids,
garbage, a truncated tail), is left to pymavlink: :func:`split` hands those bytes back whole, cut
only at the frame boundaries pymavlink's own parser would find.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import common as mavlink

__all__ = ["encode", "split"]

_V2 = 0xFD
_V1 = 0xFE
_HEADER = struct.Struct("<BBBBBBBHB")  # marker, len, incompat, compat, seq, sys, comp, id (24 bit)
_CRC = struct.Struct("<H")
_SIGNED = 0x01  # incompat flag: a 13-byte signature follows the checksum
_SIGNATURE_LEN = 13

# Payloads in wire order (fields sorted by type size, as MAVLink serialises them).
_LOCAL_POSITION_NED = struct.Struct("<Iffffff")  # time_boot_ms, x, y, z, vx, vy, vz
_ATTITUDE = struct.Struct("<Iffffff")  # time_boot_ms, roll, pitch, yaw, roll/pitch/yaw speed
_ATTITUDE_QUATERNION = struct.Struct("<Ifffffff4f")  # ..., q1..q4, rates, repr_offset_q
_GLOBAL_POSITION_INT = struct.Struct("<IiiiihhhH")  # ..., lat, lon, alt, rel_alt, v, hdg
_SET_ATTITUDE_TARGET = struct.Struct("<I4fffffBBB")  # ..., q, rates, thrust, target, mask


def _local_position_ned(m: Any) -> bytes:
    return _LOCAL_POSITION_NED.pack(m.time_boot_ms, m.x, m.y, m.z, m.vx, m.vy, m.vz)


def _attitude(m: Any) -> bytes:
    return _ATTITUDE.pack(
        m.time_boot_ms, m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed
    )


def _attitude_quaternion(m: Any) -> bytes:
    r = m.repr_offset_q
    return _ATTITUDE_QUATERNION.pack(
        m.time_boot_ms, m.q1, m.q2, m.q3, m.q4, m.rollspeed, m.pitchspeed, m.yawspeed,
        r[0], r[1], r[2], r[3],
    )  # fmt: skip


def _global_position_int(m: Any) -> bytes:
    return _GLOBAL_POSITION_INT.pack(
        m.time_boot_ms, m.lat, m.lon, m.alt, m.relative_alt, m.vx, m.vy, m.vz, m.hdg
    )


#: message class → (payload packer, header id bytes, CRC extra as one byte)
_ENCODERS: dict[type, tuple[Callable[[Any], bytes], int, bytes]] = {
    cls: (pack, cls.id, bytes((cls.crc_extra,)))
    for cls, pack in (
        (mavlink.MAVLink_local_position_ned_message, _local_position_ned),
        (mavlink.MAVLink_attitude_message, _attitude),
        (mavlink.MAVLink_attitude_quaternion_message, _attitude_quaternion),
        (mavlink.MAVLink_global_position_int_message, _global_position_int),
    )
}


def encode(msg: mavlink.MAVLink_message, seq: int, sysid: int, compid: int) -> bytes | None:
    """The unsigned MAVLink 2 frame of ``msg`` if it is a hot message, else None.

    Identical to ``msg.pack(mav)`` for a ``mav`` with these ids and sequence number and no
    signing (it raises what ``struct`` raises for a value that does not fit its field, as
    pymavlink does). Unlike ``pack`` it leaves ``msg`` untouched.
    """
    entry = _ENCODERS.get(type(msg))
    if entry is None:
        return None
    pack, msg_id, extra = entry
    payload = pack(msg).rstrip(b"\0") or b"\0"  # MAVLink 2 cuts trailing zeros, keeps one byte
    frame = _HEADER.pack(_V2, len(payload), 0, 0, seq, sysid, compid, msg_id, 0) + payload
    return frame + _CRC.pack(mcrf4xx(extra, mcrf4xx(frame[1:], 0xFFFF)))


def _set_attitude_target(payload: bytes) -> mavlink.MAVLink_message:
    t, q0, q1, q2, q3, rr, pr, yr, thrust, sysid, compid, mask = _SET_ATTITUDE_TARGET.unpack(
        payload
    )
    return mavlink.MAVLink_set_attitude_target_message(
        t, sysid, compid, mask, [q0, q1, q2, q3], rr, pr, yr, thrust
    )


#: message id → (builder from the full-size payload, payload size, CRC extra as one byte)
_DECODERS: dict[int, tuple[Callable[[bytes], mavlink.MAVLink_message], int, bytes]] = {
    mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: (
        _set_attitude_target,
        _SET_ATTITUDE_TARGET.size,
        bytes((mavlink.MAVLink_set_attitude_target_message.crc_extra,)),
    ),
}


def split(data: bytes | bytearray) -> list[mavlink.MAVLink_message | bytes | bytearray]:
    """Decode the hot frames of one datagram; hand everything else back as raw bytes.

    Parameters
    ----------
    data : bytes or bytearray
        One datagram: MAVLink frames back to back, possibly with garbage between them.

    Returns
    -------
    list
        In datagram order: a decoded message for every unsigned MAVLink 2 hot frame with a good
        checksum, and a slice of ``data`` for each run of anything else. A slice is cut exactly
        where pymavlink's parser would start a frame, so parsing each slice on its own gives
        what parsing the whole datagram would have given for those bytes.
    """
    out: list[mavlink.MAVLink_message | bytes | bytearray] = []
    n = len(data)
    i = 0
    slow = -1  # start of the pending chunk for pymavlink, -1: none
    while i < n:
        marker = data[i]
        if marker != _V2 and marker != _V1:
            # A bad-prefix run ends at the next start-of-frame marker (or the end).
            nexts = [j for j in (data.find(b"\xfd", i), data.find(b"\xfe", i)) if j >= 0]
            if slow < 0:
                slow = i
            i = min(nexts) if nexts else n
            continue
        if i + 3 > n:
            break  # a tail too short for a length byte: pymavlink counts it truncated
        mlen, flags = data[i + 1], data[i + 2]
        if marker == _V1:
            end = i + mlen + 8
        else:
            end = i + mlen + 12 + (_SIGNATURE_LEN if flags & _SIGNED else 0)
        if end > n:
            break
        msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16 if marker == _V2 else -1
        entry = _DECODERS.get(msg_id) if flags == 0 else None
        if entry is not None:
            build, size, extra = entry
            body = data[i + 1 : end - 2]
            crc = data[end - 2] | data[end - 1] << 8
            if mcrf4xx(extra, mcrf4xx(body, 0xFFFF)) == crc:
                if slow >= 0:
                    out.append(data[slow:i])
                    slow = -1
                frame = bytearray(data[i:end])
                payload = data[i + 10 : end - 2]
                payload = payload + bytes(size - mlen) if mlen < size else payload[:size]
                msg = build(payload)
                msg._msgbuf = frame
                msg._payload = frame[6:-2]  # what pymavlink stores (it starts at byte 6)
                msg._crc = crc
                msg._header = mavlink.MAVLink_header(
                    msg_id, 0, data[i + 3], mlen, data[i + 4], data[i + 5], data[i + 6]
                )
                out.append(msg)
                i = end
                continue
        if slow < 0:
            slow = i
        i = end
    if slow < 0 and i < n:
        slow = i
    if slow >= 0:
        out.append(data[slow:])
    return out
