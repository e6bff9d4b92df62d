"""SET_ATTITUDE_TARGET intake: decoding, checks, rate-limited STATUSTEXT (in-process)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fake_autopilot.services.heartbeat import HeartbeatService
from fake_autopilot.services.setpoint import (
    AttitudeSetpoint,
    RejectReason,
    SetpointOwner,
    SetpointParams,
    SetpointService,
    quaternion_to_roll_pitch,
)
from mavwire.codec import Codec, mavlink

SYSID, COMPID = 2, 1
COMPANION = (191, 191)
NAN = math.nan


def _hamilton(a: list[float], b: list[float]) -> list[float]:
    """Quaternion product a ⊗ b, both (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


def quat(roll: float, pitch: float, yaw: float) -> list[float]:
    """ZYX Euler → (w, x, y, z) as the product of the three axis rotations yaw ⊗ pitch ⊗ roll.

    Composed from single-axis rotations, independently of the closed form under test.
    """
    about_z = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    about_y = [math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]
    about_x = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
    return _hamilton(_hamilton(about_z, about_y), about_x)


def target(q, thrust=0.5, mask=7, time_boot_ms=1000, to=(SYSID, COMPID)):
    return mavlink.MAVLink_set_attitude_target_message(
        time_boot_ms, to[0], to[1], mask, q, 0.0, 0.0, 0.0, thrust
    )


class Sink:
    def __init__(self) -> None:
        self.delivered: list[tuple[AttitudeSetpoint, float]] = []
        self.rejected: list[tuple[RejectReason, float]] = []

    def deliver(self, sp: AttitudeSetpoint, now_s: float) -> None:
        self.delivered.append((sp, now_s))

    def reject(self, reason: RejectReason, now_s: float) -> None:
        self.rejected.append((reason, now_s))


@pytest.fixture
def sink() -> Sink:
    return Sink()


@pytest.fixture
def service(sink: Sink) -> SetpointService:
    return SetpointService(
        SYSID, COMPID, sink.deliver, HeartbeatService().statustext, on_reject=sink.reject
    )


def test_mavsdk_style_setpoint_gives_roll_pitch_thrust_and_stamp(service, sink):
    roll, pitch = math.radians(20.0), math.radians(4.0)
    out = service.handle(target(quat(roll, pitch, 1.3), 0.6, 7, 4321), COMPANION, 2.0)
    assert out == []
    ((sp, now_s),) = sink.delivered
    assert now_s == 2.0
    assert sp.roll_rad == pytest.approx(roll, abs=1e-12)
    assert sp.pitch_rad == pytest.approx(pitch, abs=1e-12)
    assert (sp.thrust_frac, sp.time_boot_ms) == (0.6, 4321)
    assert service.last == sp


def test_yaw_does_not_change_roll_or_pitch(service, sink):
    for yaw in (-3.0, 0.0, 2.0):
        service.handle(target(quat(-0.4, 0.1, yaw)), COMPANION, 0.0)
    rolls = {round(sp.roll_rad, 12) for sp, _ in sink.delivered}
    pitches = {round(sp.pitch_rad, 12) for sp, _ in sink.delivered}
    assert rolls == {-0.4} and pitches == {0.1}


def test_slightly_off_unit_quaternion_is_normalised(service, sink):
    q = [1.03 * c for c in quat(0.3, -0.2, 0.0)]
    service.handle(target(q), COMPANION, 0.0)
    sp = sink.delivered[0][0]
    assert (sp.roll_rad, sp.pitch_rad) == (pytest.approx(0.3), pytest.approx(-0.2))


@pytest.mark.parametrize(
    ("q", "thrust", "reason"),
    [
        ([NAN, 0.0, 0.0, 0.0], 0.5, RejectReason.NON_FINITE_ATTITUDE),
        ([1.0, math.inf, 0.0, 0.0], 0.5, RejectReason.NON_FINITE_ATTITUDE),
        ([0.0, 0.0, 0.0, 0.0], 0.5, RejectReason.NON_UNIT_QUATERNION),
        ([2.0, 0.0, 0.0, 0.0], 0.5, RejectReason.NON_UNIT_QUATERNION),
        ([1.0, 0.0, 0.0, 0.0], NAN, RejectReason.NON_FINITE_THRUST),
        ([1.0, 0.0, 0.0, 0.0], 1.01, RejectReason.THRUST_RANGE),
        ([1.0, 0.0, 0.0, 0.0], -0.1, RejectReason.THRUST_RANGE),
    ],
)
def test_bad_setpoints_are_rejected_with_reason_and_last_good_kept(
    service, sink, q, thrust, reason
):
    service.handle(target(quat(0.2, 0.05, 0.0), 0.4), COMPANION, 0.0)
    good = service.last
    out = service.handle(target(q, thrust), COMPANION, 0.1)
    assert len(sink.delivered) == 1  # nothing new delivered
    assert service.last == good
    assert sink.rejected == [(reason, 0.1)]
    assert service.stats().rejected == {reason: 1}
    assert [m.get_type() for m in out] == ["STATUSTEXT"]
    assert reason.value in out[0].text


def test_rejection_statustext_is_rate_limited_and_counts_the_suppressed(sink):
    service = SetpointService(
        SYSID,
        COMPID,
        sink.deliver,
        HeartbeatService().statustext,
        SetpointParams(status_interval_s=1.0),
    )
    bad = target([NAN, 0.0, 0.0, 0.0])
    texts = []
    for k in range(50):  # 50 Hz of garbage for one second, then one more after the interval
        texts += service.handle(bad, COMPANION, k * 0.02)
    texts += service.handle(bad, COMPANION, 1.0)
    assert len(texts) == 2
    assert texts[0].text == "Setpoints rejected (1): attitude not finite"
    assert texts[1].text == "Setpoints rejected (50): attitude not finite"
    assert service.stats().rejected_total == 51


def test_throttle_ignore_keeps_last_thrust(service, sink):
    service.handle(target(quat(0.0, 0.0, 0.0), 0.7), COMPANION, 0.0)
    service.handle(target(quat(0.5, 0.0, 0.0), NAN, mask=7 | 64), COMPANION, 0.1)
    sp = sink.delivered[-1][0]
    assert sp.thrust_frac == 0.7 and sp.roll_rad == pytest.approx(0.5)


def test_attitude_ignore_keeps_last_attitude(service, sink):
    service.handle(target(quat(0.3, 0.1, 0.0), 0.5), COMPANION, 0.0)
    service.handle(target([NAN] * 4, 0.9, mask=7 | 128), COMPANION, 0.1)
    sp = sink.delivered[-1][0]
    assert (sp.roll_rad, sp.pitch_rad, sp.thrust_frac) == (
        pytest.approx(0.3),
        pytest.approx(0.1),
        0.9,
    )


def test_keeping_a_value_before_any_was_accepted_is_rejected(service, sink):
    service.handle(target(quat(0.3, 0.1, 0.0), NAN, mask=7 | 64), COMPANION, 0.0)
    assert sink.delivered == []
    assert sink.rejected == [(RejectReason.INCOMPLETE, 0.0)]


def test_body_rate_setpoints_are_rejected(service, sink):
    service.handle(target(quat(0.0, 0.0, 0.0), 0.5, mask=128), COMPANION, 0.0)
    assert sink.rejected == [(RejectReason.BODY_RATES, 0.0)]


def test_thrust_body_needs_the_extension(service, sink):
    service.handle(target(quat(0.0, 0.0, 0.0), 0.5, mask=7 | 32), COMPANION, 0.0)
    assert sink.rejected == [(RejectReason.THRUST_BODY, 0.0)]


def test_rate_fields_are_ignored_even_when_nan(service, sink):
    msg = mavlink.MAVLink_set_attitude_target_message(
        5, SYSID, COMPID, 7, quat(0.1, 0.0, 0.0), NAN, NAN, NAN, 0.5
    )
    service.handle(msg, COMPANION, 0.0)
    assert len(sink.delivered) == 1


@pytest.mark.parametrize("to", [(0, 0), (SYSID, 0), (0, COMPID)])
def test_broadcast_addressing_is_accepted(service, sink, to):
    service.handle(target(quat(0.0, 0.0, 0.0), to=to), COMPANION, 0.0)
    assert len(sink.delivered) == 1


@pytest.mark.parametrize("to", [(SYSID + 1, COMPID), (SYSID, 2)])
def test_other_targets_are_ignored_and_counted(service, sink, to):
    assert service.handle(target(quat(0.0, 0.0, 0.0), to=to), COMPANION, 0.0) == []
    assert sink.delivered == [] and sink.rejected == []
    assert service.stats().ignored_target == 1


def test_position_targets_are_unsupported_silently(service, sink):
    local = mavlink.MAVLink_set_position_target_local_ned_message(
        0, SYSID, COMPID, 1, 0, 10, 0, -50, 0, 0, 0, 0, 0, 0, 0, 0
    )
    glob = mavlink.MAVLink_set_position_target_global_int_message(
        0, SYSID, COMPID, 6, 0, 473977419, 85455940, 50, 0, 0, 0, 0, 0, 0, 0, 0
    )
    assert service.handle(local, COMPANION, 0.0) == []
    assert service.handle(glob, COMPANION, 0.0) == []
    assert service.stats().unsupported == 2
    assert sink.delivered == []


def test_setpoint_crosses_the_wire():
    sink = Sink()
    service = SetpointService(SYSID, COMPID, sink.deliver, HeartbeatService().statustext)
    client, vehicle = Codec(*COMPANION), Codec(SYSID, COMPID)
    (msg,) = vehicle.decode(client.encode(target(quat(math.radians(20), 0.0, 0.0), 0.6)))
    service.handle(msg, (msg.get_srcSystem(), msg.get_srcComponent()), 0.0)
    sp = sink.delivered[0][0]
    assert sp.roll_rad == pytest.approx(math.radians(20), abs=1e-6)  # float32 on the wire
    assert sp.thrust_frac == pytest.approx(0.6, abs=1e-7)


def test_params_are_validated():
    with pytest.raises(ValueError, match="quat_norm_tolerance"):
        SetpointParams(quat_norm_tolerance=NAN)
    with pytest.raises(ValueError, match="status_interval_s"):
        SetpointParams(status_interval_s=-1.0)


# --------------------------------------------------------------------------- properties

angles = st.floats(-math.pi, math.pi)


@given(roll=st.floats(-3.1, 3.1), pitch=st.floats(-1.5, 1.5), yaw=angles)
def test_roll_pitch_round_trip(roll, pitch, yaw):
    r, p = quaternion_to_roll_pitch(*quat(roll, pitch, yaw))
    assert r == pytest.approx(roll, abs=1e-9)
    assert p == pytest.approx(pitch, abs=1e-9)


floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


@given(
    q=st.lists(floats, min_size=4, max_size=4),
    thrust=floats,
    mask=st.integers(0, 255),
    stamp=st.integers(0, 2**32 - 1),
)
def test_anything_delivered_is_finite_and_in_range(q, thrust, mask, stamp):
    sink = Sink()
    service = SetpointService(
        SYSID, COMPID, sink.deliver, HeartbeatService().statustext, on_reject=sink.reject
    )
    service.handle(target(quat(0.1, 0.1, 0.0), 0.5), COMPANION, 0.0)  # a good one to keep
    service.handle(target(q, thrust, mask, stamp), COMPANION, 0.5)
    assert len(sink.delivered) + len(sink.rejected) == 2
    for sp, _ in sink.delivered:
        assert all(math.isfinite(v) for v in (sp.roll_rad, sp.pitch_rad, sp.thrust_frac))
        assert abs(sp.roll_rad) <= math.pi and abs(sp.pitch_rad) <= math.pi / 2
        assert 0.0 <= sp.thrust_frac <= 1.0


def test_the_first_peer_owns_the_setpoint_stream_until_it_falls_silent() -> None:
    owner = SetpointOwner(gap_s=0.5)
    assert owner.admits("companion", 0.0)
    assert not owner.admits("intruder", 0.1)
    assert owner.admits("companion", 0.2)
    assert not owner.admits("intruder", 0.65)  # the owner spoke 0.45 s ago
    assert owner.admits("intruder", 0.75)  # silent for the gap: a new owner
    assert not owner.admits("companion", 0.85)
