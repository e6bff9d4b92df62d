"""In-process tests of the companion's MAVLink services (no sockets, fake clocks).

Each test plays the autopilot itself: it answers the companion's requests with real MAVLink 2
frames (packed with the autopilot's ids and decoded by the companion's codec, so source ids and
raw payload bytes are exactly what a link would deliver), and drops or duplicates packets on
purpose.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import random
import re
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.generator.mavcrc import x25crc

from companion.config import CompanionConfig, ConfigError
from companion.geo import EARTH_RADIUS_M, Home, enu_to_lla, lla_to_enu
from companion.loiter import LoiterEnd
from companion.services.command import CommandRetry, CommandSender
from companion.services.heartbeat import Px4Mode, mode_name, observe_heartbeat
from companion.services.mission import fence_obstacles, mission_path
from companion.services.offboard import (
    AttitudeSetpoint,
    OffboardEntry,
    OffboardPolicy,
    attitude_target_message,
)
from companion.services.params import (
    ENVELOPE_PARAMS,
    ParamReader,
    ParamRetry,
    decode_param_value,
    envelope_from_params,
    with_airframe_fallback,
)
from companion.streamer import KeepAlive, Streamer
from mavwire.codec import Codec, mavlink
from mavwire.mission_client import MissionDownload, MissionRetry
from mavwire.mission_items import MissionItem

AUTOPILOT = 1
COMPANION = 191
HOME = Home(47.397742, 8.545594, 488.0)


def from_autopilot(msg: mavlink.MAVLink_message, sysid: int = AUTOPILOT, compid: int = 1):
    """``msg`` as the companion's codec decodes it after the autopilot packed it."""
    frame = msg.pack(mavlink.MAVLink(None, sysid, compid))
    (decoded,) = Codec(COMPANION, COMPANION).decode(frame)
    return decoded


def param_value_raw(name: str, value: int, ptype: int = 6):
    """A PARAM_VALUE whose float field holds exactly ``value``'s four bytes, as PX4 sends it.

    Packed by hand (payload bytes patched, CRC recomputed): a Python float cannot carry every
    float32 bit pattern (signalling NaNs get quietened), so pymavlink alone could not send it.
    """
    msg = mavlink.MAVLink_param_value_message(name.encode(), 0.0, ptype, 40, 3)
    frame = bytearray(msg.pack(mavlink.MAVLink(None, AUTOPILOT, 1)))
    frame[10:14] = struct.pack("<i", value)
    crc = x25crc(bytes(frame[1:-2]))
    crc.accumulate(bytes([mavlink.MAVLink_param_value_message.crc_extra]))
    frame[-2:] = struct.pack("<H", crc.crc)
    (decoded,) = Codec(COMPANION, COMPANION).decode(bytes(frame))
    return decoded


# --------------------------------------------------------------------------- mission download


def _item_int(seq: int, mission_type: int, command: int = 16) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_mission_item_int_message(
        COMPANION, COMPANION, seq, 3, command, 0, 1, 0.0, 0.0, 0.0, math.nan,
        473977420 + 1000 * seq, 85455940 + 2000 * seq, 100.0 + seq, mission_type,
    )  # fmt: skip


def _fake_mission_server(request: mavlink.MAVLink_message, count: int, mission_type: int):
    """What a correct autopilot answers to one download request."""
    kind = request.get_type()
    if kind == "MISSION_REQUEST_LIST":
        return [mavlink.MAVLink_mission_count_message(COMPANION, COMPANION, count, mission_type)]
    if kind == "MISSION_REQUEST_INT":
        return [_item_int(request.seq, mission_type)]
    return []


