"""Mission files (.plan and QGC WPL 110) parse into MISSION_ITEM_INT rows; bad files say where."""

import json
import math
from pathlib import Path

import pytest

from mavwire.codec import mavlink
from tools.flight.mission_io import MissionFileError, load_mission_file

MISSION_FILES = Path(__file__).resolve().parents[1] / "mission_files"

WPL = """QGC WPL 110
# a comment line
0\t1\t3\t16\t0\t30\t0\t0\t47.402000\t8.550000\t80.000000\t1
1\t0\t3\t16\t0\t30\t0\t0\t47.403000\t8.551000\t90.000000\t1
2\t0\t2\t20\t0\t0\t0\t0\t0\t0\t0\t1
"""


def test_wpl_rows_become_items(tmp_path):
    path = tmp_path / "m.waypoints"
    path.write_text(WPL)
    plan = load_mission_file(path)
    assert [i.command for i in plan.mission] == [16, 16, 20]
    first = plan.mission[0]
    assert (first.x, first.y, first.z) == (474020000, 85500000, 80.0)
    assert (first.lat_deg, first.lon_deg) == pytest.approx((47.402, 8.55), abs=1e-12)
    # RTL is not positional: its x/y travel unscaled.
    assert plan.mission[2].x == 0
    assert plan.fence == () and plan.rally == ()


def test_shipped_plan_has_tower_fence():
    plan = load_mission_file(MISSION_FILES / "fw3_tower.plan")
    assert len(plan.mission) == 1 and plan.mission[0].command == 16
    assert math.isnan(plan.mission[0].param4)  # JSON null is NaN (unset yaw)
    (tower,) = plan.fence
    assert tower.command == mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION and tower.param1 == 30.0
    assert tower.z == 0.0  # a QGroundControl fence has no height: the scenario gives it


@pytest.mark.parametrize(
    ("mutate", "where"),
    [
        (lambda d: d["mission"]["items"][0].__setitem__("params", [0, 0, 0]), "params"),
        (lambda d: d["mission"]["items"][0]["params"].__setitem__(4, 123.0), "params[4:6]"),
        (lambda d: d["mission"]["items"][0].__setitem__("type", "ComplexItem"), ".type"),
        (lambda d: d["geoFence"]["circles"][0]["circle"].__setitem__("radius", -5), "radius"),
        (lambda d: d.__setitem__("fileType", "Nope"), "fileType"),
    ],
)
def test_bad_plan_names_the_field(tmp_path, mutate, where):
    doc = json.loads((MISSION_FILES / "fw3_tower.plan").read_text())
    mutate(doc)
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(doc))
    with pytest.raises(MissionFileError) as err:
        load_mission_file(path)
    assert str(path) in str(err.value) and where in str(err.value)


def test_bad_wpl_names_the_line(tmp_path):
    path = tmp_path / "bad.waypoints"
    path.write_text(WPL.replace("1\t0\t3\t16\t0\t30", "1\t0\t3\tsixteen\t0\t30"))
    with pytest.raises(MissionFileError, match=r"line 4"):
        load_mission_file(path)
    path.write_text("not a mission\n")
    with pytest.raises(MissionFileError, match=r"line 1"):
        load_mission_file(path)
