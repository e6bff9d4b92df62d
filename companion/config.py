"""Companion configuration: link settings and the formation law's gains.

Gains start from one of the law's presets (:func:`companion.law.params.fixed_wing_scale`, the
default, or :func:`~companion.law.params.paper_scale`) and may be overridden from a scenario TOML
file. The companion reads two tables of that file and skips the others of
:data:`mavwire.scenario_tables.SCENARIO_TABLES` (they belong to the emulator and the tools); a
table that no program owns is an error::

    [formation]
    preset = "fixed_wing"        # or "paper"
    r_a_m = 22.0                 # any FormationParams field
    k_v_per_s = 0.6
    [formation.leader]           # any LeaderParams field (enums by name)
    turn_radius_min_m = 60.0
    [formation.avoidance]        # any AvoidanceParams field
    safety_m = 10.0
    [formation.safety]           # any SafetyParams field: the per-aircraft safety layer
    enabled = true

    [companion]                  # any CompanionConfig field below, e.g.
    aircraft = 3
    obstacle_height_m = 150.0
    goal_radius_m = 30.0
    leader_start_m = [200.0, 100.0, 200.0]
    plan_path = true             # plan the leader's route round the fence's obstacles

Command-line options win over the ``[companion]`` table, which wins over the defaults. Every
error (:class:`ConfigError`) names the file and the field. The airframe envelope is never taken
from here: it is read from the autopilot's parameters at start-up, and the preset's gains are
then built for that envelope (:meth:`CompanionConfig.law_params`).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.law.params import (
    Envelope,
    LawParams,
    fixed_wing_scale,
    paper_scale,
)
from companion.services.params import ENVELOPE_PARAMS
from mavwire.scenario_tables import ScenarioDocumentError, read_scenario_document

__all__ = ["CompanionConfig", "ConfigError", "load_scenario_tables"]

_PRESETS = {"fixed_wing": fixed_wing_scale, "paper": lambda envelope: paper_scale()}


class ConfigError(ValueError):
    """Bad configuration; the message names the file (if any) and the field."""


@dataclass(frozen=True, slots=True)
class CompanionConfig:
    """Everything the companion program needs besides what it reads from the autopilots.

    Attributes
    ----------
    aircraft : int
        Number of aircraft (links), 1..254.
    api_port_base : int
        Aircraft i's link listens on ``api_port_base + i`` (PX4 SITL offboard API: 14540).
    bind_address : str
        Address the links bind to.
    sysid, compid : int
        The companion's own MAVLink ids (191/191: MAV_COMP_ID_ONBOARD_COMPUTER, no clash with
        aircraft 1..N or ground stations 255/245).
    connect_timeout_s : float
        Wall seconds to wait for every autopilot's HEARTBEAT (and for each start-up step).
    link_timeout_s : float
        Wall seconds without HEARTBEAT after which a link counts as lost in flight.
    control_rate_hz : float
        Rate requested for LOCAL_POSITION_NED and ATTITUDE (one control cycle per frame).
    keepalive_hz : float
        Wall-clock resend rate of the latched setpoints.
    obstacle_height_m : float
        Height of a fence exclusion cylinder whose item carries no altitude.
    goal_radius_m : float
        The mission is complete when the virtual leader is this close to the last waypoint.
    accept_radius_m : float or None
        Waypoint acceptance radius; None takes the item's own or the autopilot's NAV_ACC_RAD.
    max_sim_time_s : float or None
        End the flight after this much autopilot time (None: fly until the goal or a signal).
    leader_start_m : tuple of 3 float or None
        Where the virtual leader starts, ENU metres about home (None: the aircraft's centroid).
    plan_path : bool
        Plan the virtual leader's route round the fence's obstacles at start-up
        (:mod:`companion.planner`), inflated by the formation's radius, the safety distance and
        a margin, in file where only one aircraft fits; off by default (the leader flies
        straight at each waypoint and the followers avoid on their own, as the benchmark
        scenarios are defined). A plan with no safe route ends the start-up.
    log_path : str or None
        JSON-lines cycle log.
    preset : str
        ``"fixed_wing"`` or ``"paper"``: the law preset the overrides apply to.
    formation, leader, avoidance, safety : mapping
        Field overrides of FormationParams, LeaderParams, AvoidanceParams, SafetyParams
        (``[formation.safety] enabled = true`` switches the per-aircraft safety layer on).
    airframe : mapping
        Airframe parameter values (the names of docs/architecture.md, e.g. ``SIM_MASS``) used
        for any envelope parameter the autopilot does not have. The emulator has them all; a
        real PX4 or ArduPilot has no ``SIM_*`` lift-curve parameters, so flying one needs this
        table (``[companion.airframe]`` in the scenario). The autopilot's own values win.
    """

    aircraft: int = 3
    api_port_base: int = 14540
    bind_address: str = "127.0.0.1"
    sysid: int = 191
    compid: int = 191
    connect_timeout_s: float = 10.0
    link_timeout_s: float = 3.0
    control_rate_hz: float = 50.0
    keepalive_hz: float = 20.0
    obstacle_height_m: float = 150.0
    goal_radius_m: float = 30.0
    accept_radius_m: float | None = None
    max_sim_time_s: float | None = None
    leader_start_m: tuple[float, float, float] | None = None
    plan_path: bool = False
    log_path: str | None = None
    preset: str = "fixed_wing"
    formation: Mapping[str, Any] = field(default_factory=dict)
    leader: Mapping[str, Any] = field(default_factory=dict)
    avoidance: Mapping[str, Any] = field(default_factory=dict)
    safety: Mapping[str, Any] = field(default_factory=dict)
    airframe: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, value in self.airframe.items():
            if name not in ENVELOPE_PARAMS:
                raise ConfigError(
                    f"[companion.airframe].{name} is not an airframe parameter "
                    f"(one of {', '.join(ENVELOPE_PARAMS)})"
                )
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"[companion.airframe].{name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ConfigError(f"[companion.airframe].{name} must be finite, got {value!r}")
        _check_int("aircraft", self.aircraft, 1, 254)
        _check_int("api_port_base", self.api_port_base, 1, 65535 - self.aircraft + 1)
        _check_int("sysid", self.sysid, 1, 255)
        _check_int("compid", self.compid, 1, 255)
        for name in ("connect_timeout_s", "link_timeout_s", "control_rate_hz", "keepalive_hz"):
            _check_positive(name, getattr(self, name))
        for name in ("obstacle_height_m", "goal_radius_m"):
            _check_positive(name, getattr(self, name))
        for name in ("accept_radius_m", "max_sim_time_s"):
            if getattr(self, name) is not None:
                _check_positive(name, getattr(self, name))
        if self.leader_start_m is not None:
            start = self.leader_start_m
            if (
                not isinstance(start, list | tuple)
                or len(start) != 3
                or not all(_is_number(v) and math.isfinite(v) for v in start)
            ):
                raise ConfigError(f"leader_start_m must be 3 finite numbers, got {start!r}")
            object.__setattr__(self, "leader_start_m", tuple(float(v) for v in start))
        if not isinstance(self.plan_path, bool):
            raise ConfigError(f"plan_path must be true or false, got {self.plan_path!r}")
        if not isinstance(self.bind_address, str) or not self.bind_address:
            raise ConfigError(f"bind_address must be a host address, got {self.bind_address!r}")
        if self.log_path is not None and (not isinstance(self.log_path, str) or not self.log_path):
            raise ConfigError(f"log_path must be a file path, got {self.log_path!r}")
        if self.sysid <= self.aircraft:
            raise ConfigError(
                f"sysid {self.sysid} collides with the aircraft ids 1..{self.aircraft}"
            )
        if self.preset not in _PRESETS:
            raise ConfigError(f"preset must be one of {sorted(_PRESETS)}, got {self.preset!r}")
        self.law_params(Envelope())  # reject bad gain overrides before any link opens

    def law_params(self, envelope: Envelope) -> LawParams:
        """The law's parameters for ``envelope``: the preset, then the overrides."""
        base = _PRESETS[self.preset](envelope)
        try:
            return dataclasses.replace(
                base,
                formation=_override(base.formation, self.formation, "formation"),
                leader=_override(base.leader, self.leader, "formation.leader"),
                avoidance=_override(base.avoidance, self.avoidance, "formation.avoidance"),
                safety=_override(base.safety, self.safety, "formation.safety"),
            )
        except (TypeError, ValueError) as exc:
            raise ConfigError(str(exc)) from exc

    @classmethod
    def build(cls, scenario: str | Path | None, cli: Mapping[str, Any]) -> CompanionConfig:
        """Defaults ← the scenario's ``[formation]``/``[companion]`` tables ← CLI options.

        Parameters
        ----------
        scenario : path or None
            Scenario TOML file.
        cli : mapping
            Options given on the command line (None values mean "not given").
        """
        values: dict[str, Any] = {}
        where = "command line"
        if scenario is not None:
            where = str(scenario)
            values.update(load_scenario_tables(scenario))
        values.update({k: v for k, v in cli.items() if v is not None})
        try:
            return cls(**values)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from exc
        except TypeError as exc:  # wrong type reaching a comparison
            raise ConfigError(f"{where}: {exc}") from exc


def load_scenario_tables(path: str | Path) -> dict[str, Any]:
    """The ``[formation]`` and ``[companion]`` tables of a scenario, as CompanionConfig fields.

    Raises
    ------
    ConfigError
        Naming the file and the offending table/field.
    """
    path = Path(path)
    try:
        doc = read_scenario_document(path)
    except ScenarioDocumentError as exc:
        raise ConfigError(str(exc)) from None
    out: dict[str, Any] = {}
    companion = doc.get("companion", {})
    if not isinstance(companion, dict):
        raise ConfigError(f"{path}: [companion] must be a table")
    known = {f.name for f in dataclasses.fields(CompanionConfig)} - {
        "preset",
        "formation",
        "leader",
        "avoidance",
        "safety",
    }
    airframe = companion.get("airframe", {})
    if not isinstance(airframe, dict):
        raise ConfigError(f"{path}: [companion.airframe] must be a table")
    for key, value in companion.items():
        if key not in known:
            raise ConfigError(
                f"{path}: [companion].{key} is not a companion setting "
                f"(known keys: {', '.join(sorted(known))})"
            )
        out[key] = value
    formation = doc.get("formation", {})
    if not isinstance(formation, dict):
        raise ConfigError(f"{path}: [formation] must be a table")
    formation = dict(formation)
    if "preset" in formation:
        out["preset"] = formation.pop("preset")
    for sub in ("leader", "avoidance", "safety"):
        table = formation.pop(sub, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: [formation.{sub}] must be a table")
        out[sub] = table
    out["formation"] = formation
    for key, value in companion.items():
        if isinstance(value, dict) and key != "airframe":
            raise ConfigError(f"{path}: [companion].{key} must be a value, not a table")
    return out


def _override(base: Any, overrides: Mapping[str, Any], table: str) -> Any:
    """``dataclasses.replace`` with each override checked against the field's default type."""
    defaults = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    changes = {}
    for key, value in overrides.items():
        if key not in defaults:
            raise ConfigError(
                f"[{table}].{key} is not a field of {type(base).__name__} "
                f"(known keys: {', '.join(defaults)})"
            )
        changes[key] = _coerce(f"[{table}].{key}", defaults[key], value)
    return dataclasses.replace(base, **changes)


def _coerce(where: str, default: Any, value: Any) -> Any:
    if isinstance(default, enum.Enum):
        enum_type = type(default)
        if isinstance(value, str) and value.upper() in enum_type.__members__:
            return enum_type[value.upper()]
        raise ConfigError(f"{where} must be one of {list(enum_type.__members__)}, got {value!r}")
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} must be an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
            raise ConfigError(f"{where} must be a number, got {value!r}")
        return float(value)
    raise ConfigError(f"{where} cannot be set from a scenario")


def _check_int(name: str, value: Any, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ConfigError(f"{name} must be an integer in {lo}..{hi}, got {value!r}")


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _check_positive(name: str, value: Any) -> None:
    if not _is_number(value) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")
