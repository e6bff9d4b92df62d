"""The per-aircraft safety layer (companion/law/safety.py, docs/safety.md).

Assumed: the default envelope and ``SafetyParams(enabled=True)`` (safety distance 10 m,
separation 10 m); closed loops fly the emulator's fixed-wing dynamics with the default inner
loop (roll lag 0.15 s, 120°/s) at 50 Hz control and 250 Hz physics; in-process runs are the
FW-3 formation (three followers, 18 m/s) against a wall, a U-shaped dead end and a close pair
of towers, 90 s each.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion import frames
from companion.law import kernel
from companion.law.cycle import FollowerStates, control_cycle, initial_memory
from companion.law.inversion import AttitudeSetpoints
from companion.law.obstacles import Obstacle
from companion.law.params import (
    AvoidanceMethod,
    Envelope,
    LawParams,
    SafetyParams,
    fixed_wing_scale,
    paper_scale,
)
from companion.law.safety import SafetyAction, SafetyMemory, filter_setpoints, obstacle_rows
from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import state_array, velocity_ned_m_s
from fake_autopilot.simulation import Simulation
from fake_autopilot.world import World
from tools.report import metrics
from tools.simulation import fw_scenarios as fw
from tools.simulation.inprocess import (
    SIM_HOME,
    fly_scenario,
    scenario_params,
    trimmed_states,
)
from tools.simulation.scenario_file import Tower

ENV = Envelope()
SAFETY = SafetyParams(enabled=True)
TURN_RADIUS_M = ENV.min_turn_radius_m


def _tower(x: float, y: float, radius: float) -> Obstacle:
    return Obstacle(np.array([x, y, 100.0]), radius, 100.0)


def _setpoints(roll: float, pitch: float, thrust: float) -> AttitudeSetpoints:
    return AttitudeSetpoints(np.array([roll]), np.array([pitch]), np.array([thrust]))


angles = st.floats(-math.pi, math.pi, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(
    x=st.floats(-200.0, 200.0),
    y=st.floats(-200.0, 200.0),
    heading=angles,
    speed=st.floats(0.0, 30.0),
    roll=st.one_of(st.floats(-10.0, 10.0), st.just(math.nan), st.just(math.inf)),
    pitch=st.one_of(st.floats(-10.0, 10.0), st.just(math.nan)),
    thrust=st.one_of(st.floats(-5.0, 5.0), st.just(-math.inf)),
)
def test_output_is_always_inside_the_envelope(x, y, heading, speed, roll, pitch, thrust) -> None:
    """Whatever the nominal command and the state, the output is finite and within the bank,
    pitch and thrust limits."""
    pos = np.array([[x, y, 100.0], [x + 30.0, y, 100.0]])
    vel = np.tile([speed * math.cos(heading), speed * math.sin(heading), 0.0], (2, 1))
    nominal = AttitudeSetpoints(np.full(2, roll), np.full(2, pitch), np.full(2, thrust))
    out = filter_setpoints(
        SafetyMemory.initial(2), pos, vel, nominal, [_tower(0.0, 0.0, 20.0)], ENV, SAFETY, 0.02
    )
    sp = out.setpoints
    for values in (sp.roll_ned_rad, sp.pitch_rad, sp.thrust_frac):
        assert np.all(np.isfinite(values))
    assert np.all(np.abs(sp.roll_ned_rad) <= ENV.bank_max_rad)
    assert np.all(np.abs(sp.pitch_rad) <= ENV.pitch_max_rad)
    assert np.all((sp.thrust_frac >= 0.0) & (sp.thrust_frac <= 1.0))


@settings(max_examples=100, deadline=None)
@given(
    bearing=angles,
    heading=angles,
    distance=st.floats(400.0, 5000.0),
    roll=st.floats(-ENV.bank_max_rad, ENV.bank_max_rad),
    pitch=st.floats(-0.3, 0.3),
    thrust=st.floats(0.0, 1.0),
)
def test_far_from_danger_the_nominal_passes_bit_for_bit(
    bearing, heading, distance, roll, pitch, thrust
) -> None:
    """Tower and other aircraft beyond any escape's reach: the nominal comes out unchanged."""
    pos = np.array(
        [[0.0, 0.0, 100.0], [distance * math.cos(bearing), distance * math.sin(bearing), 100.0]]
    )
    vel = np.tile([18.0 * math.cos(heading), 18.0 * math.sin(heading), 0.0], (2, 1))
    tower = _tower(-distance * math.cos(bearing), -distance * math.sin(bearing), 30.0)
    nominal = AttitudeSetpoints(np.full(2, roll), np.full(2, pitch), np.full(2, thrust))
    out = filter_setpoints(SafetyMemory.initial(2), pos, vel, nominal, [tower], ENV, SAFETY, 0.02)
    assert np.array_equal(out.setpoints.roll_ned_rad, nominal.roll_ned_rad)
    assert np.array_equal(out.setpoints.pitch_rad, nominal.pitch_rad)
    assert np.array_equal(out.setpoints.thrust_frac, nominal.thrust_frac)
    assert not out.overridden.any()
    assert np.all(np.isinf(out.clearance_m))


