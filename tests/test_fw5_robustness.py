"""FW-5 beyond its one geometry: the loiter-next-to-a-tower family (``fw_scenarios.write_fw5``).

The fast tests check the family's geometry and the sweep tool's pure parts. The slow test flies
a handful of geometries with the law's fixed-wing preset (``fixed_wing_scale``: directional
safety level, mode switch margin 0.35) and asserts the FW-5 criteria: orbit RMS of the
formation centroid ≤ 5 m over the two judged laps, clearance to the solid tower ≥ 10 m,
follower pairs ≥ 15 m apart, envelope kept, no collision.

Only geometries the preset passes are asserted. The sweep (``python -m
tools.simulation.fw5_sweep``) finds
others that it fails, among them (bearing°, gap to the orbit m, tower radius m):
(45, 40, 30) clearance 8.3 m; (0, 40, 20) clearance 9.5 m; (315, 40, 20) clearance 2.2 m;
(270, 40, 30) orbit RMS 6.2 m; (225, 40, 30) orbit RMS 6.1 m; (315, 30, 30) a follower hits
the tower; (270, 30, 30) orbit RMS 19 m; and every tower inside the orbit (gap −30 or −40 m:
orbit RMS 6.7–12.6 m).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tools.report import metrics
from tools.simulation import fw5_sweep as sweep
from tools.simulation import fw_scenarios as fw

_ORBIT_M = fw.FW5_ORBIT_RADIUS_M


def _surface_gap_m(scenario: fw.LoiterScenario) -> float:
    """Signed gap from the orbit to the tower's surface, outward positive (for one tower)."""
    axis = math.dist(scenario.center_m[:2], scenario.tower.center_m[:2])
    if axis > _ORBIT_M:
        return axis - scenario.tower.radius_m - _ORBIT_M
    return axis + scenario.tower.radius_m - _ORBIT_M


def test_default_family_member_is_the_suite_fw5() -> None:
    """fw5() with no arguments is the suite's scenario: tower due east, 40 m gap, r = 30 m."""
    sc = fw.fw5()
    assert sc.tower.center_m == (1350.0, 0.0, fw.ALTITUDE_M)
    assert (sc.tower.radius_m, sc.tower.half_height_m) == (30.0, 100.0)
    # The influence region the law sizes by reaction distance (not the suite sketch's 110 m).
    assert sc.tower.semi_axis_h_m == pytest.approx(122.1, abs=0.1)
    assert sc.tower.semi_axis_v_m == pytest.approx(207.8, abs=0.1)
    assert sc.start_m == (800.0, 0.0, fw.ALTITUDE_M)
    assert sc.center_m == (1200.0, 0.0, fw.ALTITUDE_M) and sc.radius_m == 80.0
    assert _surface_gap_m(sc) == pytest.approx(40.0)


@given(
    bearing=st.floats(-720.0, 720.0),
    gap=st.floats(1.0, 200.0),
    radius=st.floats(1.0, 60.0),
    inside=st.booleans(),
)
def test_family_puts_the_tower_surface_at_the_requested_gap(
    bearing: float, gap: float, radius: float, inside: bool
) -> None:
    """For any bearing, the tower's surface is |offset| from the orbit, on the requested side."""
    offset = -gap if inside else gap
    if inside and gap + radius > _ORBIT_M:
        with pytest.raises(ValueError, match="cannot stand"):
            fw.fw5(bearing, offset, radius)
        return
    sc = fw.fw5(bearing, offset, radius)
    assert _surface_gap_m(sc) == pytest.approx(offset, abs=1e-9)
    rel = np.subtract(sc.tower.center_m, sc.center_m)
    assert rel[2] == 0.0
    if np.hypot(rel[0], rel[1]) > 1e-3:  # a concentric tower has no bearing
        direction = math.degrees(math.atan2(rel[1], rel[0]))
        assert abs((direction - bearing + 180.0) % 360.0 - 180.0) < 1e-6
    # The tower stands on the ground, so the emulator's world can hold it.
    assert sc.tower.center_m[2] - sc.tower.half_height_m == 0.0


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((math.nan, 40.0, 30.0), "finite"),
        ((0.0, math.inf, 30.0), "finite"),
        ((0.0, 40.0, 0.0), "radius"),
        ((0.0, 40.0, -5.0), "radius"),
        ((0.0, 0.0, 30.0), "on the orbit"),
        ((0.0, -60.0, 30.0), "cannot stand"),
    ],
)
def test_family_refuses_impossible_geometry(args: tuple[float, float, float], match: str) -> None:
    """NaN/inf, a non-positive radius, a tower on the orbit or one that cannot fit inside."""
    with pytest.raises(ValueError, match=match):
        fw.fw5(*args)


