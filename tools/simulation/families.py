"""Scenario families: seeded generators that write scenario files of cluttered airspace.

Each generator draws one member of its family from a seed (``numpy.random.default_rng(seed)``)
and writes it as a scenario file pair (``STEM.toml`` + ``STEM.plan``, the format of
``docs/scenario_format.md``) into a directory, returning the TOML's path; the file is then read
like any other (:func:`tools.simulation.scenario_file.load_scenario_file`) and flown in process
or over UDP. The same seed always writes the same file.

Every straight-course family shares the fixed-wing suite's set-up (:mod:`fw_scenarios`: the
realistic airframe with load-factor limit 2, three followers on a 29 m circle round the virtual
leader, 100 m above home, 18 m/s) and a *course frame*: the leader starts at a random point
within ±``START_BOX_M`` north and east of home, flying a random course (heading uniform in
[0°, 360°)), and the goal lies ``COURSE_LENGTH_M`` ahead on that course. Geometry is given in
that frame as (along, left) metres from the start; the families place it round
``OBSTACLE_ALONG_M`` ahead:

=====================  ====================================================================
family                 geometry (ranges drawn uniformly from the seed)
=====================  ====================================================================
``wall``               an open chain of two segments across the course: total length
                       200–400 m, turned ±30° from square to the course, bent ±30° at its
                       middle vertex, centre 650–750 m ahead and ±40 m to the side
``wall`` (closed)      a closed polygon of 3–6 vertices at 80–150 m from its centre (angles
                       evenly spaced ±25 % of the step), centre as above
``dead_end``           a U opening towards the start: arms 200–300 m long, base 650–750 m
                       ahead; inner width 200–260 m (``turnable``: wider than the formation's
                       U-turn, 2·(50 + 29 + 10) = 178 m) or 90–130 m (wider than the
                       formation with its safety distance, 78 m, narrower than its U-turn);
                       the U's axis ±(inner width / 8) to the side of the course
``close_pair``         two towers of radius 20–35 m whose surfaces are ``gap_m`` apart, the
                       line of centres turned ±20° from square to the course, the gap's middle
                       650–750 m ahead and ±10 m to the side
``forest``             a Poisson number of towers (mean density × area) over the box
                       300–1300 m ahead and ±400 m to the side, radii in ``radius_range_m``,
                       placed one by one at uniform points and refused when closer than
                       ``min_gap_m`` (surface to surface) to one already placed
``loiter_tower``       FW-5 (:func:`fw_scenarios.fw5_document`): the loiter circle of
                       r = 80 m next to one tower, bearing 0–360°, gap to the orbit 25–60 m
                       (outside), radius 20–40 m; the start stays FW-5's
=====================  ====================================================================

Walls (the U included) are written as chains of overlapping cylinders, radius
``CHAIN_RADIUS_M`` every ``CHAIN_SPACING_M`` at most along each side (:func:`chain_cylinders`):
the scenario format knows only vertical cylinders. :class:`Wall` keeps the polygon itself, so
polygon obstacles, when the format has them, replace that one function.

Every member has a safe path by construction (:attr:`Family.safe_path` says which): the walls,
U's and pairs are finite and stand clear of the start and goal, so the formation can always fly
round them; the forest's gap lets one aircraft turn between any two towers and its box is
finite. Whether today's law finds that path is what a campaign (``python -m tools.campaign``)
measures.

Every file's ``[criteria]`` say what success is: the goal reached, no collision, clearance to the
solid obstacles of at least the safety distance (10 m), follower separation of at least 15 m,
the envelope kept (FW-5 adds its orbit RMS). The avoidance mode is a table of the file too:
``"individual"`` (each follower avoids on its own, the leader flies through) or ``"formation"``
(the virtual leader avoids the obstacles inflated by R*, ``[formation.leader] avoid_obstacles``,
with the influence regions sized by Eq. 21: the FW-3(b) set-up of ``fw3b_tower_formation.toml``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from fake_autopilot.world import Home
from tools.simulation.fw_scenarios import (
    ALTITUDE_M,
    CRUISE_M_S,
    FORMATION_RADIUS_M,
    FW3_FILE,
    SAFETY_MARGIN_M,
    circle_followers,
    fw0_turn_radius_m,
    fw5_document,
    suite_document,
    waypoint_plan,
    write_scenario_files,
)

MODES = (
    "individual",
    "formation",
    "individual+layer",
    "formation+layer",
    "individual+layer+plan",
    "formation+layer+plan",
)
"""Avoidance modes: followers on their own, or the formation-level leader avoidance; ``+layer``
switches the per-aircraft safety layer on (``[formation.safety] enabled = true``), ``+plan``
the leader's route planned round the obstacles (``[companion] plan_path = true``)."""