def _closed_loop(
    start_enu: np.ndarray, heading: float, tower: Obstacle, duration_s: float, filtered: bool = True
) -> tuple[float, float]:
    """Fly one aircraft whose nominal command banks hard toward the tower's axis, through
    the filter, on the emulator's dynamics; return (min clearance to the tower's surface,
    share of cycles overridden)."""
    af = Airframe.default()
    vel = np.array([[18.0 * math.cos(heading), 18.0 * math.sin(heading), 0.0]])
    initial = trimmed_states(start_enu[None, :], vel, af).to_states()
    sim = Simulation(World(SIM_HOME, ()), [af], initial, 0.004)
    pos_ned = state_array(initial)[:, :3]
    vel_ned = np.array([velocity_ned_m_s(st) for st in initial])
    memory = SafetyMemory.initial(1)
    rows = obstacle_rows([tower])
    pitch = af.alpha_for_lift_rad(af.mass_kg * af.g_m_s2 / math.cos(ENV.bank_max_rad), 18.0)
    clearance, overridden = math.inf, 0
    n_cycles = round(duration_s * 50)
    for k in range(n_cycles):
        p, v = frames.vec_enu_from_ned(pos_ned), frames.vec_enu_from_ned(vel_ned)
        to_tower = tower.center_m[:2] - p[0, :2]
        error = math.remainder(
            math.atan2(to_tower[1], to_tower[0]) - math.atan2(v[0, 1], v[0, 0]), 2 * math.pi
        )
        bank = math.copysign(ENV.bank_max_rad, error) if abs(error) > 0.05 else 0.0
        out = filter_setpoints(
            memory, p, v, _setpoints(-bank, pitch, 0.6), rows, ENV, SAFETY, 0.0 if k == 0 else 0.02
        )
        memory = out.memory
        overridden += int(out.overridden[0])
        sp = out.setpoints if filtered else _setpoints(-bank, pitch, 0.6)
        cmd = np.array([[sp.roll_ned_rad[0], sp.pitch_rad[0], sp.thrust_frac[0]]])
        result = sim.step(cmd, 5)
        pos_ned, vel_ned = result.states[:, :3], result.velocity_ned_m_s
        q = frames.vec_enu_from_ned(pos_ned)[0]
        dist = math.hypot(*(q[:2] - tower.center_m[:2])) - tower.radius_m
        clearance = min(clearance, dist)
    return clearance, overridden / n_cycles


@settings(max_examples=12, deadline=None)
@given(
    radius=st.floats(5.0, 40.0),
    bearing=angles,
    heading=angles,
    extra=st.floats(0.0, 60.0),
)
def test_closed_loop_against_a_nominal_steering_at_the_tower_keeps_the_safety_distance(
    radius, bearing, heading, extra
) -> None:
    """Start outside the safety region by at least one turn diameter, heading anywhere; the
    nominal command banks hard at the tower for 25 s: the clearance never drops below the
    safety distance."""
    tower = _tower(0.0, 0.0, radius)
    distance = radius + SAFETY.safety_distance_m + 2.0 * TURN_RADIUS_M + extra
    start = np.array([distance * math.cos(bearing), distance * math.sin(bearing), 100.0])
    clearance, _ = _closed_loop(start, heading, tower, 25.0)
    assert clearance >= SAFETY.safety_distance_m


