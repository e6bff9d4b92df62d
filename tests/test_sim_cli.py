"""``python -m tools.sim``: a scenario file flown in process, summarised as ``tools.fly`` does."""

from __future__ import annotations

import json
from pathlib import Path

from mavwire.exit_codes import ExitCode
from tools import sim
from tools.simulation.file_flight import fly_scenario_file

MISSIONS = Path(__file__).resolve().parents[1] / "mission_files"


def _no_constant(name: str) -> float:
    raise AssertionError(f"summary.json holds {name}, which strict JSON parsers refuse")


def test_the_default_file_flies_to_the_goal_and_writes_the_summary(tmp_path: Path) -> None:
    code = sim.main([str(MISSIONS / "fw3_tower.toml"), "--out", str(tmp_path), "--no-plots",
                     "--quiet"])  # fmt: skip
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert code == ExitCode.OK == summary["exit_status"]
    assert summary["verdict"] == "goal reached" and summary["goal_reached"]
    assert summary["transport"] == "in-process" and summary["collisions"] == 0
    # The FW-3(a) bars of the file's [criteria].
    assert summary["min_clearance_m"] >= 10.0 and summary["min_pairwise_m"] >= 15.0
    assert "SUCCESS (goal reached)" in (tmp_path / "summary.txt").read_text()


def test_a_loiter_plan_ends_when_its_turns_are_flown(tmp_path: Path) -> None:
    flight = fly_scenario_file(MISSIONS / "fw5_loiter.toml")
    nav = flight.navigator
    assert nav.reason is not None and nav.reason.name == "LOITER_FLOWN"
    assert nav.orbit is not None and nav.progress.turns >= nav.orbit.amount
    assert flight.loiter_captured_s is not None and flight.loiter_second_turn_s is not None
    assert flight.loiter_captured_s < flight.loiter_second_turn_s < flight.record.time_s[-1]


def test_the_time_limit_ends_the_flight_as_a_failed_goal(tmp_path: Path) -> None:
    code = sim.main([str(MISSIONS / "fw3_tower.toml"), "--max-sim-time-s", "20", "--out",
                     str(tmp_path), "--no-plots", "--quiet"])  # fmt: skip
    summary = json.loads((tmp_path / "summary.json").read_text(), parse_constant=_no_constant)
    assert code == ExitCode.CRITERIA_FAILED and summary["verdict"] == "goal not reached"
    assert abs(summary["duration_s"] - 20.0) < 0.05
    assert summary["leader_at_goal_s"] is None  # never: strict JSON has no Infinity


def test_a_bad_scenario_file_exits_2_with_one_line(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[mission]\nname = 'x'\n")
    assert sim.main([str(bad), "--out", str(tmp_path / "out"), "--quiet"]) == ExitCode.USAGE
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.toml" in err
