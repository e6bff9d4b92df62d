"""The fixed-wing benchmark scenarios FW-0 … FW-5 as data (geometry, initial state, criteria).

Fixed-wing scale (the paper's distances scaled up so that a real small airframe can fly them):
cruise 18 m/s, bank limit 45°, airspeed band 14–24 m/s, load-factor limit 2, three followers on a
formation sphere of radius R* = 29 m (side 50 m), altitude 100 m. The frame is the law's ENU
(x east, y north, z up). Obstacles are vertical cylinders with an influence ellipsoid whose
semi-axes are sized by the reaction distance of a fixed wing, not by the paper's Eq. 21 (which
would give a region too small to turn in).

Nothing here runs a simulation: :mod:`tools.sim` flies a scenario, :mod:`tools.metrics`
summarises the run and :func:`failed_criteria` compares that summary with the scenario's pass
criteria.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fake_autopilot.airframe import Airframe

CRUISE_M_S = 18.0
ALTITUDE_M = 100.0
FORMATION_RADIUS_M = 29.0
FOLLOWER_BEARINGS_DEG = (90.0, 210.0, 330.0)
GOAL_RADIUS_M = 30.0
BANK_MAX_DEG = 45.0
AIRSPEED_MIN_M_S = 14.0
AIRSPEED_MAX_M_S = 24.0
LOAD_FACTOR_MAX = 2.0
SAFETY_MARGIN_M = 10.0

Vec3 = tuple[float, float, float]


def fw_airframe(ideal: bool = False) -> Airframe:
    """The suite's airframe: the project default with the suite's load-factor limit of 2.

    ``ideal=True`` removes the inner-loop lags (the model is then exactly Eq. 1); otherwise the
    realistic roll/pitch lags of the default preset apply.
    """
    base = Airframe.ideal() if ideal else Airframe.default()
    return dataclasses.replace(base, load_factor_max=LOAD_FACTOR_MAX)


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
        Influence ellipsoid semi-axes A (horizontal) and B (vertical).
    """

    center_m: Vec3
    radius_m: float
    half_height_m: float
    semi_axis_h_m: float
    semi_axis_v_m: float


@dataclass(frozen=True, slots=True)
class PassCriteria:
    """Thresholds a run must meet; ``None`` means the scenario does not judge that metric.

    Attributes
    ----------
    settle_within_s : float or None
        e_R < ``settle_radius_fraction``·R* and e_S < ``settle_spread`` from this time on.
    min_pairwise_m, min_clearance_m : float or None
        Lower bounds on the follower pair distance and the clearance to the solid obstacles.
    formation_rms_max_m, side_spread_max : float or None
        Upper bounds on the formation RMS and the side spread after ``rms_after_s``.
    radius_error_max_fraction : float or None
        Upper bound on max e_R over the whole run, as a fraction of R*.
    reformation_max_s : float or None
        Upper bound on the re-formation time after the last obstacle region.
    goal_required : bool
        The formation centroid must reach the goal sphere before the timeout.
    envelope_required : bool
        No time below V_min, above bank limit + 1° or above the load-factor limit.
    """

    settle_within_s: float | None = None
    settle_radius_fraction: float = 0.05
    settle_spread: float = 0.05
    min_pairwise_m: float | None = None
    min_clearance_m: float | None = None
    formation_rms_max_m: float | None = None
    side_spread_max: float | None = None
    rms_after_s: float = 0.0
    radius_error_max_fraction: float | None = None
    reformation_max_s: float | None = None
    goal_required: bool = False
    envelope_required: bool = True


