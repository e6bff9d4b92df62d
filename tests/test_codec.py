"""The shared codec (batched datagrams, hostile input, counters, the hot-message fast path in
both directions) and the emulator shell's sans-IO services: heartbeat/STATUSTEXT, TIMESYNC/PING,
telemetry streams, and the tlog format."""

from __future__ import annotations

import dataclasses
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from fake_autopilot.link import MAX_PEERS, Link
from fake_autopilot.services.heartbeat import HeartbeatFields, HeartbeatService
from fake_autopilot.services.telemetry import (
    DEFAULT_RATES_HZ,
    AttitudeTarget,
    TelemetryService,
    VehicleSample,
)
from fake_autopilot.services.timesync import TimesyncService
from fake_autopilot.tlog import TlogWriter
from fake_autopilot.world import Home
from mavwire.codec import Codec, DecodeCounters, mavlink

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


def test_invalid_ids_are_refused():
    with pytest.raises(ValueError, match="src_system"):
        Codec(0, 191)
    with pytest.raises(ValueError, match="src_component"):
        Codec(191, 256)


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
    log = TlogWriter(path, clock=lambda: next(clock))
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


# --------------------------------------------------------------------------- telemetry (pure)

HOME = Home(47.397742, 8.545594, 488.0)
SAMPLE = VehicleSample(
    pos_ned_m=(10.0, -5.0, -100.0),
    vel_ned_m_s=(17.0, 3.0, -0.5),
    lat_deg=47.3978,
    lon_deg=8.5455,
    alt_amsl_m=588.0,
    roll_rad=0.2,
    pitch_rad=0.05,
    yaw_rad=0.17,
    body_rates_rad_s=(0.01, 0.02, 0.1),
    airspeed_m_s=17.3,
    throttle_frac=0.42,
    attitude_target=AttitudeTarget(7, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5),
)


def _counts(svc: TelemetryService, seconds: float, step_s: float = 0.004) -> dict[str, int]:
    counts: dict[str, int] = {}
    for k in range(round(seconds / step_s)):
        for msg in svc.poll(k * step_s, SAMPLE):
            counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    return counts


@pytest.mark.parametrize("profile", ["normal", "onboard"])
def test_stream_profiles_run_at_their_default_rates_in_simulated_time(profile):
    svc = TelemetryService(profile, HOME, 1)
    counts = _counts(svc, 10.0)
    for msg_id, hz in DEFAULT_RATES_HZ[profile].items():
        name = mavlink.mavlink_map[msg_id].msgname
        expected = 10.0 * hz
        if name == "MISSION_CURRENT":
            expected = 10.0  # 1 Hz; it changes never here
        # Deadlines fall on 4 ms steps: at most one message more or less over 10 s.
        assert abs(counts.get(name, 0) - expected) <= 1, (name, counts.get(name))


def test_set_interval_default_disable_and_unsupported():
    svc = TelemetryService("normal", HOME, 1)
    gpi = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    assert svc.interval_us(gpi) == 200_000
    assert svc.set_interval(gpi, 20_000, now_s=1.0) == mavlink.MAV_RESULT_ACCEPTED
    assert svc.interval_us(gpi) == 20_000
    assert svc.set_interval(gpi, -1) == mavlink.MAV_RESULT_ACCEPTED
    assert svc.interval_us(gpi) == -1
    assert "GLOBAL_POSITION_INT" not in _counts(svc, 2.0)
    assert svc.set_interval(gpi, 0) == mavlink.MAV_RESULT_ACCEPTED
    assert svc.interval_us(gpi) == 200_000
    assert svc.set_interval(gpi, float("nan")) == mavlink.MAV_RESULT_DENIED
    assert svc.set_interval(gpi, -5) == mavlink.MAV_RESULT_DENIED
    assert svc.set_interval(148, 1000) == mavlink.MAV_RESULT_UNSUPPORTED
    assert svc.message_interval(gpi).interval_us == 200_000
    assert svc.message_interval(148).interval_us == 0