def _run_download(count: int, loss: float, duplicate: float, seed: int, mission_type: int = 0):
    """Drive a download over a lossy, duplicating channel; returns (download, acks, clock)."""
    rng = random.Random(seed)
    dl = MissionDownload(AUTOPILOT, 1, mission_type, MissionRetry(timeout_s=0.25, max_tries=50))
    now = 0.0
    outbox = dl.start(now)
    acks = []
    for _ in range(100_000):
        if dl.finished:
            break
        inbox = []
        for request in outbox:
            if request.get_type() == "MISSION_ACK":
                acks.append(request)
                continue
            if rng.random() < loss:
                continue  # request lost
            for answer in _fake_mission_server(request, count, mission_type):
                if rng.random() < loss:
                    continue  # answer lost
                copies = 2 if rng.random() < duplicate else 1
                inbox.extend([from_autopilot(answer)] * copies)
        outbox = []
        for msg in inbox:
            outbox += dl.handle(msg, now)
        if not outbox:
            now += 0.05
            outbox = dl.poll(now)
    for request in outbox:
        if request.get_type() == "MISSION_ACK":
            acks.append(request)
    return dl, acks, now


@settings(max_examples=40, deadline=None)
@given(
    count=st.integers(0, 25),
    loss=st.sampled_from([0.0, 0.05, 0.3]),
    duplicate=st.sampled_from([0.0, 0.2]),
    seed=st.integers(0, 10_000),
    mission_type=st.sampled_from([0, 1]),
)
def test_download_survives_loss_and_duplicates(count, loss, duplicate, seed, mission_type) -> None:
    dl, acks, _ = _run_download(count, loss, duplicate, seed, mission_type)
    assert dl.ok, dl.error
    assert [item.seq for item in dl.items] == list(range(count))
    assert all(item.mission_type == mission_type for item in dl.items)
    assert [item.z for item in dl.items] == [100.0 + seq for seq in range(count)]
    assert len(acks) == 1
    assert acks[0].type == mavlink.MAV_MISSION_ACCEPTED and acks[0].mission_type == mission_type


def test_download_rerequests_after_silence_and_then_gives_up() -> None:
    dl = MissionDownload(AUTOPILOT, 1, 0, MissionRetry(timeout_s=0.5, max_tries=3))
    sent = dl.start(0.0)
    assert [m.get_type() for m in sent] == ["MISSION_REQUEST_LIST"]
    assert dl.poll(0.49) == []
    assert [m.get_type() for m in dl.poll(0.5)] == ["MISSION_REQUEST_LIST"]
    assert [m.get_type() for m in dl.poll(1.0)] == ["MISSION_REQUEST_LIST"]
    assert dl.poll(1.5) == [] and dl.finished and not dl.ok
    assert "count" in dl.error and "3 requests" in dl.error


def test_download_ignores_other_systems_types_and_unrequested_items() -> None:
    dl = MissionDownload(AUTOPILOT, 1, 0)
    dl.start(0.0)
    assert dl.handle(from_autopilot(_fake_mission_server_count(2, 0), sysid=7), 0.0) == []
    assert dl.handle(from_autopilot(_fake_mission_server_count(2, 1)), 0.0) == []  # fence
    (request,) = dl.handle(from_autopilot(_fake_mission_server_count(2, 0)), 0.0)
    assert request.get_type() == "MISSION_REQUEST_INT" and request.seq == 0
    assert dl.handle(from_autopilot(_item_int(1, 0)), 0.0) == []  # not the one asked for
    (request,) = dl.handle(from_autopilot(_item_int(0, 0)), 0.0)
    assert request.seq == 1


def _fake_mission_server_count(count: int, mission_type: int) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_mission_count_message(COMPANION, COMPANION, count, mission_type)


def test_download_aborts_on_autopilot_error_ack() -> None:
    dl = MissionDownload(AUTOPILOT, 1, 0)
    dl.start(0.0)
    dl.handle(from_autopilot(_fake_mission_server_count(3, 0)), 0.0)
    nack = mavlink.MAVLink_mission_ack_message(COMPANION, COMPANION, 15, 0)  # CANCELLED
    dl.handle(from_autopilot(nack), 0.1)
    assert dl.finished and not dl.ok and "OPERATION_CANCELLED" in dl.error
    assert dl.refusal == mavlink.MAV_MISSION_OPERATION_CANCELLED


