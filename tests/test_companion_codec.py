"""The companion's transport: MAVLink codec (whole datagrams, batched frames, hostile bytes)
and the UDP link (one socket, locked onto its autopilot)."""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket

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