def test_frame_carries_position_and_attitude_with_one_stamp_and_what_is_due():
    svc = TelemetryService("onboard", HOME, 1, overrides_hz={30: 50.0, 32: 50.0})
    first = svc.frame(0.0, SAMPLE)
    assert [m.get_type() for m in first[:2]] == ["LOCAL_POSITION_NED", "ATTITUDE"]
    assert {m.get_type() for m in first} >= {"SYS_STATUS", "HOME_POSITION", "GPS_RAW_INT"}
    later = svc.frame(0.02, SAMPLE)
    assert {m.time_boot_ms for m in later if hasattr(m, "time_boot_ms")} == {20}
    assert [m.get_type() for m in later].count("ATTITUDE") == 1


def test_messages_agree_with_the_sample():
    svc = TelemetryService("normal", HOME, 7, unix_epoch_s=1_700_000_000.0)
    msgs = {m.get_type(): m for m in svc.poll(0.0, SAMPLE)}
    gpi, hud, sys_status = msgs["GLOBAL_POSITION_INT"], msgs["VFR_HUD"], msgs["SYS_STATUS"]
    assert (gpi.lat, gpi.lon, gpi.alt, gpi.relative_alt) == (473978000, 85455000, 588000, 100000)
    assert (gpi.vx, gpi.vy, gpi.vz) == (1700, 300, -50)
    assert hud.throttle == 42 and hud.climb == pytest.approx(0.5)
    health = mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert sys_status.onboard_control_sensors_health & health == health
    assert msgs["GPS_RAW_INT"].fix_type == 3 and msgs["GPS_RAW_INT"].satellites_visible >= 10
    assert msgs["EXTENDED_SYS_STATE"].landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
    assert msgs["SYSTEM_TIME"].time_unix_usec == 1_700_000_000_000_000
    assert msgs["ATTITUDE_TARGET"].thrust == 0.5
    (version,) = svc.request(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, SAMPLE, 0.0)
    caps = version.capabilities
    assert caps & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert caps & mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    assert not caps & mavlink.MAV_PROTOCOL_CAPABILITY_FTP
    assert version.uid == 7
    assert svc.request(12345, SAMPLE, 0.0) is None
    # Every message packs (field ranges respected).
    tx = Codec(7, 1)
    for msg in msgs.values():
        tx.encode(msg)


def test_mission_current_goes_out_at_once_on_a_change():
    svc = TelemetryService("normal", HOME, 1)
    svc.poll(0.0, SAMPLE)
    changed = dataclasses.replace(SAMPLE, mission_seq=3, mission_total=5)
    out = [m.get_type() for m in svc.poll(0.004, changed)]
    assert out == ["MISSION_CURRENT"]


# --------------------------------------------------------------------------- link (no socket)
def test_link_drops_foreign_sources_and_learns_only_valid_mavlink_peers():
    got: list[tuple] = []
    link = Link("api0", Codec(1, 1), ("127.0.0.1", 14540), lambda _l, m, s: got.append((m, s)))
    frame = _client().encode(mavlink.MAVLink_ping_message(1, 2, 0, 0))
    link.datagram_received(frame, ("192.0.2.7", 5000))  # not loopback: dropped unread
    assert link.counters.foreign_dropped == 1 and got == []
    link.datagram_received(b"\x00garbage", ("127.0.0.1", 5001))  # no valid MAVLink: not a peer
    assert link.peers == (("127.0.0.1", 14540),)
    link.datagram_received(frame, ("127.0.0.1", 5002))
    assert link.peers == (("127.0.0.1", 14540), ("127.0.0.1", 5002))
    assert got[-1][1] == ("127.0.0.1", 5002)
    for port in range(6000, 6000 + 2 * MAX_PEERS):
        link.datagram_received(frame, ("127.0.0.1", port))
    assert len(link.peers) == MAX_PEERS and link.peers[0] == ("127.0.0.1", 14540)
    bound_anywhere = Link(
        "gcs0", Codec(1, 1), None, lambda _l, m, s: got.append((m, s)), accept_foreign=True
    )
    bound_anywhere.datagram_received(frame, ("192.0.2.7", 5000))
    assert bound_anywhere.peers == (("192.0.2.7", 5000),)


# -- hot-message fast path (mavwire.fastframes) -------------------------------------------------
# The struct codec must be invisible: the same bytes out as pymavlink, and, in, the same messages
# and the same counts as pymavlink's parser over the whole datagram (the codec's ``_decode_slow``,
# which every frame the fast path declines takes). Both directions are checked for every hot
# message: the four telemetry messages and SET_ATTITUDE_TARGET.

