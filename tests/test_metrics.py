"""Tests of the standard run metrics on hand-built trajectories with known answers."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tools.report import metrics
from tools.simulation.fw_scenarios import Tower
from tools.simulation.inprocess import TrajectoryRecord, kinematic_record
from tools.simulation.scenario_file import PassCriteria

DT = 0.25


def _triangle(radius: float, phase: float = 0.0) -> np.ndarray:
    """Three points on a horizontal circle around the origin, 120° apart, shape (3, 3)."""
    ang = phase + np.radians([90.0, 210.0, 330.0])
    return np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(3)], axis=1)


def _formation_record(
    offsets_m: np.ndarray, r_star: float, towers: tuple[Tower, ...] = ()
) -> TrajectoryRecord:
    """Leader moving +x at 1 m/s; followers at leader + offsets (T, N, 3) or (N, 3)."""
    offsets_m = np.asarray(offsets_m, dtype=float)
    t = np.arange(offsets_m.shape[0] if offsets_m.ndim == 3 else 41) * DT
    leader = np.stack([t, np.zeros_like(t), np.zeros_like(t)], axis=1)
    if offsets_m.ndim == 2:
        offsets_m = np.broadcast_to(offsets_m, (t.size, *offsets_m.shape))
    pos = leader[:, None, :] + offsets_m
    vel = np.gradient(pos, t, axis=0)
    return kinematic_record(
        t,
        leader,
        np.gradient(leader, t, axis=0),
        pos,
        vel,
        towers=towers,
        goal_m=(8.0, 0.0, 0.0),
        goal_radius_m=0.5,
        formation_radius_m=r_star,
    )


def test_radius_error_is_zero_on_the_sphere_and_equals_a_common_radial_offset() -> None:
    on = _formation_record(_triangle(29.0), 29.0)
    np.testing.assert_allclose(metrics.radius_error_m(on), 0.0, atol=1e-12)
    off = _formation_record(_triangle(31.5), 29.0)
    np.testing.assert_allclose(metrics.radius_error_m(off), 2.5, atol=1e-12)


def test_side_spread_zero_for_equilateral_and_exact_for_a_345_triangle() -> None:
    eq = _formation_record(_triangle(10.0, phase=0.3), 10.0)
    np.testing.assert_allclose(metrics.side_spread(eq), 0.0, atol=1e-12)
    tri = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 4.0, 0.0]])
    rec = _formation_record(tri, 1.0)
    np.testing.assert_allclose(metrics.side_spread(rec), (5.0 - 3.0) / 4.0, atol=1e-12)
    assert metrics.summarize(rec)["min_pairwise_m"] == pytest.approx(3.0)


@pytest.mark.parametrize(
    ("point", "expected"),
    [
        ((5.0, 0.0, 0.0), 2.0),  # beside the wall, mid-height
        ((0.0, 0.0, 7.0), 3.0),  # above the top face
        ((6.0, 0.0, -8.0), 5.0),  # off the bottom rim: hypot(3, 4)
        ((1.0, 0.0, 0.0), -2.0),  # inside, nearest to the wall
        ((0.0, 0.5, 3.5), -0.5),  # inside, nearest to the top face
    ],
)
def test_cylinder_distance_pinned_cases(point: tuple[float, ...], expected: float) -> None:
    d = metrics.cylinder_distance_m(np.array(point), np.zeros(3), 3.0, 4.0)
    assert float(d) == pytest.approx(expected, abs=1e-12)


@given(
    st.floats(0.0, 2 * math.pi),
    st.floats(0.0, 50.0),
    st.floats(-3.9, 3.9),
    st.floats(0.0, 20.0),
)
def test_cylinder_distance_grows_one_for_one_moving_out_radially(
    azimuth: float, rho: float, z: float, step: float
) -> None:
    """Beside the wall (|z| < h) the distance is exactly radial: moving out by s adds s."""
    c = np.array([1.0, -2.0, 3.0])
    u = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
    near = c + rho * u + np.array([0.0, 0.0, z])
    far = near + step * u
    d_near = float(metrics.cylinder_distance_m(near, c, 3.0, 4.0))
    d_far = float(metrics.cylinder_distance_m(far, c, 3.0, 4.0))
    if rho >= 3.0:
        assert d_far - d_near == pytest.approx(step, abs=1e-9)
    assert d_far >= d_near - 1e-12


def test_time_to_goal_and_path_ratio_of_a_straight_flight() -> None:
    rec = _formation_record(_triangle(2.0), 2.0)
    # Centroid of the triangle is the leader; it reaches x = 7.5 (0.5 m from the goal) at 7.5 s.
    assert metrics.time_to_goal_s(rec) == pytest.approx(7.5)
    assert metrics.path_length_ratio(rec) == pytest.approx(1.0, abs=1e-9)
    far = dataclasses.replace(rec, goal_m=np.array([100.0, 0.0, 0.0]))
    assert metrics.time_to_goal_s(far) == math.inf


def test_path_ratio_of_a_detour_is_its_geometric_length_ratio() -> None:
    """A centroid going (0,0) → (4,3) → (8,0) has ratio 10/(8 − goal radius)."""
    t = np.arange(0, 11) * 1.0
    x = np.linspace(0.0, 8.0, 11)
    y = np.where(x <= 4.0, 0.75 * x, 0.75 * (8.0 - x))
    pos = np.stack([x, y, np.zeros_like(x)], axis=1)[:, None, :]
    rec = kinematic_record(
        t,
        pos[:, 0],
        np.zeros((11, 3)),
        pos,
        np.gradient(pos, t, axis=0),
        goal_m=(8.0, 0.0, 0.0),
        goal_radius_m=1e-3,
    )
    assert metrics.path_length_ratio(rec) == pytest.approx(10.0 / (8.0 - 1e-3))


def test_reformation_time_counts_from_the_last_exit_until_the_formation_holds() -> None:
    r_star = 10.0
    t = np.arange(81) * DT  # 0 … 20 s
    offsets = np.broadcast_to(_triangle(r_star), (t.size, 3, 3)).copy()
    offsets[t < 15.0, 0, 1] += 5.0  # follower 0 displaced until t = 15 s
    tower = Tower(
        center_m=(0.0, 100.0, 0.0),
        radius_m=1.0,
        half_height_m=1.0,
        semi_axis_h_m=2.0,
        semi_axis_v_m=2.0,
    )
    rec = _formation_record(offsets, r_star, towers=(tower,))
    # Follower 2 enters the tower's region only between t = 5 s and 10 s.
    pos = rec.pos_m.copy()
    inside = (t >= 5.0) & (t < 10.0)
    pos[inside, 2, :] = np.array([0.0, 100.5, 0.0])
    rec = dataclasses.replace(rec, pos_m=pos)
    # Follower 2 is far from its slot while inside: the formation holds from 15 s on.
    assert metrics.reformation_time_s(rec) == pytest.approx(15.0 - 10.0)
    assert metrics.settle_time_s(rec, 0.1, 0.1) == pytest.approx(15.0)


def test_reformation_is_zero_when_never_disturbed_and_inf_when_never_restored() -> None:
    rec = _formation_record(_triangle(10.0), 10.0)
    assert metrics.reformation_time_s(rec) == 0.0
    broken = _formation_record(_triangle(20.0), 10.0)
    assert metrics.reformation_time_s(broken) == math.inf


def test_envelope_violation_time_is_the_time_any_aircraft_is_out() -> None:
    rec = _formation_record(_triangle(10.0), 10.0)
    n_t = rec.time_s.size
    airspeed = np.full((n_t, 3), 18.0)
    airspeed[8:12, 1] = 13.0  # 4 samples below 14 m/s
    airspeed[15:17, 2] = 24.6  # 2 samples above 24 m/s
    bank = np.zeros((n_t, 3))
    bank[20:22, 0] = math.radians(45.5)  # within the 1° margin: no violation
    bank[30:33, 2] = -math.radians(46.5)  # 3 samples beyond it
    load = np.ones((n_t, 3))
    load[0, 0] = 2.1
    rec = dataclasses.replace(
        rec,
        airspeed_m_s=airspeed,
        bank_rad=bank,
        load_factor=load,
        airspeed_min_m_s=14.0,
        airspeed_max_m_s=24.0,
        bank_max_rad=math.radians(45.0),
        load_factor_max=2.0,
    )
    out = metrics.envelope_violation_s(rec)
    assert out == {
        "airspeed_below_min_s": pytest.approx(4 * DT),
        "airspeed_above_max_s": pytest.approx(2 * DT),
        "bank_over_max_s": pytest.approx(3 * DT),
        "load_over_max_s": pytest.approx(1 * DT),
    }
    assert metrics.summarize(rec)["success"] is False


def test_point_mass_record_has_no_envelope_violation() -> None:
    rec = _formation_record(_triangle(10.0), 10.0)
    assert all(v == 0.0 for v in metrics.envelope_violation_s(rec).values())


def test_chatter_counts_heading_rate_sign_changes_only_inside_regions() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    # Heading oscillates with period 4 s: the rate changes sign every 2 s.
    heading = 0.3 * np.sin(2 * np.pi * t / 4.0)
    vel = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(t)], axis=1)[:, None, :]
    pos = np.cumsum(vel, axis=0) * 0.01
    y_region = np.where((t >= 3.0) & (t < 11.0), 0.0, 1000.0)  # region visited 3–11 s
    pos[:, 0, 1] += y_region
    tower = Tower(
        center_m=(0.0, 0.0, 0.0),
        radius_m=1.0,
        half_height_m=1.0,
        semi_axis_h_m=500.0,
        semi_axis_v_m=500.0,
    )
    rec = kinematic_record(t, pos[:, 0], vel[:, 0], pos, vel, towers=(tower,))
    # Rate extrema... sign changes of cos(2πt/4) at t = 1, 3, 5, 7, 9, 11, …: inside (3, 11)
    # the changes at 5, 7, 9 count; 3 and 11 are on the boundary of the stay.
    assert metrics.chatter_index(rec) == 3


def test_record_round_trips_through_npz(tmp_path) -> None:
    rec = _formation_record(_triangle(10.0), 10.0)
    rec = dataclasses.replace(
        rec,
        event_time_s=np.array([1.5]),
        event_kind=np.array(["pair"]),
        event_aircraft=np.array([0]),
        event_other=np.array([2]),
    )
    path = tmp_path / "run.npz"
    rec.save_npz(path)
    back = TrajectoryRecord.load_npz(path)
    for f in dataclasses.fields(TrajectoryRecord):
        np.testing.assert_array_equal(getattr(back, f.name), getattr(rec, f.name))
    assert metrics.summarize(back)["collisions"] == 1
    assert metrics.summarize(back)["success"] is False


def test_summary_of_a_clean_straight_flight() -> None:
    rec = _formation_record(_triangle(10.0), 10.0)
    out = metrics.summarize(rec)
    assert out["success"] is True
    assert out["formation_rms_m"] == pytest.approx(0.0, abs=1e-12)
    assert out["min_clearance_m"] == math.inf
    assert out["settle_time_s"] == 0.0
    assert out["min_pairwise_m"] == pytest.approx(10.0 * math.sqrt(3.0))


def test_orbit_radius_error_of_a_centroid_on_an_offset_circle() -> None:
    """A formation whose centroid circles (5, 0) at 10 m: error vs (0, 0) spans ±5 m."""
    t = np.linspace(0.0, 2 * np.pi, 721)
    centre = np.stack([5.0 + 10.0 * np.cos(t), 10.0 * np.sin(t), np.zeros_like(t)], axis=1)
    pos = centre[:, None, :] + _triangle(3.0)[None]
    rec = kinematic_record(
        t, centre, np.gradient(centre, t, axis=0), pos, np.gradient(pos, t, axis=0)
    )
    on = metrics.orbit_radius_error_m(rec, np.array([5.0, 0.0, 0.0]), 10.0)
    np.testing.assert_allclose(on, 0.0, atol=1e-9)
    off = metrics.orbit_radius_error_m(rec, np.zeros(3), 10.0)
    assert off.max() == pytest.approx(5.0, abs=1e-6)
    assert off.min() == pytest.approx(-5.0, abs=1e-3)


@given(
    st.floats(-1e3, 1e3),
    st.floats(-1e3, 1e3),
    st.floats(-1e3, 1e3),
    st.floats(0.0, 2 * math.pi),
    st.permutations([0, 1, 2]),
)
def test_formation_metrics_ignore_translation_yaw_and_follower_order(
    dx: float, dy: float, dz: float, yaw: float, order: list[int]
) -> None:
    """e_R, e_S, pair and obstacle distances do not change when the whole run is moved,
    turned about the vertical or the followers are relabelled."""
    rng = np.random.default_rng(7)
    offsets = _triangle(10.0)[None] + rng.normal(scale=2.0, size=(41, 3, 3))
    tower = Tower(
        center_m=(5.0, 30.0, 0.0),
        radius_m=3.0,
        half_height_m=4.0,
        semi_axis_h_m=25.0,
        semi_axis_v_m=30.0,
    )
    rec = _formation_record(offsets, 10.0, towers=(tower,))
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    shift = np.array([dx, dy, dz])

    def move(p: np.ndarray) -> np.ndarray:
        return p @ rot.T + shift

    moved = dataclasses.replace(
        rec,
        pos_m=move(rec.pos_m)[:, order],
        leader_pos_m=move(rec.leader_pos_m),
        obstacle_center_m=move(rec.obstacle_center_m),
        goal_m=move(rec.goal_m),
    )
    np.testing.assert_allclose(
        metrics.radius_error_m(moved), metrics.radius_error_m(rec), atol=1e-9
    )
    np.testing.assert_allclose(metrics.side_spread(moved), metrics.side_spread(rec), atol=1e-9)
    np.testing.assert_allclose(
        np.sort(metrics.pairwise_distances_m(moved), axis=1),
        np.sort(metrics.pairwise_distances_m(rec), axis=1),
        atol=1e-9,
    )
    np.testing.assert_allclose(
        metrics.obstacle_distances_m(moved)[:, :, 0],
        metrics.obstacle_distances_m(rec)[:, order, 0],
        atol=1e-9,
    )


def test_the_goal_is_reached_only_when_every_follower_is_near_it() -> None:
    """The leader at the goal with one follower trailing its slot by more than 2 R* the whole
    flight: "goal reached" is refused, naming the follower's distance; on its slot it passes."""
    criteria = PassCriteria(goal_reached=True)
    at_goal = np.array([10.0, 0.0, 0.0])  # where the leader ends
    on_slots = dataclasses.replace(_formation_record(_triangle(1.0), 1.0), goal_m=at_goal)
    summary = metrics.summarize(on_slots) | {"goal_reached": True}
    assert metrics.failed_criteria(summary, criteria) == []
    offsets = np.broadcast_to(_triangle(1.0), (41, 3, 3)).copy()
    offsets[:, 0, 0] -= 4.5  # follower 0 trails its slot all along: > 2 R* + goal radius
    left_behind = dataclasses.replace(_formation_record(offsets, 1.0), goal_m=at_goal)
    summary = metrics.summarize(left_behind) | {"goal_reached": True}
    (failure,) = metrics.failed_criteria(summary, criteria)
    assert failure.startswith("a follower") and "> 2.5 m" in failure