# --------------------------------------------------------------------------- parameters


_PX4_VALUES: dict[str, tuple[float | int, int]] = {
    "SIM_MASS": (3.0, 9),
    "MAV_SYS_ID": (1, 6),
    "CAL_GYRO0_ID": (20000000, 6),
    "NEGATIVE_INT": (-123456, 6),
    "NAN_PATTERN": (0x7F800001, 6),  # int32 whose bytes are a signalling NaN as a float
}


def _param_answer(request: mavlink.MAVLink_message):
    """The decoded PARAM_VALUE a PX4 autopilot answers (None for an unknown name)."""
    name = request.param_id
    if name not in _PX4_VALUES:
        return None
    value, ptype = _PX4_VALUES[name]
    if ptype == 6:
        return param_value_raw(name, value)
    return from_autopilot(mavlink.MAVLink_param_value_message(name.encode(), value, ptype, 40, 3))


def test_param_reads_decode_px4_bytewise_int32() -> None:
    names = list(_PX4_VALUES)
    reader = ParamReader(AUTOPILOT, 1, names, ParamRetry(timeout_s=0.5, in_flight=2))
    outbox = reader.start(0.0)
    assert len(outbox) == 2  # paced: never more than in_flight outstanding
    while outbox:
        request = outbox.pop(0)
        outbox += reader.handle(_param_answer(request), 0.0)
    assert reader.ok
    assert reader.values == {name: value for name, (value, _) in _PX4_VALUES.items()}
    assert isinstance(reader.values["CAL_GYRO0_ID"], int)


def test_param_read_retries_lost_requests_then_gives_up_unknown_names() -> None:
    reader = ParamReader(AUTOPILOT, 1, ["SIM_MASS", "NO_SUCH_PARAM"], ParamRetry(0.5, 3, 4))
    sends = {"SIM_MASS": 0, "NO_SUCH_PARAM": 0}
    outbox, now = reader.start(0.0), 0.0
    while not reader.finished:
        for request in outbox:
            sends[request.param_id] += 1
            answer = _param_answer(request)
            # The first two requests for SIM_MASS are lost on the way.
            if answer is not None and sends[request.param_id] > 2:
                outbox_more = reader.handle(answer, now)
                assert outbox_more == []
        now += 0.1
        outbox = reader.poll(now)
    assert reader.values == {"SIM_MASS": 3.0}
    assert reader.failed == ["NO_SUCH_PARAM"]
    assert sends == {"SIM_MASS": 3, "NO_SUCH_PARAM": 3}
    assert not reader.ok


def test_param_reader_ignores_unrequested_and_foreign_values() -> None:
    reader = ParamReader(AUTOPILOT, 1, ["SIM_MASS"])
    reader.start(0.0)
    other = mavlink.MAVLink_param_value_message(b"SIM_MASS", 9.0, 9, 40, 3)
    assert reader.handle(from_autopilot(other, sysid=2), 0.0) == []
    unasked = mavlink.MAVLink_param_value_message(b"SIM_RHO", 1.0, 9, 40, 3)
    reader.handle(from_autopilot(unasked), 0.0)
    assert reader.values == {} and not reader.finished


@given(st.integers(-(2**31), 2**31 - 1))
def test_bytewise_int32_round_trips_every_value(value: int) -> None:
    assert decode_param_value(param_value_raw("X", value)) == value