@dataclass(frozen=True, slots=True)
class FwScenario:
    """One fixed-wing benchmark scenario.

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
    path_scale : float or None
        FW-2 only: the leader flies the §VI path shape scaled by this factor
        (:func:`curved_path_point`) instead of chasing a fixed goal.
    formation_level : bool
        FW-3(b): the leader avoids the tower inflated by R* + 10 m; the followers keep formation.
    criteria : PassCriteria
        What the run must achieve.
    goal_radius_m : float
        Radius of the goal sphere of the formation centroid.
    formation_radius_m : float
        Nominal R* of the suite (the law's own R* follows from its gains: 29.09 m).
    notes : str
        Free text on choices the suite leaves open.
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
    goal_radius_m: float = GOAL_RADIUS_M
    formation_radius_m: float = FORMATION_RADIUS_M
    notes: str = ""

    @property
    def n_followers(self) -> int:
        """Number of followers."""
        return len(self.follower_pos_m)


def _vec3(values: NDArray[np.float64]) -> Vec3:
    """Three floats from an array of shape (3,)."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def _timeout_s(start_m: Vec3, goal_m: Vec3) -> float:
    """Timeout rule of the suite: twice the straight distance at cruise speed."""
    return 2.0 * math.dist(start_m, goal_m) / CRUISE_M_S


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


def fw1() -> FwScenario:
    """FW-1 assembly: Fig. 9 scaled ×10; leader straight and level along +x."""
    leader = (200.0, 100.0, 200.0)
    vel = (CRUISE_M_S, 0.0, 0.0)
    duration = 150.0
    return FwScenario(
        name="FW-1",
        leader_pos_m=leader,
        leader_vel_m_s=vel,
        follower_pos_m=((20.0, 20.0, 160.0), (-100.0, 20.0, 170.0), (200.0, 0.0, 150.0)),
        follower_vel_m_s=(vel, vel, vel),
        towers=(),
        goal_m=(leader[0] + 3.0 * CRUISE_M_S * duration, leader[1], leader[2]),
        duration_s=duration,
        criteria=PassCriteria(settle_within_s=120.0, min_pairwise_m=15.0),
        notes="goal far ahead on +x so that the leader flies straight for the whole run",
    )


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


def fw2(scale: float) -> FwScenario:
    """FW-2 curved leader path of scale s (21: R_min 134 m, 8: 51 m, 5: 32 m < turn radius).

    Everyone starts on the path tangent (heading 51° at x = 0) at cruise speed, so that the
    run measures formation keeping along the curve rather than a start transient.
    """
    start = _vec3(curved_path_point(0.0, scale))
    vel = _vec3(CRUISE_M_S * curved_path_tangent(0.0, scale))
    goal = _vec3(curved_path_point(FW2_LENGTH_X_M, scale))
    pos, vels = circle_followers(start, vel)
    return FwScenario(
        name=f"FW-2 s={scale:g}",
        leader_pos_m=start,
        leader_vel_m_s=vel,
        follower_pos_m=pos,
        follower_vel_m_s=vels,
        towers=(),
        goal_m=goal,
        duration_s=_timeout_s(start, goal),
        criteria=PassCriteria(
            formation_rms_max_m=3.0, side_spread_max=0.10, rms_after_s=60.0, goal_required=True
        ),
        path_scale=scale,
    )


FW3_TOWER = Tower(
    center_m=(700.0, 0.0, ALTITUDE_M),
    radius_m=30.0,
    half_height_m=100.0,
    semi_axis_h_m=110.0,
    semi_axis_v_m=208.0,
)


def fw3(formation_level: bool) -> FwScenario:
    """FW-3 head-on tower (start, tower centre and goal collinear: the exact tie).

    ``formation_level=False`` is FW-3(a): the leader flies through, every follower avoids on
    its own. ``True`` is FW-3(b): the leader avoids the tower inflated by R* + 10 m.
    """
    leader = (0.0, 0.0, ALTITUDE_M)
    vel = (CRUISE_M_S, 0.0, 0.0)
    goal = (1600.0, 0.0, ALTITUDE_M)
    pos, vels = circle_followers(leader, vel)
    common: dict[str, Any] = {
        "min_clearance_m": SAFETY_MARGIN_M,
        "min_pairwise_m": 15.0,
        "goal_required": True,
    }
    if formation_level:
        criteria = PassCriteria(radius_error_max_fraction=0.3, reformation_max_s=10.0, **common)
    else:
        criteria = PassCriteria(reformation_max_s=30.0, **common)
    return FwScenario(
        name="FW-3b" if formation_level else "FW-3a",
        leader_pos_m=leader,
        leader_vel_m_s=vel,
        follower_pos_m=pos,
        follower_vel_m_s=vels,
        towers=(FW3_TOWER,),
        goal_m=goal,
        duration_s=_timeout_s(leader, goal),
        criteria=criteria,
        formation_level=formation_level,
    )


