"""The virtual leader's planned route (companion.planner) and the navigator flying it."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.law.formation import equilibrium_radius_m
from companion.law.obstacles import Obstacle
from companion.law.params import fixed_wing_scale
from companion.navigator import EndReason, Navigator, NavigatorParams
from companion.planner import NoSafePath, PlannedRoute, plan_inflations_m, plan_route
from companion.services.mission import TargetPath

ALT_M = 100.0
FORMATION_M = 49.0  # R* ≈ 29 m + d_s 10 m + 10 m margin (the fixed-wing preset, 3 aircraft)
AIRCRAFT_M = 20.0  # d_s 10 m + 10 m margin
START = (0.0, 0.0, ALT_M)
GOAL = (1200.0, 0.0, ALT_M)
WAYPOINT = (900.0, -60.0, ALT_M)  # behind the wall of the navigator tests


def _tower(east: float, north: float, radius: float = 10.0, height: float = 150.0) -> Obstacle:
    return Obstacle((east, north, height / 2.0), radius, height / 2.0)


def _chain(a: tuple[float, float], b: tuple[float, float], step: float = 15.0) -> list[Obstacle]:
    """Cylinders r = 10 m every ``step`` metres from a to b (a wall)."""
    n = max(1, round(math.dist(a, b) / step))
    return [_tower(*(np.asarray(a) + (np.asarray(b) - a) * k / n)) for k in range(n + 1)]


def _segment_clearance_m(route: PlannedRoute, obstacles: list[Obstacle]) -> float:
    """Smallest (distance to the obstacle's axis − radius − inflation) over segments and discs."""
    worst = math.inf
    verts = route.vertices_m[:, :2]
    for ob in (obstacles[j] for j in route.obstacles):
        c = ob.center_m[:2]
        for a, b in itertools.pairwise(verts):
            d = b - a
            t = 0.0 if not d.any() else float(np.clip(np.dot(c - a, d) / np.dot(d, d), 0, 1))
            gap = float(np.linalg.norm(a + t * d - c)) - ob.radius_m - route.inflation_m
            worst = min(worst, gap)
    return worst


def _straight_blocked(a, b, obstacles: list[Obstacle], inflation_m: float) -> bool:
    route = PlannedRoute(
        np.asarray(a, float), np.asarray([b], float), np.zeros(1, np.int64), False, inflation_m,
        tuple(range(len(obstacles))),
    )  # fmt: skip
    return _segment_clearance_m(route, obstacles) < 0.0


# --------------------------------------------------------------------------- properties

coord = st.floats(-800.0, 800.0)
towers = st.builds(
    lambda e, n, r: _tower(e, n, r), coord, coord, st.floats(5.0, 60.0)
)  # fmt: skip
points = st.tuples(coord, coord, st.floats(50.0, 140.0))


@settings(max_examples=60, deadline=None)
@given(
    start=points,
    waypoints=st.lists(points, min_size=1, max_size=3),
    obstacles=st.lists(towers, max_size=6),
    inflation=st.floats(0.0, 50.0),
)
def test_a_route_starts_at_the_start_ends_at_the_goal_and_clears_every_inflated_disc(
    start, waypoints, obstacles, inflation
) -> None:
    try:
        route = plan_route(start, waypoints, obstacles, inflation)
    except NoSafePath as exc:
        # Only a start or waypoint inside a disc, or a blocked straight leg, can be refused.
        msg = str(exc)
        assert "inside obstacle" in msg or "no passage" in msg
        if "no passage" in msg:
            legs = zip([start, *waypoints[:-1]], waypoints, strict=True)
            assert any(_straight_blocked(a, b, obstacles, inflation) for a, b in legs)
        return
    np.testing.assert_array_equal(route.vertices_m[0], start)
    np.testing.assert_array_equal(route.points_m[-1], waypoints[-1])
    np.testing.assert_array_equal(route.points_m[route.is_waypoint], waypoints)
    assert np.all(np.diff(route.leg) >= 0) and not route.split
    assert _segment_clearance_m(route, obstacles) >= -1e-6
    chain = np.array([start, *waypoints])[:, :2]
    straight = float(np.linalg.norm(np.diff(chain, axis=0), axis=1).sum())
    assert route.length_m >= straight - 1e-6


@given(start=points, waypoints=st.lists(points, min_size=1, max_size=5))
def test_with_no_obstacle_the_route_is_the_waypoints(start, waypoints) -> None:
    route = plan_route(start, waypoints, [], FORMATION_M)
    np.testing.assert_array_equal(route.points_m, waypoints)
    np.testing.assert_array_equal(route.leg, np.arange(len(waypoints)))
    assert route.is_waypoint.all() and not route.split


def test_planned_points_climb_linearly_along_their_leg() -> None:
    route = plan_route((0.0, 0.0, 100.0), [(1200.0, 0.0, 160.0)], [_tower(600, 0, 30, 300)], 40.0)
    lengths = np.linalg.norm(np.diff(route.vertices_m[:, :2], axis=0), axis=1).cumsum()
    np.testing.assert_allclose(route.points_m[:, 2], 100.0 + 60.0 * lengths / lengths[-1])


def test_obstacles_below_the_flight_by_more_than_the_margin_are_flown_over() -> None:
    low = _tower(600.0, 0.0, radius=30.0, height=50.0)  # top 50 m: 50 m under the flight
    route = plan_route(START, [GOAL], [low], 40.0)
    assert route.obstacles == () and len(route.points_m) == 1
    tall = _tower(600.0, 0.0, radius=30.0, height=70.0)  # top within 40 m of the flight
    route = plan_route(START, [GOAL], [tall], 40.0)
    assert route.obstacles == (0,) and len(route.points_m) > 1
    assert _segment_clearance_m(route, [tall]) >= -1e-6


# --------------------------------------------------------------------------- the hard maps


def test_a_wall_across_the_path_is_gone_round_at_one_end() -> None:
    wall = _chain((600.0, -150.0), (600.0, 150.0))
    route = plan_route(START, [GOAL], wall, FORMATION_M)
    assert not route.split and _segment_clearance_m(route, wall) >= -1e-6
    # It crosses the wall's line beyond one end (|north| > 150 + 10 + 49 m), not through it.
    verts = route.vertices_m
    crossing = [
        a[1] + (b[1] - a[1]) * (600.0 - a[0]) / (b[0] - a[0])
        for a, b in itertools.pairwise(verts)
        if (a[0] - 600.0) * (b[0] - 600.0) <= 0.0 and a[0] != b[0]
    ]
    assert crossing and all(abs(y) > 150.0 + 10.0 + FORMATION_M - 1e-6 for y in crossing)
    assert route.length_m > 1200.0


def test_a_dead_end_opening_towards_the_formation_is_never_entered() -> None:
    """A U of cylinders (arms 300 m long, 200 m apart, the base far side) opens towards the
    start with the goal straight behind it: the route goes round outside, no point of it in the
    U's convex hull."""
    u_shape = (
        _chain((400.0, 100.0), (700.0, 100.0))
        + _chain((700.0, 100.0), (700.0, -100.0))
        + _chain((700.0, -100.0), (400.0, -100.0))
    )
    route = plan_route(START, [GOAL], u_shape, FORMATION_M)
    assert not route.split and _segment_clearance_m(route, u_shape) >= -1e-6
    # Densely sample the polyline: no sample inside the hull of the centres, [400,700]×[−100,100].
    verts = route.vertices_m[:, :2]
    samples = np.concatenate(
        [a + np.linspace(0.0, 1.0, 200)[:, None] * (b - a) for a, b in itertools.pairwise(verts)]
    )
    inside = (
        (samples[:, 0] >= 400.0)
        & (samples[:, 0] <= 700.0)
        & (np.abs(samples[:, 1]) <= 100.0)
    )  # fmt: skip
    assert not inside.any()


def test_a_close_pair_in_open_space_is_gone_round_by_the_whole_formation() -> None:
    """A gap of 80 m between walls: narrower than the formation needs (2 × 49 m), wider than one
    aircraft (2 × 20 m). Round both is feasible for the formation, so the route is not split."""
    pair = [_tower(500.0, 60.0, 20.0), _tower(500.0, -60.0, 20.0)]
    route = plan_route(START, [GOAL], pair, FORMATION_M, split_inflation_m=AIRCRAFT_M)
    assert not route.split and route.inflation_m == FORMATION_M
    assert _segment_clearance_m(route, pair) >= -1e-6
    assert np.abs(route.points_m[:-1, 1]).min() > 60.0  # round the outside, not the gap


def test_a_ring_whose_only_gap_fits_one_aircraft_gives_a_split_route_through_it() -> None:
    """The start is inside a ring of cylinders (r = 10 m every 15 m) with one gap of 60 m
    between walls: the formation (98 m) cannot leave, one aircraft (40 m) can."""
    ring_r, gap_half_rad = 300.0, (60.0 / 2.0 + 10.0) / 300.0
    angles = np.arange(gap_half_rad, 2 * math.pi - gap_half_rad + 1e-9, 15.0 / ring_r)
    ring = [_tower(ring_r * math.cos(a), ring_r * math.sin(a)) for a in angles]
    with pytest.raises(NoSafePath, match="no passage 49 m clear"):
        plan_route(START, [GOAL], ring, FORMATION_M)
    route = plan_route(START, [GOAL], ring, FORMATION_M, split_inflation_m=AIRCRAFT_M)
    assert route.split and route.inflation_m == AIRCRAFT_M
    assert _segment_clearance_m(route, ring) >= -1e-6
    # The route leaves the ring through the gap (east, round bearing 0).
    verts = route.vertices_m[:, :2]
    radii = np.linalg.norm(verts, axis=1)
    k = int(np.argmax(radii > ring_r))
    a, b = verts[k - 1], verts[k]
    t = (ring_r - radii[k - 1]) / (radii[k] - radii[k - 1])  # near enough for the bearing
    exit_point = a + t * (b - a)
    assert abs(math.atan2(exit_point[1], exit_point[0])) < gap_half_rad


# --------------------------------------------------------------------------- refusals


def test_a_goal_inside_an_obstacle_is_no_safe_path_naming_both() -> None:
    obstacles = [_tower(300.0, 400.0), _tower(1200.0, 30.0, 25.0)]
    with pytest.raises(NoSafePath, match=r"waypoint 1 \(1200, 0, 100\) m is inside obstacle 1"):
        plan_route(START, [(600.0, 0.0, ALT_M), GOAL], obstacles, FORMATION_M)
    with pytest.raises(NoSafePath, match=r"for one aircraft: waypoint 1 .* inside obstacle 1"):
        plan_route(
            START, [(600.0, 0.0, ALT_M), GOAL], obstacles, FORMATION_M, split_inflation_m=10.0
        )


def test_a_start_inside_an_inflated_obstacle_is_no_safe_path() -> None:
    with pytest.raises(NoSafePath, match=r"the start \(0, 0, 100\) m is inside obstacle 0"):
        plan_route(START, [GOAL], [_tower(40.0, 0.0)], FORMATION_M)


def test_a_goal_no_passage_reaches_is_no_safe_path_naming_the_leg() -> None:
    ring = [_tower(300 * math.cos(a), 300 * math.sin(a)) for a in np.arange(0, 2 * math.pi, 0.05)]
    with pytest.raises(NoSafePath, match=r"to waypoint 0 .*for one aircraft: no passage 20 m"):
        plan_route(START, [GOAL], ring, FORMATION_M, split_inflation_m=AIRCRAFT_M)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"inflation_m": -1.0}, "inflation_m"),
        ({"inflation_m": 10.0, "split_inflation_m": math.nan}, "split_inflation_m"),
        ({"inflation_m": 10.0, "sides": 2}, "sides"),
        ({"inflation_m": 10.0, "vertical_margin_m": -5.0}, "vertical_margin_m"),
    ],
)
def test_malformed_input_is_a_value_error_naming_the_argument(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        plan_route(START, [GOAL], [], **kwargs)
    with pytest.raises(ValueError, match="waypoints_m"):
        plan_route(START, np.zeros((0, 3)), [], 10.0)


def test_inflations_for_a_law_are_the_formation_radius_safety_and_margin() -> None:
    law = fixed_wing_scale()
    formation_m, aircraft_m = plan_inflations_m(law, 3)
    radius_m = equilibrium_radius_m(law.formation, 3)
    assert formation_m == pytest.approx(radius_m + law.avoidance.safety_m + 10.0)
    assert aircraft_m == pytest.approx(law.avoidance.safety_m + 10.0)
    assert 45.0 < formation_m < 55.0


# --------------------------------------------------------------------------- the navigator


def _wall_navigator(waypoints, **params) -> tuple[Navigator, list[Obstacle]]:
    wall = _chain((600.0, -150.0), (600.0, 150.0))
    pts = np.array(waypoints, dtype=float)
    path = TargetPath(points_m=pts, accept_radius_m=np.full(len(pts), math.nan))
    nav_params = NavigatorParams(
        goal_radius_m=30.0, plan_inflation_m=FORMATION_M, plan_split_inflation_m=AIRCRAFT_M,
        **params,
    )  # fmt: skip
    return Navigator(path, nav_params, wall, START), wall


def _fly(nav: Navigator, step) -> tuple[np.ndarray, list[int], list[int]]:
    """Fly ``step(pos, target) -> pos`` at 10 Hz until the navigator is done."""
    pos, flight_s = np.array(START), 0.0
    track, reached, waypoints = [pos], [], []
    target = nav.target_m(pos)
    while not nav.done:
        assert flight_s < 600.0
        pos = step(pos, target)
        result = nav.update(pos, flight_s)
        track.append(pos)
        reached += [] if result.reached is None else [result.reached]
        waypoints.append(result.waypoint)
        target, flight_s = result.target_m, flight_s + 0.1
    return np.array(track), reached, waypoints


def _clearance_m(track: np.ndarray, obstacles: list[Obstacle]) -> float:
    centres = np.array([ob.center_m[:2] for ob in obstacles])
    gaps = np.linalg.norm(track[:, None, :2] - centres[None], axis=2) - 10.0
    return float(gaps.min())


def test_a_point_mass_leader_on_the_planned_navigator_goes_round_the_wall_to_the_goal() -> None:
    nav, wall = _wall_navigator([WAYPOINT, GOAL])
    assert nav.route is not None and len(nav.route_m) > 2 and not nav.split

    def point_mass(pos, target):
        offset = target - pos
        return pos + offset * min(1.0, 20.0 * 0.1 / max(float(np.linalg.norm(offset)), 1e-9))

    track, reached, waypoints = _fly(nav, point_mass)
    assert nav.reason is EndReason.GOAL
    assert reached == [0, 1]  # the mission's own waypoints, in order; planned points are none
    assert waypoints == sorted(waypoints) and set(waypoints) == {0, 1}
    assert _clearance_m(track, wall) >= FORMATION_M - 1e-6


def test_a_turn_limited_leader_overshoots_the_planned_corners_outwards_only() -> None:
    """A leader at 18 m/s turning no tighter than 50 m (the fixed-wing preset's) keeps the
    planned clearance within the margin: passing each planned point before turning does not cut
    the corners towards the wall."""
    nav, wall = _wall_navigator([GOAL])
    heading = [0.0]

    def fixed_wing(pos, target):
        speed, dt, turn_m = 18.0, 0.1, 50.0
        want = math.atan2(target[1] - pos[1], target[0] - pos[0])
        error = (want - heading[0] + math.pi) % (2 * math.pi) - math.pi
        heading[0] += float(np.clip(error, -speed / turn_m * dt, speed / turn_m * dt))
        return pos + speed * dt * np.array([math.cos(heading[0]), math.sin(heading[0]), 0.0])

    track, reached, _ = _fly(nav, fixed_wing)
    assert nav.reason is EndReason.GOAL and reached == [0]
    assert _clearance_m(track, wall) >= FORMATION_M - 10.0


def test_replanning_for_a_changed_map_routes_the_rest_round_the_new_obstacle() -> None:
    nav, wall = _wall_navigator([WAYPOINT, GOAL])
    block = _tower(1050.0, -30.0, 40.0)  # on the way from waypoint 0 to the goal
    leader = np.array(WAYPOINT)
    nav.update(leader, 0.0)
    while nav.waypoint == 0:  # fly the planned points to waypoint 0
        nav.update(nav.route_m[nav.route_point], 1.0)
    route = nav.replan([*wall, block], leader)
    assert route is not None and len(wall) in route.obstacles
    assert _segment_clearance_m(route, [*wall, block]) >= -1e-6
    assert nav.route_point == 0 and nav.waypoint == 1
    np.testing.assert_array_equal(nav.route_m[-1], GOAL)
    before = nav.route_m.copy()
    with pytest.raises(NoSafePath, match="inside obstacle"):
        nav.replan([_tower(1200.0, 0.0)], leader)
    np.testing.assert_array_equal(nav.route_m, before)


def test_a_navigator_without_planning_flies_the_waypoints_and_planning_needs_a_start() -> None:
    pts = np.array([(600.0, 400.0, ALT_M), GOAL])
    path = TargetPath(points_m=pts, accept_radius_m=np.full(2, math.nan))
    nav = Navigator(path, NavigatorParams(), [_tower(600.0, 0.0)], START)
    assert nav.route is None and not nav.split
    np.testing.assert_array_equal(nav.route_m, pts)
    with pytest.raises(ValueError, match="does not plan"):
        nav.replan([], START)
    with pytest.raises(ValueError, match="start position"):
        Navigator(path, NavigatorParams(plan_inflation_m=FORMATION_M), [])