COURSE_LENGTH_M = 1600.0
OBSTACLE_ALONG_M = 700.0
"""Where along the course the walls, U's and pairs stand (±50 m)."""
START_BOX_M = 100.0
OBSTACLE_HEIGHT_M = 200.0
"""Every obstacle is 200 m tall: the formation at 100 m cannot fly over it."""
CHAIN_RADIUS_M = 10.0
CHAIN_SPACING_M = 15.0
SEPARATION_MIN_M = 15.0
FORMATION_WIDTH_M = 2.0 * FORMATION_RADIUS_M
"""Width of the formation sphere (58 m)."""
LEADER_TURN_RADIUS_M = 50.0
"""Smallest turn of the fixed-wing virtual leader (``LeaderParams.turn_radius_min_m``)."""
UTURN_WIDTH_M = 2.0 * (LEADER_TURN_RADIUS_M + FORMATION_RADIUS_M + SAFETY_MARGIN_M)
"""Inner width the formation needs to turn round keeping its safety distance (178 m)."""
TURNABLE_WIDTH_M = (200.0, 260.0)
BLIND_WIDTH_M = (90.0, 130.0)
NARROW_GAP_M = 40.0
"""A gap a single aircraft passes keeping 10 m each side, below the formation's width."""
WIDE_GAP_M = 100.0
"""A gap the whole formation passes keeping its safety distance (above 58 + 2·10 m)."""
FOREST_ALONG_M = (300.0, 1300.0)
FOREST_LEFT_M = 400.0
FOREST_DENSITY_PER_KM2 = 40.0
FOREST_RADIUS_RANGE_M = (10.0, 25.0)
FOREST_MIN_GAP_M = 2.0 * fw0_turn_radius_m()
"""One aircraft's turn diameter at cruise and full bank (66 m)."""
FOREST_ATTEMPTS_PER_TREE = 50

CRITERIA: dict[str, Any] = {
    "clearance_min_m": SAFETY_MARGIN_M,
    "separation_min_m": SEPARATION_MIN_M,
    "goal_reached": True,
    "envelope_kept": True,
    "collisions_max": 0,
}
"""Success in a straight-course family."""


# --------------------------------------------------------------------------- geometry
@dataclass(frozen=True, slots=True)
class Circle:
    """A vertical cylinder in the course frame: ``along_m`` ahead, ``left_m`` to the left."""

    along_m: float
    left_m: float
    radius_m: float


@dataclass(frozen=True, slots=True)
class Wall:
    """A wall along a polyline of (along, left) vertices in the course frame.

    ``closed`` joins the last vertex to the first: the outline of a polygon block.
    """

    vertices_m: tuple[tuple[float, float], ...]
    closed: bool = False


def chain_cylinders(
    wall: Wall, radius_m: float = CHAIN_RADIUS_M, spacing_m: float = CHAIN_SPACING_M
) -> tuple[Circle, ...]:
    """The wall as overlapping cylinders: one on every vertex, at most ``spacing_m`` apart.

    With the spacing below the diameter the cylinders overlap, so no aircraft slips between
    two of them. This is the one place a wall becomes cylinders.
    """
    points = list(wall.vertices_m)
    if wall.closed:
        points.append(points[0])
    circles = [Circle(*points[0], radius_m)]
    for (a0, l0), (a1, l1) in itertools.pairwise(points):
        steps = max(1, math.ceil(math.hypot(a1 - a0, l1 - l0) / spacing_m - 1e-9))
        for k in range(1, steps + 1):
            circles.append(Circle(a0 + (a1 - a0) * k / steps, l0 + (l1 - l0) * k / steps, radius_m))
    if wall.closed:
        circles.pop()  # the first vertex again
    return tuple(circles)


