"""Fixed-wing benchmark suite FW-0 … FW-5 (the scenario files of mission_files/, FW-0 data).

Assumed everywhere (the suite's fixed-wing scale): default airframe of docs/architecture.md
with the load-factor limit set to 2 (``fw_airframe``), cruise 18 m/s, bank limit 45°, airspeed
band 14–24 m/s, control 50 Hz, physics 250 Hz, the law's ``fixed_wing_scale()`` gains with the
envelope read from that airframe. Each test states what else it assumed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion import frames
from companion.law.params import Envelope
from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import (
    AttitudeCommand,
    PlaneState,
    derivatives,
    load_factor,
    step,
)
from tests.law_terms import attitude_setpoints, invert_within_envelope
from tools.report import metrics
from tools.simulation import fw_scenarios as fw
from tools.simulation.inprocess import (
    envelope_from_airframe,
    fly_loiter,
    fly_scenario,
    trimmed_states,
)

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


def _summary(scenario: fw.FwScenario):
    """Fly a scenario with the suite's realistic airframe (lags on) and summarise it."""
    rec = fly_scenario(scenario)
    summary = metrics.summarize(
        rec,
        settle_after_s=scenario.criteria.formation_rms_after_s,
        settle_radius_fraction=scenario.criteria.settle_radius_fraction,
        settle_spread=scenario.criteria.settle_spread_max,
    )
    return rec, summary


@pytest.mark.slow
def test_fw1_assembly_from_the_scaled_fig9_start() -> None:
    """FW-1: e_R < 0.05 R* and e_S < 0.05 within 120 s and for good; d_ij ≥ 15 m; envelope.

    Assumed: realistic inner loop (roll lag 0.15 s, pitch lag 0.20 s); leader straight and
    level at 18 m/s toward a goal 8 km ahead; 150 s.
    """
    sc = fw.fw1()
    rec, s = _summary(sc)
    assert metrics.failed_criteria(s, sc.criteria) == []
    # The far wingman starts ~330 m from the leader: assembly takes a while, it is not instant.
    assert s["settle_time_s"] > 30.0
    assert rec.time_s[-1] == pytest.approx(sc.duration_s)


@pytest.mark.slow
@pytest.mark.parametrize("scale", fw.FW2_SCALES)
def test_fw2_formation_keeps_its_shape_along_the_curved_leader_path(scale: float) -> None:
    """FW-2: formation RMS ≤ 3 m and e_S ≤ 0.10 after 60 s; V ∈ [14, 24]; |φ| ≤ 45° + 1°.

    Assumed: the virtual leader chases a carrot 60 m ahead (in x) on the path; its own turn
    radius is bounded at 1.5 R_min = 50 m, so at s = 5 (crests of 32 m radius) it smooths the
    path and the wingmen follow the smoothed one.
    """
    sc = fw.fw2(scale)
    rec, s = _summary(sc)
    assert metrics.failed_criteria(s, sc.criteria) == []
    assert s["airspeed_min_m_s"] >= fw.AIRSPEED_MIN_M_S
    assert s["airspeed_max_m_s"] <= fw.AIRSPEED_MAX_M_S
    # The path does curve: the leader's heading swings by tens of degrees.
    leader_heading = np.degrees(np.arctan2(rec.leader_vel_m_s[:, 1], rec.leader_vel_m_s[:, 0]))
    assert np.ptp(leader_heading) > 40.0


@pytest.mark.slow
def test_fw3a_individual_avoidance_of_a_head_on_tower() -> None:
    """FW-3(a): clearance ≥ 10 m, d_ij ≥ 15 m, envelope, re-formation ≤ 30 s.

    Assumed: the leader flies through the tower (it is virtual); each follower avoids on its
    own with the law's reaction-sized influence region (A = 122 m, B = 208 m).
    """
    sc = fw.fw3(False)
    rec, s = _summary(sc)
    assert metrics.failed_criteria(s, sc.criteria) == []
    assert s["radius_error_max_m"] > 0.5 * rec.formation_radius_m  # the formation did split
    assert np.any(rec.mode != 0)


@pytest.mark.slow
def test_fw3b_formation_level_avoidance_keeps_the_triangle() -> None:
    """FW-3(b): as (a) plus e_R,max ≤ 0.3 R* and re-formation ≤ 10 s.

    Assumed: the leader avoids the tower inflated by R*; influence regions sized by Eq. 21 ×
    1.2 (``scenario_params``); the run is repeated to show that the choice made under the
    exact tie (leader, tower centre and goal collinear) is deterministic.
    """
    sc = fw.fw3(True)
    rec, s = _summary(sc)
    assert metrics.failed_criteria(s, sc.criteria) == []
    # The leader itself went round: its track leaves the centre line by more than R*.
    assert np.abs(rec.leader_pos_m[:, 1]).max() > rec.formation_radius_m
    again = fly_scenario(dataclasses.replace(sc, duration_s=40.0))
    n = again.time_s.size
    np.testing.assert_array_equal(again.leader_pos_m, rec.leader_pos_m[:n])
    np.testing.assert_array_equal(again.mode, rec.mode[:n])


def _orbit_rms_m(rec, scenario: fw.LoiterScenario) -> float:
    """RMS of the centroid's orbit-radius error over the judged laps (after the capture)."""
    err = metrics.orbit_radius_error_m(rec, np.array(scenario.center_m), scenario.radius_m)
    return float(np.sqrt(np.mean(err[rec.time_s >= scenario.criteria.loiter_capture_s] ** 2)))


@pytest.mark.slow
def test_fw5_loiter_capture_without_the_tower() -> None:
    """FW-5 guidance alone: the formation centroid flies the 80 m circle within 5 m RMS.

    Assumed: the leader pursues ``loiter_navigator`` (carrot 0.6 rad ahead); start 400 m short of
    the circle heading +x; 40 s capture, then two laps judged. Without this the tower case
    below would not say anything about the obstacle term.
    """
    sc = fw.fw5()
    rec = fly_loiter(sc, with_tower=False)
    assert _orbit_rms_m(rec, sc) <= sc.criteria.orbit_rms_max_m
    s = metrics.summarize(rec)
    assert s["min_pairwise_m"] >= 15.0 and s["collisions"] == 0
    assert s["bank_over_max_s"] == s["airspeed_below_min_s"] == s["load_over_max_s"] == 0.0


@pytest.mark.slow
def test_fw5_loiter_next_to_the_tower() -> None:
    """FW-5: with the tower 40 m off the orbit, orbit RMS ≤ 5 m over 2 laps and d_obs ≥ 10 m.

    Assumed: as the test above, with the law's rotational avoidance (fixed-wing sizing).
    """
    sc = fw.fw5()
    rec = fly_loiter(sc)
    s = metrics.summarize(rec)
    assert s["min_clearance_m"] >= sc.criteria.clearance_min_m
    assert _orbit_rms_m(rec, sc) <= sc.criteria.orbit_rms_max_m