def test_closed_loop_without_the_filter_hits_the_tower() -> None:
    """The adversarial nominal of the closed loop does fly into the tower unfiltered, so what
    the property above checks is the filter's doing."""
    start, tower = np.array([-150.0, 40.0, 100.0]), _tower(0.0, 0.0, 20.0)
    unfiltered, _ = _closed_loop(start, 0.0, tower, 15.0, filtered=False)
    guarded, share = _closed_loop(start, 0.0, tower, 15.0)
    assert unfiltered < 0.0
    assert guarded >= SAFETY.safety_distance_m and share > 0.0


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(-100.0, 100.0),
    y=st.floats(-100.0, 100.0),
    z=st.floats(-50.0, 300.0),
    radius=st.floats(1.0, 50.0),
    half=st.floats(1.0, 100.0),
)
def test_prism_distance_of_a_circular_footprint_is_the_cylinder_distance(x, y, z, radius, half):
    obstacle = Obstacle(np.array([3.0, -4.0, 100.0]), radius, half)
    row = obstacle_rows([obstacle])[0]
    expected = metrics.cylinder_distance_m(np.array([x, y, z]), obstacle.center_m, radius, half)
    assert kernel.prism_distance(row, x, y, z) == pytest.approx(float(expected), abs=1e-9)


def test_head_on_near_the_tower_the_filter_turns_away_and_latches() -> None:
    """Heading at a tower 50 m from its surface with a wings-level nominal: no escape turn
    is left after the commit time, so an escape is flown, at the bank limit, and kept while
    latched even though the nominal asks for straight flight."""
    rows = obstacle_rows([_tower(0.0, 0.0, 30.0)])
    pos, vel = np.array([[-80.0, 0.0, 100.0]]), np.array([[18.0, 0.0, 0.0]])
    nominal = _setpoints(0.0, 0.05, 0.5)
    first = filter_setpoints(SafetyMemory.initial(1), pos, vel, nominal, rows, ENV, SAFETY, 0.02)
    assert first.overridden[0]
    assert first.action[0] in (
        SafetyAction.LEFT,
        SafetyAction.RIGHT,
        SafetyAction.CLIMB_LEFT,
        SafetyAction.CLIMB_RIGHT,
    )
    assert abs(first.setpoints.roll_ned_rad[0]) == pytest.approx(ENV.bank_max_rad)
    # Far away the next cycle, but the escape is latched for latch_s.
    away = np.array([[-5000.0, 0.0, 100.0]])
    second = filter_setpoints(first.memory, away, vel, nominal, rows, ENV, SAFETY, 0.02)
    assert second.action[0] == first.action[0]
    later = second
    for _ in range(round(SAFETY.latch_s / 0.02) + 1):
        later = filter_setpoints(later.memory, away, vel, nominal, rows, ENV, SAFETY, 0.02)
    assert later.action[0] == SafetyAction.NOMINAL
    assert later.setpoints.roll_ned_rad[0] == 0.0


def test_two_aircraft_head_on_are_kept_apart_by_the_separation() -> None:
    """Two followers head-on 150 m apart at 18 m/s, nominal straight: the filter overrides
    at least one of them before the pair's escapes run out."""
    pos = np.array([[-75.0, 0.0, 100.0], [75.0, 0.0, 100.0]])
    vel = np.array([[18.0, 0.0, 0.0], [-18.0, 0.0, 0.0]])
    nominal = AttitudeSetpoints(np.zeros(2), np.full(2, 0.05), np.full(2, 0.5))
    memory = SafetyMemory.initial(2)
    far = filter_setpoints(memory, pos * 4.0, vel, nominal, [], ENV, SAFETY, 0.02)
    assert not far.overridden.any()
    near = filter_setpoints(memory, pos * 0.5, vel, nominal, [], ENV, SAFETY, 0.02)
    assert near.overridden.any()