@dataclass(frozen=True, slots=True)
class Course:
    """A straight-course member: start, course and obstacles in the course frame.

    Attributes
    ----------
    start_north_m, start_east_m : float
        Start of the virtual leader about home.
    heading_deg : float
        Course, from north clockwise.
    towers : tuple of Circle
        Single cylinders.
    walls : tuple of Wall
        Walls, written as :func:`chain_cylinders`.
    """

    start_north_m: float
    start_east_m: float
    heading_deg: float
    towers: tuple[Circle, ...] = ()
    walls: tuple[Wall, ...] = ()

    def circles(self) -> tuple[Circle, ...]:
        """Every cylinder of the member: the towers, then each wall's chain."""
        return self.towers + tuple(c for w in self.walls for c in chain_cylinders(w))

    def ned(self, along_m: float, left_m: float) -> tuple[float, float]:
        """(north, east) about home of a point of the course frame."""
        psi = math.radians(self.heading_deg)
        return (
            self.start_north_m + along_m * math.cos(psi) + left_m * math.sin(psi),
            self.start_east_m + along_m * math.sin(psi) - left_m * math.cos(psi),
        )


# --------------------------------------------------------------------------- members
def _start(rng: np.random.Generator) -> dict[str, float]:
    """Start about home and course of a straight-course member (drawn first, always)."""
    north, east = rng.uniform(-START_BOX_M, START_BOX_M, size=2).tolist()
    return {"start_north_m": north, "start_east_m": east, "heading_deg": rng.uniform(0.0, 360.0)}


def _across(angle_rad: float) -> tuple[float, float]:
    """(along, left) unit vector turned ``angle_rad`` from the left axis towards ahead."""
    return math.sin(angle_rad), math.cos(angle_rad)


def wall_course(seed: int, closed: bool = False) -> Course:
    """The ``wall`` member of ``seed``: an open chain, or a closed polygon outline."""
    rng = np.random.default_rng(seed)
    start = _start(rng)
    centre = (OBSTACLE_ALONG_M + rng.uniform(-50.0, 50.0), rng.uniform(-40.0, 40.0))
    if closed:
        n = int(rng.integers(3, 7))
        step = 2.0 * math.pi / n
        angles = rng.uniform(0.0, step) + step * (np.arange(n) + rng.uniform(-0.25, 0.25, n))
        radii = rng.uniform(80.0, 150.0, n)
        vertices = tuple(
            (centre[0] + r * math.cos(a), centre[1] + r * math.sin(a))
            for a, r in zip(angles.tolist(), radii.tolist(), strict=True)
        )
    else:
        half = rng.uniform(100.0, 200.0)
        turn = math.radians(rng.uniform(-30.0, 30.0))
        bend = math.radians(rng.uniform(-30.0, 30.0))
        # Two halves from the middle vertex, the second turned by the bend against the first.
        (a1, l1), (a2, l2) = _across(turn + bend / 2.0), _across(turn - bend / 2.0)
        vertices = (
            (centre[0] + half * a1, centre[1] + half * l1),
            centre,
            (centre[0] - half * a2, centre[1] - half * l2),
        )
    return Course(**start, walls=(Wall(vertices, closed),))


def dead_end_course(seed: int, turnable: bool) -> Course:
    """The ``dead_end`` member of ``seed``: a U opening towards the start."""
    rng = np.random.default_rng(seed)
    start = _start(rng)
    width = rng.uniform(*(TURNABLE_WIDTH_M if turnable else BLIND_WIDTH_M))
    depth = rng.uniform(200.0, 300.0)
    base = OBSTACLE_ALONG_M + rng.uniform(-50.0, 50.0)
    axis = rng.uniform(-width / 8.0, width / 8.0)
    h = width / 2.0 + CHAIN_RADIUS_M  # chain axis: the inner surface is width/2 off the U's axis
    vertices = (
        (base - depth, axis + h),
        (base, axis + h),
        (base, axis - h),
        (base - depth, axis - h),
    )
    return Course(**start, walls=(Wall(vertices),))


