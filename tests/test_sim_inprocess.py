"""In-process simulation: the law's setpoints reach the emulator's dynamics as on the wire.

Assumed: the suite's airframe (``fw_airframe``), the law's ``fixed_wing_scale()`` gains with the
envelope read from the airframe, control 50 Hz, physics 250 Hz. Runs are 10–30 s of simulated
time so the file stays fast.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion.law.params import AvoidanceMethod
from fake_autopilot.dynamics import AttitudeCommand, step
from fake_autopilot.world import World, judge
from tools.report import metrics
from tools.simulation import fw_scenarios as fw
from tools.simulation.inprocess import (
    SIM_HOME,
    SimConfig,
    TrajectoryRecord,
    _event_row,
    envelope_from_airframe,
    fly,
    fly_scenario,
    goal_navigator,
    scenario_params,
    trimmed_states,
    world_cylinders,
)


def _short(scenario: fw.FwScenario, duration_s: float) -> fw.FwScenario:
    return dataclasses.replace(scenario, duration_s=duration_s)


def test_envelope_is_read_field_by_field_from_the_airframe() -> None:
    af = dataclasses.replace(fw.fw_airframe(), mass_kg=4.2, bank_max_rad=math.radians(40.0))
    env = envelope_from_airframe(af)
    assert env.mass_kg == 4.2
    assert env.bank_max_rad == pytest.approx(math.radians(40.0))
    assert env.load_factor_max == fw.LOAD_FACTOR_MAX
    assert env.thrust_max_n == af.thrust_max_n and env.cl_max == af.cl_max


def test_ideal_inner_loop_flies_exactly_the_commanded_roll_with_the_ned_sign() -> None:
    """With zero lags the roll after a control period is the previous setpoint (NED roll).

    The recorded bank is ENU (= −roll_ned), so bank[k+1] = −roll_cmd[k] sample by sample;
    a sign slip in the frames on either side would flip it.
    """
    rec = fly_scenario(_short(fw.fw1(), 20.0), airframe=fw.fw_airframe(ideal=True))
    clamp = fw.fw_airframe().bank_max_rad
    expected = -np.clip(rec.roll_cmd_ned_rad[:-1], -clamp, clamp)
    np.testing.assert_allclose(rec.bank_rad[1:], expected, atol=1e-12)
    assert np.abs(rec.bank_rad).max() > math.radians(5.0)  # the assembly does turn


def test_followers_on_their_slots_stay_there_in_straight_level_flight() -> None:
    """Start on the formation circle at R* with the leader's velocity: nothing to correct."""
    rec = fly_scenario(dataclasses.replace(fw.fw3(False), towers=(), duration_s=20.0))
    e_r = metrics.radius_error_m(rec)
    # They start 29 m out; R* of the law is 29.09 m, so the error starts at 0.09 m.
    assert e_r[0] == pytest.approx(abs(29.0 - rec.formation_radius_m), abs=1e-9)
    assert e_r.max() < 1.0
    assert np.ptp(rec.pos_m[:, :, 2]) < 2.0  # altitude held within 2 m
    assert np.all(np.abs(rec.airspeed_m_s - fw.CRUISE_M_S) < 1.0)
    # Straight and level: the wing carries the weight, n = L/(m g) ≈ 1.
    np.testing.assert_allclose(rec.load_factor, 1.0, atol=0.05)
    assert rec.event_kind.size == 0


def test_wire_float32_rounds_setpoints_and_stays_close_to_the_double_run() -> None:
    sc = _short(fw.fw1(), 10.0)
    exact = fly_scenario(sc)
    wire = fly_scenario(sc, config=SimConfig(wire_float32=True))
    for name in ("roll_cmd_ned_rad", "pitch_cmd_rad", "thrust_frac_cmd"):
        values = getattr(wire, name)
        np.testing.assert_array_equal(values.astype(np.float32).astype(np.float64), values)
    assert not np.array_equal(exact.roll_cmd_ned_rad, wire.roll_cmd_ned_rad)
    # float32 carries ~7 digits: after 10 s the positions agree to centimetres.
    assert np.abs(exact.pos_m - wire.pos_m).max() < 0.05


def test_runs_are_deterministic_and_round_trip_through_npz(tmp_path) -> None:
    sc = _short(fw.fw1(), 10.0)
    first = fly_scenario(sc)
    second = fly_scenario(sc)
    path = tmp_path / "fw1.npz"
    first.save_npz(path)
    back = TrajectoryRecord.load_npz(path)
    for f in dataclasses.fields(TrajectoryRecord):
        np.testing.assert_array_equal(getattr(second, f.name), getattr(first, f.name))
        np.testing.assert_array_equal(getattr(back, f.name), getattr(first, f.name))


