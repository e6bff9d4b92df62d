"""Wind, gusts and reported-position errors: the physics, the statistics, the plumbing.

The dynamics are relative to the air mass and the ground position moves with the wind: in a
constant wind the air-relative state is exactly that of still air and the ground track drifts by
the wind vector; a steady turn keeps its air-relative radius V²/(g tan φ). The gusts are
first-order filters discretised exactly (their sample σ and autocorrelation at the lag L/V are
checked against the theory, with tolerances from the sample count), seeded per aircraft. The GPS
errors touch only what telemetry reports. Still air is bit-identical to the model without wind
(a golden FW-3 run recorded before wind existed). The law, given each aircraft's wind, inverts
Eq. 3 on the air-relative velocity and flies FW-3(b) in 5 m/s wind with gusts. Over UDP a
PARAM_SET of SIM_WIND_SPD separates the reported ground velocity from the air velocity, and the
companion receives the wind in WIND_COV.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.fleet import Fleet
from companion.link import open_link
from companion.services.command import CommandRetry, CommandSender
from companion.startup import WIND_RATE_HZ
from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import AttitudeCommand, PlaneState, command_array, step
from fake_autopilot.gps_noise import GpsNoise, GpsNoiseParams
from fake_autopilot.param_table import ParamStore
from fake_autopilot.scenario import ScenarioError, parse_scenario
from fake_autopilot.simulation import Simulation
from fake_autopilot.wind import WindField, WindParams, gust_coefficients, mean_wind_ned_m_s
from fake_autopilot.world import Home, World
from mavwire.codec import Codec, mavlink
from mavwire.testing import MavClient
from tests.emulator_harness import HOST, running_emulator, wait_for
from tools.report.metrics import summarize
from tools.simulation.fw_scenarios import fw3
from tools.simulation.inprocess import SimConfig, fly_scenario

GOLDEN = Path(__file__).parent / "data" / "fw3_still_air_4s.npz"
WORLD = World(Home(47.0, 8.0, 400.0), (), 2.0)
DT = 0.004
AIR_COLUMNS = slice(3, 9)  # V, γ, ψ, φ, θ, crashed


def _trim(airframe: Airframe, airspeed_m_s: float, bank_rad: float) -> AttitudeCommand:
    """The command of a level turn at ``bank_rad`` (0: straight) for an ideal airframe."""
    lift = airframe.mass_kg * airframe.g_m_s2 / math.cos(bank_rad)
    alpha = airframe.alpha_for_lift_rad(lift, airspeed_m_s)
    thrust = airframe.drag_n(airspeed_m_s, alpha) / airframe.thrust_max_n
    return AttitudeCommand(bank_rad, alpha, thrust)


def _state(airframe: Airframe, airspeed_m_s: float, heading_rad: float) -> PlaneState:
    alpha = airframe.alpha_for_lift_rad(airframe.mass_kg * airframe.g_m_s2, airspeed_m_s)
    return PlaneState(0.0, 0.0, -100.0, airspeed_m_s, 0.0, heading_rad, 0.0, alpha)


# --------------------------------------------------------------------------- mean wind
def test_wind_direction_is_where_it_comes_from_clockwise_from_north() -> None:
    east = mean_wind_ned_m_s(WindParams(speed_m_s=5.0, from_rad=math.radians(270.0)))
    assert east == pytest.approx((0.0, 5.0, 0.0), abs=1e-12)  # from the west: blows east
    south = mean_wind_ned_m_s(WindParams(speed_m_s=5.0, from_rad=0.0))
    assert south == pytest.approx((-5.0, 0.0, 0.0), abs=1e-12)
    rising = mean_wind_ned_m_s(WindParams(speed_m_s=2.0, from_rad=0.0, dir_z_rad=math.pi / 2))
    assert rising == pytest.approx((0.0, 0.0, -2.0), abs=1e-12)  # NED down < 0: air rises
    assert mean_wind_ned_m_s(WindParams(from_rad=1.0)) == (0.0, 0.0, 0.0)


@settings(max_examples=40, deadline=None)
@given(
    speed=st.floats(0.0, 15.0),
    from_rad=st.floats(-math.pi, math.pi),
    dir_z_rad=st.floats(-0.5, 0.5),
    bank_rad=st.floats(-0.6, 0.6),
    heading_rad=st.floats(-math.pi, math.pi),
)
def test_constant_wind_drifts_the_track_and_leaves_the_air_relative_state_alone(
    speed: float, from_rad: float, dir_z_rad: float, bank_rad: float, heading_rad: float
) -> None:
    af = Airframe.default()
    wind = mean_wind_ned_m_s(WindParams(speed, from_rad, dir_z_rad))
    cmd = _trim(af, 18.0, bank_rad)
    still = windy = _state(af, 18.0, heading_rad)
    n_steps = 200
    for _ in range(n_steps):
        still = step(still, cmd, af, DT)
        windy = step(windy, cmd, af, DT, wind)
    air = ("airspeed_m_s", "gamma_rad", "heading_rad", "roll_rad", "pitch_rad", "crashed")
    assert all(getattr(windy, f) == getattr(still, f) for f in air)  # exactly, bit for bit
    drift = np.subtract(
        (windy.north_m, windy.east_m, windy.down_m), (still.north_m, still.east_m, still.down_m)
    )
    np.testing.assert_allclose(drift, np.multiply(wind, n_steps * DT), rtol=0.0, atol=1e-9)


def test_steady_turn_keeps_its_air_relative_radius_in_wind() -> None:
    af = Airframe.ideal()
    v, bank = 18.0, math.radians(30.0)
    wind = WindParams(speed_m_s=6.0, from_rad=math.radians(240.0))
    w = np.array(mean_wind_ned_m_s(wind))
    sim = Simulation(WORLD, [af], [_state(af, v, 0.0)], DT, winds=[wind])
    radius = v * v / (af.g_m_s2 * math.tan(bank))
    lap_s = 2.0 * math.pi * radius / v
    n = round(lap_s / DT)
    result = sim.step(command_array([_trim(af, v, bank)]), n)
    track = np.array([sim.state(0).north_m, sim.state(0).east_m])
    # One lap through the air: the air-relative position is back where it started, so the
    # ground position moved by the wind over the lap.
    np.testing.assert_allclose(track, w[:2] * n * DT, atol=0.05)
    # The air-relative track (ground minus the wind's displacement) is the circle V²/(g tan φ).
    sim2 = Simulation(WORLD, [af], [_state(af, v, 0.0)], DT, winds=[wind])
    points = []
    for k in range(1, 73):
        sim2.step(command_array([_trim(af, v, bank)]), n // 72)
        s = sim2.state(0)
        points.append((s.north_m, s.east_m) - w[:2] * (k * (n // 72)) * DT)
    p = np.array(points)
    # Least-squares circle: x² + y² = 2 c_x x + 2 c_y y + k.
    design = np.column_stack([2.0 * p, np.ones(len(p))])
    (cx, cy, k), *_ = np.linalg.lstsq(design, (p * p).sum(axis=1), rcond=None)
    np.testing.assert_allclose(np.hypot(p[:, 0] - cx, p[:, 1] - cy), radius, rtol=2e-3)
    assert math.sqrt(k + cx * cx + cy * cy) == pytest.approx(radius, rel=1e-3)
    assert result.states[0, 3] == pytest.approx(v, abs=1e-6)
    # The reported ground speed is the air velocity plus the wind, not the airspeed.
    ground = np.array(sim.ground_velocity_ned_m_s(0))
    assert np.linalg.norm(ground - w) == pytest.approx(v, rel=1e-9)


# --------------------------------------------------------------------------- gusts
def _gust_series(params: WindParams, airspeed: float, dt: float, n: int) -> np.ndarray:
    field = WindField([params], [airspeed], dt)
    out = np.empty((n, 1, 3))
    field.advance(out)
    return out[:, 0, :]


def test_gust_statistics_match_the_first_order_filter() -> None:
    sigma, length, airspeed = 1.0, 100.0, 20.0
    tau = length / airspeed
    dt = tau / 10.0  # the discretisation is exact for any step: a coarse one keeps this short
    n = 200_000
    gust = _gust_series(
        WindParams(turbulence_m_s=sigma, turbulence_length_m=length), airspeed, dt, n
    )
    a, _ = gust_coefficients(length, airspeed, dt)
    lag = 10  # L/V
    # Bartlett's variances of the AR(1) sample variance and lag-k autocorrelation.
    var_s2 = 2.0 * sigma**4 * (1.0 + a * a) / (1.0 - a * a) / n
    var_r = ((1 + a * a) * (1 - a ** (2 * lag)) / (1 - a * a) - 2 * lag * a ** (2 * lag)) / n
    for axis in range(3):
        x = gust[:, axis] - gust[:, axis].mean()
        variance = float(np.mean(x * x))
        assert abs(variance - sigma**2) < 5.0 * math.sqrt(var_s2)
        r = float(np.mean(x[:-lag] * x[lag:]) / variance)
        assert abs(r - math.exp(-1.0)) < 5.0 * math.sqrt(var_r)
    # The axes are independent.
    assert abs(float(np.corrcoef(gust[:, 0], gust[:, 2])[0, 1])) < 5.0 * math.sqrt(var_r)


def test_gusts_are_deterministic_per_seed_and_per_aircraft() -> None:
    p = WindParams(speed_m_s=3.0, turbulence_m_s=1.0, seed=7)
    one = _gust_series(p, 18.0, DT, 500)
    assert np.array_equal(one, _gust_series(p, 18.0, DT, 500))
    assert not np.array_equal(one, _gust_series(dataclasses.replace(p, seed=8), 18.0, DT, 500))
    # Aircraft 0's stream does not depend on how many aircraft fly, and aircraft differ.
    fleet = WindField([p] * 4, [18.0] * 4, DT)
    out = np.empty((500, 4, 3))
    fleet.advance(out)
    assert np.array_equal(out[:, 0], one)
    assert not np.array_equal(out[:, 1], out[:, 0])
    # Advancing in chunks gives the same sequence as one call.
    chunks = WindField([p], [18.0], DT)
    parts = [np.empty((k, 1, 3)) for k in (1, 99, 400)]
    for part in parts:
        chunks.advance(part)
    assert np.array_equal(np.concatenate(parts)[:, 0], one)


# --------------------------------------------------------------------------- GPS errors
def test_gps_noise_touches_the_reports_only() -> None:
    af = Airframe.default()
    start = [_state(af, 18.0, 0.3), _state(af, 18.0, -0.3)]
    start[1] = dataclasses.replace(start[1], east_m=80.0)
    cmds = command_array([_trim(af, 18.0, 0.0)] * 2)
    noise = GpsNoiseParams(position_sigma_m=2.0, velocity_sigma_m_s=0.3, seed=3)
    quiet = Simulation(WORLD, [af] * 2, start, DT)
    noisy = Simulation(WORLD, [af] * 2, start, DT, gps_noise=[noise] * 2)
    errors, velocity_errors = [], []
    for _ in range(2000):
        truth = quiet.step(cmds)
        seen = noisy.step(cmds)
        assert np.array_equal(seen.states, truth.states)
        assert np.array_equal(seen.velocity_ned_m_s, truth.velocity_ned_m_s)
        s = noisy.state(0)
        errors.append(
            np.subtract(noisy.reported_position_ned_m(0), (s.north_m, s.east_m, s.down_m))
        )
        velocity_errors.append(
            np.subtract(noisy.reported_velocity_ned_m_s(0), noisy.ground_velocity_ned_m_s(0))
        )
    assert quiet.reported_position_ned_m(0) == (
        quiet.state(0).north_m, quiet.state(0).east_m, quiet.state(0).down_m
    )  # fmt: skip
    e, ev = np.array(errors), np.array(velocity_errors)
    bound = 5.0 / math.sqrt(len(e))  # of the relative error of a sample σ, and of the mean / σ
    np.testing.assert_allclose(e.std(axis=0), 2.0, rtol=bound)
    np.testing.assert_allclose(ev.std(axis=0), 0.3, rtol=bound)
    assert np.all(np.abs(e.mean(axis=0)) < 2.0 * bound)


def test_gps_bias_wanders_slowly_with_its_stationary_sigma() -> None:
    tau, sigma = 2.0, 1.5
    gps = GpsNoise([GpsNoiseParams(bias_sigma_m=sigma, bias_tau_s=tau, seed=1)], 0.1)
    series = []
    for _ in range(40_000):
        gps.advance(1)
        series.append(gps.position_error_ned_m[0].copy())
    x = np.array(series)
    a = math.exp(-0.1 / tau)
    n = len(x)
    var_s2 = 2.0 * sigma**4 * (1.0 + a * a) / (1.0 - a * a) / n
    assert np.all(np.abs(x.var(axis=0) - sigma**2) < 5.0 * math.sqrt(var_s2))
    lag1 = np.mean((x[:-1] - x.mean(0)) * (x[1:] - x.mean(0)), axis=0) / x.var(axis=0)
    np.testing.assert_allclose(lag1, a, atol=5.0 * math.sqrt((1 - a * a) / n))


# --------------------------------------------------------------------------- still air
def test_still_air_is_bit_identical_to_the_model_without_wind() -> None:
    """A short FW-3(a) flight recorded before the wind existed, flown again with the wind
    given explicitly as zero (and with a direction, which zero speed must ignore)."""
    golden = np.load(GOLDEN)
    for wind in (WindParams(), WindParams(from_rad=1.234, turbulence_length_m=55.0)):
        sc = dataclasses.replace(fw3(False), duration_s=4.0, wind=wind)
        rec = fly_scenario(sc, config=SimConfig(stop_after_goal_s=None))
        for name in golden.files:
            assert np.array_equal(getattr(rec, name), golden[name]), name


# --------------------------------------------------------------------------- in process
def test_fw3b_in_a_light_crosswind_keeps_its_separation() -> None:
    """2 m/s from the north across the track, no gusts: FW-3(b) flies without a collision."""
    sc = dataclasses.replace(fw3(True), wind=WindParams(speed_m_s=2.0, from_rad=0.0))
    summary = summarize(fly_scenario(sc))
    assert summary["collisions"] == 0
    assert summary["min_pairwise_m"] > 20.0 and summary["min_clearance_m"] > 10.0


def test_fw3b_in_5_m_s_wind_and_1_m_s_gusts_is_collision_free() -> None:
    """5 m/s from the north with 1 m/s gusts on every axis: the law inverts Eq. 3 on the
    air-relative velocity (ground velocity minus each aircraft's wind), so no follower takes
    the ground speed for its airspeed, stalls or hits the ground; the formation keeps its
    separation and its clearance from the tower, and every follower keeps flying."""
    sc = dataclasses.replace(
        fw3(True), wind=WindParams(speed_m_s=5.0, from_rad=0.0, turbulence_m_s=1.0, seed=1)
    )
    summary = summarize(fly_scenario(sc))
    assert summary["collisions"] == 0
    assert summary["min_pairwise_m"] > 20.0 and summary["min_clearance_m"] > 10.0
    assert summary["airspeed_below_min_s"] == 0.0
    assert summary["formation_rms_m"] < 0.3 * summary["formation_radius_m"]


# --------------------------------------------------------------------------- scenario, params
def test_scenario_wind_and_gps_tables_reach_the_parameters() -> None:
    data = {
        "aircraft": [{"north_m": 0.0, "east_m": 0.0, "alt_m": 100.0}],
        "wind": {"speed_m_s": 5.0, "from_deg": 270.0, "turbulence_m_s": 1.0, "seed": 4},
        "gps": {"position_sigma_m": 1.5, "bias_tau_s": 30.0},
    }
    scenario = parse_scenario(data, "w.toml")
    assert scenario.wind == WindParams(5.0, math.radians(270.0), 0.0, 1.0, 100.0, 4)
    assert scenario.gps_noise == GpsNoiseParams(position_sigma_m=1.5, bias_tau_s=30.0)
    store = ParamStore.from_airframe(scenario.airframe, 1, scenario.wind, scenario.gps_noise)
    assert store.get("SIM_WIND_SPD") == 5.0 and store.get("SIM_WIND_DIR") == pytest.approx(270.0)
    assert store.get("SIM_WIND_TURB") == 1.0 and store.get("SIM_GPS1_NOISE") == 1.5
    back = store.to_wind(WindParams(seed=4))
    assert back.speed_m_s == 5.0 and back.turbulence_m_s == 1.0 and back.seed == 4
    assert back.from_rad == pytest.approx(scenario.wind.from_rad, abs=1e-12)
    assert store.to_gps_noise(GpsNoiseParams()) == scenario.gps_noise


@pytest.mark.parametrize(
    ("table", "row", "where"),
    [
        ("wind", {"speed_m_s": -1.0}, "wind.speed_m_s"),
        ("wind", {"from_deg": 10.0, "from_rad": 0.2}, "wind.from_deg"),
        ("wind", {"dir_z_deg": 120.0}, "wind.dir_z_deg"),
        ("wind", {"gusts": 1.0}, "wind.gusts"),
        ("wind", {"seed": 1.5}, "wind.seed"),
        ("gps", {"bias_tau_s": 0.0}, "gps.bias_tau_s"),
    ],
)
def test_bad_wind_and_gps_keys_name_the_field(table: str, row: dict, where: str) -> None:
    data = {"aircraft": [{"north_m": 0.0, "east_m": 0.0, "alt_m": 100.0}], table: row}
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "bad.toml")
    assert info.value.where == where, str(info.value)


# --------------------------------------------------------------------------- over UDP
def _set_param(client: MavClient, name: str, value: float) -> None:
    set_msg = mavlink.MAVLink_param_set_message(
        1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32
    )
    echo = client.request(set_msg, "PARAM_VALUE", lambda m: m.param_id == name)
    assert echo.param_value == pytest.approx(value)


def _air_minus_ground(client: MavClient) -> np.ndarray:
    """Ground velocity minus the air velocity along the nose (GLOBAL_POSITION_INT's velocity
    and heading, one instant; the VFR_HUD airspeed, steady in level flight): the wind the
    aircraft reports flying in."""
    airspeed = client.wait_message("VFR_HUD").airspeed
    fix = client.wait_message("GLOBAL_POSITION_INT")
    heading = math.radians(fix.hdg / 100.0)
    ground = np.array([fix.vx, fix.vy]) / 100.0
    return ground - airspeed * np.array([math.cos(heading), math.sin(heading)])


def test_param_set_wind_speed_separates_ground_speed_from_airspeed() -> None:
    speedup = ("--speedup", "4")  # the loiter turns the aircraft through the wind sooner
    with running_emulator(extra_args=speedup) as emu, MavClient(emu.gcs_port(0)) as client:
        client.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        client.wait_heartbeat()
        still = _air_minus_ground(client)
        assert np.hypot(*still) < 0.5  # wings level or loitering: ground = air velocity
        for name, value in (("SIM_WIND_DIR", 270.0), ("SIM_WIND_SPD", 6.0)):
            _set_param(client, name, value)

        def windy() -> list[float] | None:  # the change takes effect at the next physics step
            wind = _air_minus_ground(client)
            return wind.tolist() if np.hypot(*wind) > 3.0 else None

        wind = wait_for(windy)
        np.testing.assert_allclose(wind, (0.0, 6.0), atol=0.6)  # from the west: blows east
        # Loitering through the wind, VFR_HUD's ground speed leaves its airspeed.
        huds = []

        def apart() -> bool:
            huds.append(client.wait_message("VFR_HUD"))
            return abs(huds[-1].groundspeed - huds[-1].airspeed) > 4.0

        wait_for(apart, timeout_s=30.0)
        assert all(abs(h.airspeed - 18.0) < 2.5 for h in huds)
        assert emu.proc.poll() is None, emu.stderr_text


def test_the_companion_receives_wind_cov_and_flies_the_frame_with_it() -> None:
    """The emulator streams WIND_COV on the API link (2 Hz by default) with the wind the aircraft
    flies in; the companion's fleet keeps the latest and hands it to the law with the frame
    (ENU), and the companion's SET_MESSAGE_INTERVAL for it is accepted."""

    async def receive(port: int) -> tuple[tuple[float, float, float], np.ndarray, bool]:
        loop = asyncio.get_running_loop()
        fleet = Fleet(loop.time)
        fleet.add(await open_link(0, HOST, port, Codec(191, 191), fleet.on_message))
        ac = fleet.aircraft[0]
        try:
            deadline = loop.time() + 30.0
            while ac.wind_ned_m_s is None or abs(ac.wind_ned_m_s[1]) < 3.0:
                assert loop.time() < deadline, "no WIND_COV with the wind set"
                await asyncio.sleep(0.05)
            wind_ned = ac.wind_ned_m_s
            _, followers = await asyncio.wait_for(fleet.next_frame(), 30.0)
            assert followers.wind_m_s is not None
            assert ac.link.target_system is not None
            interval = (mavlink.MAVLINK_MSG_ID_WIND_COV, 1e6 / WIND_RATE_HZ, 0, 0, 0, 0, 0)
            sender = CommandSender(
                191,
                ac.link.target_system,
                1,
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                interval,
                CommandRetry(),
            )
            await asyncio.wait_for(ac.exchanges.run(sender), 30.0)
            return wind_ned, followers.wind_m_s, sender.accepted
        finally:
            fleet.close()

    with running_emulator() as emu, MavClient(emu.gcs_port(0)) as client:
        client.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        client.wait_heartbeat()
        for name, value in (("SIM_WIND_DIR", 270.0), ("SIM_WIND_SPD", 6.0)):
            _set_param(client, name, value)
        wind_ned, wind_enu, accepted = asyncio.run(receive(emu.remote_api_port(0)))
        assert emu.proc.poll() is None, emu.stderr_text
    # From the west: blows east (no gusts, so exactly the mean wind, to float32).
    np.testing.assert_allclose(wind_ned, (0.0, 6.0, 0.0), atol=1e-6)
    np.testing.assert_allclose(wind_enu, [[6.0, 0.0, 0.0]], atol=1e-6)
    assert accepted
