"""Scenario files: the one definition of a scenario, read into what the tools fly.

A scenario file (``mission_files/*.toml``, format in ``docs/scenario_format.md``) holds the
world, the aircraft, the formation, the mission and the pass criteria. Three programs read it,
each its own tables (:mod:`mavwire.scenario_tables`); this module reads the tools' ones and
builds from the whole file:

- :class:`ScenarioFile`: the emulator's :class:`~fake_autopilot.scenario.Scenario`, the
  mission plan to upload (its fence derived from ``[[obstacles]]``), the criteria;
- :func:`in_process_scenario`: the :class:`FwScenario` or :class:`LoiterScenario` that
  :mod:`tools.simulation.inprocess` flies (ENU, the law's frame).

The ``[[obstacles]]`` are the one source of the world's obstacles: the ground station uploads
one exclusion circle per obstacle, its height in the item's altitude. A ``.plan`` may keep its
own geofence circles (QGroundControl shows them), but they must be the obstacles' circles: a
circle that moved, or an obstacle without its circle, is refused (:class:`ScenarioFileError`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.config import CompanionConfig, ConfigError
from companion.law.obstacles import Obstacle, influence_field
from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import velocity_ned_m_s
from fake_autopilot.scenario import STILL_AIR, Scenario, ScenarioError, parse_scenario
from fake_autopilot.wind import WindParams
from fake_autopilot.world import Cylinder, Home, lla_to_ned, ned_to_lla
from mavwire.codec import mavlink
from mavwire.mission_items import MissionItem, MissionType, deg_e7
from mavwire.scenario_tables import ScenarioDocumentError, read_scenario_document
from tools.flight.mission_io import MissionFileError, MissionPlan, load_mission_file

Vec3 = tuple[float, float, float]

FENCE_TOLERANCE_M = 1.0
"""A plan's exclusion circle is an obstacle's when centre and radius agree within this (the
1e-7° resolution of a mission item is about 1 cm)."""
PLAN_RESOLUTION_M = 0.01
"""Positions read from a plan are rounded to this: the resolution of its 1e-7° coordinates."""
VELOCITY_ROUND_OFF_M_S = 1e-12
LOITER_COMMANDS = (17, 18, 19)
"""MAV_CMD_NAV_LOITER_UNLIM, _TURNS and _TIME: a plan ending in one ends in a loiter."""
FENCE_MODES = ("obstacles", "none")


class ScenarioFileError(ValueError):
    """A scenario file that cannot be used; the message names the file(s) and the field."""


@dataclass(frozen=True, slots=True)
class Tower:
    """A solid vertical cylinder and its influence ellipsoid, ENU.

    Attributes
    ----------
    center_m : (x, y, z)
        Centre of the cylinder (half-way up its axis).
    radius_m, half_height_m : float
        Solid cylinder.
    semi_axis_h_m, semi_axis_v_m : float
        Influence ellipsoid semi-axes A (horizontal) and B (vertical), as the law sizes them.
    """

    center_m: Vec3
    radius_m: float
    half_height_m: float
    semi_axis_h_m: float
    semi_axis_v_m: float


@dataclass(frozen=True, slots=True)
class PassCriteria:
    """The ``[criteria]`` table: thresholds a run must meet (``None``: not judged).

    Attributes
    ----------
    settle_time_max_s : float or None
        e_R < ``settle_radius_fraction``·R* and e_S < ``settle_spread_max`` from this time on.
    separation_min_m, clearance_min_m : float or None
        Lower bounds on the follower pair distance and the clearance to the solid obstacles.
    formation_rms_max_m, side_spread_max : float or None
        Upper bounds on the formation RMS and the side spread after ``formation_rms_after_s``.
    radius_error_max_fraction : float or None
        Upper bound on max e_R over the whole run, as a fraction of R*.
    reformation_time_max_s : float or None
        Upper bound on the re-formation time after the last obstacle region.
    goal_reached : bool
        The mission must be completed (goal sphere reached, or the final loiter flown).
    time_to_goal_max_s : float or None
        Upper bound on the formation centroid's time to the goal sphere.
    envelope_kept : bool
        No time below V_min, above bank limit + 1° or above the load-factor limit.
    collisions_max : int
        Most collision events allowed (world truth).
    orbit_rms_max_m : float or None
        Loiter: upper bound on the centroid's orbit-radius RMS over the judged laps.
    loiter_capture_s, loiter_laps_judged : float, int
        Loiter: time allowed to capture the circle, then the laps judged (in process).
    """

    settle_time_max_s: float | None = None
    settle_radius_fraction: float = 0.05
    settle_spread_max: float = 0.05
    separation_min_m: float | None = None
    clearance_min_m: float | None = None
    formation_rms_max_m: float | None = None
    side_spread_max: float | None = None
    formation_rms_after_s: float = 0.0
    radius_error_max_fraction: float | None = None
    reformation_time_max_s: float | None = None
    goal_reached: bool = False
    time_to_goal_max_s: float | None = None
    envelope_kept: bool = True
    collisions_max: int = 0
    orbit_rms_max_m: float | None = None
    loiter_capture_s: float = 40.0
    loiter_laps_judged: int = 2


@dataclass(frozen=True, slots=True)
class FwScenario:
    """A scenario as :func:`tools.simulation.inprocess.fly_scenario` flies it (ENU, the law's
    frame).

    Attributes
    ----------
    name : str
        Identifier (``"FW-3a"``).
    leader_pos_m, leader_vel_m_s : (x, y, z)
        Initial virtual-leader state.
    follower_pos_m, follower_vel_m_s : tuple of (x, y, z)
        Initial follower states, one per follower.
    towers : tuple of Tower
        Obstacles.
    goal_m : (x, y, z)
        The target the virtual leader is attracted to (Eq. 12/13) and the goal sphere centre.
    duration_s : float
        Timeout of the run.
    criteria : PassCriteria
        What the run must achieve.
    path_scale : float or None
        FW-2 only: the leader flies the §VI path shape scaled by this factor
        (:func:`tools.simulation.fw_scenarios.curved_path_point`) instead of chasing a fixed goal.
    formation_level : bool
        The leader avoids the obstacles inflated by R* (``[formation.leader] avoid_obstacles``).
    goal_radius_m : float
        Radius of the goal sphere of the formation centroid.
    wind : WindParams
        The wind the followers fly in (the file's ``[wind]``); their start velocities are
        relative to the air.
    """

    name: str
    leader_pos_m: Vec3
    leader_vel_m_s: Vec3
    follower_pos_m: tuple[Vec3, ...]
    follower_vel_m_s: tuple[Vec3, ...]
    towers: tuple[Tower, ...]
    goal_m: Vec3
    duration_s: float
    criteria: PassCriteria
    path_scale: float | None = None
    formation_level: bool = False
    goal_radius_m: float = 30.0
    wind: WindParams = STILL_AIR

    @property
    def n_followers(self) -> int:
        """Number of followers."""
        return len(self.follower_pos_m)


@dataclass(frozen=True, slots=True)
class LoiterScenario:
    """A plan ending in a loiter, as :func:`tools.simulation.inprocess.fly_loiter` flies it
    (counter-clockwise).

    The virtual leader is steered onto the circle (``tools.simulation.inprocess.loiter_navigator``);
    the orbit is
    judged on the formation centroid over ``criteria.loiter_laps_judged`` laps after
    ``criteria.loiter_capture_s``.

    Attributes
    ----------
    name : str
        Identifier.
    center_m : (x, y, z)
        Loiter centre; ``radius_m`` its radius.
    tower : Tower
        The tower next to the orbit.
    start_m, start_vel_m_s : (x, y, z)
        Initial leader state; the followers start on the formation circle around it.
    criteria : PassCriteria
    wind : WindParams
        The wind the followers fly in (the file's ``[wind]``).
    """

    name: str
    center_m: Vec3
    radius_m: float
    tower: Tower
    start_m: Vec3
    start_vel_m_s: Vec3
    criteria: PassCriteria
    wind: WindParams = STILL_AIR

    @property
    def lap_s(self) -> float:
        """Time of one lap at the start speed."""
        return 2.0 * math.pi * self.radius_m / math.hypot(*self.start_vel_m_s)

    @property
    def duration_s(self) -> float:
        """Capture time plus the judged laps."""
        return self.criteria.loiter_capture_s + self.criteria.loiter_laps_judged * self.lap_s


@dataclass(frozen=True, slots=True)
class ScenarioFile:
    """One scenario file, read and checked by every program's rules.

    Attributes
    ----------
    path : Path
    name : str
        ``[mission] name`` (default: the file's stem).
    emulator : Scenario
        What the emulator reads (home, airframe, aircraft, world).
    companion : CompanionConfig
        The companion's settings from ``[formation]`` and ``[companion]``.
    plan_path : Path
        The ``.plan`` (or ``QGC WPL``) file of ``[mission] plan``.
    plan : MissionPlan
        What the ground station uploads: the plan's mission, the fence from the obstacles.
    time_limit_s : float or None
        ``[mission] time_limit_s``: end the flight after this much simulated time.
    criteria : PassCriteria
    curved_path_scale : float or None
        ``[sim] curved_path_scale`` (FW-2: the leader flies the curved path in process).
    """

    path: Path
    name: str
    emulator: Scenario
    companion: CompanionConfig
    plan_path: Path
    plan: MissionPlan
    time_limit_s: float | None
    criteria: PassCriteria
    curved_path_scale: float | None


# --------------------------------------------------------------------------- reading
def _table(path: Path, doc: Mapping[str, Any], name: str, keys: tuple[str, ...]) -> dict[str, Any]:
    table = doc.get(name, {})
    if not isinstance(table, dict):
        raise ScenarioFileError(f"{path}: [{name}] must be a table")
    for key in table:
        if key not in keys:
            raise ScenarioFileError(
                f"{path}: [{name}].{key}: unknown key (known keys: {', '.join(keys)})"
            )
    return table


def _criteria(path: Path, doc: Mapping[str, Any]) -> PassCriteria:
    fields = {f.name: f for f in dataclasses.fields(PassCriteria)}
    table = _table(path, doc, "criteria", tuple(fields))
    values: dict[str, Any] = {}
    for key, value in table.items():
        default = fields[key].default
        if isinstance(default, bool):
            ok = isinstance(value, bool)
        elif isinstance(default, int):
            ok = isinstance(value, int) and not isinstance(value, bool) and value >= 0
        else:
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            ok = ok and math.isfinite(value) and value >= 0
            value = float(value) if ok else value
        if not ok:
            kind = type(default).__name__ if default is not None else "number"
            raise ScenarioFileError(
                f"{path}: [criteria].{key}: must be a finite {kind} >= 0, got {value!r}"
            )
        values[key] = value
    return PassCriteria(**values)


def _positive(path: Path, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ScenarioFileError(f"{path}: {where}: must be a number > 0, got {value!r}")
    if not math.isfinite(value):
        raise ScenarioFileError(f"{path}: {where}: must be finite, got {value!r}")
    return float(value)


def load_scenario_file(path: str | Path) -> ScenarioFile:
    """Read and check a scenario file against every program's tables.

    Raises
    ------
    ScenarioFileError
        One line naming the file (and the plan, for a fence that disagrees with the obstacles),
        the table or key, and what is wrong.
    """
    path = Path(path).resolve()
    try:
        doc = read_scenario_document(path)
    except ScenarioDocumentError as exc:
        raise ScenarioFileError(str(exc)) from None
    try:
        emulator = parse_scenario(doc, str(path))
        companion = CompanionConfig.build(path, {"aircraft": len(doc.get("aircraft", []))})
    except (ScenarioError, ConfigError) as exc:
        raise ScenarioFileError(str(exc)) from None
    mission = _table(path, doc, "mission", ("name", "plan", "time_limit_s", "fence"))
    if not isinstance(mission.get("plan"), str):
        raise ScenarioFileError(f'{path}: [mission].plan: expected plan = "FILE.plan"')
    fence_mode = mission.get("fence", "obstacles")
    if fence_mode not in FENCE_MODES:
        raise ScenarioFileError(
            f"{path}: [mission].fence: must be one of {', '.join(FENCE_MODES)}, got {fence_mode!r}"
        )
    plan_path = path.parent / mission["plan"]
    try:
        plan = load_mission_file(plan_path)
    except MissionFileError as exc:
        raise ScenarioFileError(f"{path}: [mission].plan: {exc}") from None
    if not plan.mission:
        raise ScenarioFileError(f"{path}: [mission].plan: {plan_path} has no mission items")
    fence = obstacle_fence(emulator.world.obstacles, emulator.home)
    check_plan_fence(plan, fence, path, plan_path, emulator.home)
    limit = mission.get("time_limit_s")
    sim = _table(path, doc, "sim", ("curved_path_scale",))
    scale = sim.get("curved_path_scale")
    return ScenarioFile(
        path=path,
        name=str(mission.get("name", path.stem)),
        emulator=emulator,
        companion=companion,
        plan_path=plan_path,
        plan=dataclasses.replace(plan, fence=fence if fence_mode == "obstacles" else ()),
        time_limit_s=None if limit is None else _positive(path, "[mission].time_limit_s", limit),
        criteria=_criteria(path, doc),
        curved_path_scale=None
        if scale is None
        else _positive(path, "[sim].curved_path_scale", scale),
    )


# --------------------------------------------------------------------------- fence
def obstacle_fence(obstacles: tuple[Cylinder, ...], home: Home) -> tuple[MissionItem, ...]:
    """One exclusion circle per obstacle, its height (m above home) in the item's altitude."""
    items = []
    for seq, obstacle in enumerate(obstacles):
        lat, lon, _ = ned_to_lla(obstacle.north_m, obstacle.east_m, 0.0, home)
        items.append(
            MissionItem(
                seq=seq,
                frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                command=mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                current=0,
                autocontinue=1,
                param1=obstacle.radius_m,
                param2=0.0,
                param3=0.0,
                param4=0.0,
                x=deg_e7(float(lat)),
                y=deg_e7(float(lon)),
                z=obstacle.height_m,
                mission_type=MissionType.FENCE,
            )
        )
    return tuple(items)


def _circle_ned(item: MissionItem, home: Home) -> tuple[float, float, float]:
    north, east, _ = lla_to_ned(item.lat_deg, item.lon_deg, home.alt_amsl_m, home)
    return float(north), float(east), item.param1


def check_plan_fence(
    plan: MissionPlan,
    fence: tuple[MissionItem, ...],
    scenario_path: Path,
    plan_path: Path,
    home: Home,
) -> None:
    """Refuse a plan whose geofence is not the obstacles' circles (an empty one is fine).

    Raises
    ------
    ScenarioFileError
        One line naming both files and the first circle or obstacle that disagrees.
    """
    if not plan.fence:
        return
    ours = [_circle_ned(item, home) for item in fence]
    for k, item in enumerate(plan.fence):
        north, east, radius = _circle_ned(item, home)
        if item.command != mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION:
            raise ScenarioFileError(
                f"{plan_path}: geofence item {k} is not an exclusion circle; the fence of "
                f"{scenario_path} is its [[obstacles]] (exclusion circles only)"
            )
        if not any(
            math.hypot(north - n, east - e) <= FENCE_TOLERANCE_M
            and abs(radius - r) <= FENCE_TOLERANCE_M
            for n, e, r in ours
        ):
            raise ScenarioFileError(
                f"{plan_path}: exclusion circle {k} (north {north:.1f} m, east {east:.1f} m, "
                f"radius {radius:g} m) is no obstacle of {scenario_path}: move the obstacle "
                "there too, or remove the circle"
            )
    for j, (n, e, r) in enumerate(ours):
        if not any(
            math.hypot(north - n, east - e) <= FENCE_TOLERANCE_M
            for north, east, _ in (_circle_ned(item, home) for item in plan.fence)
        ):
            raise ScenarioFileError(
                f"{scenario_path}: obstacles[{j}] (north {n:.1f} m, east {e:.1f} m, radius "
                f"{r:g} m) has no exclusion circle in {plan_path}"
            )


# --------------------------------------------------------------------------- in process
def _enu(north_m: float, east_m: float, up_m: float) -> Vec3:
    return (float(east_m), float(north_m), float(up_m))


def _enu_velocity(north_m_s: float, east_m_s: float, down_m_s: float) -> Vec3:
    """ENU velocity of a start state; components below ``VELOCITY_ROUND_OFF_M_S`` are zero.

    A heading of 90° gives cos(π/2) ≈ 6e-17, not 0: that round-off of the degree → radian
    conversion would put a start on the exact tie (FW-3) a hair off it.
    """
    enu = (float(east_m_s), float(north_m_s), -float(down_m_s))
    return tuple(0.0 if abs(v) < VELOCITY_ROUND_OFF_M_S else v for v in enu)  # type: ignore[return-value]


def _item_enu(item: MissionItem, home: Home) -> Vec3:
    """A positional item's place in ENU about home, rounded to the plan's resolution."""
    north, east, _ = lla_to_ned(item.lat_deg, item.lon_deg, home.alt_amsl_m, home)
    return tuple(  # type: ignore[return-value]
        round(v / PLAN_RESOLUTION_M) * PLAN_RESOLUTION_M + 0.0 for v in _enu(north, east, item.z)
    )


def towers(
    obstacles: tuple[Cylinder, ...], companion: CompanionConfig, airframe: Airframe
) -> tuple[Tower, ...]:
    """The scenario's obstacles as ENU towers with the influence regions the law sizes."""
    # tools.simulation.inprocess imports this module's types: its envelope rule is looked up when
    # first used.
    from tools.simulation.inprocess import envelope_from_airframe

    solid = [
        Obstacle(np.array([o.east_m, o.north_m, o.height_m / 2.0]), o.radius_m, o.height_m / 2.0)
        for o in obstacles
    ]
    params = companion.law_params(envelope_from_airframe(airframe))
    field = influence_field(solid, params.avoidance)
    return tuple(
        Tower(_enu(o.north_m, o.east_m, o.height_m / 2.0), o.radius_m, o.height_m / 2.0, a, b)
        for o, a, b in zip(
            obstacles, field.semi_axis_h_m.tolist(), field.semi_axis_v_m.tolist(), strict=True
        )
    )


def start_states(sf: ScenarioFile) -> tuple[tuple[Vec3, ...], tuple[Vec3, ...], Vec3, Vec3]:
    """The followers' start positions and velocities and the virtual leader's, ENU.

    The leader starts at ``[companion] leader_start_m`` (default: the aircraft's centroid) with
    their mean velocity, as the companion starts it.
    """
    aircraft = sf.emulator.aircraft
    pos = tuple(_enu(a.state.north_m, a.state.east_m, -a.state.down_m) for a in aircraft)
    vel = tuple(_enu_velocity(*velocity_ned_m_s(a.state)) for a in aircraft)
    leader = sf.companion.leader_start_m or tuple(float(v) for v in np.mean(pos, axis=0))
    leader_vel = tuple(float(v) for v in np.mean(vel, axis=0))
    return pos, vel, leader, leader_vel  # type: ignore[return-value]


def in_process_scenario(source: str | Path | ScenarioFile) -> FwScenario | LoiterScenario:
    """The scenario as :mod:`tools.simulation.inprocess` flies it: a loiter for a plan ending in
    one.

    The followers are the file's aircraft (ENU), flying in its ``[wind]``; the virtual leader
    starts at
    ``[companion] leader_start_m`` (default: the aircraft's centroid) with their mean velocity;
    the goal is the plan's last item. Without ``[mission] time_limit_s`` a run lasts twice the
    straight distance to the goal at the airframe's cruise speed (the suite's timeout rule).
    """
    sf = source if isinstance(source, ScenarioFile) else load_scenario_file(source)
    emu = sf.emulator
    pos, vel, leader, leader_vel = start_states(sf)
    last = sf.plan.mission[-1]
    goal = _item_enu(last, emu.home)
    obstacles = towers(emu.world.obstacles, sf.companion, emu.airframe)
    if last.command in LOITER_COMMANDS:
        if last.param3 >= 0.0 or len(obstacles) != 1:
            raise ScenarioFileError(
                f"{sf.path}: in process a loiter is flown counter-clockwise (radius < 0) next to "
                "exactly one obstacle"
            )
        return LoiterScenario(
            sf.name, goal, abs(last.param3), obstacles[0], leader, leader_vel, sf.criteria, emu.wind
        )
    if sf.time_limit_s is not None:
        duration = sf.time_limit_s
    else:
        duration = 2.0 * math.dist(leader, goal) / emu.airframe.airspeed_cruise_m_s
    return FwScenario(
        name=sf.name,
        leader_pos_m=leader,  # type: ignore[arg-type]
        leader_vel_m_s=leader_vel,  # type: ignore[arg-type]
        follower_pos_m=pos,
        follower_vel_m_s=vel,
        towers=obstacles,
        goal_m=goal,
        duration_s=duration,
        criteria=sf.criteria,
        path_scale=sf.curved_path_scale,
        formation_level=bool(sf.companion.leader.get("avoid_obstacles", False)),
        goal_radius_m=sf.companion.goal_radius_m,
        wind=emu.wind,
    )


# --------------------------------------------------------------------------- writing
def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to a scenario file")


def _toml_table(name: str, table: Mapping[str, Any]) -> list[str]:
    lines = [f"[{name}]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in table.items() if not isinstance(v, dict)]
    for key, sub in table.items():
        if isinstance(sub, dict):
            lines += ["", *_toml_table(f"{name}.{key}", sub)]
    return lines


def scenario_text(doc: Mapping[str, Any]) -> str:
    """The TOML text of a scenario document (tables of scalars, arrays of tables, sub-tables)."""
    lines: list[str] = []
    for name, value in doc.items():
        rows = value if isinstance(value, list) else [value]
        for row in rows:
            if isinstance(value, list):
                lines += [f"[[{name}]]", *(f"{k} = {_toml_value(v)}" for k, v in row.items())]
            else:
                lines += _toml_table(name, row)
            lines.append("")
    return "\n".join(lines)