def test_world_reports_a_pair_collision_once_when_it_starts() -> None:
    """Two followers 1.5 m apart (collision distance 2 m): one 'pair' event at the first step."""
    sc = fw.fw1()
    pos = np.array(sc.follower_pos_m)
    pos[1] = pos[0] + np.array([0.0, 1.5, 0.0])
    sc = dataclasses.replace(sc, follower_pos_m=tuple(map(tuple, pos)), duration_s=2.0)
    rec = fly_scenario(sc)
    pairs = rec.event_kind == "pair"
    assert pairs.sum() == 1
    assert (rec.event_aircraft[pairs][0], rec.event_other[pairs][0]) == (0, 1)
    assert rec.event_time_s[pairs][0] == pytest.approx(1.0 / 250.0)
    assert metrics.summarize(rec)["success"] is False


def test_world_reports_flying_into_the_tower_without_avoidance() -> None:
    """FW-3 with the obstacle term and the safety layer switched off: the follower on the
    centre line hits it."""
    sc = fw.fw3(False)
    af = fw.fw_airframe()
    params = scenario_params(sc, af)
    params = dataclasses.replace(
        params,
        avoidance=dataclasses.replace(params.avoidance, method=AvoidanceMethod.NONE),
        safety=dataclasses.replace(params.safety, enabled=False),
    )
    sc = dataclasses.replace(sc, duration_s=45.0)
    rec = fly_scenario(sc, airframe=af, params=params)
    hits = rec.event_kind == "obstacle"
    assert hits.any()
    assert set(rec.event_other[hits]) == {0}
    t_hit = rec.event_time_s[hits].min()
    # Nearest follower (bearing 330°: 25 m ahead, 14.5 m south) reaches x = 700 − 26 m first.
    assert 30.0 < t_hit < 40.0
    assert metrics.summarize(rec)["min_clearance_m"] < 0.0


def test_collisions_are_found_at_the_same_physics_step_as_by_a_step_by_step_loop() -> None:
    """Tower, pair and ground events of a run equal those of the per-step reference loop.

    ``fly`` advances each control period with one fleet-kernel call and judges the physics
    steps only when the collision screen sees someone near; the reference replays the run's
    setpoints through ``dynamics.step`` per aircraft and ``world.judge`` after every step.
    Events (time, kind, parties) and the final states must be identical.
    """
    sc = fw.fw3(False)
    af = fw.fw_airframe()
    params = scenario_params(sc, af)
    params = dataclasses.replace(
        params, avoidance=dataclasses.replace(params.avoidance, method=AvoidanceMethod.NONE)
    )
    params = dataclasses.replace(params, safety=dataclasses.replace(params.safety, enabled=False))
    pos = np.array(sc.follower_pos_m)
    vel = np.array(sc.follower_vel_m_s)
    pos[1] = pos[0] + np.array([0.0, 1.5, 0.0])  # a pair 1.5 m apart (limit 2 m)
    states = trimmed_states(pos, vel, af).to_states()
    states[2] = dataclasses.replace(states[2], down_m=-2.0, gamma_rad=-0.3, pitch_rad=-0.3)
    rec = fly(
        pos,
        vel,
        sc.leader_pos_m,
        sc.leader_vel_m_s,
        sc.towers,
        goal_navigator(sc.goal_m, sc.goal_radius_m),
        params,
        af,
        40.0,
        sc.goal_m,
        sc.goal_radius_m,
        initial_states=states,
    )
    got = list(
        zip(
            rec.event_time_s.tolist(),
            rec.event_kind.tolist(),
            rec.event_aircraft.tolist(),
            rec.event_other.tolist(),
            strict=True,
        )
    )
    assert {"pair", "ground", "obstacle"} <= {kind for _, kind, _, _ in got}
    world = World(SIM_HOME, world_cylinders(sc.towers))
    dt = 1.0 / 250.0
    planes, ongoing, want = states, frozenset(), []
    for k in range(len(rec.time_s) - 1):
        cmds = [
            AttitudeCommand(r, p, th)
            for r, p, th in zip(
                rec.roll_cmd_ned_rad[k].tolist(),
                rec.pitch_cmd_rad[k].tolist(),
                rec.thrust_frac_cmd[k].tolist(),
                strict=True,
            )
        ]
        for s in range(5):
            planes = [step(p, c, af, dt) for p, c in zip(planes, cmds, strict=True)]
            verdict = judge(
                [(p.north_m, p.east_m, p.down_m) for p in planes],
                world,
                float(rec.time_s[k]) + (s + 1) * dt,
                ongoing,
            )
            ongoing = verdict.ongoing
            want.extend(_event_row(e) for e in verdict.events)
    assert got == want
    assert rec.pos_m[-1].tolist() == [[p.east_m, p.north_m, -p.down_m] for p in planes]


def test_bad_configuration_is_rejected_clearly() -> None:
    with pytest.raises(ValueError, match="whole multiple"):
        SimConfig(physics_rate_hz=240.0).substeps()
    floating = dataclasses.replace(fw.fw3(False).towers[0], center_m=(700.0, 0.0, 150.0))
    with pytest.raises(ValueError, match="stand on the ground"):
        world_cylinders((floating,))
    sc = fw.fw1()
    bad = dataclasses.replace(sc, follower_vel_m_s=((math.nan, 0.0, 0.0),) * 3)
    with pytest.raises(ValueError, match="airspeeds"):
        fly_scenario(bad)
