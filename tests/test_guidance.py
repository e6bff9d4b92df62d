"""Built-in guidance: loiter circles, mission legs, RTL, envelope limits."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import PlaneState, step
from fake_autopilot.guidance import (
    GuidanceTarget,
    LegTarget,
    LevelTarget,
    LoiterTarget,
    guide,
    loiter_entry_center,
)
from fake_autopilot.persona import FlightMode
from fake_autopilot.vehicle import (
    MissionItemReached,
    MissionWaypoint,
    Vehicle,
    VehicleConfig,
    WaypointKind,
)

AF = Airframe.default()
DT = 0.01  # coarser than the emulator's 250 Hz to keep the closed-loop flights quick


def fly(start: PlaneState, target: GuidanceTarget, seconds: float) -> list[PlaneState]:
    """Fly ``target`` for ``seconds``; return every state."""
    track = []
    state = start
    for _ in range(round(seconds / DT)):
        state = step(state, guide(state, AF, target), AF, DT)
        track.append(state)
    return track


@pytest.mark.parametrize(("radius", "clockwise"), [(80.0, True), (50.0, True), (120.0, False)])
def test_loiter_holds_a_circle_of_the_set_radius(radius: float, clockwise: bool) -> None:
    # Start well off the circle, low and slow: the field must bring it in.
    start = PlaneState(400.0, -300.0, -70.0, 15.0, 0.0, 2.5, 0.0, 0.05)
    track = fly(start, LoiterTarget(0.0, 0.0, 100.0, radius, clockwise), 120.0)
    settled = track[round(60.0 / DT) :]
    errors = [abs(math.hypot(s.north_m, s.east_m) - radius) for s in settled]
    heights = [-s.down_m for s in settled]
    turn = sum(
        math.remainder(b.heading_rad - a.heading_rad, 2 * math.pi)
        for a, b in itertools.pairwise(settled)
    )
    state = track[-1]
    assert max(errors) < 0.02 * radius
    assert max(abs(h - 100.0) for h in heights) < 0.5
    assert (turn > 0) == clockwise  # heading increases on a clockwise circle (NED)
    assert abs(state.airspeed_m_s - AF.airspeed_cruise_m_s) < 0.1


def test_loiter_entry_centre_puts_the_aircraft_on_the_circle() -> None:
    state = PlaneState(10.0, 20.0, -100.0, 18.0, 0.0, 0.5, 0.0, 0.0)
    for clockwise in (True, False):
        n, e = loiter_entry_center(state, 80.0, clockwise)
        assert math.hypot(n - 10.0, e - 20.0) == pytest.approx(80.0)
        # The centre is perpendicular to the course: right for clockwise, left otherwise.
        course = (math.cos(0.5), math.sin(0.5))
        to_centre = (n - 10.0, e - 20.0)
        assert course[0] * to_centre[0] + course[1] * to_centre[1] == pytest.approx(0.0, abs=1e-9)
        cross = course[0] * to_centre[1] - course[1] * to_centre[0]
        assert (cross > 0) == clockwise


def test_leg_converges_on_the_line_and_climbs_within_the_limits() -> None:
    start = PlaneState(0.0, 150.0, -100.0, 18.0, 0.0, 1.2, 0.0, 0.05)
    track = fly(start, LegTarget(0.0, 0.0, 3000.0, 0.0, 150.0), 60.0)
    assert max(abs(s.gamma_rad) for s in track) <= AF.gamma_max_rad
    assert max(abs(s.east_m) for s in track[round(45.0 / DT) :]) < 1.0
    state = track[-1]
    assert -state.down_m == pytest.approx(150.0, abs=0.5)
    assert abs(math.remainder(state.heading_rad, 2 * math.pi)) < 0.01


def test_level_target_flies_wings_level_at_cruise() -> None:
    state = fly(PlaneState(0.0, 0.0, -100.0, 22.0, 0.1, 0.0, 0.4, 0.1), LevelTarget(), 30.0)[-1]
    assert abs(state.roll_rad) < 1e-3 and abs(state.gamma_rad) < 1e-3
    assert state.airspeed_m_s == pytest.approx(AF.airspeed_cruise_m_s, abs=0.05)


def run_vehicle(vehicle: Vehicle, state: PlaneState, seconds: float, t0: float = 0.0):  # type: ignore[no-untyped-def]
    """Close the loop vehicle → dynamics; return (final state, events, track)."""
    events, track = [], []
    for k in range(round(seconds / DT)):
        t = t0 + k * DT
        events += vehicle.tick(state, t)
        state = step(state, vehicle.command(state, AF, t), AF, DT)
        track.append(state)
    return state, events, track


def test_mission_reaches_each_waypoint_in_order_then_circles_the_last() -> None:
    vehicle = Vehicle.initial(config=VehicleConfig(acceptance_radius_m=10.0))
    waypoints = [
        MissionWaypoint(1, 400.0, 0.0, 110.0),
        MissionWaypoint(2, 400.0, 400.0, 120.0),
        MissionWaypoint(3, 0.0, 400.0, 100.0),
    ]
    vehicle.set_mission(waypoints, 0.0)
    assert vehicle.request_mode(FlightMode.AUTO_MISSION, 0.0).accepted
    state = PlaneState(0.0, 0.0, -100.0, 18.0, 0.0, 0.0, 0.0, 0.03)
    state, events, track = run_vehicle(vehicle, state, 150.0)
    reached = [e for e in events if isinstance(e, MissionItemReached)]
    assert [e.seq for e in reached] == [1, 2, 3]
    times = [e.time_s for e in reached]
    assert times == sorted(times)
    # At each reported time the aircraft was inside the acceptance radius of that waypoint.
    for event, wp in zip(reached, waypoints, strict=True):
        s = track[round(event.time_s / DT) - 1]
        assert math.hypot(s.north_m - wp.north_m, s.east_m - wp.east_m) <= 10.0 + 18.0 * DT
    assert vehicle.progress.finished and vehicle.mode is FlightMode.AUTO_MISSION
    # Finished: it circles the last waypoint at the loiter radius.
    tail = [math.hypot(s.north_m, s.east_m - 400.0) for s in track[-2500:]]
    assert max(abs(r - vehicle.config.loiter_radius_m) for r in tail) < 2.0


def test_mission_loiter_and_return_items() -> None:
    vehicle = Vehicle.initial()
    vehicle.set_mission(
        [MissionWaypoint(0, 500.0, 0.0, 100.0), MissionWaypoint(1, 0, 0, 0, WaypointKind.RETURN)],
        0.0,
    )
    assert vehicle.request_mode(FlightMode.AUTO_MISSION, 0.0).accepted
    state = PlaneState(0.0, 0.0, -100.0, 18.0, 0.0, 0.0, 0.0, 0.03)
    _, events, _ = run_vehicle(vehicle, state, 40.0)
    assert [e.seq for e in events if isinstance(e, MissionItemReached)] == [0, 1]
    assert vehicle.mode is FlightMode.AUTO_RTL


def test_rtl_heads_home_and_circles_it() -> None:
    vehicle = Vehicle.initial()
    state = PlaneState(1500.0, -900.0, -130.0, 18.0, 0.0, 0.3, 0.0, 0.03)
    assert vehicle.request_mode(FlightMode.AUTO_RTL, 0.0).accepted
    state, _, track = run_vehicle(vehicle, state, 200.0)
    distances = [math.hypot(s.north_m, s.east_m) for s in track]
    start = distances[0]
    # It turns toward home within a few seconds, then closes in steadily.
    arrive = next(k for k, d in enumerate(distances) if d < 100.0)
    assert arrive * DT < (start - 100.0) / 18.0 + 25.0
    closing = distances[round(10.0 / DT) : arrive]
    assert all(b < a for a, b in zip(closing[::250], closing[250::250], strict=False))
    tail = distances[-5000:]
    assert max(abs(d - vehicle.config.loiter_radius_m) for d in tail) < 2.0
    assert -state.down_m == pytest.approx(130.0, abs=0.5)  # RTL keeps its entry altitude


@settings(max_examples=300, deadline=None)
@given(
    north=st.floats(-5000, 5000),
    east=st.floats(-5000, 5000),
    down=st.floats(-500, -1),
    airspeed=st.floats(5.0, 40.0),
    gamma=st.floats(-0.6, 0.6),
    heading=st.floats(-math.pi, math.pi),
    roll=st.floats(-3.0, 3.0),
    altitude=st.floats(10, 400),
    kind=st.sampled_from(["loiter", "leg", "level"]),
)
def test_guidance_respects_bank_stall_and_thrust_limits(
    north: float,
    east: float,
    down: float,
    airspeed: float,
    gamma: float,
    heading: float,
    roll: float,
    altitude: float,
    kind: str,
) -> None:
    state = PlaneState(north, east, down, airspeed, gamma, heading, roll, gamma + 0.05)
    target = {
        "loiter": LoiterTarget(0.0, 0.0, altitude, 80.0),
        "leg": LegTarget(0.0, 0.0, 1000.0, 500.0, altitude),
        "level": LevelTarget(),
    }[kind]
    cmd = guide(state, AF, target)
    assert abs(cmd.roll_rad) <= AF.bank_max_rad
    assert 0.0 <= cmd.thrust_frac <= 1.0
    cl = AF.cl0 + AF.cl_alpha_per_rad * (cmd.pitch_rad - gamma)
    assert cl <= 0.9 * AF.cl_max + 1e-9
    qs = 0.5 * AF.air_density_kg_m3 * AF.wing_area_m2 * airspeed**2
    assert qs * cl <= AF.load_factor_max * AF.mass_kg * AF.g_m_s2 * (1 + 1e-9)
