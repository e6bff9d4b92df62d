"""Bad input never crashes the law: it is sanitised, reported, and the commands stay finite."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion.law import AvoidanceMode, Obstacle, fixed_wing_scale, initial_memory, paper_scale
from companion.law.params import Envelope
from tests import law_cases
from tests.law_cases import COMMANDS

FW = fixed_wing_scale()
R = 29.0
_ANG = np.radians([90.0, 210.0, 330.0])
TRIANGLE = np.stack((R * np.cos(_ANG), R * np.sin(_ANG), np.full(3, 100.0)), axis=1)
CRUISE = np.tile([18.0, 0.0, 0.0], (3, 1))
LEADER = np.array([0.0, 0.0, 100.0])
TARGET = np.array([1600.0, 0.0, 100.0])


def run(pos, vel, *, target=TARGET, obstacles=(), dt=0.02, params=FW, memory=None):
    return law_cases.cycle(
        params, pos, vel, LEADER, [18.0, 0.0, 0.0], target, list(obstacles), dt=dt, memory=memory
    )


def assert_finite(out) -> None:
    law_cases.assert_finite(out, (*COMMANDS, "vel_cmd_m_s", "diagnostics.accel_lost_m_s2"))
    env = FW.envelope
    assert np.all(np.abs(out.bank_rad) <= env.bank_max_rad + 1e-12)
    assert np.all((out.setpoints.thrust_frac >= 0.0) & (out.setpoints.thrust_frac <= 1.0))


@pytest.mark.parametrize("field", ["pos", "vel"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e12])
def test_non_finite_or_implausible_follower_state(field: str, value: float) -> None:
    pos, vel = TRIANGLE.copy(), CRUISE.copy()
    (pos if field == "pos" else vel)[1, 2] = value
    out = run(pos, vel)
    assert_finite(out)
    assert out.diagnostics.invalid_state.tolist() == [False, True, False]
    assert any("invalid state" in note for note in out.diagnostics.notes)
    assert out.modes[1] == int(AvoidanceMode.NONE)
    np.testing.assert_array_equal(out.accel_cmd_m_s2[1], 0.0)
    # The others fly as if the bad one were not there (it is left out of the repulsion).
    alone = run(TRIANGLE[[0, 2]], CRUISE[[0, 2]])
    np.testing.assert_allclose(out.accel_cmd_m_s2[[0, 2]], alone.accel_cmd_m_s2, rtol=1e-12)


def test_all_followers_invalid() -> None:
    out = run(np.full((3, 3), math.nan), np.full((3, 3), math.nan))
    assert_finite(out)
    assert out.diagnostics.invalid_state.all()


def test_no_followers() -> None:
    out = run(np.zeros((0, 3)), np.zeros((0, 3)))
    assert out.accel_cmd_m_s2.shape == (0, 3)
    assert out.setpoints.thrust_frac.shape == (0,)


def test_follower_on_the_leader_and_at_rest() -> None:
    """Zero distance to the leader and zero speed: finite, and the basis falls back."""
    pos = TRIANGLE.copy()
    pos[0] = LEADER
    vel = CRUISE.copy()
    vel[0] = 0.0
    out = run(pos, vel)
    assert_finite(out)


def test_coincident_followers_are_separated_deterministically() -> None:
    pos = TRIANGLE.copy()
    pos[2] = pos[1]
    out = run(pos, CRUISE, params=paper_scale())
    assert_finite(out)
    assert out.diagnostics.coincident_pairs == 1
    assert any("coincident" in note for note in out.diagnostics.notes)
    split = out.accel_cmd_m_s2[1] - out.accel_cmd_m_s2[2]
    assert split[0] > 0.0  # the lower index is pushed toward +x
    again = run(pos, CRUISE, params=paper_scale())
    np.testing.assert_array_equal(again.accel_cmd_m_s2, out.accel_cmd_m_s2)


def test_follower_inside_an_obstacle_is_reported_and_pushed_out() -> None:
    tower = Obstacle(np.array([0.0, R, 100.0]), 5.0, 50.0)
    pos = TRIANGLE.copy()
    pos[0] = tower.center_m + np.array([-2.0, 0.0, 0.0])  # 2 m inside the wall
    vel = CRUISE.copy()
    out = run(pos, vel, obstacles=[tower])
    assert_finite(out)
    assert out.diagnostics.inside_obstacle.tolist() == [True, False, False]
    assert any("inside an obstacle" in note for note in out.diagnostics.notes)
    outward = pos[0] - tower.center_m
    outward /= np.linalg.norm(outward)
    assert out.vel_cmd_m_s[0] @ outward >= -1e-9


def test_follower_at_the_obstacle_centre() -> None:
    tower = Obstacle(np.array([0.0, R, 100.0]), 5.0, 50.0)
    pos = TRIANGLE.copy()
    pos[0] = tower.center_m
    out = run(pos, CRUISE, obstacles=[tower])
    assert_finite(out)
    assert out.diagnostics.inside_obstacle[0]


@pytest.mark.parametrize("bad", [math.nan, math.inf, 1e300])
def test_bad_target_keeps_the_previous_one(bad: float) -> None:
    first = run(TRIANGLE, CRUISE)
    out = run(TRIANGLE, CRUISE, target=[bad, 0.0, 0.0], memory=first.memory)
    assert_finite(out)
    assert out.diagnostics.target_replaced
    np.testing.assert_array_equal(out.memory.target_m, TARGET)


@pytest.mark.parametrize(
    ("dt", "used"), [(math.nan, 0.0), (-0.1, 0.0), (math.inf, 0.0), (60.0, 0.5)]
)
def test_bad_dt_is_replaced(dt: float, used: float) -> None:
    out = run(TRIANGLE, CRUISE, dt=dt)
    assert_finite(out)
    assert out.diagnostics.dt_replaced
    assert out.diagnostics.dt_used_s == used


def test_wrong_shapes_raise_a_clear_error() -> None:
    with pytest.raises(ValueError, match=r"\(3, 3\)"):
        run(TRIANGLE[:2], CRUISE[:2], memory=initial_memory(LEADER, [18, 0, 0], 3, 0, FW))
    with pytest.raises(ValueError, match="target_m"):
        run(TRIANGLE, CRUISE, target=[1.0, 2.0])


@pytest.mark.parametrize(
    ("center", "radius", "half", "match"),
    [
        ([0.0, math.nan, 0.0], 1.0, 1.0, "center_m"),
        ([0.0, 0.0], 1.0, 1.0, "center_m"),
        ([0.0, 0.0, 0.0], -1.0, 1.0, "radius_m"),
        ([0.0, 0.0, 0.0], 1.0, math.inf, "half_height_m"),
    ],
)
def test_bad_obstacles_are_rejected(center, radius: float, half: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Obstacle(center, radius, half)


def test_bad_initial_memory_is_rejected() -> None:
    with pytest.raises(ValueError, match="finite"):
        initial_memory([math.nan, 0.0, 0.0], [0.0, 0.0, 0.0], 3, 0, FW)
    with pytest.raises(ValueError, match="≥ 0"):
        initial_memory([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], -1, 0, FW)


def test_bad_envelope_is_rejected() -> None:
    with pytest.raises(ValueError, match="90°"):
        Envelope(bank_max_rad=2.0).validate()
    with pytest.raises(ValueError, match="load factors"):
        Envelope(load_factor_min=3.0).validate()


@pytest.mark.parametrize("name", [f.name for f in dataclasses.fields(Envelope)])
def test_every_envelope_constant_must_be_finite(name: str) -> None:
    with pytest.raises(ValueError, match=f"Envelope.{name} must be finite"):
        dataclasses.replace(Envelope(), **{name: math.inf}).validate()
