"""Hardware-in-the-loop style flights: emulator and companion as separate processes over UDP.

Each test runs both programs exactly as a user would (``tools.hil.fly`` is the launcher's
runner; one test runs the README's first command itself), lockstep unless stated, and judges
the flight by the emulator's world truth (its truth CSV and collision events), not by what the
companion believed. Pass criteria are those of the fixed-wing benchmark suite (FW-1, FW-3).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from fake_autopilot.scenario import load_scenario
from tools.hil import fly
from tools.hil_record import hil_record
from tools.metrics import summarize

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "mission_files"
FW1 = MISSIONS / "fw1_assembly.toml"
FW3 = MISSIONS / "fw3_tower.toml"


def _summary(scenario_path: Path, out: Path) -> dict[str, Any]:
    record = hil_record(
        load_scenario(scenario_path), scenario_path, out / "truth.csv",
        out / "companion.jsonl", out / "events.jsonl",
    )
    return summarize(record)


def _events(out: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


def test_readme_first_command_flies_fw3_tower(tmp_path):
    """`python -m tools.fly` (the README's first command) flies the default mission: FW-3.

    FW-3(a) criteria (each follower avoids the 30 m tower on its own, the leader flies
    through): clearance to the solid tower ≥ 10 m, pairwise ≥ 15 m, no envelope violation,
    re-formation ≤ 30 s; plus: no collision by the emulator's judgement, no setpoint rejected,
    no lockstep timeout, exit status 0, and the summary and plots written.
    """
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "tools.fly", "--out", str(out), "--quiet"],
        cwd=REPO, capture_output=True, text=True, timeout=900,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] and summary["verdict"] == "goal reached"
    assert summary["collisions"] == 0
    assert summary["min_clearance_m"] >= 10.0
    assert summary["min_pairwise_m"] >= 15.0
    assert summary["reformation_time_s"] <= 30.0
    assert summary["airspeed_below_min_s"] == 0.0 and summary["bank_over_max_s"] == 0.0
    assert summary["rejected_setpoints"] == 0 and summary["lockstep_timeouts"] == 0
    assert summary["offboard_losses"] == 0
    assert "SUCCESS" in (out / "summary.txt").read_text()
    plots = [Path(p) for p in summary["plots"]]
    assert len(plots) == 6 and all(p.stat().st_size > 10_000 for p in plots)


def test_fw1_assembly_over_udp(tmp_path):
    """FW-1: scattered followers assemble around a straight-flying leader.

    Criteria: e_R < 0.05 R* and e_S < 0.05 within 120 s and for good; pairwise ≥ 15 m; no
    envelope violation; no collision.
    """
    result = fly(FW1, tmp_path, max_sim_time_s=150.0)
    assert result.companion_returncode == 0
    assert result.emulator_summary["collisions"] == "0"
    summary = _summary(FW1, tmp_path)
    assert summary["settle_time_s"] <= 120.0
    assert summary["min_pairwise_m"] >= 15.0
    assert summary["airspeed_below_min_s"] == 0.0 and summary["bank_over_max_s"] == 0.0


def test_two_lockstep_flights_are_identical(tmp_path):
    """Lockstep makes a whole UDP flight reproducible: same truth, same setpoints, same summary."""
    runs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        result = fly(FW3, out, max_sim_time_s=20.0)
        assert result.companion_returncode == 0
        runs.append(out)
    # Compare the truth while the companion flew: after it exits, the emulator's lockstep waits
    # out its wall-clock timeout until the launcher stops it, so the tail length is not defined.
    last_cycle_s = json.loads((runs[0] / "companion.jsonl").read_text().splitlines()[-1])["t_s"]
    truth = [
        [row for row in (r / "truth.csv").read_text().splitlines()[1:]
         if float(row.split(",", 1)[0]) <= last_cycle_s]
        for r in runs
    ]
    assert len(truth[0]) > 3 * 20 * 50 * 0.9
    assert truth[0] == truth[1]
    # Every commanded value is identical. The companion's logged "mode" is left out: it is its
    # belief from HEARTBEATs, which go out at 1 Hz of wall time, not of simulated time.
    setpoints = [
        [
            [{k: v for k, v in a.items() if k != "mode"} for a in json.loads(line)["aircraft"]]
            for line in (r / "companion.jsonl").read_text().splitlines()
        ]
        for r in runs
    ]
    assert setpoints[0] == setpoints[1]
    assert _summary(FW3, runs[0]) == _summary(FW3, runs[1])


def test_speedup_flight_holds_formation_and_loses_no_setpoint(tmp_path):
    """Realtime clock at ×4: the companion's dt comes from the autopilot's stamps, so the law
    flies the same; the keep-alive keeps every aircraft in OFFBOARD (no loss failsafe)."""
    result = fly(FW3, tmp_path, clock="realtime", speedup=4.0, max_sim_time_s=25.0)
    assert result.companion_returncode == 0
    events = _events(tmp_path)
    entered = [e for e in events if e["event"] == "mode" and e["new"] == "OFFBOARD"]
    left = [e for e in events if e["event"] == "mode" and e["old"] == "OFFBOARD"]
    assert len(entered) == 3
    # The only exits from OFFBOARD are the companion's hold commands at the end of the flight.
    assert all(e["new"] == "AUTO_LOITER" and e["reason"] == "command" for e in left), left
    assert result.emulator_summary["rejected_setpoints"] == "0"
    summary = _summary(FW3, tmp_path)
    # Straight flight before the tower: the formation stays on its sphere.
    assert summary["radius_error_final_m"] < 0.05 * summary["formation_radius_m"]