def test_bad_safety_parameters_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"SafetyParams\.safety_distance_m"):
        SafetyParams(safety_distance_m=-1.0)
    with pytest.raises(ValueError, match=r"SafetyParams\.latch_s"):
        SafetyParams(latch_s=math.nan)
    with pytest.raises(ValueError, match="dt_s"):
        filter_setpoints(
            SafetyMemory.initial(1),
            np.zeros((1, 3)),
            np.ones((1, 3)),
            _setpoints(0.0, 0.0, 0.5),
            [],
            ENV,
            SAFETY,
            -1.0,
        )


def test_presets_the_cycle_reports_overrides_only_with_the_layer_on() -> None:
    """Both presets: off (opt-in); switched on in the fixed-wing preset, with the law's obstacle
    term off, a follower heading at a tower 40 m from its surface is overridden and the cycle
    says so. Paper scale: the setpoints are the law's own."""
    assert not fixed_wing_scale().safety.enabled and not paper_scale().safety.enabled
    assert fixed_wing_scale().safety.safety_distance_m == fixed_wing_scale().avoidance.safety_m
    blind = _with_layer(fixed_wing_scale())
    blind = dataclasses.replace(
        blind, avoidance=dataclasses.replace(blind.avoidance, method=AvoidanceMethod.NONE)
    )
    tower = [_tower(0.0, 0.0, 30.0)]
    states = FollowerStates(np.array([[-70.0, 0.0, 100.0]]), np.array([[18.0, 0.0, 0.0]]))
    for params, expect in ((blind, True), (paper_scale(), False)):
        memory = initial_memory([-70.0, 29.0, 100.0], [18.0, 0.0, 0.0], 1, 1, params)
        out = control_cycle(memory, states, [2000.0, 29.0, 100.0], tower, params, 0.02)
        assert bool(out.overridden[0]) is expect
        assert bool(out.safety_action[0] != SafetyAction.NOMINAL) is expect
        if expect:
            assert any("safety layer" in note for note in out.diagnostics.notes)
        else:
            assert np.isinf(out.safety_clearance_m[0])
            assert out.setpoints.roll_ned_rad[0] == -out.bank_rad[0]


def _with_layer(params: LawParams) -> LawParams:
    """``params`` with the safety layer switched on, as ``[formation.safety] enabled = true``."""
    return dataclasses.replace(params, safety=dataclasses.replace(params.safety, enabled=True))


def _row(x: float, y: float, r: float) -> Tower:
    return Tower(
        center_m=(x, y, 100.0),
        radius_m=r,
        half_height_m=100.0,
        semi_axis_h_m=0.0,
        semi_axis_v_m=0.0,
    )


def _wall() -> tuple[Tower, ...]:
    """11 cylinders r = 10 m every 15 m (150 m) across the path, 700 m ahead."""
    return tuple(_row(700.0, -75.0 + 15.0 * k, 10.0) for k in range(11))


def _dead_end() -> tuple[Tower, ...]:
    """A U of cylinders r = 10 m every 15 m opening west: bottom at x = 800 m, arms ±60 m."""
    bottom = [_row(800.0, -60.0 + 15.0 * k, 10.0) for k in range(9)]
    arms = [_row(800.0 - 15.0 * k, y, 10.0) for y in (-60.0, 60.0) for k in range(1, 11)]
    return tuple(bottom + arms)


def _close_pair() -> tuple[Tower, ...]:
    """Two towers r = 25 m whose 40 m gap is narrower than the 58 m wide formation."""
    return (_row(700.0, -45.0, 25.0), _row(700.0, 45.0, 25.0))


@pytest.mark.parametrize("formation_level", [False, True], ids=["individual", "formation"])
@pytest.mark.parametrize("towers", [_wall(), _dead_end(), _close_pair()], ids=["wall", "U", "pair"])
def test_formation_through_clustered_towers_never_breaks_the_safety_distance(
    towers, formation_level
) -> None:
    sc = dataclasses.replace(fw.fw3(formation_level), towers=towers, duration_s=90.0)
    params = _with_layer(scenario_params(sc, fw.fw_airframe()))
    rec = fly_scenario(sc, params=params)
    assert rec.event_kind.size == 0  # no collision with a tower, another aircraft or the ground
    assert metrics.obstacle_distances_m(rec).min() >= params.safety.safety_distance_m
