"""The fixed-wing benchmark suite FW-0 … FW-5: its scenario files and the suite's shapes.

Fixed-wing scale (the paper's distances scaled up so that a real small airframe can fly them):
cruise 18 m/s, bank limit 45°, airspeed band 14–24 m/s, load-factor limit 2, three followers on a
formation sphere of radius R* = 29 m (side 50 m), altitude 100 m. The frame is the law's ENU
(x east, y north, z up). Obstacles are vertical cylinders with an influence ellipsoid whose
semi-axes are sized by the reaction distance of a fixed wing, not by the paper's Eq. 21 (which
would give a region too small to turn in).

Each flying scenario is one file under ``mission_files/`` (world, aircraft, formation, mission,
``[criteria]``), read by :func:`tools.simulation.scenario_file.in_process_scenario`: :func:`fw1`,
:func:`fw3` and :func:`fw5` read the suite's files; the families (FW-2 scales, FW-5 tower
placements) are written as scenario files by :func:`write_fw2` and :func:`write_fw5`. FW-0 (the
inner-loop steps) flies no formation and is data here. Nothing here runs a simulation:
:mod:`tools.simulation.inprocess` flies a scenario, :mod:`tools.report.metrics` summarises the run
and judges it
(:func:`tools.report.metrics.failed_criteria`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fake_autopilot.airframe import Airframe
from fake_autopilot.world import Home, ned_to_lla
from tools.simulation.scenario_file import (
    FwScenario,
    LoiterScenario,
    PassCriteria,
    Tower,
    in_process_scenario,
    scenario_text,
)

__all__ = [
    "FwScenario",
    "LoiterScenario",
    "PassCriteria",
    "Tower",
    "circle_followers",
    "curved_path_point",
    "curved_path_tangent",
    "fw0_steps",
    "fw1",
    "fw2",
    "fw3",
    "fw5",
    "fw5_document",
    "fw_airframe",
    "suite_document",
    "waypoint_plan",
    "write_fw2",
    "write_fw5",
    "write_scenario_files",
]

CRUISE_M_S = 18.0
ALTITUDE_M = 100.0
FORMATION_RADIUS_M = 29.0
FOLLOWER_BEARINGS_DEG = (90.0, 210.0, 330.0)
BANK_MAX_DEG = 45.0
AIRSPEED_MIN_M_S = 14.0
AIRSPEED_MAX_M_S = 24.0
LOAD_FACTOR_MAX = 2.0
SAFETY_MARGIN_M = 10.0

Vec3 = tuple[float, float, float]

MISSION_FILES = Path(__file__).resolve().parents[2] / "mission_files"
FW1_FILE = MISSION_FILES / "fw1_assembly.toml"
FW3_FILE = MISSION_FILES / "fw3_tower.toml"
FW3B_FILE = MISSION_FILES / "fw3b_tower_formation.toml"
FW5_FILE = MISSION_FILES / "fw5_loiter.toml"
FW5_ORBIT_RADIUS_M = 80.0
FW5_CENTER_EAST_M = 1200.0
"""The FW-5 loiter circle of ``fw5_loiter.toml`` (its plan's last item), for the family."""


def fw_airframe(ideal: bool = False) -> Airframe:
    """The suite's airframe: the project default with the suite's load-factor limit of 2.

    ``ideal=True`` removes the inner-loop lags (the model is then exactly Eq. 1); otherwise the
    realistic roll/pitch lags of the default preset apply.
    """
    base = Airframe.ideal() if ideal else Airframe.default()
    return dataclasses.replace(base, load_factor_max=LOAD_FACTOR_MAX)


def _vec3(values: NDArray[np.float64]) -> Vec3:
    """Three floats from an array of shape (3,)."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def circle_followers(leader_m: Vec3, vel_m_s: Vec3) -> tuple[tuple[Vec3, ...], tuple[Vec3, ...]]:
    """Followers on the horizontal circle of radius R* around the leader, leader's velocity."""
    pos = tuple(
        (
            leader_m[0] + FORMATION_RADIUS_M * math.cos(math.radians(b)),
            leader_m[1] + FORMATION_RADIUS_M * math.sin(math.radians(b)),
            leader_m[2],
        )
        for b in FOLLOWER_BEARINGS_DEG
    )
    return pos, tuple(vel_m_s for _ in pos)


@dataclass(frozen=True, slots=True)
class InnerLoopStep:
    """FW-0: one step of virtual acceleration μ (ENU, m/s²) commanded at cruise speed."""

    name: str
    accel_m_s2: Vec3
    saturates: bool


G_M_S2 = 9.80665


def fw0_steps() -> tuple[InnerLoopStep, ...]:
    """FW-0 μ steps: ±0.5 g lateral, ±0.3 g vertical (unsaturated), and saturating ones.

    Lateral is +y (north) for a leader flying +x (east); the saturating cases ask for 3 g
    sideways (beyond the 45° bank limit) and 1.5 g down-pull (negative lift).
    """
    g = G_M_S2
    return (
        InnerLoopStep("lateral +0.5 g", (0.0, 0.5 * g, 0.0), False),
        InnerLoopStep("lateral -0.5 g", (0.0, -0.5 * g, 0.0), False),
        InnerLoopStep("vertical +0.3 g", (0.0, 0.0, 0.3 * g), False),
        InnerLoopStep("vertical -0.3 g", (0.0, 0.0, -0.3 * g), False),
        InnerLoopStep("lateral 3 g", (0.0, 3.0 * g, 0.0), True),
        InnerLoopStep("push -1.5 g", (0.0, 0.0, -1.5 * g), True),
    )


def fw0_turn_radius_m(airspeed_m_s: float = CRUISE_M_S, bank_deg: float = BANK_MAX_DEG) -> float:
    """Level coordinated turn radius V²/(g tan φ): 33.0 m at 18 m/s and 45°."""
    return airspeed_m_s**2 / (G_M_S2 * math.tan(math.radians(bank_deg)))


def curved_path_point(x_m: NDArray[np.float64] | float, scale: float) -> NDArray[np.float64]:
    """FW-2 leader path: y = 10 s sin(x/(8 s)), z = 100 + 0.05 x (§VI shape scaled by s).

    Returns an array of shape (..., 3).
    """
    x = np.asarray(x_m, dtype=float)
    return np.stack([x, 10.0 * scale * np.sin(x / (8.0 * scale)), ALTITUDE_M + 0.05 * x], axis=-1)


def curved_path_tangent(x_m: NDArray[np.float64] | float, scale: float) -> NDArray[np.float64]:
    """Unit tangent of :func:`curved_path_point` (direction of increasing x), shape (..., 3)."""
    x = np.asarray(x_m, dtype=float)
    d = np.stack(
        [np.ones_like(x), 1.25 * np.cos(x / (8.0 * scale)), np.full_like(x, 0.05)], axis=-1
    )
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def curved_path_min_radius_m(scale: float) -> float:
    """Smallest horizontal radius of curvature of the FW-2 path: 6.4 s (at the crests)."""
    return 6.4 * scale


FW2_SCALES = (21.0, 8.0, 5.0)
FW2_LENGTH_X_M = 2000.0


def write_fw2(scale: float, directory: Path) -> Path:
    """Write the FW-2 scenario of scale s (and its plan) into ``directory``; return its path.

    Scales 21: R_min 134 m, 8: 51 m, 5: 32 m (below the turn radius). Everyone starts on the
    path tangent (heading 51° at x = 0) at cruise speed, so that the run measures formation
    keeping along the curve rather than a start transient; the plan's one waypoint is the end of
    the path, and in process the leader chases a carrot on the path (``[sim] curved_path_scale``).
    """
    start = _vec3(curved_path_point(0.0, scale))
    vel = _vec3(CRUISE_M_S * curved_path_tangent(0.0, scale))
    goal = _vec3(curved_path_point(FW2_LENGTH_X_M, scale))
    pos, _ = circle_followers(start, vel)
    heading_deg = math.degrees(math.atan2(vel[0], vel[1]))
    gamma_deg = math.degrees(math.asin(vel[2] / math.hypot(*vel)))
    stem = f"fw2_s{scale:g}"
    doc = suite_document(
        FW3_FILE,
        mission={"name": f"FW-2 s={scale:g}"},
        criteria={
            "formation_rms_max_m": 3.0,
            "side_spread_max": 0.10,
            "formation_rms_after_s": 60.0,
            "goal_reached": True,
        },
        sim={"curved_path_scale": scale},
    )
    doc["aircraft"] = [
        {
            "north_m": p[1],
            "east_m": p[0],
            "alt_m": p[2],
            "heading_deg": heading_deg,
            "airspeed_m_s": CRUISE_M_S,
            "gamma_deg": gamma_deg,
        }
        for p in pos
    ]
    doc["obstacles"] = []
    doc["companion"]["leader_start_m"] = list(start)
    return write_scenario_files(directory, stem, doc, waypoint_plan(goal, Home(**doc["home"])))


def fw2(scale: float) -> FwScenario:
    """The FW-2 scenario of scale s as the in-process simulation flies it (:func:`write_fw2`)."""
    with tempfile.TemporaryDirectory() as directory:
        return _fw(in_process_scenario(write_fw2(scale, Path(directory))))


def _fw(scenario: FwScenario | LoiterScenario) -> FwScenario:
    assert isinstance(scenario, FwScenario), scenario
    return scenario


def fw1() -> FwScenario:
    """FW-1 assembly (``mission_files/fw1_assembly.toml``): Fig. 9 scaled ×10."""
    return _fw(in_process_scenario(FW1_FILE))


def fw3(formation_level: bool) -> FwScenario:
    """FW-3 head-on tower: (a) ``fw3_tower.toml``, (b) ``fw3b_tower_formation.toml``.

    ``formation_level=False`` is FW-3(a): the leader flies through, every follower avoids on
    its own. ``True`` is FW-3(b): the leader avoids the tower inflated by R*.
    """
    return _fw(in_process_scenario(FW3B_FILE if formation_level else FW3_FILE))


def suite_document(base: Path, **tables: dict[str, Any]) -> dict[str, Any]:
    """The TOML document of the suite file ``base`` with the given tables replaced."""
    doc = tomllib.loads(base.read_text(encoding="utf-8"))
    doc.update(tables)
    return doc


def waypoint_plan(goal_m: Vec3, home: Home) -> dict[str, Any]:
    """A QGroundControl plan whose one item is a waypoint at ``goal_m`` (ENU about ``home``).

    The plan is FW-3's (acceptance radius 30 m, relative altitude) without geofence circles, so
    the uploaded fence is the scenario's ``[[obstacles]]``.
    """
    lat, lon, _ = ned_to_lla(goal_m[1], goal_m[0], 0.0, home)
    plan = json.loads((MISSION_FILES / "fw3_tower.plan").read_text())
    plan["geoFence"]["circles"] = []
    plan["mission"]["items"][0]["params"][4:7] = [
        round(float(lat), 7),
        round(float(lon), 7),
        goal_m[2],
    ]
    return plan


def write_scenario_files(
    directory: Path, stem: str, doc: dict[str, Any], plan: dict[str, Any], header: str = ""
) -> Path:
    """Write ``stem.toml`` (the document, after the ``header`` comment lines) and ``stem.plan``.

    The document's ``[mission] plan`` is set to the written plan. Returns the path of the
    scenario file.
    """
    doc = dict(doc, mission=dict(doc.get("mission", {}), plan=f"{stem}.plan"))
    (directory / f"{stem}.plan").write_text(json.dumps(plan, indent=2) + "\n")
    path = directory / f"{stem}.toml"
    comment = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    path.write_text(comment + ("\n" if comment else "") + scenario_text(doc))
    return path


def write_fw5(
    directory: Path,
    tower_bearing_deg: float = 0.0,
    tower_offset_m: float = 40.0,
    tower_radius_m: float = 30.0,
) -> Path:
    """Write a member of the FW-5 family (:func:`fw5_document`) into ``directory``."""
    stem = f"fw5_b{tower_bearing_deg:g}_o{tower_offset_m:g}_r{tower_radius_m:g}"
    doc, plan = fw5_document(tower_bearing_deg, tower_offset_m, tower_radius_m)
    return write_scenario_files(directory, stem, doc, plan)


def fw5_document(
    tower_bearing_deg: float = 0.0,
    tower_offset_m: float = 40.0,
    tower_radius_m: float = 30.0,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The scenario document and plan of a member of the FW-5 family (loiter r = 80 m next to a
    tower).

    The defaults give ``mission_files/fw5_loiter.toml`` itself: tower of radius 30 m due east of
    the loiter centre, its surface 40 m outside the orbit. The other values move the tower (the
    file's ``[[obstacles]]``; the written plan has no fence of its own, so the uploaded fence is
    the moved tower) for robustness sweeps; the start (400 m west of the centre, heading +x)
    never moves, so the bearing also changes where the tower lies relative to the approach (at
    180° it stands between the start and the circle).

    Parameters
    ----------
    tower_bearing_deg : float
        Direction of the tower's axis seen from the loiter centre, ENU (from +x, east,
        counter-clockwise).
    tower_offset_m : float
        Gap between the orbit and the nearest point of the tower's surface, measured outward:
        positive puts the tower outside the circle, negative inside it.
    tower_radius_m : float
        Radius of the solid cylinder (its height stays 200 m: no overflight).

    Raises
    ------
    ValueError
        A non-finite value, a radius ≤ 0, a tower that would cut the orbit (offset 0) or an
        inside offset too large for the tower to fit within the circle.
    """
    values = (tower_bearing_deg, tower_offset_m, tower_radius_m)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"FW-5 tower parameters must be finite, got {values!r}")
    if tower_radius_m <= 0.0:
        raise ValueError(f"tower radius must be > 0, got {tower_radius_m!r}")
    if tower_offset_m == 0.0:
        raise ValueError("a tower offset of 0 puts the tower on the orbit")
    # Distance from the loiter centre to the tower's axis.
    if tower_offset_m > 0.0:
        axis_m = FW5_ORBIT_RADIUS_M + tower_offset_m + tower_radius_m
    else:
        axis_m = FW5_ORBIT_RADIUS_M + tower_offset_m - tower_radius_m
        if axis_m < 0.0:
            raise ValueError(
                f"a tower of radius {tower_radius_m} m cannot stand {-tower_offset_m} m "
                f"inside an orbit of radius {FW5_ORBIT_RADIUS_M} m"
            )
    bearing = math.radians(tower_bearing_deg)
    doc = suite_document(FW5_FILE)
    height_m = doc["obstacles"][0]["height_m"]
    doc["obstacles"] = [
        {
            "north_m": axis_m * math.sin(bearing),
            "east_m": FW5_CENTER_EAST_M + axis_m * math.cos(bearing),
            "radius_m": tower_radius_m,
            "height_m": height_m,
        }
    ]
    plan = json.loads((MISSION_FILES / "fw5_loiter.plan").read_text())
    plan["geoFence"]["circles"] = []
    return doc, plan


def fw5(
    tower_bearing_deg: float = 0.0,
    tower_offset_m: float = 40.0,
    tower_radius_m: float = 30.0,
) -> LoiterScenario:
    """A member of the FW-5 family (:func:`write_fw5`) as the in-process simulation flies it.

    With the defaults this is ``mission_files/fw5_loiter.toml`` read directly.
    """
    if (tower_bearing_deg, tower_offset_m, tower_radius_m) == (0.0, 40.0, 30.0):
        scenario = in_process_scenario(FW5_FILE)
    else:
        with tempfile.TemporaryDirectory() as directory:
            path = write_fw5(Path(directory), tower_bearing_deg, tower_offset_m, tower_radius_m)
            scenario = in_process_scenario(path)
    assert isinstance(scenario, LoiterScenario), scenario
    return scenario
