"""The companion's MAVLink codec: whole datagrams, batched frames, hostile bytes."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v10 import common as mavlink1

from companion.codec import Codec, mavlink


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
