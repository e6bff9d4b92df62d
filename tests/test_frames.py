"""Every sign of the NED ↔ ENU conversion, pinned by hand-checked cases and by physics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.frames import (
    bank_enu_from_roll_ned,
    flight_path_angle_rad,
    heading_enu_from_heading_ned,
    heading_enu_rad,
    heading_ned_from_heading_enu,
    roll_ned_from_bank_enu,
    vec_enu_from_ned,
    vec_ned_from_enu,
    wrap_pi,
)
from companion.law import FollowerStates
from tests.law_strategies import vec3


@pytest.mark.parametrize(
    ("heading_ned_deg", "heading_enu_deg"),
    [(90.0, 0.0), (0.0, 90.0), (180.0, -90.0), (270.0, 180.0), (-90.0, 180.0), (45.0, 45.0)],
)
def test_heading_cases(heading_ned_deg: float, heading_enu_deg: float) -> None:
    got = math.degrees(float(heading_enu_from_heading_ned(math.radians(heading_ned_deg))))
    assert got == pytest.approx(heading_enu_deg, abs=1e-12)


def test_heading_90_ned_is_east_velocity() -> None:
    """Flying east: NED velocity (0, v, 0) has course 90° in NED and ψ_enu = 0 in ENU."""
    vel_ned = np.array([0.0, 18.0, 0.0])
    assert math.degrees(math.atan2(vel_ned[1], vel_ned[0])) == pytest.approx(90.0)
    assert float(heading_enu_rad(vec_enu_from_ned(vel_ned))) == pytest.approx(0.0, abs=1e-15)


def test_position_and_velocity_axes() -> None:
    ned = np.array([1.0, 2.0, 3.0])  # 1 m north, 2 m east, 3 m below
    np.testing.assert_array_equal(vec_enu_from_ned(ned), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(vec_ned_from_enu([2.0, 1.0, -3.0]), ned)


def test_climb_is_positive_z_and_positive_gamma() -> None:
    vel_ned = np.array([18.0, 0.0, -2.0])  # north, climbing 2 m/s
    vel_enu = vec_enu_from_ned(vel_ned)
    assert vel_enu[2] == 2.0
    gamma_enu = float(flight_path_angle_rad(vel_enu))
    gamma_ned = float(flight_path_angle_rad(vel_ned, frame="ned"))
    assert gamma_enu == pytest.approx(math.atan2(2.0, 18.0))
    assert gamma_ned == pytest.approx(gamma_enu)


def test_flight_path_angle_rejects_unknown_frame() -> None:
    with pytest.raises(ValueError, match="frame"):
        flight_path_angle_rad([1.0, 0.0, 0.0], frame="nwu")


def test_vector_shape_checked() -> None:
    with pytest.raises(ValueError, match="length 3"):
        vec_enu_from_ned([1.0, 2.0])


def test_bank_sign() -> None:
    assert float(roll_ned_from_bank_enu(0.3)) == -0.3
    assert float(bank_enu_from_roll_ned(-0.3)) == 0.3


def test_right_turn_is_negative_enu_bank_and_decreasing_psi() -> None:
    """Fly the corrected Eq. 1 in ENU with a negative bank and look at it in NED.

    A right turn (seen from above, heading_ned increasing) must come from a positive NED roll,
    i.e. a negative ENU bank, and show ψ_enu decreasing.
    """
    g, speed, bank_enu = 9.80665, 18.0, -math.radians(30.0)
    lift_per_mass = g / math.cos(bank_enu)  # level coordinated turn
    psi, dt = 0.0, 1e-3
    vel_ned_track = []
    for _ in range(1000):
        psi_dot = lift_per_mass * math.sin(bank_enu) / speed  # Eq. 1, γ = 0
        psi += psi_dot * dt
        vel_enu = speed * np.array([math.cos(psi), math.sin(psi), 0.0])
        vel_ned_track.append(vec_ned_from_enu(vel_enu))
    assert psi < 0.0
    heading_ned = np.unwrap([math.atan2(v[1], v[0]) for v in vel_ned_track])
    assert np.all(np.diff(heading_ned) > 0.0)  # clockwise from above: a right turn
    assert float(roll_ned_from_bank_enu(bank_enu)) > 0.0  # right wing down
    np.testing.assert_allclose(
        heading_enu_from_heading_ned(heading_ned[-1]), wrap_pi(psi), atol=1e-12
    )


@given(vec3(1e6))
def test_vector_round_trip(v: np.ndarray) -> None:
    np.testing.assert_array_equal(vec_ned_from_enu(vec_enu_from_ned(v)), v)


@given(st.floats(-100.0, 100.0))
def test_heading_round_trip_and_range(angle: float) -> None:
    enu = float(heading_enu_from_heading_ned(angle))
    assert -math.pi < enu <= math.pi
    back = float(heading_ned_from_heading_enu(enu))
    assert float(wrap_pi(back - angle)) == pytest.approx(0.0, abs=1e-9)


@given(st.floats(-1e4, 1e4))
def test_wrap_pi_range_and_equivalence(angle: float) -> None:
    w = float(wrap_pi(angle))
    assert -math.pi < w <= math.pi
    assert math.cos(w) == pytest.approx(math.cos(angle), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(angle), abs=1e-9)


def test_wrap_pi_edges() -> None:
    assert float(wrap_pi(-math.pi)) == pytest.approx(math.pi)
    assert float(wrap_pi(math.pi)) == pytest.approx(math.pi)


def test_follower_states_from_ned() -> None:
    """LOCAL_POSITION_NED (x north, y east, z down) becomes the law's ENU state."""
    states = FollowerStates.from_ned([[10.0, 20.0, -100.0]], [[0.0, 18.0, -1.0]])
    np.testing.assert_array_equal(states.pos_m, [[20.0, 10.0, 100.0]])
    np.testing.assert_array_equal(states.vel_m_s, [[18.0, 0.0, 1.0]])
    assert float(heading_enu_rad(states.vel_m_s)[0]) == pytest.approx(0.0)
