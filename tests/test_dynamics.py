"""Physics of the point-mass model: closed forms, limits, energy, batch/scalar agreement."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import (
    AttitudeCommand,
    PlaneState,
    _integrated_state,
    derivatives,
    load_factor,
    specific_energy_j_kg,
    step,
    velocity_ned_m_s,
)

DT = 0.004
IDEAL = Airframe.ideal()
DEFAULT = Airframe.default()


def trimmed_turn(af: Airframe, airspeed: float, bank: float) -> tuple[PlaneState, AttitudeCommand]:
    """Level coordinated turn: L cos φ = m g, T = D, pitch = α (γ = 0)."""
    lift = af.mass_kg * af.g_m_s2 / math.cos(bank)
    alpha = af.alpha_for_lift_rad(lift, airspeed)
    thrust = af.drag_n(airspeed, alpha)
    state = PlaneState(0.0, 0.0, -100.0, airspeed, 0.0, 0.3, bank, alpha)
    return state, AttitudeCommand(bank, alpha, thrust / af.thrust_max_n)


def fit_circle(points: np.ndarray) -> tuple[float, float, float]:
    """Algebraic least-squares circle fit; returns (centre x, centre y, radius)."""
    x, y = points[:, 0], points[:, 1]
    a = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    (c0, c1, c2), *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = c0 / 2.0, c1 / 2.0
    return cx, cy, math.sqrt(c2 + cx * cx + cy * cy)


# --------------------------------------------------------------------------- airframe
def test_airframe_derived_numbers_match_the_closed_forms() -> None:
    af = DEFAULT
    weight = af.mass_kg * af.g_m_s2
    level_stall = math.sqrt(2 * weight / (af.air_density_kg_m3 * af.wing_area_m2 * af.cl_max))
    assert af.stall_speed_m_s() == pytest.approx(level_stall, rel=1e-12)
    assert af.stall_speed_m_s() == pytest.approx(10.96, abs=0.01)
    assert af.stall_speed_m_s(math.radians(45)) == pytest.approx(level_stall * 2**0.25, rel=1e-12)
    # At 18 m/s the 45° bank limit binds (n = 1.41 < 2.5): R = V²/(g tan 45°) = 33.0 m.
    assert af.min_turn_radius_m(18.0) == pytest.approx(18.0**2 / af.g_m_s2, rel=1e-12)
    assert IDEAL.roll_tau_s == 0.0 and IDEAL.pitch_tau_s == 0.0
    assert DEFAULT.roll_tau_s == 0.15 and DEFAULT.pitch_tau_s == 0.20


@pytest.mark.parametrize(
    ("field", "value", "needle"),
    [
        ("mass_kg", -1.0, "mass_kg"),
        ("cl_max", 0.1, "cl0"),
        ("bank_max_rad", 2.0, "bank_max_rad"),
        ("roll_tau_s", float("nan"), "roll_tau_s"),
        ("airspeed_cruise_m_s", 30.0, "airspeed"),
        ("load_factor_max", 0.5, "load_factor_max"),
    ],
)
def test_airframe_rejects_bad_values(field: str, value: float, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        dataclasses.replace(DEFAULT, **{field: value})


# --------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("af", [IDEAL, DEFAULT], ids=["ideal", "default"])
@pytest.mark.parametrize("bank_deg", [-40.0, 20.0, 30.0])
def test_coordinated_level_turn_radius(af: Airframe, bank_deg: float) -> None:
    bank = math.radians(bank_deg)
    state, cmd = trimmed_turn(af, 18.0, bank)
    radius = 18.0**2 / (af.g_m_s2 * math.tan(abs(bank)))
    period = 2 * math.pi * radius / 18.0
    points = []
    for _ in range(int(period / DT) + 1):
        state = step(state, cmd, af, DT)
        points.append((state.north_m, state.east_m))
    _, _, fitted = fit_circle(np.array(points))
    assert abs(fitted - radius) / radius < 0.005
    assert state.down_m == pytest.approx(-100.0, abs=1e-6)


@settings(max_examples=300, deadline=None)
@given(
    airspeed=st.floats(12.0, 30.0),
    gamma=st.floats(-0.4, 0.4),
    heading=st.floats(-math.pi, math.pi),
    thrust_frac=st.floats(0.0, 1.0),
    lift_frac=st.floats(0.0, 1.0),
    bank_frac=st.floats(-1.0, 1.0),
)
def test_ideal_loop_reproduces_eq1_from_a_desired_thrust_lift_bank(
    airspeed: float,
    gamma: float,
    heading: float,
    thrust_frac: float,
    lift_frac: float,
    bank_frac: float,
) -> None:
    af = IDEAL
    m, g = af.mass_kg, af.g_m_s2
    qs = 0.5 * af.air_density_kg_m3 * airspeed**2 * af.wing_area_m2
    lift = lift_frac * min(af.load_factor_max * m * g, qs * af.cl_max)
    thrust = thrust_frac * af.thrust_max_n
    bank = bank_frac * af.bank_max_rad
    # The companion's encoding: α from the wanted lift, pitch = γ + α, thrust as a fraction.
    alpha = (lift / qs - af.cl0) / af.cl_alpha_per_rad
    state = PlaneState(10.0, -5.0, -80.0, airspeed, gamma, heading, 0.0, 0.0)
    rates = derivatives(state, AttitudeCommand(bank, gamma + alpha, thrust_frac), af)
    drag = qs * (af.cd0 + af.cd_k * (lift / qs) ** 2)
    expected = (
        airspeed * math.cos(gamma) * math.cos(heading),
        airspeed * math.cos(gamma) * math.sin(heading),
        -airspeed * math.sin(gamma),
        (thrust - drag) / m - g * math.sin(gamma),
        (lift * math.cos(bank) - m * g * math.cos(gamma)) / (m * airspeed),
        lift * math.sin(bank) / (m * airspeed * math.cos(gamma)),
    )
    got = (
        rates.north_m_s,
        rates.east_m_s,
        rates.down_m_s,
        rates.airspeed_m_s2,
        rates.gamma_rad_s,
        rates.heading_rad_s,
    )
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-9)


def test_stall_caps_lift() -> None:
    af = IDEAL
    airspeed = 14.0
    qs = 0.5 * af.air_density_kg_m3 * airspeed**2 * af.wing_area_m2
    assert qs * af.cl_max < af.load_factor_max * af.mass_kg * af.g_m_s2  # stall binds first
    state = PlaneState(0.0, 0.0, -100.0, airspeed, 0.0, 0.0, 0.0, 0.0)
    alpha_stall = (af.cl_max - af.cl0) / af.cl_alpha_per_rad
    gamma_rates = []
    for alpha in (alpha_stall - 0.05, alpha_stall, alpha_stall + 0.1, alpha_stall + 0.5):
        rates = derivatives(state, AttitudeCommand(0.0, alpha, 0.5), af)
        gamma_rates.append(rates.gamma_rad_s)
    capped = (qs * af.cl_max - af.mass_kg * af.g_m_s2) / (af.mass_kg * airspeed)
    assert gamma_rates[0] < capped
    np.testing.assert_allclose(gamma_rates[1:], capped, rtol=1e-12)


def test_load_factor_is_clamped_at_high_speed() -> None:
    af = IDEAL
    state = PlaneState(0.0, 0.0, -100.0, 24.0, 0.0, 0.0, 0.0, 0.2)
    assert load_factor(state, af) == pytest.approx(af.load_factor_max, rel=1e-12)
    rates = derivatives(state, AttitudeCommand(0.0, 0.2, 0.5), af)
    lift = af.load_factor_max * af.mass_kg * af.g_m_s2
    assert rates.gamma_rad_s == pytest.approx((lift - af.mass_kg * af.g_m_s2) / (3.0 * 24.0))


# --------------------------------------------------------------------------- energy
def test_specific_energy_constant_when_thrust_equals_drag() -> None:
    af = IDEAL
    state = PlaneState(0.0, 0.0, -100.0, 20.0, 0.1, 0.0, 0.0, 0.15)
    e0 = specific_energy_j_kg(state, af)
    for k in range(2500):  # 10 s of climbing, descending and turning
        t = k * DT
        cmd_roll = 0.5 * math.sin(0.7 * t)
        cmd_pitch = 0.12 + 0.1 * math.sin(0.9 * t)
        drag = af.drag_n(state.airspeed_m_s, cmd_pitch - state.gamma_rad)
        state = step(state, AttitudeCommand(cmd_roll, cmd_pitch, drag / af.thrust_max_n), af, DT)
    # Thrust is held over each step while drag changes inside it: the drift is O(dt).
    assert abs(specific_energy_j_kg(state, af) - e0) / e0 < 1e-4
    assert abs(state.down_m + 100.0) > 5.0  # the trajectory really traded height and speed


def test_specific_energy_rate_is_minus_drag_power_without_thrust() -> None:
    af = IDEAL
    state = PlaneState(0.0, 0.0, -200.0, 20.0, 0.0, 0.0, 0.3, 0.1)
    cmd = AttitudeCommand(0.3, 0.1, 0.0)
    rates = derivatives(state, cmd, af)
    drag = af.drag_n(state.airspeed_m_s, 0.1)
    e_rate = state.airspeed_m_s * rates.airspeed_m_s2 - af.g_m_s2 * rates.down_m_s
    assert e_rate == pytest.approx(-drag * state.airspeed_m_s / af.mass_kg, rel=1e-12)
    # Over a trajectory: Δe equals the integral of −D V/m (trapezoid on the step samples).
    e0 = specific_energy_j_kg(state, af)
    loss = 0.0
    power = drag * state.airspeed_m_s / af.mass_kg
    for _ in range(1000):
        state = step(state, cmd, af, DT)
        new_power = af.drag_n(state.airspeed_m_s, 0.1 - state.gamma_rad) * state.airspeed_m_s
        new_power /= af.mass_kg
        loss += 0.5 * DT * (power + new_power)
        power = new_power
    assert specific_energy_j_kg(state, af) - e0 == pytest.approx(-loss, rel=1e-5)


def test_climb_rate_is_airspeed_times_sin_gamma() -> None:
    af = IDEAL
    gamma = math.radians(8.0)
    airspeed = 18.0
    lift = af.mass_kg * af.g_m_s2 * math.cos(gamma)  # γ̇ = 0
    alpha = af.alpha_for_lift_rad(lift, airspeed)
    thrust = af.drag_n(airspeed, alpha) + af.mass_kg * af.g_m_s2 * math.sin(gamma)  # V̇ = 0
    state = PlaneState(0.0, 0.0, -100.0, airspeed, gamma, 0.0, 0.0, gamma + alpha)
    cmd = AttitudeCommand(0.0, gamma + alpha, thrust / af.thrust_max_n)
    assert derivatives(state, cmd, af).down_m_s == pytest.approx(-airspeed * math.sin(gamma))
    assert velocity_ned_m_s(state)[2] == pytest.approx(-airspeed * math.sin(gamma))
    end = state
    for _ in range(1250):
        end = step(end, cmd, af, DT)
    climb = (state.down_m - end.down_m) / (1250 * DT)
    assert climb == pytest.approx(airspeed * math.sin(gamma), rel=1e-9)


# --------------------------------------------------------------------------- inner loop
@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_attitude_lag_respects_rate_limit_and_converges_first_order(axis: str) -> None:
    af = DEFAULT
    state = PlaneState(0.0, 0.0, -300.0, 18.0, 0.0, 0.0, 0.0, 0.05)
    target = math.radians(40.0 if axis == "roll" else 25.0)
    cmd = (
        AttitudeCommand(target, 0.05, 0.3) if axis == "roll" else AttitudeCommand(0.0, target, 0.3)
    )
    tau = af.roll_tau_s if axis == "roll" else af.pitch_tau_s
    rate_max = af.roll_rate_max_rad_s if axis == "roll" else af.pitch_rate_max_rad_s
    previous = getattr(state, f"{axis}_rad")
    history = []
    limited = 0
    for _ in range(500):
        state = step(state, cmd, af, DT)
        value = getattr(state, f"{axis}_rad")
        rate = (value - previous) / DT
        assert rate <= rate_max * (1 + 1e-9)
        limited += rate > rate_max * (1 - 1e-9)
        previous = value
        history.append(value)
    assert limited > 10  # the command step was big enough to hit the rate limit
    assert history[-1] == pytest.approx(target, abs=1e-4)
    # Once inside the linear region the error decays as exp(−t/τ) per step.
    errors = np.abs(target - np.array(history[250:300]))
    ratio = errors[1:] / errors[:-1]
    np.testing.assert_allclose(ratio, math.exp(-DT / tau), rtol=1e-3)


def test_bank_command_is_clamped() -> None:
    state = PlaneState(0.0, 0.0, -300.0, 18.0, 0.0, 0.0, 0.0, 0.05)
    out = step(state, AttitudeCommand(1.4, 0.05, 0.3), IDEAL, DT)
    assert out.roll_rad == pytest.approx(IDEAL.bank_max_rad)


# --------------------------------------------------------------------------- ground, batch, input
def test_ground_contact_crashes_and_freezes() -> None:
    af = IDEAL
    state = PlaneState(5.0, 6.0, -0.05, 18.0, -0.3, 0.2, 0.0, -0.3)
    cmd = AttitudeCommand(0.0, -0.3, 0.0)
    crashed = state
    for _ in range(10):
        crashed = step(crashed, cmd, af, DT)
    assert crashed.crashed and crashed.down_m == 0.0 and crashed.airspeed_m_s == 0.0
    assert step(crashed, cmd, af, DT) == crashed


def test_bad_inputs_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="thrust_frac"):
        AttitudeCommand(0.0, 0.0, float("nan"))
    with pytest.raises(ValueError, match="down_m"):
        PlaneState(0.0, 0.0, float("inf"), 18.0, 0.0, 0.0, 0.0, 0.0)
    state = PlaneState(0.0, 0.0, -100.0, 18.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="dt_s"):
        step(state, AttitudeCommand(0.0, 0.0, 0.5), IDEAL, 0.0)


# --------------------------------------------------------------------------- properties
finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6)


@settings(max_examples=300, deadline=None)
@given(
    north=finite,
    east=finite,
    down=st.floats(-5000.0, -1e-3),
    airspeed=st.floats(0.0, 80.0),
    gamma=st.floats(-1.5, 1.5),
    heading=finite,
    roll_frac=st.floats(-1.0, 1.0),
    pitch=st.floats(-1.5, 1.5),
    cmd_roll=finite,
    cmd_pitch=finite,
    cmd_thrust=finite,
    dt=st.floats(1e-4, 0.05),
    ideal=st.booleans(),
)
def test_step_is_finite_wrapped_and_within_limits(
    north: float,
    east: float,
    down: float,
    airspeed: float,
    gamma: float,
    heading: float,
    roll_frac: float,
    pitch: float,
    cmd_roll: float,
    cmd_pitch: float,
    cmd_thrust: float,
    dt: float,
    ideal: bool,
) -> None:
    af = IDEAL if ideal else DEFAULT
    state = PlaneState(
        north, east, down, airspeed, gamma, heading, roll_frac * af.bank_max_rad, pitch
    )
    out = step(state, AttitudeCommand(cmd_roll, cmd_pitch, cmd_thrust), af, dt)
    values = dataclasses.astuple(out)[:8]
    assert all(math.isfinite(v) for v in values)
    assert -math.pi <= out.heading_rad < math.pi
    assert abs(out.roll_rad) <= af.bank_max_rad * (1 + 1e-12)
    assert load_factor(out, af) <= af.load_factor_max * (1 + 1e-12)
    assert out.airspeed_m_s >= 0.0


# --------------------------------------------------------------------------- fast paths
def reference_step(
    state: PlaneState, cmd: AttitudeCommand, af: Airframe, dt: float
) -> tuple[list[float], bool]:
    """Textbook RK4 of the module docstring's model on an 8-vector: an independent oracle."""

    def clip(x: float, lo: float, hi: float) -> float:
        return min(max(x, lo), hi)

    roll_cmd = clip(cmd.roll_rad, -af.bank_max_rad, af.bank_max_rad)
    pitch_cmd = clip(cmd.pitch_rad, -math.pi / 2, math.pi / 2)
    thrust = clip(cmd.thrust_frac, 0.0, 1.0) * af.thrust_max_n
    y = np.array(dataclasses.astuple(state)[:8], dtype=float)
    if af.roll_tau_s == 0.0:
        y[6] = roll_cmd
    if af.pitch_tau_s == 0.0:
        y[7] = pitch_cmd

    def lag(error: float, tau: float, rate_max: float) -> float:
        return 0.0 if tau == 0.0 else clip(error / tau, -rate_max, rate_max)

    def f(y: np.ndarray) -> np.ndarray:
        v, gamma, heading, roll, pitch = y[3:].tolist()
        qbar_s = 0.5 * af.air_density_kg_m3 * v * v * af.wing_area_m2
        cl = clip(af.cl0 + af.cl_alpha_per_rad * (pitch - gamma), -af.cl_max, af.cl_max)
        if qbar_s > 0.0:
            cl_load = af.load_factor_max * af.mass_kg * af.g_m_s2 / qbar_s
            cl = clip(cl, -cl_load, cl_load)
        lift, drag = qbar_s * cl, qbar_s * (af.cd0 + af.cd_k * cl**2)
        m, g = af.mass_kg, af.g_m_s2
        v_den = max(v, 1.0)
        return np.array(
            [
                v * math.cos(gamma) * math.cos(heading),
                v * math.cos(gamma) * math.sin(heading),
                -v * math.sin(gamma),
                (thrust - drag) / m - g * math.sin(gamma),
                (lift * math.cos(roll) - m * g * math.cos(gamma)) / (m * v_den),
                lift * math.sin(roll) / (m * v_den * max(math.cos(gamma), 0.05)),
                lag(roll_cmd - roll, af.roll_tau_s, af.roll_rate_max_rad_s),
                lag(pitch_cmd - pitch, af.pitch_tau_s, af.pitch_rate_max_rad_s),
            ]
        )

    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    y[3] = max(y[3], 0.0)
    y[4] = clip(y[4], -1.5, 1.5)
    y[5] = (y[5] + math.pi) % (2.0 * math.pi) - math.pi
    crashed = bool(y[2] >= 0.0)
    if crashed:
        y[2] = y[3] = 0.0
    return y.tolist(), crashed


