"""Hand-written MAVLink 2 framing for the hot messages of a lockstep cycle.

Every control period the autopilot side packs LOCAL_POSITION_NED, ATTITUDE,
ATTITUDE_QUATERNION and GLOBAL_POSITION_INT for every aircraft and the companion side decodes
them; the companion packs one SET_ATTITUDE_TARGET per aircraft and the autopilot side decodes
it. pymavlink spends most of its time on generic bookkeeping around those few bytes; here each
of them is one precompiled ``struct.Struct`` and two ``fastcrc`` calls, in both directions.

The frames are byte-identical to pymavlink's MAVLink 2 output (the same wire order of fields,
trailing zero bytes of the payload cut to at least one byte, CRC-16/MCRF4XX over header and
payload with the message's CRC extra), and the messages decoded here are real pymavlink message
objects equal to what ``MAVLink.decode`` builds (same fields, header, raw frame and CRC).
Everything else, and every frame this module does not decode itself (signed frames, MAVLink 1,
bad CRC, unknown ids, garbage, a truncated tail), is left to pymavlink: :func:`split` hands
those bytes back whole, cut only at the frame boundaries pymavlink's own parser would find.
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

# Payloads in wire order (fields sorted by type size, as MAVLink serialises them). For the four
# telemetry messages pymavlink's constructors take the fields in this same order.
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


def _set_attitude_target(m: Any) -> bytes:
    q = m.q
    return _SET_ATTITUDE_TARGET.pack(
        m.time_boot_ms, q[0], q[1], q[2], q[3], m.body_roll_rate, m.body_pitch_rate,
        m.body_yaw_rate, m.thrust, m.target_system, m.target_component, m.type_mask,
    )  # fmt: skip


#: message class → (payload packer, message id (all below 2**16), CRC extra as one byte)
_ENCODERS: dict[type, tuple[Callable[[Any], bytes], int, bytes]] = {
    cls: (pack, cls.id, bytes((cls.crc_extra,)))
    for cls, pack in (
        (mavlink.MAVLink_local_position_ned_message, _local_position_ned),
        (mavlink.MAVLink_attitude_message, _attitude),
        (mavlink.MAVLink_attitude_quaternion_message, _attitude_quaternion),
        (mavlink.MAVLink_global_position_int_message, _global_position_int),
        (mavlink.MAVLink_set_attitude_target_message, _set_attitude_target),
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
    return frame + _CRC.pack(mcrf4xx(extra, mcrf4xx(frame[1:])))


def _attitude_quaternion_message(values: tuple) -> mavlink.MAVLink_message:
    *head, r0, r1, r2, r3 = values
    return mavlink.MAVLink_attitude_quaternion_message(*head, [r0, r1, r2, r3])


def _set_attitude_target_message(values: tuple) -> mavlink.MAVLink_message:
    t, q0, q1, q2, q3, rr, pr, yr, thrust, sysid, compid, mask = values
    return mavlink.MAVLink_set_attitude_target_message(
        t, sysid, compid, mask, [q0, q1, q2, q3], rr, pr, yr, thrust
    )


#: message id → (payload layout, message from the unpacked payload, CRC extra as one byte)
_DECODERS: dict[int, tuple[struct.Struct, Callable[[tuple], mavlink.MAVLink_message], bytes]] = {
    cls.id: (layout, build, bytes((cls.crc_extra,)))
    for cls, layout, build in (
        (
            mavlink.MAVLink_local_position_ned_message,
            _LOCAL_POSITION_NED,
            lambda v: mavlink.MAVLink_local_position_ned_message(*v),
        ),
        (
            mavlink.MAVLink_attitude_message,
            _ATTITUDE,
            lambda v: mavlink.MAVLink_attitude_message(*v),
        ),
        (
            mavlink.MAVLink_attitude_quaternion_message,
            _ATTITUDE_QUATERNION,
            _attitude_quaternion_message,
        ),
        (
            mavlink.MAVLink_global_position_int_message,
            _GLOBAL_POSITION_INT,
            lambda v: mavlink.MAVLink_global_position_int_message(*v),
        ),
        (
            mavlink.MAVLink_set_attitude_target_message,
            _SET_ATTITUDE_TARGET,
            _set_attitude_target_message,
        ),
    )
}


def _hot_message(data: bytes | bytearray, i: int, end: int) -> mavlink.MAVLink_message | None:
    """The message of the unsigned MAVLink 2 frame ``data[i:end]``; None if not hot or bad CRC."""
    _, mlen, _, compat, seq, sysid, compid, id_low, id_high = _HEADER.unpack_from(data, i)
    msg_id = id_low | id_high << 16
    entry = _DECODERS.get(msg_id)
    if entry is None:
        return None
    layout, build, extra = entry
    crc = mcrf4xx(extra, mcrf4xx(data[i + 1 : end - 2]))
    if crc != data[end - 2] | data[end - 1] << 8:
        return None
    if mlen >= layout.size:  # a longer payload carries extensions this dialect does not know
        values = layout.unpack_from(data, i + 10)
    else:  # MAVLink 2 cut the trailing zeros
        values = layout.unpack(data[i + 10 : end - 2] + bytes(layout.size - mlen))
    msg = build(values)
    frame = bytearray(data[i:end])
    msg._msgbuf = frame
    msg._payload = frame[6:-2]  # what pymavlink stores (it starts at byte 6)
    msg._crc = crc
    msg._header = mavlink.MAVLink_header(msg_id, 0, compat, mlen, seq, sysid, compid)
    return msg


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
        msg = _hot_message(data, i, end) if marker == _V2 and flags == 0 else None
        if msg is not None:
            if slow >= 0:
                out.append(data[slow:i])
                slow = -1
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
