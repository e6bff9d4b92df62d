"""Scenario files: the default loads, every kind of bad file names file and field."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import AttitudeCommand, derivatives, step
from fake_autopilot.persona import FlightMode
from fake_autopilot.scenario import (
    ScenarioError,
    default_scenario,
    load_scenario,
)
from fake_autopilot.vehicle import Vehicle
from fake_autopilot.world import judge

DEFAULT_FILE = Path(__file__).resolve().parents[1] / "mission_files" / "default.toml"

GOOD = """
[home]
lat_deg = 46.5
lon_deg = 7.0
alt_amsl_m = 600

[airframe]
preset = "ideal"
mass_kg = 3.5
bank_max_deg = 40
roll_rate_max_deg_s = 90

[[aircraft]]
north_m = 10
east_m = -20
alt_m = 80
heading_deg = 90
airspeed_m_s = 20
mode = "LOITER"

[[aircraft]]
north_m = 100
east_m = 0
down_m = -120
gamma_deg = 5
mode = "AUTO_RTL"

[[obstacles]]
north_m = 300
east_m = 50
radius_m = 12
height_m = 90

[emulator]
collision_distance_m = 3.0

[formation]                 # read by the companion; skipped here
radius_m = 29
[companion]
anything = "goes"
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


def test_default_file_equals_default_scenario() -> None:
    from_file = load_scenario(DEFAULT_FILE)
    built = default_scenario(3)
    assert from_file.aircraft == built.aircraft
    assert from_file.world == built.world
    assert from_file.airframe == built.airframe == Airframe.default()
    assert from_file.home.lat_deg == 47.397742 and from_file.home.alt_amsl_m == 488.0


def test_default_scenario_geometry_and_trim() -> None:
    scenario = default_scenario(5)
    assert len(scenario.aircraft) == 5
    af = scenario.airframe
    for i, start in enumerate(scenario.aircraft):
        s = start.state
        assert start.mode is FlightMode.AUTO_LOITER
        assert (s.north_m, s.east_m, s.down_m) == (0.0, 60.0 * i, -100.0)
        assert s.airspeed_m_s == af.airspeed_cruise_m_s
        # Trimmed: level flight holds (γ̇ = 0) at the start attitude.
        rates = derivatives(s, AttitudeCommand(s.roll_rad, s.pitch_rad, 0.2), af)
        assert rates.gamma_rad_s == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="n_aircraft"):
        default_scenario(0)


def test_good_file_loads(tmp_path: Path) -> None:
    scenario = load_scenario(write(tmp_path, GOOD))
    assert scenario.home.lat_deg == 46.5 and scenario.home.alt_amsl_m == 600.0
    af = scenario.airframe
    assert af.roll_tau_s == 0.0 and af.mass_kg == 3.5
    assert af.bank_max_rad == pytest.approx(math.radians(40))
    assert af.roll_rate_max_rad_s == pytest.approx(math.radians(90))
    first, second = scenario.aircraft
    assert first.mode is FlightMode.AUTO_LOITER and second.mode is FlightMode.AUTO_RTL
    assert first.state.down_m == -80.0 and first.state.heading_rad == pytest.approx(math.pi / 2)
    assert first.state.airspeed_m_s == 20.0
    assert second.state.down_m == -120.0 and second.state.airspeed_m_s == af.airspeed_cruise_m_s
    assert second.state.gamma_rad == pytest.approx(math.radians(5))
    assert scenario.world.collision_distance_m == 3.0
    (obstacle,) = scenario.world.obstacles
    assert (obstacle.north_m, obstacle.radius_m, obstacle.height_m) == (300.0, 12.0, 90.0)


def test_slope_given_per_degree_is_converted(tmp_path: Path) -> None:
    text = GOOD.replace("mass_kg = 3.5", "cl_alpha_per_deg = 0.1")
    af = load_scenario(write(tmp_path, text)).airframe
    assert af.cl_alpha_per_rad == pytest.approx(0.1 * 180 / math.pi)