def test_envelope_needs_every_parameter_and_converts_degrees() -> None:
    values = {
        "FW_AIRSPD_MIN": 14.0, "FW_AIRSPD_TRIM": 18.0, "FW_AIRSPD_MAX": 24.0, "FW_R_LIM": 40.0,
        "FW_P_LIM_MAX": 30.0, "FW_P_LIM_MIN": -20.0,
        "SIM_MASS": 3.5, "SIM_WING_AREA": 0.4, "SIM_RHO": 1.2, "SIM_CL0": 0.2, "SIM_CLA": 5.0,
        "SIM_CLMAX": 1.0, "SIM_CD0": 0.03, "SIM_CDK": 0.05, "SIM_THR_MAX": 15.0, "SIM_NMAX": 2.5,
    }  # fmt: skip
    assert set(values) == set(ENVELOPE_PARAMS)
    env = envelope_from_params(values)
    assert env.mass_kg == 3.5 and env.air_density_kg_m3 == 1.2
    assert math.isclose(env.bank_max_rad, math.radians(40.0))
    assert math.isclose(env.gamma_max_rad, math.radians(20.0))  # the tighter pitch limit
    with pytest.raises(KeyError, match="SIM_CDK"):
        envelope_from_params({k: v for k, v in values.items() if k != "SIM_CDK"})


def test_airframe_fallback_fills_only_what_the_autopilot_lacks(tmp_path) -> None:
    """A real PX4 has the FW_* limits but no SIM_* lift curve: the scenario supplies those; the
    autopilot's own values always win, and what neither gives is reported missing."""
    read = {"FW_AIRSPD_MIN": 12.0, "FW_R_LIM": 35.0, "COM_OF_LOSS_T": 1.0}
    failed = ["SIM_MASS", "SIM_CLA", "NAV_ACC_RAD"]
    values, filled, missing = with_airframe_fallback(
        read, failed, {"SIM_MASS": 2.5, "FW_AIRSPD_MIN": 99.0}
    )
    assert values["SIM_MASS"] == 2.5 and values["FW_AIRSPD_MIN"] == 12.0
    assert filled == ["SIM_MASS"] and missing == ["SIM_CLA"]
    assert "NAV_ACC_RAD" not in values  # not an envelope parameter: the companion's default

    scenario = tmp_path / "px4.toml"
    scenario.write_text("[companion.airframe]\nSIM_MASS = 2.5\nSIM_CLA = 4.8\n")
    config = CompanionConfig.build(scenario, {})
    assert dict(config.airframe) == {"SIM_MASS": 2.5, "SIM_CLA": 4.8}
    scenario.write_text("[companion.airframe]\nSIM_WINGSPAN = 2.0\n")
    with pytest.raises(ConfigError, match=r"px4.toml.*SIM_WINGSPAN"):
        CompanionConfig.build(scenario, {})
    scenario.write_text('[companion.airframe]\nSIM_MASS = "heavy"\n')
    with pytest.raises(ConfigError, match=r"SIM_MASS must be a number"):
        CompanionConfig.build(scenario, {})


# --------------------------------------------------------------------------- commands


def _ack(command: int, result: int, target: int = COMPANION, sysid: int = AUTOPILOT):
    msg = mavlink.MAVLink_command_ack_message(command, result, 0, 0, target, COMPANION)
    return from_autopilot(msg, sysid=sysid)


def test_command_retries_with_increasing_confirmation_then_times_out() -> None:
    sender = CommandSender(
        COMPANION, AUTOPILOT, 1, 176, [1, 6, 0, 0, 0, 0, 0], CommandRetry(0.5, 3)
    )
    sent = sender.start(0.0) + sender.poll(0.4) + sender.poll(0.5) + sender.poll(1.0)
    assert [m.confirmation for m in sent] == [0, 1, 2]
    assert all(m.command == 176 and m.target_system == AUTOPILOT for m in sent)
    assert sender.poll(1.5) == [] and sender.finished and sender.result is None


