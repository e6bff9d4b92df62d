"""Eq. 3 and its envelope: exact inverse of the corrected Eq. 1, limits, setpoint mapping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.law.cycle import FollowerStates, control_cycle, initial_memory
from companion.law.params import Envelope, fixed_wing_scale
from tests.law_strategies import (
    accelerations,
    corrected_eq1_accel,
    flight_velocity,
    follower_swarm,
    obstacle,
    vec3,
)
from tests.law_terms import (
    attitude_setpoints,
    drag_n,
    eq3_controls,
    flight_path_basis,
    invert_within_envelope,
)

ENV = Envelope()
G = ENV.g_m_s2


def _level(speed: float = 18.0) -> np.ndarray:
    return np.array([[speed, 0.0, 0.0]])


def test_basis_is_orthonormal_and_right_handed() -> None:
    vel = np.array([[10.0, 5.0, 3.0], [-3.0, 0.0, -8.0]])
    b = flight_path_basis(vel)
    for e in (b.e_v, b.e_gamma, b.e_psi):
        np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.einsum("ij,ij->i", b.e_v, b.e_gamma), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.einsum("ij,ij->i", b.e_v, b.e_psi), 0.0, atol=1e-15)
    np.testing.assert_allclose(np.cross(b.e_v, b.e_psi), b.e_gamma, atol=1e-15)
    np.testing.assert_allclose(b.e_v * b.speed_m_s[:, None], vel, atol=1e-12)


def test_zero_speed_uses_fallback() -> None:
    b = flight_path_basis(np.zeros((1, 3)), fallback_dir=np.array([0.0, 1.0, 0.0]))
    assert b.degenerate[0]
    np.testing.assert_allclose(b.e_v[0], [0.0, 1.0, 0.0], atol=1e-15)


@settings(max_examples=300, deadline=None)
@given(
    vel=flight_velocity(),
    mu=accelerations(15.0),
    mass=st.floats(1.0, 20.0),
    drag=st.floats(0.0, 50.0),
)
def test_eq3_is_exact_inverse_of_corrected_eq1(
    vel: np.ndarray, mu: np.ndarray, mass: float, drag: float
) -> None:
    """P0 as a property: Eq. 3 (atan2/hypot) then the corrected Eq. 1 gives μ back, L ≥ 0."""
    thrust, lift, bank = eq3_controls(mu[None], vel[None], np.array([drag]), mass, G)
    assert lift[0] >= 0.0
    assert -math.pi <= bank[0] <= math.pi
    p_ddot = corrected_eq1_accel(vel[None], thrust, lift, bank, np.array([drag]), mass, G)
    assert np.max(np.abs(p_ddot[0] - mu)) < 1e-9


def test_printed_tan_form_would_give_negative_lift() -> None:
    """A steep dive request (den < 0) — the printed L = m·den/cos δ is negative there."""
    mu = np.array([[0.0, 0.0, -1.5 * G]])
    _, lift, bank = eq3_controls(mu, _level(), np.zeros(1), ENV.mass_kg, G)
    den = -0.5 * G
    printed_lift = ENV.mass_kg * den / math.cos(math.atan(0.0 / den))
    assert printed_lift < 0.0
    assert lift[0] == pytest.approx(-ENV.mass_kg * den)
    assert abs(bank[0]) == pytest.approx(math.pi)


def test_unsaturated_request_is_realised_exactly() -> None:
    mu = np.array([[0.3, 1.5, 0.4]])
    res = invert_within_envelope(mu, _level(), ENV)
    np.testing.assert_allclose(res.accel_achieved_m_s2, mu, atol=1e-12)
    np.testing.assert_allclose(res.accel_lost_m_s2, 0.0, atol=1e-12)
    flags = (res.speed_limited, res.gamma_limited, res.lift_limited, res.bank_limited)
    assert not any(f[0] for f in flags) and not res.thrust_limited[0]
    drag = drag_n(res.basis.speed_m_s, res.lift_n, ENV)
    p_ddot = corrected_eq1_accel(
        _level(), res.thrust_n, res.lift_n, res.bank_rad, drag, ENV.mass_kg, G
    )
    np.testing.assert_allclose(p_ddot, mu, atol=1e-9)


def test_level_turn_at_bank_limit_has_the_minimum_radius() -> None:
    """FW-0: a 2 g lateral request at 18 m/s clips to a level 45° turn, radius V²/(g tan 45°)."""
    res = invert_within_envelope(np.array([[0.0, 2.0 * G, 0.0]]), _level(), ENV)
    assert res.bank_limited[0]
    assert res.bank_rad[0] == pytest.approx(ENV.bank_max_rad)
    lateral = res.accel_achieved_m_s2[0, 1]
    assert res.accel_achieved_m_s2[0, 2] == pytest.approx(0.0, abs=1e-12)
    radius = 18.0**2 / lateral
    assert radius == pytest.approx(33.04, abs=0.5)
    assert res.accel_lost_m_s2[0, 1] == pytest.approx(2.0 * G - lateral)


def test_right_turn_request_banks_negative_and_rolls_positive() -> None:
    """Flying east, accelerating toward −y (south) is a right turn: bank_enu < 0, roll_ned > 0."""
    res = invert_within_envelope(np.array([[0.0, -3.0, 0.0]]), _level(), ENV)
    assert res.bank_rad[0] < 0.0
    sp = attitude_setpoints(
        res.thrust_n, res.lift_n, res.bank_rad, res.basis.speed_m_s, res.basis.gamma_rad, ENV
    )
    assert sp.roll_ned_rad[0] > 0.0


@settings(max_examples=200, deadline=None)
@given(vel=flight_velocity(0.5, 40.0), mu=accelerations(200.0))
def test_clamped_outputs_stay_in_the_envelope(vel: np.ndarray, mu: np.ndarray) -> None:
    res = invert_within_envelope(mu[None], vel[None], ENV)
    speed = float(np.linalg.norm(vel))
    qs = 0.5 * ENV.air_density_kg_m3 * ENV.wing_area_m2 * speed**2
    assert 0.0 <= res.thrust_n[0] <= ENV.thrust_max_n + 1e-9
    assert res.lift_n[0] <= ENV.load_factor_max * ENV.mass_kg * G * (1 + 1e-12)
    assert res.lift_n[0] <= qs * ENV.cl_max * (1 + 1e-12) + 1e-12
    assert abs(res.bank_rad[0]) <= ENV.bank_max_rad + 1e-12
    # Either the minimum lift is met or the stall limit is what stops it.
    den = res.lift_n[0] * math.cos(res.bank_rad[0]) / ENV.mass_kg
    assert den >= min(ENV.load_factor_min * G, qs * ENV.cl_max / ENV.mass_kg) - 1e-9
    np.testing.assert_allclose(res.accel_achieved_m_s2[0] + res.accel_lost_m_s2[0], mu, atol=1e-9)
    # What is realised is what the corrected Eq. 1 does with the clamped controls.
    drag = drag_n(res.basis.speed_m_s, res.lift_n, ENV)
    p_ddot = corrected_eq1_accel(
        vel[None], res.thrust_n, res.lift_n, res.bank_rad, drag, ENV.mass_kg, G
    )
    np.testing.assert_allclose(p_ddot, res.accel_achieved_m_s2, atol=1e-8)


def test_speed_barrier_refuses_to_slow_below_the_floor() -> None:
    floor = ENV.speed_floor_m_s
    res = invert_within_envelope(np.array([[-5.0, 0.0, 0.0]]), _level(floor), ENV)
    assert res.speed_limited[0]
    assert res.accel_achieved_m_s2[0, 0] >= -1e-12  # V̇ = μ·ê_V ≥ 0 at the floor


def test_speed_floor_is_above_banked_stall() -> None:
    banked_stall = ENV.stall_speed_level_m_s / math.sqrt(math.cos(ENV.bank_max_rad))
    assert ENV.stall_speed_level_m_s == pytest.approx(10.96, abs=0.01)
    assert banked_stall == pytest.approx(13.03, abs=0.05)
    assert ENV.speed_floor_m_s >= max(ENV.airspeed_min_m_s, banked_stall)


def test_dive_request_keeps_positive_lift() -> None:
    res = invert_within_envelope(np.array([[0.0, 0.0, -3.0 * G]]), _level(), ENV)
    assert res.lift_n[0] > 0.0
    assert res.lift_limited[0] or res.gamma_limited[0]
    assert abs(res.bank_rad[0]) < 1e-12


def test_setpoint_mapping_reproduces_lift_through_the_lift_curve() -> None:
    """pitch − γ is the α at which the emulator's L = q̄ S (C_L0 + C_Lα α) equals the commanded L."""
    vel = np.array([[17.0, 3.0, 1.5], [20.0, -2.0, -2.0]])
    mu = np.array([[0.5, 2.0, 0.8], [-0.3, -1.0, -0.5]])
    res = invert_within_envelope(mu, vel, ENV)
    sp = attitude_setpoints(
        res.thrust_n, res.lift_n, res.bank_rad, res.basis.speed_m_s, res.basis.gamma_rad, ENV
    )
    alpha = sp.pitch_rad - res.basis.gamma_rad
    qs = 0.5 * ENV.air_density_kg_m3 * ENV.wing_area_m2 * res.basis.speed_m_s**2
    lift_emulated = qs * np.minimum(ENV.cl0 + ENV.cl_alpha_per_rad * alpha, ENV.cl_max)
    np.testing.assert_allclose(lift_emulated, res.lift_n, rtol=1e-12)
    np.testing.assert_allclose(sp.roll_ned_rad, -res.bank_rad)
    np.testing.assert_allclose(sp.thrust_frac, res.thrust_n / ENV.thrust_max_n)
    assert np.all((sp.thrust_frac >= 0.0) & (sp.thrust_frac <= 1.0))


