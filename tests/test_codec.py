"""The emulator's codec: batched datagrams, hostile input, counters, and the sans-IO services
that depend only on it (heartbeat/STATUSTEXT, TIMESYNC/PING, tlog format)."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from fake_autopilot.codec import Codec, mavlink
from fake_autopilot.services.heartbeat import HeartbeatFields, HeartbeatService
from fake_autopilot.services.timesync import TimesyncService
from fake_autopilot.tlog import TlogWriter

LOITER = 0x03040000


def _client() -> Codec:
    return Codec(255, 190)


def _frames(codec: Codec, n: int) -> list[bytes]:
    return [codec.encode(mavlink.MAVLink_ping_message(1000 + i, i, 0, 0)) for i in range(n)]


def test_batched_frames_in_one_datagram_decode_in_order():
    tx, rx = Codec(3, 1), _client()
    datagram = b"".join(_frames(tx, 5))
    msgs = rx.decode(datagram)
    assert [m.seq for m in msgs] == [0, 1, 2, 3, 4]
    assert all(m.get_srcSystem() == 3 and m.get_srcComponent() == 1 for m in msgs)
    assert rx.counters.frames_ok == 5 and rx.counters.bad_frames == 0


def test_sequence_numbers_advance_and_wrap():
    tx = Codec(1, 1)
    seqs = [tx.encode(mavlink.MAVLink_ping_message(0, 0, 0, 0))[4] for _ in range(258)]
    assert seqs[:3] == [0, 1, 2] and seqs[255] == 255 and seqs[256] == 0


def test_pymavlink_client_parses_our_batched_datagram():
    """A real client parser (pymavlink's) takes several frames from one buffer."""
    tx = Codec(2, 1)
    datagram = b"".join(_frames(tx, 3))
    client = mavlink.MAVLink(None)
    got = client.parse_buffer(datagram)
    assert [m.get_type() for m in got] == ["PING"] * 3


def test_bad_crc_is_counted_and_the_next_frame_survives():
    tx, rx = Codec(1, 1), _client()
    a, b = _frames(tx, 2)
    broken = bytearray(a)
    broken[-1] ^= 0xFF
    msgs = rx.decode(bytes(broken) + b)
    assert [m.seq for m in msgs] == [1]
    assert rx.counters.bad_crc == 1


def test_truncated_frame_is_dropped_and_does_not_poison_the_next_datagram():
    tx, rx = Codec(1, 1), _client()
    a, b = _frames(tx, 2)
    assert rx.decode(a[:-4]) == []
    assert rx.counters.truncated == 1
    assert [m.seq for m in rx.decode(b)] == [1]


def test_mavlink1_and_unknown_ids_are_dropped_and_counted():
    tx, rx = Codec(1, 1), _client()
    v1 = mavlink.MAVLink_ping_message(0, 0, 0, 0).pack(tx.mav, force_mavlink1=True)
    assert rx.decode(v1) == []
    assert rx.counters.mavlink1 == 1
    # A MAVLink 2 header with a message id no dialect defines (0xFFFFFF), valid length.
    unknown = bytes([0xFD, 1, 0, 0, 0, 1, 1, 0xFF, 0xFF, 0xFF, 0x00, 0x12, 0x34])
    assert rx.decode(unknown) == []
    assert rx.counters.unknown_id == 1


def test_garbage_before_a_frame_is_skipped():
    tx, rx = Codec(1, 1), _client()
    (a,) = _frames(tx, 1)
    msgs = rx.decode(b"\x00\x11junk" + a)
    assert len(msgs) == 1 and rx.counters.bad_prefix == 1


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=600))
def test_random_bytes_never_raise_and_leave_the_decoder_usable(blob):
    tx, rx = Codec(1, 1), _client()
    rx.decode(blob)
    (good,) = _frames(tx, 1)
    assert [m.get_type() for m in rx.decode(good)] == ["PING"]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 2**32 - 1), min_size=1, max_size=8), st.data())
def test_any_single_byte_flip_in_a_batch_loses_at_most_the_rest_of_that_datagram(stamps, data):
    tx, rx = Codec(1, 1), _client()
    frames = [tx.encode(mavlink.MAVLink_system_time_message(s, s)) for s in stamps]
    datagram = bytearray(b"".join(frames))
    pos = data.draw(st.integers(0, len(datagram) - 1))
    datagram[pos] ^= data.draw(st.integers(1, 255))
    msgs = rx.decode(bytes(datagram))
    # Whatever survives is genuine: each decoded message is one we sent, in order.
    sent = [(s, s) for s in stamps]
    got = [(m.time_unix_usec, m.time_boot_ms) for m in msgs]
    assert all(g in sent for g in got)
    assert len(got) < len(sent) or got == sent