@dataclass(frozen=True, slots=True)
class LoiterScenario:
    """FW-5: the formation captures a counter-clockwise loiter circle next to a tower.

    The virtual leader is steered onto the circle (``tools.sim.loiter_target``); the orbit is
    judged on the formation centroid over the last ``laps`` laps, after ``capture_s``.

    Attributes
    ----------
    center_m : (x, y, z)
        Loiter centre; ``radius_m`` its radius.
    tower : Tower
        The tower next to the orbit (its surface 40 m outside it in the suite's FW-5).
    start_m, start_vel_m_s : (x, y, z)
        Initial leader state (400 m short of the circle, heading +x); followers around it.
    laps : int
        Laps over which the orbit error is judged after capture.
    orbit_rms_max_m, min_clearance_m : float
        Pass thresholds.
    capture_s : float
        Time allowed to capture the circle before the laps are judged.
    min_pairwise_m : float
        Lower bound on the follower pair distance (the FW-1/FW-3 bound of the suite).
    """

    center_m: Vec3
    radius_m: float
    tower: Tower
    start_m: Vec3
    start_vel_m_s: Vec3
    laps: int = 2
    orbit_rms_max_m: float = 5.0
    min_clearance_m: float = SAFETY_MARGIN_M
    capture_s: float = 40.0
    min_pairwise_m: float = 15.0

    @property
    def lap_s(self) -> float:
        """Time of one lap at cruise speed."""
        return 2.0 * math.pi * self.radius_m / CRUISE_M_S

    @property
    def duration_s(self) -> float:
        """Capture time plus the judged laps."""
        return self.capture_s + self.laps * self.lap_s


FW5_CENTER_M: Vec3 = (1200.0, 0.0, ALTITUDE_M)
FW5_ORBIT_RADIUS_M = 80.0
FW5_TOWER_HALF_HEIGHT_M = 100.0
FW5_TOWER_SEMI_AXIS_H_M = 110.0
"""Nominal horizontal influence semi-axis of the 30 m FW-5 tower (the law sizes its own)."""
FW5_TOWER_SEMI_AXIS_V_M = 208.0


