"""The companion's transport: MAVLink codec (whole datagrams, batched frames, hostile bytes)
and the UDP link (one socket, locked onto its autopilot)."""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v10 import common as mavlink1

from companion.codec import Codec, mavlink
from companion.link import open_link


def _autopilot_frame(msg: mavlink.MAVLink_message, sysid: int = 1) -> bytes:
    return msg.pack(mavlink.MAVLink(None, sysid, 1))


def _heartbeat() -> mavlink.MAVLink_heartbeat_message:
    return mavlink.MAVLink_heartbeat_message(1, 12, 1, 0x00060000, 4, 3)


def test_round_trip_keeps_fields_and_ids() -> None:
    sender, receiver = Codec(191, 191), Codec(1, 1)
    msg = mavlink.MAVLink_set_attitude_target_message(
        1234, 2, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.6
    )
    (decoded,) = receiver.decode(sender.encode(msg))
    assert decoded.get_type() == "SET_ATTITUDE_TARGET"
    assert (decoded.get_srcSystem(), decoded.get_srcComponent()) == (191, 191)
    assert decoded.time_boot_ms == 1234 and decoded.target_system == 2
    assert math.isclose(decoded.thrust, 0.6, rel_tol=1e-6)
    assert receiver.bad_frames == 0 and receiver.frames_in == 1


def test_sequence_number_advances_per_frame() -> None:
    sender, receiver = Codec(191, 191), Codec(1, 1)
    seqs = [receiver.decode(sender.encode(_heartbeat()))[0].get_seq() for _ in range(3)]
    assert seqs == [0, 1, 2]


def test_batched_frames_in_one_datagram_all_decode_in_order() -> None:
    lpn = mavlink.MAVLink_local_position_ned_message(500, 1.0, 2.0, -3.0, 18.0, 0.0, 0.0)
    att = mavlink.MAVLink_attitude_message(500, 0.1, 0.05, 1.2, 0.0, 0.0, 0.0)
    codec = Codec(191, 191)
    out = codec.decode(_autopilot_frame(lpn) + _autopilot_frame(att))
    assert [m.get_type() for m in out] == ["LOCAL_POSITION_NED", "ATTITUDE"]
    assert codec.bad_frames == 0


def test_garbage_bad_crc_and_truncation_are_counted_not_raised() -> None:
    codec = Codec(191, 191)
    good = _autopilot_frame(_heartbeat())
    corrupted = bytearray(good)
    corrupted[-1] ^= 0xFF  # CRC byte
    assert codec.decode(b"\x00\x01garbage") == []
    assert codec.decode(bytes(corrupted)) == []
    assert codec.decode(good[:-5]) == []  # truncated: never continued by the next datagram
    bad_before = codec.bad_frames
    assert [m.get_type() for m in codec.decode(good)] == ["HEARTBEAT"]
    assert bad_before >= 3 and codec.bad_frames == bad_before


def test_mavlink1_frames_are_dropped() -> None:
    v1 = mavlink1.MAVLink(None, 1, 1)
    frame = mavlink1.MAVLink_heartbeat_message(1, 12, 1, 0, 4, 3).pack(v1)
    codec = Codec(191, 191)
    assert codec.decode(frame) == []
    assert codec.bad_frames == 1


def test_invalid_ids_are_refused() -> None:
    with pytest.raises(ValueError, match="src_system"):
        Codec(0, 191)
    with pytest.raises(ValueError, match="src_component"):
        Codec(191, 256)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_never_raise_and_parser_recovers(data: bytes) -> None:
    codec = Codec(191, 191)
    for msg in codec.decode(data):
        assert msg.get_type() != "BAD_DATA"
    (after,) = codec.decode(_autopilot_frame(_heartbeat()))
    assert after.get_type() == "HEARTBEAT"


# ------------------------------------------------------- the hot-message fast path (fastframes)
# Out: SET_ATTITUDE_TARGET must be byte-identical to pymavlink's frame. In: the telemetry of a
# cycle must decode to the messages, and the counts, that pymavlink's parser over the whole
# datagram gives (the codec's ``_decode_slow``, which every datagram took before).

_F32 = st.floats(width=32)
_F32Z = st.one_of(st.just(0.0), _F32)  # zeros at the end of a payload are cut in MAVLink 2
_U8, _U16, _U32 = st.integers(0, 255), st.integers(0, 2**16 - 1), st.integers(0, 2**32 - 1)
_I16, _I32 = st.integers(-(2**15), 2**15 - 1), st.integers(-(2**31), 2**31 - 1)