def test_command_ack_matching() -> None:
    sender = CommandSender(COMPANION, AUTOPILOT, 1, 176, [1, 6, 0, 0, 0, 0, 0])
    sender.start(0.0)
    sender.handle(_ack(511, 0), 0.1)  # another command
    sender.handle(_ack(176, 0, sysid=5), 0.1)  # another system
    sender.handle(_ack(176, 0, target=42), 0.1)  # addressed to somebody else
    assert not sender.finished
    sender.handle(_ack(176, mavlink.MAV_RESULT_IN_PROGRESS), 0.4)
    assert sender.poll(0.8) == []  # IN_PROGRESS restarted the timer
    sender.handle(_ack(176, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, target=0), 0.85)
    assert sender.finished and not sender.accepted
    assert sender.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED


def test_command_refuses_non_finite_params() -> None:
    with pytest.raises(ValueError, match="finite"):
        CommandSender(COMPANION, AUTOPILOT, 1, 176, [1, math.nan, 0, 0, 0, 0, 0])


# --------------------------------------------------------------------------- offboard


def _heartbeat(mode: Px4Mode):
    msg = mavlink.MAVLink_heartbeat_message(1, 12, 129, mode.custom_mode, 4, 3)
    return from_autopilot(msg)


def test_offboard_requested_only_after_stream_age_in_autopilot_time() -> None:
    entry = OffboardEntry(COMPANION, AUTOPILOT, OffboardPolicy(min_stream_s=1.2))
    assert entry.start(0.0) == []
    assert entry.on_autopilot_time(5000, 0.0) == []  # nothing streamed yet
    entry.on_setpoint_sent(5000)
    assert entry.on_autopilot_time(6199, 100.0) == []  # wall time is irrelevant
    (cmd,) = entry.on_autopilot_time(6200, 100.0)
    assert cmd.command == mavlink.MAV_CMD_DO_SET_MODE
    assert (cmd.param1, cmd.param2, cmd.param3) == (129.0, 6.0, 0.0)
    entry.handle(_ack(176, mavlink.MAV_RESULT_ACCEPTED), 100.1)
    assert not entry.engaged
    state, _ = observe_heartbeat(None, _heartbeat(Px4Mode.OFFBOARD), 100.2)
    entry.on_heartbeat(state)
    assert entry.engaged and entry.finished and entry.error is None


def test_offboard_rejection_is_retried_after_more_streaming_then_fails() -> None:
    policy = OffboardPolicy(min_stream_s=1.2, retry_after_s=0.5, attempts=2)
    entry = OffboardEntry(COMPANION, AUTOPILOT, policy)
    entry.on_setpoint_sent(0)
    assert len(entry.on_autopilot_time(1200, 1.0)) == 1
    entry.handle(_ack(176, mavlink.MAV_RESULT_TEMPORARILY_REJECTED), 1.1)
    assert entry.on_autopilot_time(1699, 1.2) == []
    assert len(entry.on_autopilot_time(1700, 1.3)) == 1
    assert entry.requests == 2
    entry.handle(_ack(176, mavlink.MAV_RESULT_TEMPORARILY_REJECTED), 1.4)
    assert entry.finished and not entry.engaged
    assert "TEMPORARILY_REJECTED" in entry.error and "2 attempts" in entry.error


def test_offboard_accepted_but_never_reported_is_a_failure() -> None:
    entry = OffboardEntry(COMPANION, AUTOPILOT, OffboardPolicy(attempts=1, confirm_timeout_s=3.0))
    entry.on_setpoint_sent(0)
    entry.on_autopilot_time(2000, 0.0)
    entry.handle(_ack(176, mavlink.MAV_RESULT_ACCEPTED), 0.1)
    state, _ = observe_heartbeat(None, _heartbeat(Px4Mode.AUTO_LOITER), 1.0)
    entry.on_heartbeat(state)
    entry.poll(3.0)
    assert not entry.finished
    entry.poll(3.2)
    assert entry.finished and "never reported OFFBOARD" in entry.error