def test_side_switches_counts_changes_between_rotations_only() -> None:
    """Entering (0 → cw) and leaving (cw → 0) are not switches; cw → ccw is, per follower."""
    cw, ccw = 1, 2
    mode = np.array([[0, 0], [cw, ccw], [ccw, ccw], [ccw, 0], [0, cw], [cw, ccw]])
    assert sweep.side_switches(mode) == 2


def test_sweep_command_line_refuses_bad_values() -> None:
    """NaN offsets and negative margins are argparse errors (exit 2), not crashes."""
    for argv in (["--offsets", "nan"], ["--margins", "-0.1"], ["--workers", "0"]):
        with pytest.raises(SystemExit) as exc:
            sweep.parse_args(argv)
        assert exc.value.code == 2
    args = sweep.parse_args(["--margins", "0.2,inf", "--directional", "both"])
    assert args.margins == (0.2, math.inf)


def test_loiter_criteria_name_each_failure() -> None:
    """Each FW-5 criterion is judged on its own threshold and reported with its value."""
    sc = fw.fw5()
    good = {
        "min_clearance_m": 12.0,
        "min_pairwise_m": 20.0,
        "airspeed_below_min_s": 0.0,
        "airspeed_above_max_s": 0.0,
        "bank_over_max_s": 0.0,
        "load_over_max_s": 0.0,
        "collisions": 0,
        "time_to_goal_s": 30.0,
        "orbit_rms_m": 4.9,
    }
    assert metrics.failed_criteria(good, sc.criteria) == []
    bad = dict(good, min_clearance_m=9.0, collisions=1, orbit_rms_m=5.1)
    failures = metrics.failed_criteria(bad, sc.criteria)
    assert [f.split()[0] for f in failures] == ["orbit", "min", "1"]
    assert "9.00 m < 10.0 m" in failures[1]
    assert metrics.failed_criteria(dict(good, orbit_rms_m=math.nan), sc.criteria) != []


PASSING_TODAY = [
    sweep.Fw5Case(bearing_deg=90.0, offset_m=40.0),
    sweep.Fw5Case(bearing_deg=180.0, offset_m=40.0),
    sweep.Fw5Case(bearing_deg=315.0, offset_m=40.0),
    sweep.Fw5Case(bearing_deg=0.0, offset_m=40.0, radius_m=40.0),
    sweep.Fw5Case(bearing_deg=0.0, offset_m=60.0),
    sweep.Fw5Case(bearing_deg=90.0, offset_m=60.0),
    sweep.Fw5Case(bearing_deg=180.0, offset_m=60.0),
    sweep.Fw5Case(bearing_deg=270.0, offset_m=60.0),
]


@pytest.mark.slow
@pytest.mark.parametrize("case", PASSING_TODAY, ids=lambda c: c.label())
def test_fixed_wing_preset_flies_fw5_at_other_tower_geometries(case: sweep.Fw5Case) -> None:
    """The preset meets every FW-5 criterion for towers at other bearings, gaps and radii.

    Assumed: the realistic airframe (inner-loop lags on), start 400 m west of the loiter
    centre heading east, 40 s capture then two laps judged; towers 200 m tall.
    """
    preset = sweep.Fw5Case(case.bearing_deg, case.offset_m, case.radius_m)
    assert case == preset  # the preset's avoidance options
    record = sweep.fly_case(case)
    result = sweep.judge(record, case)
    assert result.failures == ()
    # The tower mattered: some follower entered its influence region and rotated round it.
    assert np.any(record.mode != 0)
