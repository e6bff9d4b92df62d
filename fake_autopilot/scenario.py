"""Scenario files: home, aircraft start states, airframe, obstacles (TOML, stdlib ``tomllib``).

The format is described in docs/scenario_format.md. In short::

    [home]            lat_deg, lon_deg, alt_amsl_m
    [airframe]        preset = "default" | "ideal", then any Airframe field; a field whose name
                      has _rad (bank_max_rad, roll_rate_max_rad_s, cl_alpha_per_rad) may be given
                      in degrees with _deg instead (bank_max_deg, roll_rate_max_deg_s, ...)
    [[aircraft]]      north_m, east_m, alt_m (or down_m), heading_deg, airspeed_m_s, gamma_deg,
                      mode (one per aircraft; aircraft i gets sysid i + 1)
    [[obstacles]]     north_m, east_m, radius_m, height_m (vertical cylinders on the ground)
    [emulator]        collision_distance_m
    [wind]            any WindParams field (speed_m_s, from_deg, dir_z_deg, turbulence_m_s,
                      turbulence_length_m, seed): the SIM_WIND_* parameters of every aircraft
    [gps]             any GpsNoiseParams field (position_sigma_m, velocity_sigma_m_s,
                      bias_sigma_m, bias_tau_s, seed): the SIM_GPS1_* parameters

The other top-level tables of :data:`mavwire.scenario_tables.SCENARIO_TABLES` (``[formation]``,
``[companion]``, ``[mission]``, ``[criteria]``, ``[sim]``) belong to the companion and the tools
that read the same file: they are skipped here. A table that no program owns, an unknown key
inside the tables above or a bad value raises :class:`ScenarioError`, whose message names the
file, the table and field, and what is wrong (with the known names for an unknown one).

Each aircraft starts trimmed for steady flight at its airspeed and flight-path angle: wings level,
pitch = γ + α with α giving L = m g cos γ. It starts airborne and armed (a fixed wing cannot
hover), in AUTO.LOITER unless its ``mode`` says otherwise.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import PlaneState
from fake_autopilot.gps_noise import GpsNoiseParams
from fake_autopilot.persona import PX4, FlightMode
from fake_autopilot.vehicle import INITIAL_MODES
from fake_autopilot.wind import WindParams
from fake_autopilot.world import Cylinder, Home, World, judge
from mavwire.scenario_tables import (
    ScenarioDocumentError,
    read_scenario_document,
    unknown_table_message,
    unknown_tables,
)

__all__ = [
    "DEFAULT_HOME",
    "AircraftStart",
    "Scenario",
    "ScenarioError",
    "default_scenario",
    "load_scenario",
    "parse_scenario",
]

STILL_AIR = WindParams()
NO_GPS_NOISE = GpsNoiseParams()
DEFAULT_HOME = Home(47.397742, 8.545594, 488.0)
"""PX4 SITL's default home (Zurich area)."""
DEFAULT_SPACING_M = 60.0
DEFAULT_ALTITUDE_M = 100.0
MAX_AIRCRAFT = 254
"""Aircraft i has sysid i + 1; 255 belongs to ground stations."""


class ScenarioError(ScenarioDocumentError):
    """A scenario file could not be used by the emulator.

    ``source`` is the file (or "<default>" / the name given to :func:`parse_scenario`),
    ``where`` the table and field (e.g. ``aircraft[1].airspeed_m_s``), ``problem`` what is
    wrong.
    """


@dataclass(frozen=True, slots=True)
class AircraftStart:
    """Initial state and flight mode of one aircraft."""

    state: PlaneState
    mode: FlightMode


@dataclass(frozen=True, slots=True)
class Scenario:
    """Everything the emulator needs to start a run.

    Attributes
    ----------
    source : str
        Where it came from (a path or "<default>").
    airframe : Airframe
        Shared by every aircraft.
    aircraft : tuple[AircraftStart, ...]
        One entry per aircraft, in sysid order.
    world : World
        Home, obstacles and the collision distance.
    wind : WindParams
        The wind every aircraft starts in (``[wind]``; default still air).
    gps_noise : GpsNoiseParams
        The errors of every aircraft's reported position and velocity (``[gps]``; default
        none).
    """

    source: str
    airframe: Airframe
    aircraft: tuple[AircraftStart, ...]
    world: World
    wind: WindParams = STILL_AIR
    gps_noise: GpsNoiseParams = NO_GPS_NOISE

    @property
    def home(self) -> Home:
        """Origin of the local NED frame."""
        return self.world.home