def test_setpoint_message_encodes_roll_pitch_thrust_and_stamp() -> None:
    sp = AttitudeSetpoint(time_boot_ms=4321, roll_ned_rad=0.3, pitch_rad=0.1, yaw_ned_rad=1.0,
                          thrust_frac=0.55)  # fmt: skip
    msg = from_autopilot(attitude_target_message(sp, target_system=2), sysid=COMPANION)
    assert msg.type_mask == 7 and msg.time_boot_ms == 4321 and msg.target_system == 2
    w, x, y, z = msg.q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(2 * (w * y - z * x))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert np.allclose([roll, pitch, yaw], [0.3, 0.1, 1.0], atol=1e-6)
    assert math.isclose(msg.thrust, 0.55, rel_tol=1e-6)


def test_setpoint_rejects_non_finite_or_out_of_range() -> None:
    with pytest.raises(ValueError):
        AttitudeSetpoint(0, math.nan, 0.0, 0.0, 0.5)
    with pytest.raises(ValueError):
        AttitudeSetpoint(0, 0.0, 0.0, 0.0, 1.5)


def test_mode_names_and_changes() -> None:
    assert mode_name(0x00060000) == "OFFBOARD" and mode_name(0x03040000) == "AUTO_LOITER"
    first, changed = observe_heartbeat(None, _heartbeat(Px4Mode.AUTO_LOITER), 0.0)
    assert changed and first.armed
    same, changed = observe_heartbeat(first, _heartbeat(Px4Mode.AUTO_LOITER), 1.0)
    assert not changed
    assert same.is_lost(4.1, timeout_s=3.0) and not same.is_lost(3.9, timeout_s=3.0)


# --------------------------------------------------------------------------- keep-alive


def _sp(stamp: int) -> AttitudeSetpoint:
    return AttitudeSetpoint(stamp, 0.0, 0.05, 0.0, 0.4)


def test_keepalive_resends_latched_setpoint_at_fixed_rate() -> None:
    # Binary fractions (1/16 s interval, 1/512 s ticks) keep the fake clock exact.
    ka = KeepAlive(2, interval_s=1 / 16)
    assert ka.due(0.0) == [] and math.isinf(ka.next_due_s())
    ka.latch(0, _sp(1), now_s=0.0)
    sends = []
    for k in range(1, 513):  # 1 s
        sends += [(k / 512, i) for i, _ in ka.due(k / 512)]
    assert len(sends) == 16
    assert {i for _, i in sends} == {0}  # aircraft 1 has nothing latched: nothing sent
    assert np.diff([0.0] + [t for t, _ in sends]).tolist() == [1 / 16] * 16


def test_keepalive_new_setpoint_restarts_timer_and_is_what_is_resent() -> None:
    ka = KeepAlive(1, interval_s=0.05)
    ka.latch(0, _sp(1), 0.0)
    ka.latch(0, _sp(2), 0.04)
    assert ka.due(0.05) == []  # the change at 0.04 s was sent then; next resend at 0.09 s
    ((index, sp),) = ka.due(0.09)
    assert index == 0 and sp.time_boot_ms == 2


def test_keepalive_late_wakeup_sends_once_not_a_burst() -> None:
    ka = KeepAlive(1, interval_s=0.05)
    ka.latch(0, _sp(1), 0.0)
    assert len(ka.due(1.0)) == 1  # 19 periods missed: one resend
    assert ka.due(1.01) == []
    assert math.isclose(ka.next_due_s(), 1.05)


# --------------------------------------------------------------------------- geometry


def _mission_item(
    seq, command, enu, frame=3, param1=0.0, param2=0.0, z=None, mission_type=0, param3=0.0
):
    lat, lon, up = enu_to_lla(np.asarray(enu, dtype=float), HOME)
    # x/y unrounded (degrees × 1e7 as floats): the checks measure the projection, not the
    # 1e-7° resolution of MISSION_ITEM_INT.
    return MissionItem(seq, frame, command, 0, 1, param1, param2, param3, math.nan, lat * 1e7,
                       lon * 1e7, up if z is None else z, mission_type)  # fmt: skip