def assert_states_close(got: list[float], want: list[float], tol: float) -> None:
    """Element-wise within ``tol`` (relative and absolute); the heading modulo 2π."""
    heading_error = (got[5] - want[5] + math.pi) % (2.0 * math.pi) - math.pi
    assert abs(heading_error) <= tol * (1.0 + abs(want[5]))
    others = [k for k in range(8) if k != 5]
    np.testing.assert_allclose([got[k] for k in others], [want[k] for k in others], tol, tol)


plane_states = st.builds(
    PlaneState,
    north_m=st.floats(-1e4, 1e4),
    east_m=st.floats(-1e4, 1e4),
    down_m=st.floats(-3000.0, -1.0),
    airspeed_m_s=st.floats(0.0, 60.0),
    gamma_rad=st.floats(-1.5, 1.5),
    heading_rad=st.floats(-4.0, 4.0),
    roll_rad=st.floats(-1.2, 1.2),
    pitch_rad=st.floats(-1.5, 1.5),
)
commands = st.builds(
    AttitudeCommand,
    roll_rad=st.floats(-2.0, 2.0),
    pitch_rad=st.floats(-2.0, 2.0),
    thrust_frac=st.floats(-0.5, 1.5),
)


@settings(max_examples=300, deadline=None)
@given(
    state=plane_states,
    cmd=commands,
    dt=st.floats(1e-3, 0.05),
    ideal=st.booleans(),
)
def test_step_matches_a_textbook_rk4_of_the_model(
    state: PlaneState, cmd: AttitudeCommand, dt: float, ideal: bool
) -> None:
    af = IDEAL if ideal else DEFAULT
    want, crashed = reference_step(state, cmd, af, dt)
    got = step(state, cmd, af, dt)
    assert got.crashed == crashed
    assert_states_close(list(dataclasses.astuple(got)[:8]), want, 1e-12)