def fw5(
    tower_bearing_deg: float = 0.0,
    tower_offset_m: float = 40.0,
    tower_radius_m: float = 30.0,
) -> LoiterScenario:
    """FW-5 (goal non-reachable with obstacle nearby): loiter r = 80 m next to a tower.

    The defaults are the suite's FW-5: tower of radius 30 m due east of the loiter centre,
    its surface 40 m outside the orbit. The other values make a family of the same scenario
    for robustness sweeps; the start (400 m west of the centre, heading +x) never moves, so
    the bearing also changes where the tower lies relative to the approach (at 180° it
    stands between the start and the circle).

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

    Returns
    -------
    LoiterScenario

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
    cx, cy, cz = FW5_CENTER_M
    return LoiterScenario(
        center_m=FW5_CENTER_M,
        radius_m=FW5_ORBIT_RADIUS_M,
        tower=Tower(
            center_m=(cx + axis_m * math.cos(bearing), cy + axis_m * math.sin(bearing), cz),
            radius_m=tower_radius_m,
            half_height_m=FW5_TOWER_HALF_HEIGHT_M,
            # The reaction distance grows about one for one with the radius.
            semi_axis_h_m=FW5_TOWER_SEMI_AXIS_H_M + (tower_radius_m - 30.0),
            semi_axis_v_m=FW5_TOWER_SEMI_AXIS_V_M,
        ),
        start_m=(cx - 400.0, cy, cz),
        start_vel_m_s=(CRUISE_M_S, 0.0, 0.0),
    )


def loiter_failed_criteria(
    summary: dict[str, Any], orbit_rms_m: float, scenario: LoiterScenario
) -> list[str]:
    """The FW-5 criteria a run misses (empty = pass), each with its measured value.

    Parameters
    ----------
    summary : dict
        :func:`tools.metrics.summarize` of the run.
    orbit_rms_m : float
        RMS of the centroid's orbit-radius error over the judged laps (after the capture).
    scenario : LoiterScenario

    Returns
    -------
    list of str
        Orbit accuracy, clearance to the solid tower, follower pair distance, envelope and
        collision events, in that order.
    """
    failures: list[str] = []
    if not orbit_rms_m <= scenario.orbit_rms_max_m:
        failures.append(f"orbit RMS {orbit_rms_m:.2f} m > {scenario.orbit_rms_max_m} m")
    if not summary["min_clearance_m"] >= scenario.min_clearance_m:
        failures.append(
            f"min clearance {summary['min_clearance_m']:.2f} m < {scenario.min_clearance_m} m"
        )
    if not summary["min_pairwise_m"] >= scenario.min_pairwise_m:
        failures.append(
            f"min pairwise {summary['min_pairwise_m']:.2f} m < {scenario.min_pairwise_m} m"
        )
    for key in ("airspeed_below_min_s", "bank_over_max_s", "load_over_max_s"):
        if summary[key] != 0.0:
            failures.append(f"{key} = {summary[key]:.2f}")
    if summary["collisions"] != 0:
        failures.append(f"{summary['collisions']} collision events")
    return failures


def failed_criteria(summary: dict[str, Any], criteria: PassCriteria) -> list[str]:
    """The criteria a run's :func:`tools.metrics.summarize` output misses (empty = pass).

    The summary must have been computed with ``settle_after_s = criteria.rms_after_s`` and
    carry ``settle_time_s`` (settle time at the criteria's fractions) when ``settle_within_s``
    is judged.
    """
    failures: list[str] = []

    def check(ok: bool, text: str) -> None:
        if not ok:
            failures.append(text)

    r_star = summary["formation_radius_m"]
    if criteria.settle_within_s is not None:
        check(
            summary["settle_time_s"] <= criteria.settle_within_s,
            f"settle {summary['settle_time_s']:.1f} s > {criteria.settle_within_s} s",
        )
    if criteria.min_pairwise_m is not None:
        check(
            summary["min_pairwise_m"] >= criteria.min_pairwise_m,
            f"min pairwise {summary['min_pairwise_m']:.2f} m < {criteria.min_pairwise_m} m",
        )
    if criteria.min_clearance_m is not None:
        check(
            summary["min_clearance_m"] >= criteria.min_clearance_m,
            f"min clearance {summary['min_clearance_m']:.2f} m < {criteria.min_clearance_m} m",
        )
    if criteria.formation_rms_max_m is not None:
        check(
            summary["formation_rms_m"] <= criteria.formation_rms_max_m,
            f"formation RMS {summary['formation_rms_m']:.2f} m > {criteria.formation_rms_max_m} m",
        )
    if criteria.side_spread_max is not None:
        check(
            summary["side_spread_max"] <= criteria.side_spread_max,
            f"side spread {summary['side_spread_max']:.3f} > {criteria.side_spread_max}",
        )
    if criteria.radius_error_max_fraction is not None:
        limit = criteria.radius_error_max_fraction * r_star
        check(
            summary["radius_error_max_m"] <= limit,
            f"max e_R {summary['radius_error_max_m']:.2f} m > {limit:.2f} m",
        )
    if criteria.reformation_max_s is not None:
        check(
            summary["reformation_time_s"] <= criteria.reformation_max_s,
            f"re-formation {summary['reformation_time_s']:.1f} s > {criteria.reformation_max_s} s",
        )
    if criteria.goal_required:
        check(math.isfinite(summary["time_to_goal_s"]), "goal not reached before the timeout")
    if criteria.envelope_required:
        for key in ("airspeed_below_min_s", "bank_over_max_s", "load_over_max_s"):
            check(summary[key] == 0.0, f"{key} = {summary[key]:.2f}")
    check(summary["collisions"] == 0, f"{summary['collisions']} collision events")
    return failures