# --------------------------------------------------------------------------- value readers
class _Reader:
    """Reads typed values from one table, naming the file and field in every error."""

    def __init__(self, source: str, where: str, table: Any) -> None:
        if not isinstance(table, Mapping):
            raise ScenarioError(source, where, f"must be a table, got {type(table).__name__}")
        self.source = source
        self.where = where
        self.table = table
        self.used: set[str] = set()

    def error(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.source, f"{self.where}.{key}", problem)

    def has(self, key: str) -> bool:
        return key in self.table

    def number(self, key: str, default: float | None = None) -> float:
        self.used.add(key)
        if key not in self.table:
            if default is None:
                raise self.error(key, "is required")
            return default
        value = self.table[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(key, f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise self.error(key, f"must be finite, got {value!r}")
        return float(value)

    def positive(self, key: str, default: float | None = None) -> float:
        value = self.number(key, default)
        if value <= 0.0:
            raise self.error(key, f"must be > 0, got {value!r}")
        return value

    def integer(self, key: str) -> int:
        self.used.add(key)
        value = self.table[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise self.error(key, f"must be an integer >= 0, got {value!r}")
        return value

    def text(self, key: str, default: str) -> str:
        self.used.add(key)
        value = self.table.get(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {value!r}")
        return value

    def finish(self, known: tuple[str, ...] = ()) -> None:
        """Refuse any key of the table that was not read (``known`` adds names to list)."""
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            names = ", ".join(sorted(self.used | set(known)))
            raise self.error(unknown[0], f"unknown key (known keys: {names})")


def _rows(source: str, data: Mapping[str, Any], name: str) -> list[Any]:
    rows = data.get(name, [])
    if not isinstance(rows, list):
        raise ScenarioError(source, name, f"must be an array of tables ([[{name}]])")
    return rows


# --------------------------------------------------------------------------- sections
def _read_home(source: str, data: Mapping[str, Any]) -> Home:
    if "home" not in data:
        return DEFAULT_HOME
    r = _Reader(source, "home", data["home"])
    lat = r.number("lat_deg")
    lon = r.number("lon_deg")
    alt = r.number("alt_amsl_m")
    r.finish()
    if not -89.0 <= lat <= 89.0:
        raise r.error("lat_deg", f"must be within ±89°, got {lat}")
    if not -180.0 <= lon <= 180.0:
        raise r.error("lon_deg", f"must be within ±180°, got {lon}")
    return Home(lat, lon, alt)


_PRESETS = {"default": Airframe.default, "ideal": Airframe.ideal}


def _read_airframe(source: str, data: Mapping[str, Any]) -> Airframe:
    if "airframe" not in data:
        return Airframe.default()
    r = _Reader(source, "airframe", data["airframe"])
    preset = r.text("preset", "default")
    if preset not in _PRESETS:
        raise r.error("preset", f"must be one of {sorted(_PRESETS)}, got {preset!r}")
    return _read_record(r, _PRESETS[preset](), "preset")


def _read_record(r: _Reader, base: Any, fallback_key: str) -> Any:
    """``base`` (a frozen dataclass) with the fields the table gives; a field whose name has
    _rad may be given in degrees with _deg instead, an int field (a seed) takes an integer."""
    changes: dict[str, float | int] = {}
    known: list[str] = []
    for f in dataclasses.fields(base):
        name = f.name
        deg_name = name.replace("_rad", "_deg") if "_rad" in name else None
        known += [name] if deg_name is None else [name, deg_name]
        if deg_name and r.has(name) and r.has(deg_name):
            raise r.error(deg_name, f"give either {name} or {deg_name}, not both")
        if r.has(name):
            is_int = isinstance(getattr(base, name), int)
            changes[name] = r.integer(name) if is_int else r.number(name)
        elif deg_name and r.has(deg_name):
            # "per_deg" is a slope (per degree → per radian); the others are angles or rates.
            convert = math.degrees if "_per_" in name else math.radians
            changes[name] = convert(r.number(deg_name))
    r.finish(tuple(known))
    try:
        return dataclasses.replace(base, **changes)
    except (TypeError, ValueError) as exc:
        field = next((n for n in changes if n in str(exc)), fallback_key)
        if field.endswith("_rad") and not r.has(field):
            field = field.replace("_rad", "_deg")
        raise r.error(field, str(exc)) from None


def _read_optional_record(source: str, data: Mapping[str, Any], name: str, base: Any) -> Any:
    if name not in data:
        return base
    r = _Reader(source, name, data[name])
    return _read_record(r, base, next(iter(r.table), "table"))


def _read_aircraft(source: str, index: int, row: Any, airframe: Airframe) -> AircraftStart:
    r = _Reader(source, f"aircraft[{index}]", row)
    north = r.number("north_m")
    east = r.number("east_m")
    if r.has("alt_m") and r.has("down_m"):
        raise r.error("down_m", "give either alt_m or down_m, not both")
    down = r.number("down_m") if r.has("down_m") else -r.number("alt_m")
    key = "down_m" if r.has("down_m") else "alt_m"
    if down >= 0.0:
        raise r.error(key, "the aircraft must start airborne (above home)")
    heading = math.radians(r.number("heading_deg", 0.0))
    airspeed = r.positive("airspeed_m_s", airframe.airspeed_cruise_m_s)
    stall = airframe.stall_speed_m_s()
    if airspeed <= stall:
        raise r.error("airspeed_m_s", f"{airspeed} m/s is not above the stall speed {stall:.2f}")
    gamma_deg = r.number("gamma_deg", 0.0)
    if abs(math.radians(gamma_deg)) > airframe.gamma_max_rad:
        raise r.error("gamma_deg", f"{gamma_deg}° exceeds the flight-path limit")
    mode_name = r.text("mode", FlightMode.AUTO_LOITER.name)
    r.finish()
    mode = PX4.mode_from_name(mode_name)
    if mode not in INITIAL_MODES:
        allowed = ", ".join(sorted(m.name for m in INITIAL_MODES))
        raise r.error("mode", f"{mode_name!r} is not a mode to start in (one of {allowed})")
    gamma = math.radians(gamma_deg)
    alpha = airframe.alpha_for_lift_rad(
        airframe.mass_kg * airframe.g_m_s2 * math.cos(gamma), airspeed
    )
    state = PlaneState(
        north, east, down, airspeed, gamma, math.remainder(heading, 2 * math.pi), 0.0, gamma + alpha
    )
    return AircraftStart(state, mode)


def _read_obstacle(source: str, index: int, row: Any) -> Cylinder:
    r = _Reader(source, f"obstacles[{index}]", row)
    obstacle = Cylinder(
        r.number("north_m"), r.number("east_m"), r.positive("radius_m"), r.positive("height_m")
    )
    r.finish()
    return obstacle


def _read_emulator(source: str, data: Mapping[str, Any]) -> float:
    if "emulator" not in data:
        return 2.0
    r = _Reader(source, "emulator", data["emulator"])
    distance = r.positive("collision_distance_m", 2.0)
    r.finish()
    return distance


# --------------------------------------------------------------------------- entry points
def parse_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Build a :class:`Scenario` from parsed TOML data (``source`` names it in errors)."""
    unknown = unknown_tables(data)
    if unknown:
        raise ScenarioError(source, unknown[0], unknown_table_message(unknown[0]))
    home = _read_home(source, data)
    airframe = _read_airframe(source, data)
    rows = _rows(source, data, "aircraft")
    if not rows:
        raise ScenarioError(source, "aircraft", "at least one [[aircraft]] is required")
    if len(rows) > MAX_AIRCRAFT:
        raise ScenarioError(source, "aircraft", f"at most {MAX_AIRCRAFT} aircraft (sysid 1..254)")
    aircraft = tuple(_read_aircraft(source, i, row, airframe) for i, row in enumerate(rows))
    obstacles = tuple(
        _read_obstacle(source, i, row) for i, row in enumerate(_rows(source, data, "obstacles"))
    )
    world = World(home, obstacles, _read_emulator(source, data))
    wind = _read_optional_record(source, data, "wind", WindParams())
    gps_noise = _read_optional_record(source, data, "gps", GpsNoiseParams())
    positions = np.array([[a.state.north_m, a.state.east_m, a.state.down_m] for a in aircraft])
    clash = judge(positions, world, 0.0).events
    if clash:
        first = clash[0]
        raise ScenarioError(
            source, f"aircraft[{first.aircraft[0]}]", f"starts in collision: {first.statustext}"
        )
    return Scenario(source, airframe, aircraft, world, wind, gps_noise)


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a TOML scenario file; raises :class:`ScenarioError` on any problem."""
    try:
        data = read_scenario_document(path)
    except ScenarioDocumentError as exc:
        raise ScenarioError(exc.source, exc.where, exc.problem) from None
    return parse_scenario(data, str(path))


def default_scenario(n_aircraft: int = 3) -> Scenario:
    """``n_aircraft`` aircraft 60 m apart along east, 100 m up, heading north at cruise speed,
    in AUTO.LOITER, over PX4's default home; default airframe, no obstacles.

    Entering loiter, each aircraft circles a centre on its right; the circles are copies shifted
    by the spacing and flown in phase, so the aircraft keep their 60 m separation.
    """
    if isinstance(n_aircraft, bool) or not isinstance(n_aircraft, int):
        raise ValueError(f"n_aircraft must be an int, got {n_aircraft!r}")
    if not 1 <= n_aircraft <= MAX_AIRCRAFT:
        raise ValueError(f"n_aircraft must be in 1..{MAX_AIRCRAFT}, got {n_aircraft}")
    rows = [
        {"north_m": 0.0, "east_m": DEFAULT_SPACING_M * i, "alt_m": DEFAULT_ALTITUDE_M}
        for i in range(n_aircraft)
    ]
    data = {
        "home": dataclasses.asdict(DEFAULT_HOME),
        "aircraft": rows,
    }
    return parse_scenario(data, "<default>")