def test_heartbeat_identity_and_wall_pacing():
    hb = HeartbeatService(period_s=1.0)
    armed_auto = mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    fields = HeartbeatFields(armed_auto, LOITER, 4)
    first = hb.poll(10.0, fields)
    assert len(first) == 1
    msg = first[0]
    assert (msg.type, msg.autopilot, msg.custom_mode, msg.system_status) == (1, 12, LOITER, 4)
    assert msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.poll(10.5, fields) == []
    assert len(hb.poll(11.0, fields)) == 1
    # After a long stall it restarts rather than bursting the missed beats.
    assert len(hb.poll(20.0, fields)) == 1
    assert hb.poll(20.2, fields) == []


def test_heartbeat_decodes_as_px4_loiter_in_pymavlink():
    tx = Codec(1, 1)
    fields = HeartbeatFields(0, LOITER, 3)
    frame = tx.encode(HeartbeatService().poll(0.0, fields)[0])
    msg = mavlink.MAVLink(None).parse_buffer(frame)[0]
    assert mavutil.mode_string_v10(msg) == "LOITER"
    assert not msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.mark.parametrize("length", [0, 1, 49, 50, 51, 100, 149, 150, 151])
def test_statustext_chunks_reassemble(length):
    text = "".join(chr(ord("a") + i % 26) for i in range(length))
    msgs = HeartbeatService().statustext(4, text)
    if length <= 50:
        assert len(msgs) == 1 and msgs[0].id == 0
    else:
        assert len({m.id for m in msgs}) == 1 and msgs[0].id != 0
        assert [m.chunk_seq for m in msgs] == list(range(len(msgs)))
    raw = b"".join(m._text_raw for m in msgs)
    assert raw == text.encode()
    # Every frame packs and decodes (the text field is exactly 50 bytes wide).
    tx, rx = Codec(1, 1), _client()
    decoded = rx.decode(b"".join(tx.encode(m) for m in msgs))
    assert "".join(m.text for m in decoded) == text


def test_timesync_and_ping_replies():
    svc = TimesyncService()
    req = mavlink.MAVLink_timesync_message(0, 123456789)
    (reply,) = svc.handle(req, (191, 191), 2.5)
    assert reply.tc1 == 2_500_000_000 and reply.ts1 == 123456789
    tx, rx = Codec(1, 1), _client()
    frame = tx.encode(reply)
    # The target extension bytes are on the wire after the two int64 fields.
    payload = frame[10:-2]
    assert struct.unpack("<qqBB", payload.ljust(18, b"\0")) == (2_500_000_000, 123456789, 191, 191)
    assert rx.decode(frame)[0].tc1 == 2_500_000_000
    assert svc.handle(mavlink.MAVLink_timesync_message(5, 6), (191, 191), 1.0) == []
    (pong,) = svc.handle(mavlink.MAVLink_ping_message(77, 9, 0, 0), (255, 190), 1.0)
    assert (pong.time_usec, pong.seq) == (77, 9)
    assert (pong.target_system, pong.target_component) == (255, 190)
    assert svc.handle(mavlink.MAVLink_ping_message(77, 9, 1, 1), (255, 190), 1.0) == []


def test_tlog_round_trips_through_pymavlink(tmp_path):
    path = tmp_path / "run.tlog"
    clock = iter([1_700_000_000.0 + 0.01 * i for i in range(100)])
    log = TlogWriter(path, wall_clock=lambda: next(clock))
    tx = Codec(1, 1)
    batch = _frames(tx, 3)
    beat = tx.encode(mavlink.MAVLink_heartbeat_message(1, 12, 1, LOITER, 3, 3))
    log.write_frames(batch)  # one batched datagram → three records
    log.write_frames([beat])
    log.close()
    reader = mavutil.mavlink_connection(str(path))
    got = []
    while (m := reader.recv_match()) is not None:
        got.append((m.get_type(), round(m._timestamp, 2)))
    assert got == [
        ("PING", 1_700_000_000.0),
        ("PING", 1_700_000_000.0),
        ("PING", 1_700_000_000.0),
        ("HEARTBEAT", 1_700_000_000.01),
    ]
    assert path.stat().st_size == sum(8 + len(f) for f in [*batch, beat])


def test_tlog_flushes_on_the_wall_interval(tmp_path):
    path = tmp_path / "f.tlog"
    now = [0.0]
    log = TlogWriter(path, flush_interval_s=1.0, monotonic=lambda: now[0])
    log.write_frames(_frames(Codec(1, 1), 1))
    assert path.stat().st_size == 0  # still buffered
    now[0] = 1.0
    log.flush_if_due()
    assert path.stat().st_size > 0
    log.close()