_SETPOINT = st.builds(
    mavlink.MAVLink_set_attitude_target_message,
    _U32,
    _U8,
    _U8,
    _U8,
    st.lists(_F32Z, min_size=4, max_size=4),
    _F32Z,
    _F32Z,
    _F32Z,
    _F32Z,
)
_TELEMETRY = st.one_of(
    st.builds(mavlink.MAVLink_local_position_ned_message, _U32, *[_F32Z] * 6),
    st.builds(mavlink.MAVLink_attitude_message, _U32, *[_F32Z] * 6),
    st.builds(
        mavlink.MAVLink_attitude_quaternion_message,
        _U32,
        *[_F32Z] * 7,
        st.lists(_F32Z, min_size=4, max_size=4),
    ),
    st.builds(
        mavlink.MAVLink_global_position_int_message,
        _U32,
        _I32,
        _I32,
        _I32,
        _I32,
        _I16,
        _I16,
        _I16,
        _U16,
    ),
)


def _pymavlink(sysid: int = 1, compid: int = 1, seq: int = 0) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.seq = seq
    return mav


def _exact(value: object) -> object:
    if isinstance(value, float):
        return struct.pack("<d", value)  # NaN-safe, bit-exact
    if isinstance(value, (list, tuple)):
        return (type(value), [_exact(v) for v in value])  # list vs tuple matters too
    return value


def _state(msg: mavlink.MAVLink_message) -> tuple:
    attrs = {k: _exact(v) for k, v in vars(msg).items() if k != "_header"}
    return type(msg), attrs, vars(msg.get_header())


def _decodes_like_pymavlink(datagram: bytes) -> list[mavlink.MAVLink_message]:
    fast, ref = Codec(191, 191), Codec(191, 191)
    got = fast.decode(datagram)
    want: list[mavlink.MAVLink_message] = []
    ref._decode_slow(datagram, want)
    assert [_state(m) for m in got] == [_state(m) for m in want]
    assert (fast.bad_frames, fast.frames_in) == (ref.bad_frames, len(want))
    return got


@settings(max_examples=400, deadline=None)
@given(_SETPOINT, st.integers(1, 255), st.integers(1, 255), _U8)
def test_setpoint_frame_is_byte_identical_to_pymavlink(msg, sysid, compid, seq) -> None:
    codec = Codec(sysid, compid)
    codec._mav.seq = seq
    assert codec.encode(msg) == msg.pack(_pymavlink(sysid, compid, seq))


def test_setpoint_that_does_not_fit_fails_as_in_pymavlink() -> None:
    msg = mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 256, [1, 0, 0, 0], 0, 0, 0, 0.5)
    with pytest.raises(struct.error):
        msg.pack(_pymavlink())
    with pytest.raises(struct.error):
        Codec(191, 191).encode(msg)


def test_signed_link_encodes_through_pymavlink() -> None:
    codec, ref = Codec(191, 191), _pymavlink(191, 191)
    for mav in (codec._mav, ref):
        mav.signing.secret_key = bytes(range(32))
        mav.signing.sign_outgoing = True
    msg = mavlink.MAVLink_set_attitude_target_message(9, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.4)
    assert codec.encode(msg) == msg.pack(ref)


@settings(max_examples=400, deadline=None)
@given(_TELEMETRY, st.integers(1, 255), _U8, _U8)
def test_telemetry_decodes_exactly_as_pymavlink(msg, sysid, compid, seq) -> None:
    (got,) = _decodes_like_pymavlink(msg.pack(_pymavlink(sysid, compid, seq)))
    assert got.get_type() == msg.get_type()


@settings(max_examples=200, deadline=None)
@given(_TELEMETRY, st.binary(max_size=16), _U8)
def test_longer_payload_and_compat_flags_decode_as_pymavlink(msg, extension, compat) -> None:
    body = bytearray(msg.pack(_pymavlink())[:-2]) + extension
    body[1], body[3] = len(body) - 10, compat
    crc = mavlink._x25crc_slow(bytes(body[1:]) + bytes((msg.crc_extra,)))
    (got,) = _decodes_like_pymavlink(bytes(body) + struct.pack("<H", crc.crc))
    assert got.get_header().compat_flags == compat


