"""Fixed-wing benchmark suite FW-0 … FW-5 (geometry and criteria in tools/fw_scenarios.py).

Assumed everywhere (the suite's fixed-wing scale): default airframe of docs/architecture.md
with the load-factor limit set to 2 (``fw_airframe``), cruise 18 m/s, bank limit 45°, airspeed
band 14–24 m/s, control 50 Hz, physics 250 Hz, the law's ``fixed_wing_scale()`` gains with the
envelope read from that airframe. Each test states what else it assumed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion import frames
from companion.law.inversion import attitude_setpoints, invert_within_envelope
from companion.law.params import Envelope
from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import (
    AttitudeCommand,
    PlaneState,
    derivatives,
    load_factor,
    step,
)
from tools import fw_scenarios as fw
from tools.sim import envelope_from_airframe, trimmed_states

PHYSICS_DT_S = 1.0 / 250.0
CONTROL_DT_S = 1.0 / 50.0


def _cruise_state_east() -> PlaneState:
    """Level flight east (ENU +x) at 18 m/s, 100 m up, trimmed."""
    pos = np.array([[0.0, 0.0, fw.ALTITUDE_M]])
    vel = np.array([[fw.CRUISE_M_S, 0.0, 0.0]])
    states = trimmed_states(pos, vel, fw.fw_airframe(ideal=True))
    return states.to_states()[0]


def _command_for(state: PlaneState, accel_enu: np.ndarray, env: Envelope) -> tuple:
    """Eq. 3 with the envelope, then the setpoint encoding, for one aircraft."""
    vel_enu = frames.vec_enu_from_ned(
        np.array(
            [
                state.airspeed_m_s * math.cos(state.gamma_rad) * math.cos(state.heading_rad),
                state.airspeed_m_s * math.cos(state.gamma_rad) * math.sin(state.heading_rad),
                -state.airspeed_m_s * math.sin(state.gamma_rad),
            ]
        )
    )[None, :]
    res = invert_within_envelope(accel_enu[None, :], vel_enu, env)
    sp = attitude_setpoints(
        res.thrust_n, res.lift_n, res.bank_rad, res.basis.speed_m_s, res.basis.gamma_rad, env
    )
    cmd = AttitudeCommand(
        float(sp.roll_ned_rad[0]), float(sp.pitch_rad[0]), float(sp.thrust_frac[0])
    )
    return cmd, res


def _inertial_accel_enu(state: PlaneState, cmd: AttitudeCommand, airframe: Airframe) -> np.ndarray:
    """p̈ of the emulator's Eq. 1 right-hand side, converted to ENU."""
    r = derivatives(state, cmd, airframe)
    v, g, h = state.airspeed_m_s, state.gamma_rad, state.heading_rad
    e_v = np.array([math.cos(g) * math.cos(h), math.cos(g) * math.sin(h), -math.sin(g)])
    e_g = np.array([-math.sin(g) * math.cos(h), -math.sin(g) * math.sin(h), -math.cos(g)])
    e_h = np.array([-math.cos(g) * math.sin(h), math.cos(g) * math.cos(h), 0.0])
    acc_ned = r.airspeed_m_s2 * e_v + v * r.gamma_rad_s * e_g + v * r.heading_rad_s * e_h
    return frames.vec_enu_from_ned(acc_ned)


UNSATURATED = [s for s in fw.fw0_steps() if not s.saturates]
SATURATING = [s for s in fw.fw0_steps() if s.saturates]


@pytest.mark.parametrize("accel_step", UNSATURATED, ids=lambda s: s.name)
def test_fw0_achieved_acceleration_equals_the_request_while_unsaturated(accel_step) -> None:
    """Eq. 3 → setpoint (pitch = γ + α, roll_ned = −bank) → emulator Eq. 1 gives p̈ = μ.

    Assumed: ideal inner loop, level cruise east at 18 m/s.
    """
    af = fw.fw_airframe(ideal=True)
    env = envelope_from_airframe(af)
    state = _cruise_state_east()
    mu = np.array(accel_step.accel_m_s2)
    cmd, res = _command_for(state, mu, env)
    assert not (res.bank_limited | res.lift_limited | res.speed_limited | res.thrust_limited)[0]
    np.testing.assert_allclose(_inertial_accel_enu(state, cmd, af), mu, atol=1e-6)


