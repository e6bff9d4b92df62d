"""Command service: decoding, validation, effects and COMMAND_ACK (in-process, no sockets)."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fake_autopilot.persona import PX4, FlightMode
from fake_autopilot.services.command import (
    ACCEPTED,
    Arm,
    ChangeSpeed,
    CommandService,
    Effect,
    MavResult,
    Outcome,
    RequestMessage,
    SetHome,
    SetMessageInterval,
    SetMissionCurrent,
    SetMode,
)
from fake_autopilot.services.heartbeat import HeartbeatService
from mavwire.codec import mavlink
from mavwire.testing import Wire

NAN = math.nan
SYSID, COMPID = 3, 1
GCS = (245, 190)  # MAVSDK's ground-station ids
AUTO_RTL_CUSTOM_MODE = 0x05040000


class FakeShell:
    """Records every effect and answers with a scripted outcome (ACCEPTED by default)."""

    def __init__(self) -> None:
        self.effects: list[tuple[Effect, float]] = []
        self.outcomes: dict[type, Outcome] = {}

    def apply(self, effect: Effect, now_s: float) -> Outcome:
        self.effects.append((effect, now_s))
        return self.outcomes.get(type(effect), ACCEPTED)

    @property
    def applied(self) -> list[Effect]:
        return [e for e, _ in self.effects]


@pytest.fixture
def shell() -> FakeShell:
    return FakeShell()


@pytest.fixture
def service(shell: FakeShell) -> CommandService:
    return CommandService(SYSID, COMPID, shell.apply, HeartbeatService().statustext)


def long(command: int, *params: float, target=(SYSID, COMPID), confirmation: int = 0):
    p = [*params, *([NAN] * (7 - len(params)))]
    return mavlink.MAVLink_command_long_message(target[0], target[1], command, confirmation, *p)


def cmd_int(command: int, frame: int, p1: float, x: int, y: int, z: float, target=(SYSID, COMPID)):
    return mavlink.MAVLink_command_int_message(
        target[0], target[1], frame, command, 0, 0, p1, NAN, NAN, NAN, x, y, z
    )


def ack_of(out: list) -> mavlink.MAVLink_command_ack_message:
    assert out, "expected a reply"
    assert out[0].get_type() == "COMMAND_ACK"
    return out[0]


# --------------------------------------------------------------------------- arming


def test_arm_with_mavsdk_nan_params_is_accepted_and_acked_to_requester(service, shell):
    out = service.handle(long(400, 1.0), GCS, 12.5)
    ack = ack_of(out)
    assert (ack.command, ack.result) == (400, MavResult.ACCEPTED)
    assert (ack.target_system, ack.target_component) == GCS
    assert shell.effects == [(Arm(arm=True, force=False), 12.5)]


def test_force_magic_forces_disarm(service, shell):
    service.handle(long(400, 0.0, 21196.0), GCS, 0.0)
    assert shell.applied == [Arm(arm=False, force=True)]


@pytest.mark.parametrize("p1", [NAN, math.inf, 2.0, 0.5, -1.0])
def test_arm_with_bad_used_param_is_denied_and_not_applied(service, shell, p1):
    ack = ack_of(service.handle(long(400, p1), GCS, 0.0))
    assert ack.result == MavResult.DENIED
    assert shell.applied == []


def test_vehicle_refusal_becomes_the_ack_with_its_statustext(service, shell):
    shell.outcomes[Arm] = Outcome(MavResult.TEMPORARILY_REJECTED, "Disarming denied: in air")
    out = service.handle(long(400, 0.0), GCS, 0.0)
    assert ack_of(out).result == MavResult.TEMPORARILY_REJECTED
    assert [m.get_type() for m in out] == ["COMMAND_ACK", "STATUSTEXT"]
    assert out[1].text == "Disarming denied: in air"
    assert out[1].severity == mavlink.MAV_SEVERITY_WARNING


# --------------------------------------------------------------------------- modes


@pytest.mark.parametrize(
    ("p1", "p2", "p3", "mode"),
    [
        (1.0 + 128.0, 6.0, 0.0, FlightMode.OFFBOARD),  # MAVSDK offboard.start() while armed
        (1.0, 4.0, 3.0, FlightMode.AUTO_LOITER),  # hold
        (1.0, 4.0, 4.0, FlightMode.AUTO_MISSION),
        (1.0, 6.0, NAN, FlightMode.OFFBOARD),  # sub mode left unset
    ],
)
def test_do_set_mode_decodes_px4_main_and_sub(service, shell, p1, p2, p3, mode):
    ack = ack_of(service.handle(long(176, p1, p2, p3), GCS, 0.0))
    assert ack.result == MavResult.ACCEPTED
    assert shell.applied == [SetMode(mode)]


@pytest.mark.parametrize(
    ("p1", "p2"),
    [(0.0, 6.0), (128.0, 6.0), (NAN, 6.0), (1.0, NAN), (1.0, 6.5), (1.0, 300.0), (1.0, 99.0)],
)
def test_do_set_mode_without_custom_flag_or_with_bad_mode_is_denied(service, shell, p1, p2):
    assert ack_of(service.handle(long(176, p1, p2, 0.0), GCS, 0.0)).result == MavResult.DENIED
    assert shell.applied == []


def test_offboard_gate_rejection_reaches_the_client(service, shell):
    text = "Switching to Offboard is currently not available"
    shell.outcomes[SetMode] = Outcome(MavResult.TEMPORARILY_REJECTED, text)
    out = service.handle(long(176, 1.0, 6.0, 0.0), GCS, 0.0)
    assert ack_of(out).result == MavResult.TEMPORARILY_REJECTED
    assert out[1].get_type() == "STATUSTEXT" and out[1].text == text


def test_legacy_set_mode_is_acked_as_do_set_mode(service, shell):
    msg = mavlink.MAVLink_set_mode_message(SYSID, 1, AUTO_RTL_CUSTOM_MODE)
    ack = ack_of(service.handle(msg, GCS, 0.0))
    assert (ack.command, ack.result) == (176, MavResult.ACCEPTED)
    assert shell.applied == [SetMode(FlightMode.AUTO_RTL)]


@pytest.mark.parametrize(("base", "custom"), [(0, AUTO_RTL_CUSTOM_MODE), (1, 0x00990000)])
def test_legacy_set_mode_without_flag_or_with_unknown_mode_is_denied(service, shell, base, custom):
    ack = ack_of(service.handle(mavlink.MAVLink_set_mode_message(SYSID, base, custom), GCS, 0.0))
    assert (ack.command, ack.result) == (176, MavResult.DENIED)
    assert shell.applied == []


def test_legacy_set_mode_for_another_system_is_ignored(service, shell):
    msg = mavlink.MAVLink_set_mode_message(SYSID + 1, 1, AUTO_RTL_CUSTOM_MODE)
    assert service.handle(msg, GCS, 0.0) == []
    assert shell.applied == []


def test_return_to_launch_switches_to_auto_rtl(service, shell):
    assert ack_of(service.handle(long(20), GCS, 0.0)).result == MavResult.ACCEPTED
    assert shell.applied == [SetMode(FlightMode.AUTO_RTL)]


def test_mission_start_sets_first_item_then_mission_mode(service, shell):
    service.handle(long(300, 2.0, 5.0), GCS, 0.0)
    assert shell.applied == [SetMissionCurrent(2), SetMode(FlightMode.AUTO_MISSION)]


def test_mission_start_without_first_item_keeps_current(service, shell):
    service.handle(long(300), GCS, 0.0)
    assert shell.applied == [SetMode(FlightMode.AUTO_MISSION)]


def test_first_refused_effect_stops_the_command(service, shell):
    shell.outcomes[SetMissionCurrent] = Outcome(MavResult.DENIED, "Mission item 9 out of range")
    out = service.handle(long(300, 9.0), GCS, 0.0)
    assert ack_of(out).result == MavResult.DENIED
    assert shell.applied == [SetMissionCurrent(9)]  # no mode switch after the refusal


@pytest.mark.parametrize(("p1", "effects"), [(3.0, [SetMissionCurrent(3)]), (-1.0, [])])
def test_set_mission_current(service, shell, p1, effects):
    assert ack_of(service.handle(long(224, p1), GCS, 0.0)).result == MavResult.ACCEPTED
    assert shell.applied == effects


@pytest.mark.parametrize("p1", [2.5, NAN, -2.0])
def test_set_mission_current_with_bad_seq_is_denied(service, shell, p1):
    assert ack_of(service.handle(long(224, p1), GCS, 0.0)).result == MavResult.DENIED


# --------------------------------------------------------------------------- messages & streams


def test_request_message_acks_before_the_requested_message(service, shell):
    home = mavlink.MAVLink_home_position_message(
        473977419, 85455940, 488000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0
    )
    shell.outcomes[RequestMessage] = Outcome(MavResult.ACCEPTED, messages=(home,))
    out = service.handle(long(512, 242.0), GCS, 0.0)
    assert [m.get_type() for m in out] == ["COMMAND_ACK", "HOME_POSITION"]
    assert shell.applied == [RequestMessage(242, 0.0)]


def test_request_message_the_shell_cannot_build_is_unsupported(service, shell):
    shell.outcomes[RequestMessage] = Outcome(MavResult.UNSUPPORTED)
    assert ack_of(service.handle(long(512, 9999.0), GCS, 0.0)).result == MavResult.UNSUPPORTED
    assert service.stats().unsupported == 1


@pytest.mark.parametrize(
    ("command", "params", "effect"),
    [
        (512, (148.0,), RequestMessage(148, 0.0)),
        (512, (242.0, 0.0), RequestMessage(242, 0.0)),
        (520, (1.0,), RequestMessage(148, 0.0)),
        (410, (), RequestMessage(242, 0.0)),
        (510, (33.0,), RequestMessage(244, 33.0)),
    ],
)
def test_message_requests_map_to_request_message(service, shell, command, params, effect):
    assert ack_of(service.handle(long(command, *params), GCS, 0.0)).result == MavResult.ACCEPTED
    assert shell.applied == [effect]


@pytest.mark.parametrize(
    ("p2", "interval_us"), [(-1.0, -1), (0.0, 0), (50_000.0, 50_000), (1e6 / 30, 33_333)]
)
def test_set_message_interval(service, shell, p2, interval_us):
    assert ack_of(service.handle(long(511, 32.0, p2), GCS, 0.0)).result == MavResult.ACCEPTED
    assert shell.applied == [SetMessageInterval(32, interval_us)]


@pytest.mark.parametrize("p2", [-2.0, -0.5, NAN, math.inf])
def test_set_message_interval_rejects_bad_intervals(service, shell, p2):
    assert ack_of(service.handle(long(511, 32.0, p2), GCS, 0.0)).result == MavResult.DENIED
    assert shell.applied == []


# --------------------------------------------------------------------------- speed & home


@pytest.mark.parametrize(
    ("params", "effects"),
    [
        ((0.0, 20.0, -1.0), [ChangeSpeed(20.0)]),
        ((1.0, 16.0), [ChangeSpeed(16.0)]),
        ((0.0, -1.0), []),
        ((0.0, -2.0), [ChangeSpeed(None)]),
    ],
)
def test_change_speed(service, shell, params, effects):
    assert ack_of(service.handle(long(178, *params), GCS, 0.0)).result == MavResult.ACCEPTED
    assert shell.applied == effects


@pytest.mark.parametrize(
    ("params", "result"),
    [((2.0, 3.0), MavResult.UNSUPPORTED), ((0.0, 0.0), MavResult.DENIED), ((0.0, NAN), 2)],
)
def test_change_speed_refusals(service, shell, params, result):
    assert ack_of(service.handle(long(178, *params), GCS, 0.0)).result == result
    assert shell.applied == []


def test_set_home_here(service, shell):
    service.handle(long(179, 1.0), GCS, 0.0)
    assert shell.applied == [SetHome()]


def test_set_home_from_command_long_degrees(service, shell):
    service.handle(long(179, 0.0, NAN, NAN, NAN, 47.5, 8.5, 500.0), GCS, 0.0)
    assert shell.applied == [SetHome(47.5, 8.5, 500.0)]


def test_set_home_from_command_int_scales_degrees_e7(service, shell):
    out = service.handle(cmd_int(179, 5, 0.0, 473_977_419, 85_455_940, 488.0), GCS, 0.0)
    assert ack_of(out).result == MavResult.ACCEPTED
    (home,) = shell.applied
    assert home.lat_deg == pytest.approx(47.3977419, abs=1e-9)
    assert home.lon_deg == pytest.approx(8.5455940, abs=1e-9)
    assert home.alt_amsl_m == 488.0


def test_set_home_in_relative_frame_is_an_unsupported_frame(service, shell):
    out = service.handle(cmd_int(179, 6, 0.0, 473_977_419, 85_455_940, 30.0), GCS, 0.0)
    assert ack_of(out).result == MavResult.UNSUPPORTED_MAV_FRAME
    assert shell.applied == []


def test_set_home_outside_the_globe_is_denied(service, shell):
    ack = ack_of(service.handle(long(179, 0.0, NAN, NAN, NAN, 95.0, 8.5, 500.0), GCS, 0.0))
    assert ack.result == MavResult.DENIED


# --------------------------------------------------------------------------- addressing etc.


def test_unknown_command_is_unsupported(service, shell):
    ack = ack_of(service.handle(long(31_010, 1.0), GCS, 0.0))
    assert (ack.command, ack.result) == (31_010, MavResult.UNSUPPORTED)
    assert shell.applied == []


@pytest.mark.parametrize("target", [(0, 0), (SYSID, 0), (0, COMPID)])
def test_broadcast_targets_are_answered(service, target):
    assert ack_of(service.handle(long(400, 1.0, target=target), GCS, 0.0)).result == 0


@pytest.mark.parametrize("target", [(SYSID + 1, COMPID), (SYSID, 100), (1, 0)])
def test_other_targets_are_ignored_and_counted(service, shell, target):
    assert service.handle(long(400, 1.0, target=target), GCS, 0.0) == []
    assert shell.applied == []
    assert service.stats().ignored_target == 1
    assert service.stats().received == 0


def test_duplicates_are_reacked_identically(service, shell):
    first = service.handle(long(176, 1.0, 6.0, 0.0, confirmation=0), GCS, 1.0)
    second = service.handle(long(176, 1.0, 6.0, 0.0, confirmation=1), GCS, 1.5)
    third = service.handle(long(176, 1.0, 6.0, 0.0, confirmation=1), GCS, 2.0)
    acks = [ack_of(o) for o in (first, second, third)]
    assert [(a.command, a.result, a.target_system) for a in acks] == [(176, 0, 245)] * 3
    assert shell.applied == [SetMode(FlightMode.OFFBOARD)] * 3  # "make it so" again: idempotent


def test_stats_count_each_kind(service, shell):
    shell.outcomes[SetMode] = Outcome(MavResult.TEMPORARILY_REJECTED)
    service.handle(long(400, 1.0), GCS, 0.0)
    service.handle(long(176, 1.0, 6.0), GCS, 0.0)
    service.handle(long(400, NAN), GCS, 0.0)
    service.handle(long(42_424), GCS, 0.0)
    service.handle(long(400, 1.0, target=(9, 1)), GCS, 0.0)
    stats = service.stats()
    assert (stats.received, stats.accepted, stats.refused, stats.unsupported) == (4, 1, 2, 1)
    assert stats.ignored_target == 1


def test_non_command_messages_are_not_answered(service):
    assert service.handle(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), GCS, 0.0) == []


def test_ack_survives_the_wire_with_target_extension():
    """NaN params cross the wire; the ACK's target fields are packed as MAVLink 2 extensions."""
    shell = FakeShell()
    service = CommandService(SYSID, COMPID, shell.apply, HeartbeatService().statustext)
    wire = Wire((245, 190), (SYSID, COMPID))
    received = wire.up(long(400, 1.0))
    assert math.isnan(received.param2)
    sender = (received.get_srcSystem(), received.get_srcComponent())
    (ack,) = wire.down([ack_of(service.handle(received, sender, 0.0))])
    assert (ack.command, ack.result, ack.target_system, ack.target_component) == (400, 0, 245, 190)