def test_envelope_from_autopilot_params() -> None:
    env = Envelope.from_autopilot_params(
        {"SIM_MASS": 4.0, "FW_R_LIM": 35.0, "FW_AIRSPD_TRIM": 17.0}
    )
    assert env.mass_kg == 4.0
    assert env.bank_max_rad == pytest.approx(math.radians(35.0))
    assert env.airspeed_cruise_m_s == 17.0
    assert env.cl_max == ENV.cl_max
    with pytest.raises(ValueError, match="finite"):
        Envelope.from_autopilot_params({"SIM_MASS": float("nan")})
    with pytest.raises(ValueError, match="> 0"):
        Envelope.from_autopilot_params({"SIM_MASS": -1.0})
    with pytest.raises(ValueError, match="airspeed band"):
        Envelope.from_autopilot_params({"FW_AIRSPD_MIN": 30.0})


@settings(max_examples=40, deadline=None)
@given(
    swarm=follower_swarm(1, 4, speed_max_m_s=25.0),
    wind=vec3(10.0),
    gust=vec3(2.0),
    target=vec3(300.0),
    obs=obstacle(60.0),
)
def test_in_wind_the_inversion_flies_the_air_relative_velocity(
    swarm, wind, gust, target, obs
) -> None:
    """Each follower's wind w moves Eq. 3 and the envelope to v_air = v_ground − w and nothing
    else: μ and v_d (formation, tracking, avoidance over the ground) are those of still air for
    the same ground states, and (T, L, φ) and the setpoint are still air's Eq. 3 of that μ at
    the air-relative velocity."""
    pos, vel = swarm
    n = pos.shape[0]
    params = fixed_wing_scale(Envelope())
    winds = wind + gust * np.arange(n)[:, None] / max(n - 1, 1)  # each follower its own
    memory = initial_memory(pos.mean(axis=0), vel.mean(axis=0) + 1.0, n, 1, params)
    states = FollowerStates(pos, vel)
    still = control_cycle(memory, states, target, [obs], params, 0.02)
    windy = control_cycle(memory, FollowerStates(pos, vel, winds), target, [obs], params, 0.02)
    for name in ("accel_cmd_m_s2", "vel_cmd_m_s", "modes", "leader_pos_m"):
        np.testing.assert_array_equal(getattr(windy, name), getattr(still, name), err_msg=name)
    lead = windy.leader_vel_m_s
    ref = invert_within_envelope(windy.accel_cmd_m_s2, vel - winds, params.envelope, lead)
    np.testing.assert_array_equal(windy.thrust_n, ref.thrust_n)
    np.testing.assert_array_equal(windy.lift_n, ref.lift_n)
    np.testing.assert_array_equal(windy.bank_rad, ref.bank_rad)
    sp = attitude_setpoints(
        ref.thrust_n, ref.lift_n, ref.bank_rad, ref.basis.speed_m_s, ref.basis.gamma_rad,
        params.envelope,
    )  # fmt: skip
    np.testing.assert_array_equal(windy.setpoints.pitch_rad, sp.pitch_rad)
    np.testing.assert_array_equal(windy.setpoints.thrust_frac, sp.thrust_frac)
    np.testing.assert_array_equal(windy.setpoints.roll_ned_rad, sp.roll_ned_rad)
    # A zero wind is still air, float for float.
    calm = control_cycle(memory, FollowerStates(pos, vel, np.zeros((n, 3))), target, [obs],
                         params, 0.02)  # fmt: skip
    np.testing.assert_array_equal(calm.setpoints.pitch_rad, still.setpoints.pitch_rad)
    np.testing.assert_array_equal(calm.thrust_n, still.thrust_n)


def test_a_bad_wind_estimate_is_taken_as_zero_and_noted() -> None:
    params = fixed_wing_scale(Envelope())
    pos = np.array([[0.0, 0.0, 100.0], [0.0, 60.0, 100.0]])
    vel = np.array([[18.0, 0.0, 0.0], [18.0, 0.0, 0.0]])
    memory = initial_memory(pos.mean(axis=0), vel[0], 2, 0, params)
    still = control_cycle(memory, FollowerStates(pos, vel), (500.0, 0.0, 100.0), [], params, 0.02)
    bad = np.array([[np.nan, 0.0, 0.0], [2e3, 0.0, 0.0]])
    out = control_cycle(
        memory, FollowerStates(pos, vel, bad), (500.0, 0.0, 100.0), [], params, 0.02
    )
    np.testing.assert_array_equal(out.thrust_n, still.thrust_n)
    assert any("bad wind" in note and "[0, 1]" in note for note in out.diagnostics.notes)
    with pytest.raises(ValueError, match="wind_m_s"):
        control_cycle(memory, FollowerStates(pos, vel, np.zeros(3)), np.zeros(3), [], params, 0.0)