F32 = st.floats(width=32)
U8, U16, U32 = st.integers(0, 2**8 - 1), st.integers(0, 2**16 - 1), st.integers(0, 2**32 - 1)
I16, I32 = st.integers(-(2**15), 2**15 - 1), st.integers(-(2**31), 2**31 - 1)
#: Values that make trailing payload bytes zero (MAVLink 2 cuts them) come up often.
F32Z = st.one_of(st.just(0.0), F32)

HOT_TELEMETRY = st.one_of(
    st.builds(mavlink.MAVLink_local_position_ned_message, U32, *[F32Z] * 6),
    st.builds(mavlink.MAVLink_attitude_message, U32, *[F32Z] * 6),
    st.builds(
        mavlink.MAVLink_attitude_quaternion_message,
        U32,
        *[F32Z] * 7,
        st.one_of(st.just((0, 0, 0, 0)), st.lists(F32Z, min_size=4, max_size=4)),
    ),
    st.builds(
        mavlink.MAVLink_global_position_int_message, U32, I32, I32, I32, I32, I16, I16, I16, U16
    ),
)
SETPOINT = st.builds(
    mavlink.MAVLink_set_attitude_target_message,
    U32,
    U8,
    U8,
    U8,
    st.lists(F32Z, min_size=4, max_size=4),
    F32Z,
    F32Z,
    F32Z,
    F32Z,
)
HOT = st.one_of(HOT_TELEMETRY, SETPOINT)


def _canon(value):
    """Exact, NaN-safe form of a decoded value for comparison."""
    if isinstance(value, float):
        return ("f", struct.pack("<d", value))
    if isinstance(value, (list, tuple)):
        return (type(value), [_canon(v) for v in value])  # list vs tuple matters too
    return value


def _snapshot(msg) -> tuple:
    """Everything a decoded message carries: class, fields, raw frame, CRC, header."""
    fields = {k: _canon(v) for k, v in vars(msg).items() if k != "_header"}
    return type(msg), fields, vars(msg.get_header())


def _reference(datagram: bytes) -> tuple[list, DecodeCounters]:
    """pymavlink's parser over the whole datagram (the codec's path for every other frame)."""
    ref = _client()
    out: list = []
    ref._decode_slow(datagram, out)
    ref.counters.frames_ok = len(out)
    return out, ref.counters


def _assert_same_as_reference(datagram: bytes) -> list:
    rx = _client()
    got = rx.decode(datagram)
    want, counters = _reference(datagram)
    assert [_snapshot(m) for m in got] == [_snapshot(m) for m in want]
    assert rx.counters == counters
    return got


def _sender(sysid: int, compid: int, seq: int) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.seq = seq
    return mav


def _with_crc(header_and_payload: bytes, crc_extra: int) -> bytes:
    """Close a frame with a checksum computed by pymavlink's pure-Python CRC."""
    crc = mavlink._x25crc_slow(header_and_payload[1:])
    crc.accumulate(bytes((crc_extra,)))
    return header_and_payload + struct.pack("<H", crc.crc)


@settings(max_examples=400, deadline=None)
@given(HOT, st.integers(1, 255), U8, U8)
def test_hot_frames_are_byte_identical_to_pymavlink(msg, sysid, compid, seq):
    codec = Codec(sysid, compid)
    codec.mav.seq = seq
    fast = codec.encode(msg)
    assert fast == msg.pack(_sender(sysid, compid, seq))
    assert codec.mav.seq == (seq + 1) % 256


def test_an_all_zero_payload_keeps_one_byte_as_pymavlink_does():
    msg = mavlink.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    frame = Codec(1, 1).encode(msg)
    assert frame[1] == 1 and frame == msg.pack(_sender(1, 1, 0))