def close_pair_course(seed: int, gap_m: float) -> Course:
    """The ``close_pair`` member of ``seed``: two towers ``gap_m`` apart, surface to surface."""
    if not (math.isfinite(gap_m) and gap_m > 0.0):
        raise ValueError(f"close_pair: gap_m must be a finite number > 0, got {gap_m!r}")
    rng = np.random.default_rng(seed)
    start = _start(rng)
    r1, r2 = rng.uniform(20.0, 35.0, size=2).tolist()
    mid = (OBSTACLE_ALONG_M + rng.uniform(-50.0, 50.0), rng.uniform(-10.0, 10.0))
    ua, ul = _across(math.radians(rng.uniform(-20.0, 20.0)))
    d1, d2 = gap_m / 2.0 + r1, gap_m / 2.0 + r2
    towers = (
        Circle(mid[0] + d1 * ua, mid[1] + d1 * ul, r1),
        Circle(mid[0] - d2 * ua, mid[1] - d2 * ul, r2),
    )
    return Course(**start, towers=towers)


def forest_course(
    seed: int,
    density_per_km2: float = FOREST_DENSITY_PER_KM2,
    radius_range_m: tuple[float, float] = FOREST_RADIUS_RANGE_M,
    min_gap_m: float = FOREST_MIN_GAP_M,
) -> Course:
    """The ``forest`` member of ``seed``: a hard-core Poisson forest over the forest box.

    The number of towers is Poisson(density × area); they are placed one by one and a candidate
    closer than ``min_gap_m`` to a placed tower (surface to surface) is drawn again, at most
    ``FOREST_ATTEMPTS_PER_TREE`` times per tower on average, so a density the gap cannot hold
    gives fewer towers than drawn.
    """
    low, high = radius_range_m
    if not (math.isfinite(density_per_km2) and density_per_km2 >= 0.0):
        raise ValueError(
            f"forest: density_per_km2 must be finite and >= 0, got {density_per_km2!r}"
        )
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low <= high):
        raise ValueError(f"forest: radius_range_m must be 0 < low <= high, got {radius_range_m!r}")
    if not (math.isfinite(min_gap_m) and min_gap_m >= 0.0):
        raise ValueError(f"forest: min_gap_m must be finite and >= 0, got {min_gap_m!r}")
    rng = np.random.default_rng(seed)
    start = _start(rng)
    a0, a1 = FOREST_ALONG_M
    area_km2 = (a1 - a0) * 2.0 * FOREST_LEFT_M / 1e6
    wanted = int(rng.poisson(density_per_km2 * area_km2))
    towers: list[Circle] = []
    for _ in range(FOREST_ATTEMPTS_PER_TREE * wanted):
        if len(towers) == wanted:
            break
        along, left = rng.uniform(a0, a1), rng.uniform(-FOREST_LEFT_M, FOREST_LEFT_M)
        radius = rng.uniform(low, high)
        if all(
            math.hypot(along - t.along_m, left - t.left_m) - radius - t.radius_m >= min_gap_m
            for t in towers
        ):
            towers.append(Circle(along, left, radius))
    return Course(**start, towers=tuple(towers))