@pytest.mark.parametrize("accel_step", SATURATING, ids=lambda s: s.name)
def test_fw0_saturated_requests_stay_inside_the_envelope(accel_step) -> None:
    """Holding an impossible μ for 8 s keeps |φ| ≤ 45°, L ≤ 2 m g and V ≥ 14 m/s.

    Assumed: ideal inner loop; the request is re-inverted at 50 Hz, physics at 250 Hz.
    """
    af = fw.fw_airframe(ideal=True)
    env = envelope_from_airframe(af)
    state = _cruise_state_east()
    mu = np.array(accel_step.accel_m_s2)
    clamped = False
    for _ in range(int(8.0 / CONTROL_DT_S)):
        cmd, res = _command_for(state, mu, env)
        clamped |= bool((res.bank_limited | res.lift_limited)[0])
        for _ in range(int(CONTROL_DT_S / PHYSICS_DT_S)):
            state = step(state, cmd, af, PHYSICS_DT_S)
            assert abs(state.roll_rad) <= math.radians(45.0) + 1e-12
            assert load_factor(state, af) <= fw.LOAD_FACTOR_MAX + 1e-9
            assert state.airspeed_m_s >= fw.AIRSPEED_MIN_M_S
            assert not state.crashed
    assert clamped, "the request should have needed a clamp"


def test_fw0_level_45_degree_turn_radius() -> None:
    """Roll 45°, lift = m g / cos 45°, thrust = drag: a level circle of V²/(g tan φ) = 33.0 m.

    Assumed: ideal inner loop, 18 m/s, integrated for two laps at 250 Hz.
    """
    af = fw.fw_airframe(ideal=True)
    v = fw.CRUISE_M_S
    bank = math.radians(45.0)
    lift = af.mass_kg * af.g_m_s2 / math.cos(bank)
    alpha = af.alpha_for_lift_rad(lift, v)
    thrust = af.drag_n(v, alpha) / af.thrust_max_n
    state = PlaneState(0.0, 0.0, -100.0, v, 0.0, 0.0, bank, alpha)
    cmd = AttitudeCommand(bank, alpha, thrust)
    lap_s = 2.0 * math.pi * fw.fw0_turn_radius_m() / v
    points = []
    for _ in range(int(2.0 * lap_s / PHYSICS_DT_S)):
        state = step(state, cmd, af, PHYSICS_DT_S)
        points.append((state.north_m, state.east_m, state.down_m))
    p = np.array(points)
    centre = p[:, :2].mean(axis=0)
    radius = np.linalg.norm(p[:, :2] - centre, axis=1)
    assert fw.fw0_turn_radius_m() == pytest.approx(33.0, abs=0.05)
    assert radius.mean() == pytest.approx(33.0, abs=0.5)
    assert np.ptp(radius) < 0.5  # a circle, not a spiral
    assert np.ptp(p[:, 2]) < 0.05  # level
    assert state.airspeed_m_s == pytest.approx(v, abs=1e-6)


def test_scenario_geometry_matches_the_suite_definition() -> None:
    """The data encodes C.5: collinear FW-3, FW-5 orbit 40 m off the tower, FW-2 radii."""
    a, b = fw.fw3(False), fw.fw3(True)
    assert a.leader_pos_m[1] == a.towers[0].center_m[1] == a.goal_m[1]  # the exact tie
    assert b.formation_level and not a.formation_level
    assert a.duration_s == pytest.approx(2.0 * 1600.0 / 18.0)
    for sc in (a, b, fw.fw1()):
        assert sc.n_followers == 3
    start = np.array(a.follower_pos_m) - np.array(a.leader_pos_m)
    np.testing.assert_allclose(np.linalg.norm(start, axis=1), fw.FORMATION_RADIUS_M)
    loiter = fw.fw5()
    gap = math.dist(loiter.center_m, loiter.tower.center_m) - loiter.radius_m
    assert gap - loiter.tower.radius_m == pytest.approx(40.0)
    radii = [fw.curved_path_min_radius_m(s) for s in fw.FW2_SCALES]
    assert radii == pytest.approx([134.4, 51.2, 32.0])
    # Curvature of the sampled path at a crest agrees with the closed form 6.4 s.
    s = 8.0
    x = np.linspace(0.0, 2000.0, 200001)
    p = fw.curved_path_point(x, s)
    dy = np.gradient(p[:, 1], x)
    ddy = np.gradient(dy, x)
    kappa = np.abs(ddy) / (1 + dy**2) ** 1.5
    assert 1.0 / kappa.max() == pytest.approx(fw.curved_path_min_radius_m(s), rel=1e-3)