def _haversine_m(lat1, lon1, lat2, lon2, radius_m=EARTH_RADIUS_M):
    p1, p2 = math.radians(lat1), math.radians(lat2)
    dp, dl = p2 - p1, math.radians(lon2 - lon1)
    a = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * radius_m * math.asin(math.sqrt(a))


def test_projection_agrees_with_great_circle_distance() -> None:
    lat, lon = 47.4100, 8.5600  # about 1.4 km north-east of home
    east, north, up = lla_to_enu(lat, lon, 50.0, HOME)
    great_circle = _haversine_m(HOME.lat_deg, HOME.lon_deg, lat, lon)
    assert math.isclose(math.hypot(east, north), great_circle, rel_tol=1e-3)
    assert east > 0 and north > 0 and up == 50.0


def test_waypoints_to_enu_path_ends_at_first_loiter() -> None:
    items = [
        _mission_item(0, 22, (0, 0, 30)),  # takeoff: skipped
        _mission_item(1, 16, (500, 0, 100), param2=40.0),
        _mission_item(2, 16, (1000, 200, 588.0 - 488.0 + 20), frame=0, z=488.0 + 120.0),
        _mission_item(3, 17, (1500, 0, 100)),  # loiter: the goal, at the default radius
        _mission_item(4, 16, (9999, 0, 100)),  # after the goal: not flown
    ]
    path = mission_path(items, HOME, default_loiter_radius_m=80.0)
    assert len(path) == 3
    np.testing.assert_allclose(path.points_m[0], [500, 0, 100], atol=1e-6)
    np.testing.assert_allclose(path.points_m[1], [1000, 200, 120], atol=1e-6)  # AMSL frame
    np.testing.assert_allclose(path.points_m[2], [1500, 0, 100], atol=1e-6)
    assert path.accept_radius_m[0] == 40.0 and np.isnan(path.accept_radius_m[1:]).all()
    # A positive NAV_LOITER_RAD is PX4's clockwise default circle; UNLIM never ends by itself.
    assert path.loiter is not None
    np.testing.assert_allclose(path.loiter.center_m, (1500, 0, 100), atol=1e-6)
    assert path.loiter.radius_m == 80.0 and path.loiter.clockwise
    assert path.loiter.end is LoiterEnd.UNLIMITED


_UNLIMITED = LoiterEnd.UNLIMITED


@pytest.mark.parametrize(
    ("command", "params", "end", "amount", "clockwise"),
    [
        (mavlink.MAV_CMD_NAV_LOITER_TURNS, {"param1": 3, "param3": -80}, LoiterEnd.TURNS, 3, False),
        (mavlink.MAV_CMD_NAV_LOITER_TIME, {"param1": 45, "param3": 80}, LoiterEnd.TIME, 45, True),
        (mavlink.MAV_CMD_NAV_LOITER_UNLIM, {"param1": 9, "param3": -80}, _UNLIMITED, 0, False),
        (mavlink.MAV_CMD_NAV_LOITER_TO_ALT, {"param2": 80}, _UNLIMITED, 0, True),
    ],
)  # fmt: skip
def test_loiter_item_becomes_the_formation_orbit(command, params, end, amount, clockwise) -> None:
    """Radius and direction from the item's radius field (negative: counter-clockwise)."""
    path = mission_path([_mission_item(0, command, (1200, 50, 100), **params)], HOME)
    orbit = path.loiter
    assert orbit is not None and len(path) == 1
    np.testing.assert_allclose(orbit.center_m, (1200, 50, 100), atol=1e-6)
    assert orbit.radius_m == 80.0 and orbit.clockwise is clockwise
    assert orbit.end is end and orbit.amount == amount


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"param1": 2.0}, "radius 0 and no default"),
        ({"param1": 2.0, "param3": math.nan}, "radius (param3) is nan"),
        ({"param1": -1.0, "param3": 80.0}, "turns (param1) is -1.0"),
        ({"param1": math.inf, "param3": 80.0}, "turns (param1) is inf"),
    ],
)
def test_unflyable_loiter_item_is_refused_by_name(params, message) -> None:
    item = _mission_item(7, mavlink.MAV_CMD_NAV_LOITER_TURNS, (1200, 0, 100), **params)
    with pytest.raises(ValueError, match=re.escape(f"loiter item 7: {message}")):
        mission_path([item], HOME)