# --------------------------------------------------------------------------- writing
def apply_mode(doc: dict[str, Any], mode: str) -> None:
    """Write the tables of an avoidance mode (:data:`MODES`) into the document ``doc``."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    options = mode.split("+")[1:]
    # Every mode says whether the layer is on: the suite's base files switch it on.
    formation: dict[str, Any] = {"safety": {"enabled": "layer" in options}}
    if mode.startswith("formation"):
        formation.update(leader={"avoid_obstacles": True}, avoidance={"size_by_reaction": False})
    doc["formation"] = formation
    doc["companion"] = dict(doc.get("companion", {}), plan_path="plan" in options)


def _mission(name: str, time_limit_s: float | None) -> dict[str, Any]:
    if time_limit_s is not None and not (math.isfinite(time_limit_s) and time_limit_s > 0.0):
        raise ValueError(f"time_limit_s must be a finite number > 0, got {time_limit_s!r}")
    return {"name": name} if time_limit_s is None else {"name": name, "time_limit_s": time_limit_s}


def _r(value: float) -> float:
    """A position or angle rounded to the millimetre (millidegree) for a readable file."""
    return round(float(value), 3)


def course_document(
    course: Course, name: str, mode: str, time_limit_s: float | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The scenario document and plan of a straight-course member.

    The suite's home and airframe (``fw3_tower.toml``), the followers on the formation circle
    round the leader's start flying the course at cruise, the obstacles 200 m tall, the goal
    waypoint ``COURSE_LENGTH_M`` ahead, :data:`CRITERIA` and the mode's tables.
    """
    leader = (_r(course.start_east_m), _r(course.start_north_m), ALTITUDE_M)
    psi = math.radians(course.heading_deg)
    followers, _ = circle_followers(leader, (math.sin(psi), math.cos(psi), 0.0))
    doc = suite_document(FW3_FILE, mission=_mission(name, time_limit_s), criteria=dict(CRITERIA))
    doc["aircraft"] = [
        {
            "north_m": _r(p[1]),
            "east_m": _r(p[0]),
            "alt_m": ALTITUDE_M,
            "heading_deg": _r(course.heading_deg),
            "airspeed_m_s": CRUISE_M_S,
        }
        for p in followers
    ]
    doc["obstacles"] = [
        {
            "north_m": _r(north),
            "east_m": _r(east),
            "radius_m": _r(c.radius_m),
            "height_m": OBSTACLE_HEIGHT_M,
        }
        for c in course.circles()
        for north, east in [course.ned(c.along_m, c.left_m)]
    ]
    doc["companion"] = dict(doc["companion"], leader_start_m=list(leader))
    apply_mode(doc, mode)
    goal_north, goal_east = course.ned(COURSE_LENGTH_M, 0.0)
    plan = waypoint_plan((_r(goal_east), _r(goal_north), ALTITUDE_M), Home(**doc["home"]))
    return doc, plan


def _header(family: str, seed: int, mode: str, geometry: str) -> str:
    return (
        f"{family}, seed {seed}, avoidance mode {mode}: {geometry}.\n"
        f"Written by tools.simulation.families ({FAMILIES[family].description}).\n"
        f"Safe path by construction: {FAMILIES[family].safe_path}."
    )


def _write_course(
    family: str, course: Course, seed: int, directory: Path, mode: str, time_limit_s: float | None
) -> Path:
    stem = f"{family}_s{seed}_{mode}"
    doc, plan = course_document(course, f"{family} s{seed} {mode}", mode, time_limit_s)
    geometry = f"{len(doc['obstacles'])} cylinders, course {course.heading_deg:.1f}° from north"
    header = _header(family, seed, mode, geometry)
    return write_scenario_files(directory, stem, doc, plan, header)


def wall(
    seed: int,
    directory: Path,
    *,
    closed: bool = False,
    mode: str = "individual",
    time_limit_s: float | None = None,
) -> Path:
    """Write the wall of ``seed`` (``closed``: a polygon outline) into ``directory``."""
    family = "wall_polygon" if closed else "wall"
    return _write_course(family, wall_course(seed, closed), seed, directory, mode, time_limit_s)


def dead_end(
    seed: int,
    directory: Path,
    *,
    turnable: bool,
    mode: str = "individual",
    time_limit_s: float | None = None,
) -> Path:
    """Write the U-shaped dead end of ``seed`` (wide enough to turn in, or not) into
    ``directory``."""
    family = "dead_end_turnable" if turnable else "dead_end_blind"
    course = dead_end_course(seed, turnable)
    return _write_course(family, course, seed, directory, mode, time_limit_s)


def close_pair(
    seed: int,
    directory: Path,
    *,
    gap_m: float,
    mode: str = "individual",
    time_limit_s: float | None = None,
) -> Path:
    """Write the pair of towers of ``seed``, ``gap_m`` apart, into ``directory``.

    The family's name in the file is ``close_pair_narrow`` below the formation's width,
    ``close_pair_wide`` otherwise.
    """
    family = "close_pair_narrow" if gap_m < FORMATION_WIDTH_M else "close_pair_wide"
    course = close_pair_course(seed, gap_m)
    return _write_course(family, course, seed, directory, mode, time_limit_s)


def forest(
    seed: int,
    directory: Path,
    *,
    density_per_km2: float = FOREST_DENSITY_PER_KM2,
    radius_range_m: tuple[float, float] = FOREST_RADIUS_RANGE_M,
    min_gap_m: float = FOREST_MIN_GAP_M,
    mode: str = "individual",
    time_limit_s: float | None = None,
) -> Path:
    """Write the Poisson forest of ``seed`` (:func:`forest_course`) into ``directory``."""
    course = forest_course(seed, density_per_km2, radius_range_m, min_gap_m)
    return _write_course("forest", course, seed, directory, mode, time_limit_s)


