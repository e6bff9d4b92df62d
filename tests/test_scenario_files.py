"""Every scenario file of mission_files/ flown and judged by its own ``[criteria]``.

One parametrised test per file flies it in process (``python -m tools.sim``: the companion's law
and navigator driving the emulator's simulation core without sockets); the slow twin flies it
over UDP with both programs (``python -m tools.fly``); both read the criteria back from the same
summary. The other tests check that the file is the
one source of its world: a fence that disagrees with ``[[obstacles]]`` and a table no program
owns are refused with exit status 2 by every program.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from companion.__main__ import main as companion_main
from fake_autopilot.__main__ import main as emulator_main
from mavwire.exit_codes import ExitCode
from tests.processes import run_module
from tools.fly import main as fly_main
from tools.sim import main as sim_main
from tools.simulation.scenario_file import (
    ScenarioFileError,
    in_process_scenario,
    load_scenario_file,
)

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "mission_files"
SCENARIOS = sorted(p for p in MISSIONS.glob("*.toml") if "mission" in tomllib.loads(p.read_text()))
"""The flight scenarios: every file with a mission (``default.toml`` is the emulator's world)."""


def _ids(path: Path) -> str:
    return path.stem


def test_every_scenario_file_but_the_emulator_default_has_a_mission() -> None:
    assert {p.name for p in MISSIONS.glob("*.toml")} - {p.name for p in SCENARIOS} == {
        "default.toml"
    }
    assert len(SCENARIOS) >= 4


@pytest.mark.parametrize("path", SCENARIOS, ids=_ids)
def test_scenario_file_flown_in_process_meets_its_criteria(path: Path, tmp_path: Path) -> None:
    """``python -m tools.sim``: the file's aircraft, obstacles, plan and gains, flown through the
    companion's law and navigator without sockets, judged by its criteria as the launcher is."""
    code = sim_main([str(path), "--out", str(tmp_path), "--quiet", "--no-plots"])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["criteria_failed"] == [] and summary["success"]
    assert code == ExitCode.OK


@pytest.mark.slow
@pytest.mark.parametrize("path", SCENARIOS, ids=_ids)
def test_scenario_file_flown_over_udp_meets_its_criteria(path: Path, tmp_path: Path) -> None:
    """The same file through the launcher: emulator and companion processes, lockstep."""
    out = tmp_path / "run"
    proc = run_module(
        "tools.fly", str(path), "--out", str(out), "--quiet", "--no-plots", timeout_s=900
    )
    assert proc.returncode == ExitCode.OK, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["criteria_failed"] == [] and summary["success"]


def _copy(tmp_path: Path, name: str, plan: dict | None = None, text: str | None = None) -> Path:
    """A copy of a suite file (and of its plan, optionally changed) in ``tmp_path``."""
    source = MISSIONS / name
    doc = tomllib.loads(source.read_text())
    plan_name = doc["mission"]["plan"]
    plan_doc = plan or json.loads((MISSIONS / plan_name).read_text())
    (tmp_path / plan_name).write_text(json.dumps(plan_doc))
    path = tmp_path / name
    path.write_text(source.read_text() if text is None else text)
    return path


def test_a_fence_moved_in_the_plan_is_refused_naming_both_files(tmp_path: Path, capsys) -> None:
    """Moving the tower's circle in QGroundControl without moving [[obstacles]]: exit 2."""
    plan = json.loads((MISSIONS / "fw3_tower.plan").read_text())
    plan["geoFence"]["circles"][0]["circle"]["center"][1] += 0.001  # about 75 m east
    path = _copy(tmp_path, "fw3_tower.toml", plan=plan)
    with pytest.raises(ScenarioFileError, match="exclusion circle 0"):
        load_scenario_file(path)
    assert fly_main([str(path), "--out", str(tmp_path / "run"), "--quiet"]) == ExitCode.USAGE
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "fw3_tower.plan" in err and str(path) in err and "east 775" in err


def test_an_obstacle_without_its_circle_in_a_fenced_plan_is_refused(tmp_path: Path) -> None:
    text = (MISSIONS / "fw3_tower.toml").read_text()
    text += "\n[[obstacles]]\nnorth_m = 300.0\neast_m = 1000.0\nradius_m = 20.0\nheight_m = 150.0\n"
    path = _copy(tmp_path, "fw3_tower.toml", text=text)
    with pytest.raises(ScenarioFileError, match=r"obstacles\[1\].*has no exclusion circle") as err:
        load_scenario_file(path)
    assert str(path) in str(err.value) and str(tmp_path / "fw3_tower.plan") in str(err.value)


def test_the_uploaded_fence_is_the_obstacles_with_their_heights() -> None:
    """One exclusion circle per obstacle, at its axis, its radius, its height as altitude."""
    scenario_file = load_scenario_file(MISSIONS / "fw5_loiter.toml")
    (obstacle,) = scenario_file.emulator.world.obstacles
    (item,) = scenario_file.plan.fence
    assert (item.param1, item.z) == (obstacle.radius_m, obstacle.height_m)
    tower = in_process_scenario(scenario_file).tower
    assert tower.center_m == (obstacle.east_m, obstacle.north_m, obstacle.height_m / 2.0)


@pytest.mark.parametrize(
    ("criteria", "where"),
    [
        ("[formaton]\nr_a_m = 22.0\n\n[criteria]\n", "formaton"),
        ("[criteria]\nclearance_m = 3.0\n", "clearance_m"),
    ],
)
def test_unknown_tables_and_keys_exit_2_in_every_program(
    tmp_path: Path, capsys, criteria: str, where: str
) -> None:
    """A misspelt table is refused by each program, a misspelt key by the table's owner."""
    text = (MISSIONS / "fw3_tower.toml").read_text().replace("[criteria]\n", criteria, 1)
    path = _copy(tmp_path, "fw3_tower.toml", text=text)
    assert fly_main([str(path), "--quiet"]) == ExitCode.USAGE
    err = capsys.readouterr().err
    assert str(path) in err and where in err and "known" in err
    if where == "formaton":
        assert emulator_main([str(path), "--quiet"]) == ExitCode.USAGE
        assert "formaton" in capsys.readouterr().err
        assert companion_main([str(path)]) == ExitCode.USAGE
        assert "formaton" in capsys.readouterr().err
