"""The compiled fleet kernel against the one-aircraft step, the interpreted fallback, the screen.

`advance_fleet` must give exactly the floats of `step` repeated per aircraft (they run the same
compiled model, but through a different loop, array packing and crash handling), its track and
velocity outputs must be the positions and `velocity_ned_m_s` of those steps, and with
``NUMBA_DISABLE_JIT=1`` the same code must run interpreted and agree bit for bit. The collision
screen may only say "clear" where `judge` finds nothing.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import (
    STATE_COLUMNS,
    AttitudeCommand,
    PlaneState,
    PlaneStates,
    advance_fleet,
    command_array,
    derivatives,
    state_array,
    states_from_array,
    step,
    velocity_ned_m_s,
    wrap_angle_rad,
)
from fake_autopilot.world import CollisionScreen, Cylinder, Home, World, judge
from tests.processes import python_output
from tests.test_dynamics import commands, plane_states

IDEAL = Airframe.ideal()
DEFAULT = Airframe.default()

# States in the model's domain, some of them a few metres above the ground and descending, so
# that ground contact (and the frozen crashed state after it) happens within a few steps.
flying = st.builds(dataclasses.replace, plane_states, crashed=st.booleans())
near_ground = st.builds(
    PlaneState,
    north_m=st.floats(-100.0, 100.0),
    east_m=st.floats(-100.0, 100.0),
    down_m=st.floats(-0.5, -1e-4),
    airspeed_m_s=st.floats(5.0, 30.0),
    gamma_rad=st.floats(-1.0, -0.05),
    heading_rad=st.floats(-3.0, 3.0),
    roll_rad=st.floats(-0.5, 0.5),
    pitch_rad=st.floats(-1.0, 0.2),
)


@settings(max_examples=300, deadline=None)
@given(
    fleet=st.lists(st.tuples(st.one_of(flying, near_ground), commands), min_size=1, max_size=6),
    substeps=st.integers(1, 6),
    dt=st.floats(1e-3, 0.05),
    ideal=st.booleans(),
)
def test_fleet_kernel_equals_repeated_steps_bit_for_bit(
    fleet: list[tuple[PlaneState, AttitudeCommand]], substeps: int, dt: float, ideal: bool
) -> None:
    af = IDEAL if ideal else DEFAULT
    states = [s for s, _ in fleet]
    cmds = [c for _, c in fleet]
    track = np.full((substeps, len(fleet), 3), np.nan)
    velocity = np.full((len(fleet), 3), np.nan)
    got = advance_fleet(
        state_array(states), command_array(cmds), af, dt, substeps, track=track, velocity=velocity
    )
    want = states
    for k in range(substeps):
        want = [step(s, c, af, dt) for s, c in zip(want, cmds, strict=True)]
        assert track[k].tolist() == [[s.north_m, s.east_m, s.down_m] for s in want]
    assert states_from_array(got) == want  # every field, crashed flag included, exactly
    assert velocity.tolist() == [list(velocity_ned_m_s(s)) for s in want]
    for before, after in zip(states, want, strict=True):
        if before.crashed:
            assert after == before


def test_fleet_kernel_lands_a_descending_aircraft_and_freezes_it() -> None:
    low = PlaneState(0.0, 0.0, -0.1, 18.0, -0.3, 0.0, 0.0, -0.3)  # ground in ~5 steps
    high = PlaneState(0.0, 50.0, -100.0, 18.0, 0.0, 0.0, 0.0, 0.05)
    x = state_array([low, high])
    u = command_array([AttitudeCommand(0.0, -0.3, 0.0), AttitudeCommand(0.0, 0.05, 0.5)])
    track = np.empty((10, 2, 3))
    out = advance_fleet(x, u, DEFAULT, 0.004, 10, track=track)
    assert out[0, STATE_COLUMNS.index("crashed")] == 1.0
    assert out[0, 2] == 0.0 and out[0, 3] == 0.0
    landed = int(np.argmax(track[:, 0, 2] >= 0.0))
    assert 0 < landed < 9 and np.all(track[landed:, 0] == track[landed, 0])  # frozen after
    assert out[1, STATE_COLUMNS.index("crashed")] == 0.0 and out[1, 2] < -99.0
    again = advance_fleet(out, u, DEFAULT, 0.004, 5)
    assert again[0].tolist() == out[0].tolist()


def test_fleet_kernel_works_in_place_and_round_trips_the_array_forms() -> None:
    states = [
        PlaneState(float(i), 2.0 * i, -100.0, 18.0, 0.02, 0.3 * i, 0.1, 0.05) for i in range(4)
    ]
    cmds = command_array([AttitudeCommand(0.2, 0.06, 0.5)] * 4)
    x = state_array(states)
    fresh = advance_fleet(x, cmds, DEFAULT, 0.004, 3)
    assert advance_fleet(x, cmds, DEFAULT, 0.004, 3, out=x) is x
    assert x.tolist() == fresh.tolist()
    batch = PlaneStates.from_array(x)
    assert batch.to_states() == states_from_array(x)
    assert state_array(batch).tolist() == x.tolist()


def test_fleet_kernel_rejects_bad_arguments_clearly() -> None:
    x = state_array([PlaneState(0.0, 0.0, -100.0, 18.0, 0.0, 0.0, 0.0, 0.0)] * 2)
    u = command_array([AttitudeCommand(0.0, 0.0, 0.5)] * 2)
    with pytest.raises(ValueError, match="cmds must be a float64 array of shape"):
        advance_fleet(x, u[:1], DEFAULT, 0.004)
    with pytest.raises(ValueError, match="states must be a float64 array"):
        advance_fleet(x.tolist(), u, DEFAULT, 0.004)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="states must be a float64 array"):
        advance_fleet(x.astype(np.float32), u, DEFAULT, 0.004)
    with pytest.raises(ValueError, match="substeps"):
        advance_fleet(x, u, DEFAULT, 0.004, 0)
    with pytest.raises(ValueError, match="track must be"):
        advance_fleet(x, u, DEFAULT, 0.004, 2, track=np.empty((1, 2, 3)))
    with pytest.raises(ValueError, match="velocity must be"):
        advance_fleet(x, u, DEFAULT, 0.004, velocity=np.empty((3, 3)))
    with pytest.raises(ValueError, match="dt_s"):
        advance_fleet(x, u, DEFAULT, math.nan)
    for column, bad in ((2, math.nan), (3, -1.0), (5, math.inf), (8, 0.5)):
        y = x.copy()
        y[1, column] = bad
        with pytest.raises(ValueError, match="row 1 is not a valid state"):
            advance_fleet(y, u, DEFAULT, 0.004)
    v = u.copy()
    v[0, 2] = math.nan
    with pytest.raises(ValueError, match="row 0 is not a valid state and command"):
        advance_fleet(x, v, DEFAULT, 0.004)
    absurd = x.copy()
    absurd[1, 3] = 1e200  # the dynamic pressure overflows
    with pytest.raises(ValueError, match="left the finite range at row 1"):
        advance_fleet(absurd, u, DEFAULT, 0.004)
    with pytest.raises(ValueError, match="crashed column"):
        states_from_array(np.where(np.arange(9) == 8, 0.5, x))


def small_case() -> dict[str, object]:
    """A crash, a manoeuvre and a frozen aircraft through every compiled entry point."""
    states = [
        PlaneState(1.0, 2.0, -50.0, 18.0, 0.05, 3.1, 0.2, 0.1),
        PlaneState(0.0, 0.0, -0.05, 17.0, -0.4, -1.0, 0.0, -0.4),
        PlaneState(0.0, 9.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, crashed=True),
    ]
    cmds = [
        AttitudeCommand(0.5, 0.1, 0.6),
        AttitudeCommand(0.0, -0.4, 0.0),
        AttitudeCommand(0.1, 0.1, 0.1),
    ]
    fleet = advance_fleet(state_array(states), command_array(cmds), DEFAULT, 0.004, 5)
    return {
        "fleet": fleet.tolist(),
        "step": [
            dataclasses.astuple(step(s, c, DEFAULT, 0.004))
            for s, c in zip(states, cmds, strict=True)
        ],
        "rates": dataclasses.astuple(derivatives(states[0], cmds[0], DEFAULT)),
        "wrap": wrap_angle_rad(7.5),
    }


def test_interpreted_fallback_runs_and_agrees_bit_for_bit() -> None:
    """``NUMBA_DISABLE_JIT=1``: the same definitions run as Python and give the same floats."""
    script = (
        "import json, numba\n"
        "from tests.test_dynamics_compiled import small_case\n"
        "print(json.dumps({'interpreted': bool(numba.config.DISABLE_JIT), **small_case()}))\n"
    )
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    interpreted = json.loads(python_output(script, timeout_s=120, env=env))
    assert interpreted.pop("interpreted") is True
    compiled = json.loads(json.dumps(small_case()))  # tuples as lists; floats round-trip exactly
    assert interpreted == compiled
    assert compiled["fleet"][1][8] == 1.0  # the low one landed: the crash rules ran on both sides


# --------------------------------------------------------------------------- collision screen
HOME = Home(47.397742, 8.545594, 488.0)
coordinate = st.floats(-12.0, 12.0)
point = st.tuples(coordinate, coordinate, st.floats(-30.0, 0.5))
# K instants (1–5) of the same N aircraft (1–6), crowded round the towers and the ground.
tracks = st.integers(1, 6).flatmap(
    lambda n: st.lists(st.lists(point, min_size=n, max_size=n), min_size=1, max_size=5)
)
towers = st.lists(
    st.builds(
        Cylinder,
        north_m=coordinate,
        east_m=coordinate,
        radius_m=st.floats(0.5, 6.0),
        height_m=st.floats(1.0, 25.0),
    ),
    max_size=3,
)


@settings(max_examples=300, deadline=None)
@given(rows=tracks, obstacles=towers, limit=st.floats(0.5, 6.0))
def test_screen_says_clear_only_when_judge_finds_nothing(
    rows: list[list[tuple[float, float, float]]], obstacles: list[Cylinder], limit: float
) -> None:
    world = World(HOME, tuple(obstacles), limit)
    track = np.array(rows, dtype=np.float64)
    clear = CollisionScreen(world).clear(track)
    found = [judge(r, world, 0.0) for r in rows]
    if clear:
        assert all(not j.events and not j.ongoing for j in found)
    if any(j.ongoing for j in found):
        assert not clear


def test_screen_sees_each_kind_of_candidate_and_rejects_bad_tracks() -> None:
    world = World(HOME, (Cylinder(100.0, 0.0, 10.0, 50.0),), 2.0)
    screen = CollisionScreen(world)
    far = np.array([[[0.0, 0.0, -20.0], [0.0, 30.0, -20.0]]])
    assert screen.clear(far)
    for i, j, value in ((0, 2, 0.0), (0, 0, 95.0), (1, 1, 1.9), (0, 2, math.nan)):
        near = far.copy()
        near[0, i, j] = value
        assert not screen.clear(near)
    assert CollisionScreen(World(HOME)).clear(far)
    with pytest.raises(ValueError, match="track_ned_m"):
        screen.clear(far[0])