def _signed(msg: mavlink.MAVLink_message) -> bytes:
    mav = _pymavlink(3, 1, 9)
    mav.signing.secret_key = bytes(32)
    mav.signing.sign_outgoing = True
    return msg.pack(mav)


_OTHER = [
    mavlink.MAVLink_heartbeat_message(1, 12, 1, 0x00060000, 4, 3).pack(_pymavlink()),
    mavlink.MAVLink_sys_status_message(1, 1, 1, 150, 12600, -1, 100, 0, 0, 0, 0, 0, 0).pack(
        _pymavlink()
    ),
    mavlink1.MAVLink_heartbeat_message(1, 12, 1, 0, 4, 3).pack(mavlink1.MAVLink(None, 1, 1)),
]
_PART = st.one_of(
    _TELEMETRY.map(lambda m: m.pack(_pymavlink())),
    _TELEMETRY.map(_signed),
    _TELEMETRY.map(lambda m: m.pack(_pymavlink())[:-2] + b"\x00\x00"),  # (almost always) bad CRC
    st.sampled_from(_OTHER),
    st.binary(min_size=1, max_size=12),
)


@settings(max_examples=400, deadline=None)
@given(st.lists(_PART, max_size=8), st.integers(0, 30))
def test_mixed_batches_decode_exactly_as_pymavlink(parts, cut) -> None:
    datagram = b"".join(parts)
    _decodes_like_pymavlink(datagram)
    _decodes_like_pymavlink(datagram[: max(0, len(datagram) - cut)])


@settings(max_examples=400, deadline=None)
@given(st.lists(_TELEMETRY, min_size=1, max_size=5), st.data())
def test_bit_flips_are_accepted_or_rejected_as_pymavlink_does(msgs, data) -> None:
    mav = _pymavlink(1, 1)
    frames = []
    for msg in msgs:
        frames.append(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    datagram = bytearray(b"".join(frames[:1] + _OTHER[:1] + frames[1:]))
    bit = data.draw(st.integers(0, 8 * len(datagram) - 1))
    datagram[bit // 8] ^= 1 << (bit % 8)
    _decodes_like_pymavlink(bytes(datagram))


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200), _TELEMETRY)
def test_random_bytes_around_telemetry_decode_as_pymavlink(blob, msg) -> None:
    _decodes_like_pymavlink(blob)
    _decodes_like_pymavlink(blob + msg.pack(_pymavlink()) + blob)


# --------------------------------------------------------------------------- the UDP link


def test_link_locks_onto_first_autopilot_and_replies_to_its_address() -> None:
    """One socket per link: it learns the autopilot from its HEARTBEAT and answers that address.

    A ground station's HEARTBEAT does not lock the link, another system's messages are dropped,
    and nothing can be sent before the autopilot is known.
    """

    async def scenario() -> None:
        loop = asyncio.get_running_loop()
        received: list[tuple[int, str]] = []
        link = await open_link(
            0, "127.0.0.1", 0, Codec(191, 191), lambda i, m: received.append((i, m.get_type()))
        )
        autopilot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        autopilot.bind(("127.0.0.1", 0))
        autopilot.setblocking(False)
        stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stranger.bind(("127.0.0.1", 0))
        try:
            assert not link.send(_heartbeat()) and link.unsent == 1
            target = ("127.0.0.1", link.local_port)
            gcs_beat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
            stranger.sendto(gcs_beat.pack(mavlink.MAVLink(None, 255, 190)), target)
            autopilot.sendto(_autopilot_frame(_heartbeat(), sysid=2), target)
            stranger.sendto(_autopilot_frame(_heartbeat(), sysid=7), target)
            deadline = loop.time() + 10.0
            while link.foreign < 2 or not received:
                assert loop.time() < deadline, "datagrams did not arrive"
                await asyncio.sleep(0.01)
            assert link.target_system == 2
            assert link.peer == autopilot.getsockname()
            assert received == [(0, "HEARTBEAT")]
            assert link.send(
                mavlink.MAVLink_command_long_message(2, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
            )
            data = b""
            while not data:
                assert loop.time() < deadline, "the reply did not reach the autopilot"
                with contextlib.suppress(BlockingIOError):
                    data = autopilot.recv(2048)
                await asyncio.sleep(0.01)
            (msg,) = Codec(2, 1).decode(data)
            assert msg.get_type() == "COMMAND_LONG" and msg.get_srcSystem() == 191
        finally:
            link.close()
            autopilot.close()
            stranger.close()

    asyncio.run(scenario())