def test_integrated_states_are_ordinary_frozen_plane_states() -> None:
    state = PlaneState(1.0, 2.0, -100.0, 18.0, 0.05, 3.1, 0.2, 0.1)
    out = step(state, AttitudeCommand(0.3, 0.1, 0.4), DEFAULT, DT)
    assert type(out) is PlaneState
    assert out == PlaneState(*dataclasses.astuple(out)) and hash(out) == hash(
        PlaneState(*dataclasses.astuple(out))
    )
    assert out != state and out.east_m > state.east_m
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.north_m = 0.0  # type: ignore[misc]


def test_a_non_finite_result_is_rejected_not_returned() -> None:
    # A finite but absurd airspeed overflows the dynamic pressure: no NaN state comes back.
    state = PlaneState(0.0, 0.0, -100.0, 1e200, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="left the finite range"):
        step(state, AttitudeCommand(0.0, 0.0, 0.5), DEFAULT, DT)
    # The integrator's unvalidated constructor refuses every non-finite field.
    finite = [1.0, 2.0, -3.0, 18.0, 0.1, 0.2, 0.3, 0.4]
    assert _integrated_state(*finite, False) == PlaneState(*finite)
    for k in range(8):
        for bad in (math.nan, math.inf, -math.inf):
            values = list(finite)
            values[k] = bad
            assert _integrated_state(*values, False) is None