# --------------------------------------------------------------------------- properties

floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


def _all_finite(effect: Effect) -> bool:
    values = [getattr(effect, f.name) for f in dataclasses.fields(effect)]
    return all(math.isfinite(v) for v in values if isinstance(v, float))


@given(
    command=st.sampled_from([20, 176, 178, 179, 224, 300, 400, 410, 510, 511, 512, 520, 0, 65535]),
    params=st.lists(floats, min_size=7, max_size=7),
    confirmation=st.integers(0, 255),
)
def test_any_command_gets_one_ack_and_only_finite_effects(command, params, confirmation):
    shell = FakeShell()
    service = CommandService(SYSID, COMPID, shell.apply, HeartbeatService().statustext)
    out = service.handle(long(command, *params, confirmation=confirmation), GCS, 0.0)
    acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and out[0] is acks[0]
    assert acks[0].command == command and acks[0].result in set(MavResult)
    assert (acks[0].target_system, acks[0].target_component) == GCS
    assert all(_all_finite(e) for e in shell.applied)
    if acks[0].result != MavResult.ACCEPTED:
        assert shell.applied == []  # the fake shell accepts everything, so only checks refuse


@given(
    frame=st.integers(0, 21),
    x=st.integers(-(2**31), 2**31 - 1),
    y=st.integers(-(2**31), 2**31 - 1),
    z=floats,
    p1=floats,
)
def test_any_set_home_int_is_answered_and_stays_on_the_globe(frame, x, y, z, p1):
    shell = FakeShell()
    service = CommandService(SYSID, COMPID, shell.apply, HeartbeatService().statustext)
    ack = ack_of(service.handle(cmd_int(179, frame, p1, x, y, z), GCS, 0.0))
    for home in shell.applied:
        assert ack.result == MavResult.ACCEPTED
        assert home.lat_deg is None or -90.0 <= home.lat_deg <= 90.0
        assert home.lon_deg is None or -180.0 <= home.lon_deg <= 180.0


@given(
    base_mode=st.integers(0, 255),
    custom_mode=st.one_of(
        st.sampled_from([row.custom_mode for row in PX4]), st.integers(0, 2**32 - 1)
    ),
)
def test_any_legacy_set_mode_is_acked_as_176_and_taken_only_for_known_modes(base_mode, custom_mode):
    shell = FakeShell()
    service = CommandService(SYSID, COMPID, shell.apply, HeartbeatService().statustext)
    msg = mavlink.MAVLink_set_mode_message(SYSID, base_mode, custom_mode)
    ack = ack_of(service.handle(msg, GCS, 0.0))
    known = PX4.mode_from_custom_mode(custom_mode)
    expected = known if base_mode & 1 else None
    assert ack.command == 176
    assert ack.result == (MavResult.ACCEPTED if expected else MavResult.DENIED)
    assert shell.applied == ([SetMode(expected)] if expected else [])