def loiter_tower(
    seed: int,
    directory: Path,
    *,
    mode: str = "individual",
    time_limit_s: float | None = None,
) -> Path:
    """Write the FW-5 member of ``seed`` (tower bearing, gap and radius drawn) into ``directory``.

    In process the loiter lasts its capture time and judged laps (``[criteria]``), so
    ``time_limit_s`` only limits a flight over UDP.
    """
    rng = np.random.default_rng(seed)
    bearing = round(rng.uniform(0.0, 360.0), 1)
    offset = round(rng.uniform(25.0, 60.0), 1)
    radius = round(rng.uniform(20.0, 40.0), 1)
    doc, plan = fw5_document(bearing, offset, radius)
    doc["mission"] = _mission(f"loiter_tower s{seed} {mode}", time_limit_s)
    apply_mode(doc, mode)
    geometry = f"tower bearing {bearing:g}°, gap {offset:g} m, radius {radius:g} m"
    header = _header("loiter_tower", seed, mode, geometry)
    return write_scenario_files(directory, f"loiter_tower_s{seed}_{mode}", doc, plan, header)


# --------------------------------------------------------------------------- registry
Writer = Callable[..., Path]
"""``writer(seed, directory, *, mode=..., time_limit_s=...) -> Path`` of one family."""


@dataclass(frozen=True, slots=True)
class Family:
    """A named family as a campaign runs it.

    Attributes
    ----------
    name : str
    write : Writer
        Writes the member of a seed (the family's own parameters bound).
    description : str
        The geometry, in a line.
    safe_path : str
        The path that exists by construction.
    """

    name: str
    write: Writer
    description: str
    safe_path: str


_ROUND = "round either end: the obstacle is finite and stands clear of start and goal"
FAMILIES: dict[str, Family] = {
    f.name: f
    for f in (
        Family("wall", partial(wall, closed=False), "an open bent wall across the course", _ROUND),
        Family("wall_polygon", partial(wall, closed=True), "a polygon block on the course", _ROUND),
        Family(
            "dead_end_turnable",
            partial(dead_end, turnable=True),
            f"a U opening to the start, {TURNABLE_WIDTH_M[0]:g}–{TURNABLE_WIDTH_M[1]:g} m wide "
            f"(the formation turns in {UTURN_WIDTH_M:g} m)",
            "round the outside of the U (or a U-turn inside it)",
        ),
        Family(
            "dead_end_blind",
            partial(dead_end, turnable=False),
            f"a U opening to the start, {BLIND_WIDTH_M[0]:g}–{BLIND_WIDTH_M[1]:g} m wide "
            f"(narrower than the formation's {UTURN_WIDTH_M:g} m turn)",
            "round the outside of the U; none once inside",
        ),
        Family(
            "close_pair_narrow",
            partial(close_pair, gap_m=NARROW_GAP_M),
            f"two towers {NARROW_GAP_M:g} m apart, below the formation's {FORMATION_WIDTH_M:g} m",
            "round the outside of the pair (single aircraft: through the gap)",
        ),
        Family(
            "close_pair_wide",
            partial(close_pair, gap_m=WIDE_GAP_M),
            f"two towers {WIDE_GAP_M:g} m apart, above the formation's width with its safety "
            "distance",
            "through the gap, or round the outside",
        ),
        Family(
            "forest",
            forest,
            f"a Poisson forest, {FOREST_DENSITY_PER_KM2:g}/km², radii "
            f"{FOREST_RADIUS_RANGE_M[0]:g}–{FOREST_RADIUS_RANGE_M[1]:g} m, gaps ≥ "
            f"{FOREST_MIN_GAP_M:.0f} m",
            "between any two towers for one aircraft (gap ≥ its turn diameter); round the finite "
            "forest box for the formation",
        ),
        Family(
            "loiter_tower",
            loiter_tower,
            "the FW-5 loiter circle next to a tower",
            "the loiter circle itself: the tower stands 25–60 m outside it",
        ),
    )
}
