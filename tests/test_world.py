"""World truth: geodetic conversion, obstacles, collision judging."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fake_autopilot import world as world_module
from fake_autopilot.world import (
    EARTH_RADIUS_M,
    CollisionKind,
    Cylinder,
    Home,
    World,
    judge,
    lla_to_ned,
    ned_to_lla,
)

HOME = Home(47.397742, 8.545594, 488.0)


def test_lla_to_ned_known_offsets() -> None:
    # One arc-minute of latitude is R·π/10800 north; longitude shrinks with cos(latitude).
    n, e, d = lla_to_ned(HOME.lat_deg + 1 / 60, HOME.lon_deg, 500.0, HOME)
    assert n == pytest.approx(EARTH_RADIUS_M * math.pi / 10800)
    assert e == pytest.approx(0.0) and d == pytest.approx(-12.0)
    n, e, _ = lla_to_ned(HOME.lat_deg, HOME.lon_deg + 1 / 60, 488.0, HOME)
    assert e == pytest.approx(EARTH_RADIUS_M * math.pi / 10800 * math.cos(math.radians(47.397742)))
    assert n == pytest.approx(0.0)


def test_longitude_wraps_across_the_antimeridian() -> None:
    home = Home(0.0, 179.999, 0.0)
    _, east, _ = lla_to_ned(0.0, -179.999, 0.0, home)
    assert east == pytest.approx(EARTH_RADIUS_M * math.radians(0.002))
    _, lon, _ = ned_to_lla(0.0, east, 0.0, home)
    assert lon == pytest.approx(-179.999)


@settings(max_examples=200, deadline=None)
@given(
    lat0=st.floats(-80, 80),
    lon0=st.floats(-180, 180),
    north=st.floats(-20000, 20000),
    east=st.floats(-20000, 20000),
    down=st.floats(-3000, 100),
)
def test_ned_lla_round_trip(
    lat0: float, lon0: float, north: float, east: float, down: float
) -> None:
    home = Home(lat0, lon0, 300.0)
    back = lla_to_ned(*ned_to_lla(north, east, down, home), home)
    np.testing.assert_allclose(back, (north, east, down), atol=1e-6)


def test_arrays_convert_element_wise() -> None:
    north = np.array([0.0, 100.0, -250.0])
    east = np.array([10.0, -40.0, 5.0])
    down = np.array([-100.0, -90.0, -80.0])
    lat, lon, alt = ned_to_lla(north, east, down, HOME)
    for k in range(3):
        assert ned_to_lla(north[k], east[k], down[k], HOME) == pytest.approx(
            (lat[k], lon[k], alt[k])
        )


def test_bad_geometry_is_rejected() -> None:
    with pytest.raises(ValueError, match="lat_deg"):
        Home(95.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="radius_m"):
        Cylinder(0.0, 0.0, 0.0, 10.0)
    with pytest.raises(ValueError, match="height_m"):
        Cylinder(0.0, 0.0, 5.0, float("nan"))
    with pytest.raises(ValueError, match="collision_distance_m"):
        World(HOME, (), -1.0)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        judge(np.zeros((2, 2)), World(HOME), 0.0)


WORLD = World(HOME, (Cylinder(100.0, 0.0, 10.0, 50.0), Cylinder(0.0, 200.0, 5.0, 80.0)), 2.0)


def test_inside_obstacle_pair_and_ground() -> None:
    positions = np.array(
        [
            [100.0, 5.0, -40.0],  # inside obstacle 0 (5 m from the axis, below the 50 m top)
            [100.0, 5.0, -60.0],  # above obstacle 0: clear
            [0.0, 0.0, -100.0],
            [1.5, 0.0, -100.0],  # 1.5 m from the previous: a pair
            [300.0, 300.0, 0.0],  # on the ground
        ]
    )
    result = judge(positions, WORLD, 12.5)
    kinds = [(e.kind, e.aircraft, e.obstacle) for e in result.events]
    assert kinds == [
        (CollisionKind.GROUND, (4,), None),
        (CollisionKind.OBSTACLE, (0,), 0),
        (CollisionKind.PAIR, (2, 3), None),
    ]
    pair = result.events[2]
    assert pair.distance_m == pytest.approx(1.5)
    assert pair.position_ned_m == pytest.approx((0.75, 0.0, -100.0))
    assert all(e.time_s == 12.5 for e in result.events)
    assert all(0 < len(e.statustext) <= 50 for e in result.events)
    assert "vehicles 3 and 4" in pair.statustext


def test_boundaries() -> None:
    # Exactly the collision distance is not "closer than"; exactly the radius is outside.
    positions = np.array([[0.0, 0.0, -100.0], [2.0, 0.0, -100.0], [110.0, 0.0, -50.0]])
    assert judge(positions, WORLD, 0.0).events == ()
    positions[2] = (109.999, 0.0, -50.0)  # on the top face, just inside the radius
    assert [e.kind for e in judge(positions, WORLD, 0.0).events] == [CollisionKind.OBSTACLE]


def test_ongoing_collision_is_reported_once() -> None:
    positions = np.array([[0.0, 0.0, -100.0], [1.0, 0.0, -100.0]])
    first = judge(positions, WORLD, 0.0)
    assert len(first.events) == 1
    second = judge(positions + np.array([0.5, 0.0, 0.0]), WORLD, 0.1, first.ongoing)
    assert second.events == () and second.ongoing == first.ongoing
    apart_positions = np.array([[0.0, 0.0, -100.0], [1.0, 50.0, -100.0]])
    apart = judge(apart_positions, WORLD, 0.2, second.ongoing)
    assert apart.events == () and apart.ongoing == frozenset()
    again = judge(positions, WORLD, 0.3, apart.ongoing)
    assert len(again.events) == 1 and again.events[0].time_s == 0.3


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-20, -1)), max_size=12))
def test_pairs_match_brute_force(points: list[tuple[float, float, float]]) -> None:
    positions = np.array(points, dtype=float).reshape(-1, 3)
    world = World(HOME, (), 4.0)
    got = {e.aircraft for e in judge(positions, world, 0.0).events}
    want = {
        (i, j)
        for i in range(len(points))
        for j in range(i + 1, len(points))
        if np.linalg.norm(positions[i] - positions[j]) < 4.0
    }
    assert got == want


# --------------------------------------------------------------------------- fast paths
# Coordinates on a 1 m lattice half of the time, so distances of exactly the collision distance,
# exactly a radius and exactly a height (the boundaries) come up often.
coordinate = st.one_of(st.floats(-6.0, 6.0), st.integers(-6, 6).map(float))
height_down = st.one_of(st.floats(-7.0, 1.0), st.integers(-7, 1).map(float), st.just(-0.0))
fleets = st.lists(st.tuples(coordinate, coordinate, height_down), max_size=40)
cylinders = st.builds(
    Cylinder,
    north_m=st.integers(-4, 4).map(float),
    east_m=st.integers(-4, 4).map(float),
    radius_m=st.sampled_from([0.5, 1.0, 2.0, 3.0]),
    height_m=st.sampled_from([1.0, 3.0, 5.0]),
)


@settings(max_examples=300, deadline=None)
@given(points=fleets, limit=st.sampled_from([1.0, 2.0, 3.0]))
def test_direct_pair_test_equals_the_kd_tree_pairs(
    points: list[tuple[float, float, float]], limit: float
) -> None:
    array = np.array(points, dtype=float).reshape(-1, 3)
    direct = world_module._close_pairs_direct(points, limit)
    tree = world_module._close_pairs_tree(points, array, limit)
    assert direct == tree
    want = [
        (i, j)
        for i in range(len(points))
        for j in range(i + 1, len(points))
        if math.dist(points[i], points[j]) < limit
    ]
    assert [(i, j) for i, j, _ in direct] == want


@settings(max_examples=300, deadline=None)
@given(points=fleets, obstacles=st.lists(cylinders, max_size=3))
def test_small_fleet_path_equals_the_array_and_tree_path(
    points: list[tuple[float, float, float]], obstacles: list[Cylinder]
) -> None:
    world = World(HOME, tuple(obstacles), 2.0)
    small = points[: world_module.PAIR_TREE_MIN_AIRCRAFT - 1]
    fast = judge(small, world, 1.0)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(world_module, "PAIR_TREE_MIN_AIRCRAFT", 2)  # everything via NumPy + tree
        slow = judge(small, world, 1.0)
        large = judge(points, world, 1.0)
    assert fast == slow
    assert large == judge(np.array(points, dtype=float).reshape(-1, 3), world, 1.0)
    # And both are what the definitions say, boundaries included.
    ground = [i for i, p in enumerate(points) if p[2] >= 0.0]
    inside = [
        (i, k)
        for k, c in enumerate(obstacles)
        for i, (n, e, d) in enumerate(points)
        if math.hypot(n - c.north_m, e - c.east_m) < c.radius_m and 0.0 <= -d <= c.height_m
    ]
    pairs = [
        (i, j)
        for i in range(len(points))
        for j in range(i + 1, len(points))
        if math.dist(points[i], points[j]) < 2.0
    ]
    kinds = [(e.kind, e.aircraft, e.obstacle) for e in large.events]
    assert kinds == (
        [(CollisionKind.GROUND, (i,), None) for i in ground]
        + [(CollisionKind.OBSTACLE, (i,), k) for i, k in inside]
        + [(CollisionKind.PAIR, ij, None) for ij in pairs]
    )


def test_far_obstacles_and_plain_inputs() -> None:
    # Three aircraft far from both towers: nothing, whether passed as tuples, lists or an array.
    points = [(500.0, 500.0, -100.0), (530.0, 500.0, -100.0), (500.0, 530.0, -90.0)]
    for positions in (points, [list(p) for p in points], np.array(points)):
        assert judge(positions, WORLD, 0.0) == judge(points, WORLD, 0.0)
        assert judge(positions, WORLD, 0.0).events == ()
    # Integers and NaN take the NumPy route: converted, or rejected with the usual message.
    assert judge([(100, 5, -40)], WORLD, 0.0).events[0].kind is CollisionKind.OBSTACLE
    with pytest.raises(ValueError, match="finite"):
        judge([(0.0, 0.0, math.nan)], WORLD, 0.0)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        judge([(0.0, 0.0)], WORLD, 0.0)