@pytest.mark.parametrize(
    ("old", "new", "where"),
    [
        ("lat_deg = 46.5", "lat_deg = 95", "home.lat_deg"),
        ("lat_deg = 46.5", 'lat_deg = "north"', "home.lat_deg"),
        ("alt_amsl_m = 600", "alt_amsl_m = nan", "home.alt_amsl_m"),
        ("lon_deg = 7.0\n", "", "home.lon_deg"),
        ("mass_kg = 3.5", "mass_kg = -3.5", "airframe.mass_kg"),
        ("mass_kg = 3.5", "wingspan_m = 2", "airframe.wingspan_m"),
        ("mass_kg = 3.5", "bank_max_rad = 0.7", "airframe.bank_max_deg"),
        ('preset = "ideal"', 'preset = "fast"', "airframe.preset"),
        ("mass_kg = 3.5", "airspeed_cruise_m_s = 30", "airframe.airspeed_cruise_m_s"),
        ("heading_deg = 90", "heading_deg = true", "aircraft[0].heading_deg"),
        ("alt_m = 80", "alt_m = 80\ndown_m = -80", "aircraft[0].down_m"),
        ("alt_m = 80", "alt_m = -5", "aircraft[0].alt_m"),
        ("airspeed_m_s = 20", "airspeed_m_s = 9", "aircraft[0].airspeed_m_s"),
        ('mode = "LOITER"', 'mode = "OFFBOARD"', "aircraft[0].mode"),
        ('mode = "LOITER"', 'mode = "CRUISE"', "aircraft[0].mode"),
        ("gamma_deg = 5", "gamma_deg = 40", "aircraft[1].gamma_deg"),
        ("gamma_deg = 5", "gammma_deg = 5", "aircraft[1].gammma_deg"),
        ("north_m = 100\n", "", "aircraft[1].north_m"),
        ("radius_m = 12", "radius_m = 0", "obstacles[0].radius_m"),
        ("height_m = 90", "top_m = 90", "obstacles[0].height_m"),
        (
            "collision_distance_m = 3.0",
            "collision_distance_m = -1",
            "emulator.collision_distance_m",
        ),
        ("collision_distance_m = 3.0", "physics_hz = 250", "emulator.physics_hz"),
        ("north_m = 300\neast_m = 50", "north_m = 10\neast_m = -20", "aircraft[0]"),
        ("north_m = 100\neast_m = 0", "north_m = 11\neast_m = -20\nalt_m = 80", "aircraft[1]"),
        ("[home]", "home = 3\n[formation2]", "formation2"),
        ("[emulator]", "[emulatr]", "emulatr"),
    ],
)
def test_bad_file_names_file_and_field(tmp_path: Path, old: str, new: str, where: str) -> None:
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.source == str(path)
    assert str(path) in str(info.value)
    assert info.value.where.startswith(where), info.value


def test_no_aircraft_unreadable_file_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="at least one"):
        load_scenario(write(tmp_path, "[home]\nlat_deg = 1\nlon_deg = 2\nalt_amsl_m = 3\n"))
    with pytest.raises(ScenarioError, match=r"array of tables") as info:
        load_scenario(write(tmp_path, "aircraft = 3\n"))
    assert info.value.where == "aircraft"
    with pytest.raises(ScenarioError, match="cannot read") as info:
        load_scenario(tmp_path / "missing.toml")
    assert info.value.where == "file"
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, "[home\n"))
    assert info.value.where == "toml" and "scenario.toml" in str(info.value)


def test_default_scenario_flies_without_collisions() -> None:
    """The default start: three loiters in phase keep the 60 m spacing (docstring claim)."""
    scenario = default_scenario(3)
    af = scenario.airframe
    vehicles = [Vehicle.initial(a.mode) for a in scenario.aircraft]
    states = [a.state for a in scenario.aircraft]
    ongoing: frozenset = frozenset()
    spacing = []
    dt = 0.01
    for k in range(round(60.0 / dt)):
        t = k * dt
        for v, s in zip(vehicles, states, strict=True):
            v.tick(s, t)
        states = [
            step(s, v.command(s, af, t), af, dt) for v, s in zip(vehicles, states, strict=True)
        ]
        positions = np.array([(s.north_m, s.east_m, s.down_m) for s in states])
        verdict = judge(positions, scenario.world, t, ongoing)
        assert verdict.events == ()
        ongoing = verdict.ongoing
        spacing.append(np.linalg.norm(positions[1] - positions[0]))
    assert min(spacing) == pytest.approx(60.0, abs=0.5)
    assert max(spacing) == pytest.approx(60.0, abs=0.5)
    assert all(v.mode is FlightMode.AUTO_LOITER for v in vehicles)


def test_unknown_table_lists_the_known_ones(tmp_path: Path) -> None:
    """A misspelt table is refused with the file, the table and the known tables named."""
    path = write(tmp_path, GOOD.replace("[formation]", "[formaton]", 1))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.where == "formaton"
    assert "known tables: home, airframe" in str(info.value) and "criteria" in str(info.value)


def test_unknown_key_lists_the_known_ones(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD.replace("height_m = 90", "height_m = 90\ncolour = 1", 1))
    with pytest.raises(ScenarioError, match=r"known keys: east_m, height_m, north_m, radius_m"):
        load_scenario(path)
