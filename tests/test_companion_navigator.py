"""The companion's mission logic (companion.navigator): waypoints, loiter, time limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.geo import Home, enu_to_lla
from companion.law.params import LeaderModel, fixed_wing_scale, paper_scale
from companion.loiter import LoiterEnd, LoiterOrbit
from companion.navigator import (
    EndReason,
    Navigator,
    NavigatorParams,
    acceptance_radii,
    navigator_from_items,
)
from companion.services.mission import TargetPath
from mavwire.mission_items import MissionItem, deg_e7

HOME = Home(47.397742, 8.545594, 488.0)
NAN = math.nan

coords = st.floats(-3000.0, 3000.0)
points = st.tuples(coords, coords, st.floats(50.0, 300.0))
paths = st.lists(points, min_size=1, max_size=6)


def _path(pts, radii=None, loiter: LoiterOrbit | None = None) -> TargetPath:
    pts = np.array(pts, dtype=float).reshape(-1, 3)
    given_radii = np.full(len(pts), NAN) if radii is None else np.array(radii, dtype=float)
    return TargetPath(points_m=pts, accept_radius_m=given_radii, loiter=loiter)


def _orbit(end: LoiterEnd, amount: float, center=(1000.0, 0.0, 100.0), clockwise=False):
    return LoiterOrbit(center, 100.0, clockwise, end, amount)


def _around(orbit: LoiterOrbit, angle_rad: float, r_m: float | None = None) -> np.ndarray:
    r = orbit.radius_m if r_m is None else r_m
    cx, cy, cz = orbit.center_m
    return np.array([cx + r * math.cos(angle_rad), cy + r * math.sin(angle_rad), cz])


# --------------------------------------------------------------------------- acceptance radii


@pytest.mark.parametrize(
    ("params", "item_radii", "expected"),
    [
        # the item's own radius, else the default (NAV_ACC_RAD), the goal's always the goal radius
        (NavigatorParams(30.0, default_accept_radius_m=10.0), [5.0, NAN, NAN], [5.0, 10.0, 30.0]),
        # no default: the goal radius stands in
        (NavigatorParams(25.0), [NAN, NAN], [25.0, 25.0]),
        # one configured radius wins over the items'
        (NavigatorParams(30.0, accept_radius_m=50.0), [5.0, 7.0, 9.0], [50.0, 50.0, 30.0]),
        # a fixed-wing leader: never below 1.1 × its turn radius, except the goal
        (NavigatorParams(30.0, turn_radius_min_m=60.0), [5.0, 100.0, NAN], [66.0, 100.0, 30.0]),
    ],
)
def test_acceptance_radius_rule(params, item_radii, expected) -> None:
    path = _path([(float(k), 0.0, 100.0) for k in range(len(item_radii))], item_radii)
    np.testing.assert_allclose(acceptance_radii(path, params), expected)


def test_params_for_a_law_take_the_leader_turn_radius_only_for_a_fixed_wing() -> None:
    fixed = fixed_wing_scale()
    assert fixed.leader.model is LeaderModel.FIXED_WING
    params = NavigatorParams.for_law(fixed, goal_radius_m=30.0, time_limit_s=60.0)
    assert params.turn_radius_min_m == fixed.leader.turn_radius_min_m > 0.0
    assert (params.goal_radius_m, params.time_limit_s) == (30.0, 60.0)
    paper = paper_scale()
    assert paper.leader.model is not LeaderModel.FIXED_WING
    assert NavigatorParams.for_law(paper, goal_radius_m=1.0).turn_radius_min_m == 0.0


def test_unusable_params_and_an_empty_plan_are_refused() -> None:
    with pytest.raises(ValueError, match="goal_radius_m"):
        NavigatorParams(goal_radius_m=math.nan)
    with pytest.raises(ValueError, match="turn_radius_min_m"):
        NavigatorParams(turn_radius_min_m=-1.0)
    with pytest.raises(ValueError, match="no waypoint"):
        Navigator(_path([]), NavigatorParams())


# --------------------------------------------------------------------------- waypoints


@given(paths, st.lists(points, max_size=40), st.floats(1.0, 200.0))
def test_waypoint_index_never_decreases_and_the_target_is_its_waypoint(pts, leader, radius):
    nav = Navigator(_path(pts), NavigatorParams(goal_radius_m=radius))
    last = nav.waypoint
    for k, pos in enumerate(leader):
        step = nav.update(pos, 0.02 * k)
        assert last <= step.waypoint == nav.waypoint < len(pts)
        np.testing.assert_array_equal(step.target_m, nav.points_m[step.waypoint])
        last = step.waypoint
        assert nav.done == step.done and nav.reason is step.reason
        if step.done:
            assert step.reason is EndReason.GOAL and step.reached == len(pts) - 1
            break


@given(paths, st.floats(0.0, 0.99))
def test_a_leader_flying_through_every_waypoint_reaches_each_in_order(pts, fraction):
    """The leader passes each waypoint within ``fraction`` of its radius: all are accepted in
    order, one per cycle, and accepting the last is the goal."""
    nav = Navigator(_path(pts), NavigatorParams(goal_radius_m=30.0, default_accept_radius_m=20.0))
    reached = []
    step = None
    for k in range(len(pts)):
        radius = nav.accept_radius_m[nav.waypoint]
        pos = nav.points_m[nav.waypoint] + np.array([fraction * radius, 0.0, 0.0])
        step = nav.update(pos, float(k))
        reached.append(step.reached)
    assert reached == list(range(len(pts)))
    assert step is not None and step.done and step.reason is EndReason.GOAL


def test_a_leader_outside_the_radius_is_not_accepted_and_the_time_limit_ends_the_flight() -> None:
    nav = Navigator(_path([(500.0, 0.0, 100.0)]), NavigatorParams(30.0, time_limit_s=10.0))
    step = nav.update((0.0, 0.0, 100.0), 9.98)
    assert not step.done and step.reached is None and step.distance_m == pytest.approx(500.0)
    step = nav.update((0.0, 0.0, 100.0), 10.0)
    assert step.reason is EndReason.TIME_LIMIT and step.waypoint == 0


def test_the_goal_wins_over_the_time_limit_in_the_same_cycle() -> None:
    nav = Navigator(_path([(0.0, 0.0, 100.0)]), NavigatorParams(30.0, time_limit_s=1.0))
    assert nav.update((0.0, 0.0, 100.0), 1.0).reason is EndReason.GOAL


def test_the_navigator_keeps_the_first_reason_the_mission_ended_for() -> None:
    nav = Navigator(_path([(0.0, 0.0, 100.0)]), NavigatorParams(30.0, time_limit_s=1.0))
    assert not nav.done and nav.reason is None
    assert nav.update((0.0, 0.0, 100.0), 1.0).reason is EndReason.GOAL
    assert nav.done and nav.reason is EndReason.GOAL
    assert nav.update((500.0, 0.0, 100.0), 2.0).reason is EndReason.TIME_LIMIT
    assert nav.reason is EndReason.GOAL


# --------------------------------------------------------------------------- loiter


def test_the_loiter_begins_at_the_last_point_and_aims_at_the_carrot() -> None:
    orbit = _orbit(LoiterEnd.UNLIMITED, 0.0)
    nav = Navigator(_path([(500.0, 0.0, 100.0), orbit.center_m], loiter=orbit), NavigatorParams())
    leader = np.array([0.0, 0.0, 100.0])
    np.testing.assert_array_equal(nav.target_m(leader), [500.0, 0.0, 100.0])
    step = nav.update((500.0, 0.0, 100.0), 1.0)  # waypoint 0 reached: the loiter is next
    assert step.reached == 0 and step.waypoint == 1 and step.loiter is None
    np.testing.assert_array_equal(step.target_m, orbit.carrot_m((500.0, 0.0, 100.0)))
    # Loiter cycles count progress; reaching the centre is no goal.
    step = nav.update(orbit.center_m, 2.0)
    assert step.loiter is not None and step.reached is None and not step.done


@pytest.mark.parametrize("clockwise", [False, True])
@given(turns=st.floats(0.2, 3.0))
def test_loiter_turns_are_counted_and_end_the_mission_at_the_amount(clockwise, turns) -> None:
    orbit = _orbit(LoiterEnd.TURNS, turns, clockwise=clockwise)
    nav = Navigator(_path([orbit.center_m], loiter=orbit), NavigatorParams(goal_radius_m=10.0))
    sign = -1.0 if clockwise else 1.0
    dt_s, omega = 0.02, sign * 1.0  # rad/s about the centre
    step = nav.update(_around(orbit, 0.0, 150.0), 0.0)  # far off the circle: not captured
    assert step.loiter is not None and step.loiter.captured_s is None and not step.captured
    step = nav.update(_around(orbit, 0.0), dt_s)
    assert step.captured and step.loiter is not None and step.loiter.captured_s == dt_s
    k = 1
    while not step.done:
        k += 1
        step = nav.update(_around(orbit, omega * dt_s * (k - 1)), k * dt_s)
        assert step.loiter is not None and not step.captured
        assert k < 100_000
    assert step.reason is EndReason.LOITER_FLOWN
    flown = step.loiter.turns
    assert turns <= flown <= turns + abs(omega) * dt_s / (2 * math.pi) + 1e-9


def test_loiter_time_ends_its_seconds_after_the_capture_and_unlimited_goes_on() -> None:
    timed = _orbit(LoiterEnd.TIME, 5.0)
    nav = Navigator(_path([timed.center_m], loiter=timed), NavigatorParams(goal_radius_m=10.0))
    assert nav.update(_around(timed, 0.0, 200.0), 1.0).loiter.captured_s is None
    assert nav.update(_around(timed, 0.0), 2.0).captured
    assert not nav.update(_around(timed, 0.1), 6.98).done
    assert nav.update(_around(timed, 0.2), 7.0).reason is EndReason.LOITER_FLOWN

    unlimited = _orbit(LoiterEnd.UNLIMITED, 0.0)
    params = NavigatorParams(goal_radius_m=10.0, time_limit_s=100.0)
    nav = Navigator(_path([unlimited.center_m], loiter=unlimited), params)
    for k in range(1000):
        assert not nav.update(_around(unlimited, 0.05 * k), 0.05 * k).done
    assert nav.update(_around(unlimited, 0.0), 100.0).reason is EndReason.TIME_LIMIT


# --------------------------------------------------------------------------- mission items


def _item(
    command: int, frame: int, lat: float, lon: float, alt: float, **params: float
) -> MissionItem:
    """A mission item at a position, as a mission file or a download gives it."""
    values = {"param1": 0.0, "param2": 0.0, "param3": 0.0, "param4": NAN} | params
    return MissionItem(0, frame, command, 0, 1, x=deg_e7(lat), y=deg_e7(lon), z=alt, **values)


def _lla(east: float, north: float, up: float) -> tuple[float, float, float]:
    lat, lon, alt = enu_to_lla(np.array([east, north, up]), HOME)
    return float(lat), float(lon), float(alt)


def test_a_navigator_from_mission_items_reads_them_as_the_companion_reads_a_download() -> None:
    wp = _item(16, 3, *_lla(400.0, 0.0, 100.0), param2=12.0)
    takeoff = _item(22, 3, *_lla(0.0, 0.0, 50.0))  # skipped: the formation flies airborne
    loiter = _item(18, 3, *_lla(1000.0, 250.0, 100.0), param1=2.0, param3=-100.0)
    after = _item(16, 3, *_lla(0.0, 0.0, 100.0))  # after the loiter: not flown
    nav = navigator_from_items([takeoff, wp, loiter, after], HOME, NavigatorParams())
    # x/y are degrees × 1e7 on the wire: 1e-7° is about 1.1 cm
    np.testing.assert_allclose(
        nav.points_m, [[400.0, 0.0, 100.0], [1000.0, 250.0, 100.0]], atol=0.012
    )
    np.testing.assert_allclose(nav.accept_radius_m, [12.0, 30.0])
    assert nav.orbit is not None
    assert (nav.orbit.end, nav.orbit.amount, nav.orbit.radius_m) == (LoiterEnd.TURNS, 2.0, 100.0)
    assert not nav.orbit.clockwise


def test_mission_items_the_companion_would_refuse_are_refused() -> None:
    with pytest.raises(ValueError, match="no waypoint"):
        navigator_from_items([_item(22, 3, *_lla(0.0, 0.0, 50.0))], HOME, NavigatorParams())
    with pytest.raises(ValueError, match="has no altitude"):
        navigator_from_items([_item(16, 2, *_lla(0.0, 0.0, 50.0))], HOME, NavigatorParams())


def test_an_in_process_leader_flies_a_plan_of_plain_items_to_its_end() -> None:
    """The loop of the module docstring, driven by a point-mass leader instead of the law: it
    flies both waypoints, captures the loiter circle and ends after the loiter's turns."""
    items = [
        _item(16, 3, *_lla(400.0, 0.0, 100.0)),
        _item(16, 3, *_lla(400.0, 400.0, 100.0)),
        _item(18, 3, *_lla(0.0, 400.0, 100.0), param1=1.0, param3=150.0),
    ]
    nav = navigator_from_items(items, HOME, NavigatorParams(goal_radius_m=10.0))
    pos, speed_m_s, dt_s = np.array([0.0, 0.0, 100.0]), 20.0, 0.1
    target, flight_s, reached, captured = nav.target_m(pos), 0.0, [], []
    while not nav.done:
        assert flight_s < 600.0
        offset = target - pos
        pos = pos + offset * min(1.0, speed_m_s * dt_s / float(np.linalg.norm(offset)))
        step = nav.update(pos, flight_s)
        reached += [] if step.reached is None else [step.reached]
        captured += [flight_s] if step.captured else []
        target, flight_s = step.target_m, flight_s + dt_s
    assert reached == [0, 1] and len(captured) == 1
    assert nav.reason is EndReason.LOITER_FLOWN and nav.progress.turns >= 1.0