def test_path_without_loiter_has_no_orbit() -> None:
    assert mission_path([_mission_item(0, 16, (500, 0, 100))], HOME).loiter is None


def test_empty_or_non_navigation_mission_gives_empty_path() -> None:
    assert len(mission_path([], HOME)) == 0
    assert len(mission_path([_mission_item(0, 20, (0, 0, 0), frame=2)], HOME)) == 0


def test_fence_exclusion_circles_become_ground_cylinders() -> None:
    items = [
        _mission_item(0, 5004, (700, 0, 0), frame=3, param1=30.0, z=200.0),
        _mission_item(1, 5004, (0, 900, 0), frame=3, param1=12.0, z=0.0),  # no height given
        _mission_item(2, 5003, (0, 0, 0), frame=3, param1=1500.0),  # inclusion: not an obstacle
    ]
    tall, default = fence_obstacles(items, HOME, default_height_m=150.0)
    np.testing.assert_allclose(tall.center_m, [700, 0, 100], atol=1e-6)
    assert tall.radius_m == 30.0 and tall.half_height_m == 100.0
    np.testing.assert_allclose(default.center_m, [0, 900, 75], atol=1e-6)
    assert default.radius_m == 12.0 and default.half_height_m == 75.0
    with pytest.raises(ValueError, match="radius"):
        fence_obstacles([_mission_item(0, 5004, (0, 0, 0), param1=-1.0)], HOME, 150.0)


def test_streamer_sends_on_change_and_keeps_resending_the_latched_setpoint() -> None:
    """The asyncio runner: a new setpoint goes out inside ``publish``; resends carry the latest."""

    async def scenario() -> None:
        loop = asyncio.get_running_loop()
        sent: list[tuple[int, int]] = []

        def send(index: int, sp: AttitudeSetpoint) -> None:
            sent.append((index, sp.time_boot_ms))

        streamer = Streamer(KeepAlive(2, interval_s=0.01), send, loop.time)
        task = asyncio.create_task(streamer.run())
        try:
            streamer.publish(1, _sp(7))
            assert sent == [(1, 7)]  # at once, not at the next tick
            deadline = loop.time() + 20.0
            while len(sent) < 4:
                assert loop.time() < deadline, "no keep-alive resends"
                await asyncio.sleep(0.005)
            streamer.publish(1, _sp(8))
            assert sent[-1] == (1, 8)
            count = len(sent)
            while len(sent) < count + 3:
                assert loop.time() < deadline, "no keep-alive resends"
                await asyncio.sleep(0.005)
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        assert {i for i, _ in sent} == {1}  # aircraft 0 never had a setpoint: nothing sent
        assert all(stamp == 7 for _, stamp in sent[: sent.index((1, 8))])
        assert all(stamp == 8 for _, stamp in sent[sent.index((1, 8)) :])
        assert streamer.latched(1).time_boot_ms == 8 and streamer.latched(0) is None

    asyncio.run(scenario())


@given(
    east=st.floats(-5000, 5000),
    north=st.floats(-5000, 5000),
    up=st.floats(-100, 1000),
    lat=st.floats(-70, 70),
    lon=st.floats(-180, 180),
)
def test_projection_round_trips(east, north, up, lat, lon) -> None:
    home = Home(lat, lon, 300.0)
    back = lla_to_enu(*enu_to_lla(np.array([east, north, up]), home), home)
    np.testing.assert_allclose(back, [east, north, up], atol=1e-6)
