"""The vehicle state machine: modes, offboard gate and loss, arming, setpoints, persona table."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import AttitudeCommand, PlaneState, step
from fake_autopilot.persona import PX4, FlightMode
from fake_autopilot.vehicle import (
    ArmedChanged,
    CommandResult,
    MissionCurrentChanged,
    MissionWaypoint,
    ModeChanged,
    StatusText,
    Vehicle,
    VehicleConfig,
    WaypointKind,
    waypoints_from_items,
)
from fake_autopilot.world import Home, ned_to_lla

STATE = PlaneState(0.0, 0.0, -100.0, 18.0, 0.0, 0.0, 0.0, 0.03)
AF = Airframe.default()


def stream(vehicle: Vehicle, start_s: float, end_s: float, rate_hz: float = 20.0) -> float:
    """Feed valid setpoints from start_s to end_s (inclusive); return the last time."""
    k = 0
    t = start_s
    while t <= end_s + 1e-9:
        assert vehicle.on_attitude_setpoint(0.2, 0.05, 0.5, t)
        k += 1
        t = start_s + k / rate_hz
    return start_s + (k - 1) / rate_hz


# --------------------------------------------------------------------------- persona
def test_px4_custom_modes_and_do_set_mode_decoding() -> None:
    assert PX4.custom_mode(FlightMode.OFFBOARD) == 0x00060000
    assert PX4.custom_mode(FlightMode.AUTO_LOITER) == 0x03040000
    assert PX4.custom_mode(FlightMode.AUTO_MISSION) == 0x04040000
    assert PX4.custom_mode(FlightMode.AUTO_RTL) == 0x05040000
    for row in PX4:
        assert PX4.mode_from_custom_mode(row.custom_mode) is row.mode
        assert PX4.mode_from_name(row.name) is row.mode
    assert PX4.decode_do_set_mode(1, 6, float("nan")) is FlightMode.OFFBOARD
    assert PX4.decode_do_set_mode(129, 4, 3) is FlightMode.AUTO_LOITER
    assert PX4.decode_do_set_mode(0, 4, 3) is None  # CUSTOM_MODE_ENABLED missing
    assert PX4.decode_do_set_mode(1, 4, 9.5) is None
    assert PX4.decode_do_set_mode(1, 42, 0) is None
    assert PX4.base_mode(FlightMode.AUTO_LOITER, armed=True) == 1 | 4 | 8 | 16 | 128
    assert PX4.base_mode(FlightMode.MANUAL, armed=False) == 1 | 64


def test_persona_names_match_pymavlink() -> None:
    mavutil = pytest.importorskip("pymavlink.mavutil")
    for row in PX4:
        decoded = mavutil.interpret_px4_mode(PX4.base_mode(row.mode, True), row.custom_mode)
        assert decoded == row.name


# --------------------------------------------------------------------------- start and modes
def test_initial_vehicle_is_airborne_armed_and_loitering() -> None:
    vehicle = Vehicle.initial()
    assert vehicle.mode is FlightMode.AUTO_LOITER and vehicle.armed and vehicle.in_air
    assert vehicle.custom_mode == 0x03040000
    assert vehicle.system_status == 4
    with pytest.raises(ValueError, match="OFFBOARD"):
        Vehicle.initial(FlightMode.OFFBOARD)


def test_mode_transitions_emit_events() -> None:
    vehicle = Vehicle.initial()
    assert vehicle.request_mode(FlightMode.AUTO_RTL, 1.0).accepted
    assert vehicle.request_mode(FlightMode.STABILIZED, 2.0).accepted
    assert vehicle.request_mode(FlightMode.STABILIZED, 2.5).accepted  # same mode: no event
    assert vehicle.request_mode(FlightMode.AUTO_LOITER, 3.0).accepted
    events = [e for e in vehicle.tick(STATE, 3.0) if isinstance(e, ModeChanged)]
    assert [(e.old, e.new, e.reason) for e in events] == [
        (FlightMode.AUTO_LOITER, FlightMode.AUTO_RTL, "command"),
        (FlightMode.AUTO_RTL, FlightMode.STABILIZED, "command"),
        (FlightMode.STABILIZED, FlightMode.AUTO_LOITER, "command"),
    ]
    assert vehicle.tick(STATE, 3.1) == []


def test_mission_mode_needs_a_mission_and_unsupported_modes_are_refused() -> None:
    vehicle = Vehicle.initial()
    result = vehicle.request_mode(FlightMode.AUTO_MISSION, 0.0)
    assert (result.accepted, result.result_code) == (False, CommandResult.TEMPORARILY_REJECTED)
    assert result.statustext == "Switching to Mission is currently not available"
    result = vehicle.request_mode(FlightMode.AUTO_LAND, 0.0)
    assert (result.accepted, result.result_code) == (False, CommandResult.UNSUPPORTED)
    vehicle.set_mission([MissionWaypoint(0, 300.0, 0.0, 100.0)], 0.0)
    assert vehicle.request_mode(FlightMode.AUTO_MISSION, 0.0).accepted
    assert vehicle.mode is FlightMode.AUTO_MISSION


# --------------------------------------------------------------------------- offboard gate
def test_offboard_rejected_without_a_stream() -> None:
    vehicle = Vehicle.initial()
    result = vehicle.request_mode(FlightMode.OFFBOARD, 5.0)
    assert not result.accepted
    assert result.result_code is CommandResult.TEMPORARILY_REJECTED
    assert result.statustext == "Switching to Offboard is currently not available"
    assert vehicle.mode is FlightMode.AUTO_LOITER


def test_offboard_gate_needs_more_than_2_hz_for_one_second() -> None:
    vehicle = Vehicle.initial()
    last = stream(vehicle, 10.0, 10.9)
    assert not vehicle.request_mode(FlightMode.OFFBOARD, last).accepted  # only 0.9 s
    last = stream(vehicle, 10.95, 11.0)
    assert vehicle.offboard_available(last)
    assert vehicle.request_mode(FlightMode.OFFBOARD, last).accepted
    assert vehicle.mode is FlightMode.OFFBOARD


def test_offboard_gate_rejects_a_2_hz_stream_and_a_stale_one() -> None:
    slow = Vehicle.initial()
    stream(slow, 0.0, 3.0, rate_hz=2.0)  # exactly 2 Hz is not "more than 2 Hz"
    assert not slow.request_mode(FlightMode.OFFBOARD, 3.0).accepted
    stale = Vehicle.initial()
    last = stream(stale, 0.0, 2.0)
    assert stale.offboard_available(last + 0.4)
    assert not stale.request_mode(FlightMode.OFFBOARD, last + 0.6).accepted


def test_stream_restarts_after_a_gap() -> None:
    vehicle = Vehicle.initial()
    stream(vehicle, 0.0, 2.0)
    last = stream(vehicle, 3.0, 3.5)  # a 1 s gap: the second stream has only lasted 0.5 s
    assert not vehicle.offboard_available(last)


def go_offboard(vehicle: Vehicle) -> float:
    last = stream(vehicle, 0.0, 1.2)
    assert vehicle.request_mode(FlightMode.OFFBOARD, last).accepted
    vehicle.tick(STATE, last)
    return last


@pytest.mark.parametrize(
    ("action", "expected", "label"),
    [(0, FlightMode.AUTO_LOITER, "Hold"), (3, FlightMode.AUTO_RTL, "Return")],
)
def test_offboard_loss_failsafe(action: int, expected: FlightMode, label: str) -> None:
    config = VehicleConfig(offboard_loss_timeout_s=1.0, offboard_loss_action=action)
    vehicle = Vehicle.initial(config=config)
    last = go_offboard(vehicle)
    assert vehicle.tick(STATE, last + 0.99) == []  # within the timeout: still in offboard
    assert vehicle.mode is FlightMode.OFFBOARD
    events = vehicle.tick(STATE, last + 1.01)
    assert vehicle.mode is expected
    assert ModeChanged(FlightMode.OFFBOARD, expected, "failsafe", last + 1.01) in events
    texts = [e for e in events if isinstance(e, StatusText)]
    assert len(texts) == 1 and label in texts[0].text and len(texts[0].text) <= 50
    assert vehicle.system_status == 5
    assert vehicle.tick(STATE, last + 2.0) == []  # reported once


def test_link_timers_scale_with_the_speedup() -> None:
    """At speedup 4 a 20 Hz wall-clock stream arrives at 5 Hz of simulated time, with gaps of up
    to 4 × 0.5 s counted as one stream, and the loss timeout is 4 × COM_OF_LOSS_T."""
    config = VehicleConfig(offboard_loss_timeout_s=1.0, link_time_scale=4.0)
    vehicle = Vehicle.initial(config=config)
    last = stream(vehicle, 0.0, 1.6, rate_hz=1.0 / 0.8)  # 0.8 s gaps: one unbroken stream
    assert vehicle.request_mode(FlightMode.OFFBOARD, last).accepted
    vehicle.tick(STATE, last)
    assert vehicle.tick(STATE, last + 3.9) == []
    assert vehicle.mode is FlightMode.OFFBOARD
    vehicle.tick(STATE, last + 4.1)
    assert vehicle.mode is FlightMode.AUTO_LOITER
    unscaled = Vehicle.initial()
    last = stream(unscaled, 0.0, 1.6, rate_hz=1.0 / 0.8)
    assert not unscaled.request_mode(FlightMode.OFFBOARD, last).accepted
    with pytest.raises(ValueError, match="link_time_scale"):
        VehicleConfig(link_time_scale=0.0)


def test_setpoints_keep_offboard_alive() -> None:
    vehicle = Vehicle.initial()
    last = go_offboard(vehicle)
    for k in range(1, 200):
        t = last + 0.05 * k
        vehicle.on_attitude_setpoint(0.1, 0.05, 0.4, t)
        assert vehicle.tick(STATE, t) == []
    assert vehicle.mode is FlightMode.OFFBOARD


# --------------------------------------------------------------------------- setpoints
@pytest.mark.parametrize(
    ("roll", "pitch", "thrust", "reason"),
    [
        (float("nan"), 0.0, 0.5, "not finite"),
        (0.0, float("inf"), 0.5, "not finite"),
        (0.0, 0.0, 1.5, "thrust outside 0..1"),
        (0.0, 0.0, -0.1, "thrust outside 0..1"),
        (4.0, 0.0, 0.5, "attitude out of range"),
    ],
)
def test_bad_setpoint_rejected_counted_and_last_good_kept(
    roll: float, pitch: float, thrust: float, reason: str
) -> None:
    vehicle = Vehicle.initial()
    last = go_offboard(vehicle)
    good = vehicle.last_setpoint
    assert not vehicle.on_attitude_setpoint(roll, pitch, thrust, last + 0.01)
    assert vehicle.rejected_setpoints == {reason: 1}
    assert vehicle.setpoints_rejected == 1
    assert vehicle.last_setpoint == good
    assert vehicle.command(STATE, AF, last + 0.01) == good
    # A rejected setpoint is no proof of life: the failsafe still fires on time.
    vehicle.tick(STATE, last + 1.05)
    assert vehicle.mode is FlightMode.AUTO_LOITER


def test_offboard_flies_the_setpoint_and_auto_modes_fly_guidance() -> None:
    vehicle = Vehicle.initial()
    last = go_offboard(vehicle)
    assert vehicle.on_attitude_setpoint(-0.3, 0.08, 0.7, last + 0.05)
    assert vehicle.command(STATE, AF, last + 0.05) == AttitudeCommand(-0.3, 0.08, 0.7)
    assert vehicle.request_mode(FlightMode.AUTO_LOITER, last + 0.1).accepted
    cmd = vehicle.command(STATE, AF, last + 0.1)
    assert cmd != AttitudeCommand(-0.3, 0.08, 0.7)
    assert abs(cmd.roll_rad) <= AF.bank_max_rad


# --------------------------------------------------------------------------- arming
def test_arming_rules() -> None:
    vehicle = Vehicle.initial()
    refused = vehicle.arm(False, False, 1.0)
    assert (refused.accepted, refused.result_code) == (False, CommandResult.TEMPORARILY_REJECTED)
    assert refused.statustext and vehicle.armed
    assert vehicle.arm(True, False, 1.0).accepted  # already armed
    assert vehicle.arm(False, True, 2.0).accepted  # forced (21196)
    assert not vehicle.armed and vehicle.system_status == 3
    assert vehicle.command(STATE, AF, 2.0).thrust_frac == 0.0
    assert vehicle.arm(True, False, 3.0).accepted and vehicle.armed
    events = vehicle.tick(STATE, 3.0)
    assert [e for e in events if isinstance(e, ArmedChanged)] == [
        ArmedChanged(False, True, 2.0),
        ArmedChanged(True, False, 3.0),
    ]
    crashed = PlaneState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, crashed=True)
    vehicle.tick(crashed, 4.0)
    assert vehicle.arm(False, False, 4.0).accepted  # on the ground disarming is fine
    assert vehicle.system_status == 6


# --------------------------------------------------------------------------- loiter entry
def test_loiter_is_entered_on_the_circle_and_holds_it() -> None:
    vehicle = Vehicle.initial(config=VehicleConfig(loiter_radius_m=80.0))
    state = PlaneState(50.0, -20.0, -120.0, 18.0, 0.0, 1.0, 0.0, 0.03)
    assert vehicle.request_mode(FlightMode.STABILIZED, 0.0).accepted
    assert vehicle.request_mode(FlightMode.AUTO_LOITER, 0.0).accepted
    vehicle.tick(state, 0.0)
    t = 0.0
    worst = 0.0
    heights = []
    for k in range(250 * 60):
        t = k * 0.004
        state = step(state, vehicle.command(state, AF, t), AF, 0.004)
        vehicle.tick(state, t)
        if t > 20.0:
            centre_n = 50.0 + 80.0 * math.cos(1.0 + math.pi / 2)
            centre_e = -20.0 + 80.0 * math.sin(1.0 + math.pi / 2)
            worst = max(
                worst, abs(math.hypot(state.north_m - centre_n, state.east_m - centre_e) - 80)
            )
            heights.append(-state.down_m)
    assert worst < 1.0
    assert max(abs(h - 120.0) for h in heights) < 0.5


# --------------------------------------------------------------------------- mission items
class _Item:
    def __init__(self, seq: int, command: int, frame: int, x: int, y: int, z: float, **p: float):
        self.seq, self.command, self.frame, self.x, self.y, self.z = seq, command, frame, x, y, z
        self.param1 = p.get("param1", 0.0)
        self.param2 = p.get("param2", 0.0)
        self.param3 = p.get("param3", 0.0)
        self.param4 = p.get("param4", 0.0)


def test_waypoints_from_mission_items() -> None:
    home = Home(47.397742, 8.545594, 488.0)
    lat, lon, _ = ned_to_lla(300.0, -150.0, 0.0, home)
    x, y = round(lat * 1e7), round(lon * 1e7)
    items = [
        _Item(0, 16, 6, x, y, 100.0, param2=15.0),  # relative altitude, acceptance 15 m
        _Item(1, 178, 2, 0, 0, 0.0),  # DO_CHANGE_SPEED: not a waypoint
        _Item(2, 16, 5, x, y, 588.0),  # AMSL
        _Item(3, 17, 3, x, y, 50.0, param3=-60.0),
        _Item(4, 20, 2, 0, 0, 0.0),
    ]
    wps = waypoints_from_items(items, home)
    assert [w.seq for w in wps] == [0, 2, 3, 4]
    assert wps[0].north_m == pytest.approx(300.0, abs=0.02)
    assert wps[0].east_m == pytest.approx(-150.0, abs=0.02)
    assert wps[0].altitude_m == pytest.approx(100.0)
    assert wps[0].acceptance_radius_m == 15.0
    assert wps[1].altitude_m == pytest.approx(100.0)
    assert wps[2].kind is WaypointKind.LOITER and wps[2].loiter_radius_m == 60.0
    assert wps[3].kind is WaypointKind.RETURN
    with pytest.raises(ValueError, match="frame 1"):
        waypoints_from_items([_Item(0, 16, 1, 0, 0, 0.0)], home)


def test_set_mission_current() -> None:
    vehicle = Vehicle.initial()
    vehicle.set_mission([MissionWaypoint(3, 0.0, 100.0, 100.0), MissionWaypoint(5, 0, 0, 90)], 0.0)
    assert vehicle.mission_current_seq == 3
    assert vehicle.set_mission_current(5, 1.0)
    assert not vehicle.set_mission_current(4, 1.0)
    assert vehicle.mission_current_seq == 5
    assert MissionCurrentChanged(5, 1.0) in vehicle.tick(STATE, 1.0)


# --------------------------------------------------------------------------- properties
@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["setpoint", "mode", "tick", "arm"]),
            st.floats(0.0, 0.6),
            st.sampled_from(list(FlightMode)),
            st.floats(allow_nan=True, allow_infinity=True),
        ),
        max_size=60,
    )
)
def test_any_sequence_of_inputs_keeps_the_vehicle_consistent(
    ops: list[tuple[str, float, FlightMode, float]],
) -> None:
    vehicle = Vehicle.initial()
    t = 0.0
    for kind, dt, mode, value in ops:
        t += dt
        if kind == "setpoint":
            vehicle.on_attitude_setpoint(value, 0.05, 0.5, t)
        elif kind == "mode":
            before = vehicle.mode
            result = vehicle.request_mode(mode, t)
            assert vehicle.mode is (mode if result.accepted else before)
        elif kind == "arm":
            vehicle.arm(value > 0, False, t)
        else:
            vehicle.tick(STATE, t)
        cmd = vehicle.command(STATE, AF, t)
        assert all(math.isfinite(v) for v in (cmd.roll_rad, cmd.pitch_rad, cmd.thrust_frac))
        if vehicle.mode is FlightMode.OFFBOARD:
            assert vehicle.last_setpoint is not None
        assert vehicle.mode not in (FlightMode.AUTO_LAND, FlightMode.AUTO_TAKEOFF)


# --------------------------------------------------------------------------- setters in flight
def fly(vehicle: Vehicle, state: PlaneState, t0: float, seconds: float) -> PlaneState:
    for k in range(round(seconds / 0.01)):
        t = t0 + 0.01 * k
        vehicle.tick(state, t)
        state = step(state, vehicle.command(state, AF, t), AF, 0.01)
    return state


def test_speed_change_keeps_the_loiter_centre() -> None:
    vehicle = Vehicle.initial()
    state = fly(vehicle, STATE, 0.0, 30.0)
    centre = (0.0, 80.0)  # entered heading north at (0, 0): centre 80 m to the east
    assert vehicle.set_airspeed_target(22.0)
    assert not vehicle.set_airspeed_target(float("nan"))
    state = fly(vehicle, state, 30.0, 60.0)
    assert state.airspeed_m_s == pytest.approx(22.0, abs=0.1)
    radius = math.hypot(state.north_m - centre[0], state.east_m - centre[1])
    assert radius == pytest.approx(80.0, abs=2.0)


def test_new_loiter_radius_and_new_home_take_effect_in_flight() -> None:
    vehicle = Vehicle.initial()
    state = fly(vehicle, STATE, 0.0, 10.0)
    vehicle.configure(VehicleConfig(loiter_radius_m=120.0))
    state = fly(vehicle, state, 10.0, 90.0)
    assert math.hypot(state.north_m, state.east_m - 80.0) == pytest.approx(120.0, abs=2.5)
    assert vehicle.request_mode(FlightMode.AUTO_RTL, 100.0).accepted
    state = fly(vehicle, state, 100.0, 5.0)
    vehicle.set_home_ned(-600.0, 300.0, 0.0)
    state = fly(vehicle, state, 105.0, 120.0)
    assert math.hypot(state.north_m + 600.0, state.east_m - 300.0) == pytest.approx(120.0, abs=2.5)
    with pytest.raises(ValueError, match="finite"):
        vehicle.set_home_ned(float("nan"), 0.0, 0.0)