@pytest.mark.parametrize(
    ("msg", "error"),
    [
        (mavlink.MAVLink_attitude_message(0, 1e39, 0.0, 0.0, 0.0, 0.0, 0.0), OverflowError),
        (mavlink.MAVLink_global_position_int_message(0, 2**31, 0, 0, 0, 0, 0, 0, 0), struct.error),
        (
            mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 256, [1, 0, 0, 0], 0, 0, 0, 0.5),
            struct.error,
        ),
    ],
)
def test_values_that_do_not_fit_fail_as_in_pymavlink(msg, error):
    codec = Codec(1, 1)
    with pytest.raises(error):
        msg.pack(_sender(1, 1, 0))
    with pytest.raises(error):
        codec.encode(msg)
    assert codec.mav.seq == 0  # nothing was sent


def test_signing_link_falls_back_to_pymavlink():
    codec, ref = Codec(1, 1), _sender(1, 1, 0)
    for mav in (codec.mav, ref):
        mav.signing.secret_key = bytes(range(32))
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 123456
    msg = mavlink.MAVLink_attitude_message(5, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    frame = codec.encode(msg)
    assert frame == msg.pack(ref) and frame[2] & 0x01  # signed


@settings(max_examples=300, deadline=None)
@given(HOT, st.integers(1, 255), U8, U8)
def test_hot_frames_decode_exactly_as_pymavlink(msg, sysid, compid, seq):
    (got,) = _assert_same_as_reference(msg.pack(_sender(sysid, compid, seq)))
    assert got.get_type() == msg.get_type() and got.get_seq() == seq


@settings(max_examples=200, deadline=None)
@given(HOT, st.binary(max_size=20), U8)
def test_extension_bytes_or_compat_flags_decode_as_pymavlink(msg, extra, compat):
    frame = bytearray(msg.pack(_sender(7, 1, 3)))
    body = frame[:-2] + extra
    body[1] = len(body) - 10
    body[3] = compat
    (got,) = _assert_same_as_reference(_with_crc(bytes(body), msg.crc_extra))
    assert got.get_header().compat_flags == compat


def _signed(msg) -> bytes:
    mav = _sender(9, 1, 4)
    mav.signing.secret_key = bytes(32)
    mav.signing.sign_outgoing = True
    return msg.pack(mav)


PARTS = st.one_of(
    HOT.map(lambda m: ("hot", m.pack(_sender(1, 1, 0)))),
    HOT.map(lambda m: ("signed", _signed(m))),
    HOT.map(lambda m: ("bad_crc", m.pack(_sender(1, 1, 0))[:-1] + b"\x00")),
    st.sampled_from(
        [
            ("other", mavlink.MAVLink_ping_message(5, 6, 0, 0).pack(_sender(2, 1, 1))),
            ("other", mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(_sender(2, 1, 2))),
            (
                "v1",
                mavlink.MAVLink_ping_message(1, 2, 0, 0).pack(
                    _sender(2, 1, 3), force_mavlink1=True
                ),
            ),
        ]
    ),
    st.binary(min_size=1, max_size=12).map(lambda b: ("garbage", b)),
)


@settings(max_examples=400, deadline=None)
@given(st.lists(PARTS, max_size=8), st.integers(0, 30))
def test_mixed_batches_decode_exactly_as_pymavlink(parts, cut):
    datagram = b"".join(raw for _, raw in parts)
    _assert_same_as_reference(datagram)
    _assert_same_as_reference(datagram[: max(0, len(datagram) - cut)])  # a truncated tail


@settings(max_examples=400, deadline=None)
@given(st.lists(HOT, min_size=1, max_size=4), st.booleans(), st.data())
def test_bit_flips_are_accepted_or_rejected_as_pymavlink_does(msgs, with_ping, data):
    tx = Codec(191, 191)
    frames = [tx.encode(m) for m in msgs]
    if with_ping:
        frames.insert(1, tx.encode(mavlink.MAVLink_ping_message(1, 2, 0, 0)))
    datagram = bytearray(b"".join(frames))
    bit = data.draw(st.integers(0, 8 * len(datagram) - 1))
    datagram[bit // 8] ^= 1 << (bit % 8)
    _assert_same_as_reference(bytes(datagram))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200), HOT)
def test_random_bytes_around_a_hot_frame_decode_as_pymavlink(blob, msg):
    frame = msg.pack(_sender(1, 1, 0))
    _assert_same_as_reference(blob)
    _assert_same_as_reference(blob + frame + blob)
