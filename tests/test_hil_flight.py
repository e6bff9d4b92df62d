"""Hardware-in-the-loop style flights: emulator and companion as separate processes over UDP.

Each test runs both programs exactly as a user would (``tools.flight.hil.fly`` is the launcher's
runner; one test runs the README's first command itself), lockstep unless stated, and judges
the flight by the emulator's world truth (its truth CSV and collision events), not by what the
companion believed. Pass criteria are those of the fixed-wing benchmark suite (FW-1, FW-3).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fake_autopilot.dynamics import PlaneState
from fake_autopilot.scenario import load_scenario
from mavwire.exit_codes import ExitCode
from tests.processes import run_module
from tools.flight.hil import fly
from tools.flight.hil_record import companion_law_params, hil_record
from tools.report.metrics import summarize
from tools.simulation import inprocess as sim
from tools.simulation.fw_scenarios import Tower

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "mission_files"
FW1 = MISSIONS / "fw1_assembly.toml"
FW3 = MISSIONS / "fw3_tower.toml"


def _summary(scenario_path: Path, out: Path) -> dict[str, Any]:
    record = hil_record(
        load_scenario(scenario_path),
        scenario_path,
        out / "truth.csv",
        out / "companion.jsonl",
        out / "events.jsonl",
    )
    return summarize(record)


def _events(out: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def readme_flight(tmp_path_factory) -> tuple[subprocess.CompletedProcess[str], Path]:
    """One run of the README's first command, `python -m tools.fly` (the default mission, FW-3)."""
    out = tmp_path_factory.mktemp("readme") / "run"
    proc = run_module("tools.fly", "--out", str(out), "--quiet", timeout_s=900)
    return proc, out


def test_readme_first_command_flies_fw3_tower(readme_flight):
    """`python -m tools.fly` (the README's first command) flies the default mission: FW-3.

    FW-3(a) criteria (each follower avoids the 30 m tower on its own, the leader flies
    through): clearance to the solid tower ≥ 10 m, pairwise ≥ 15 m, no envelope violation,
    re-formation ≤ 30 s; plus: no collision by the emulator's judgement, no setpoint rejected,
    no lockstep timeout, exit status 0, and the summary and plots written.
    """
    proc, out = readme_flight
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


# How far the in-process flight of the same file may differ from the one over UDP on clearance
# and separation: measured 1 cm on FW-3 (the in-process flight starts in the file's states, the
# UDP one a second later, once every aircraft flies OFFBOARD); the bound of the docs' promise.
SIM_AGREEMENT_M = 1.0


def test_tools_sim_writes_the_summary_of_tools_fly_for_the_same_file(readme_flight, tmp_path):
    """`python -m tools.sim` flies the default file in process through the companion's own
    navigator: the same summary keys, the same verdict, clearance and separation within 1 m."""
    proc, out = readme_flight
    assert proc.returncode == 0, proc.stdout + proc.stderr
    sim_out = tmp_path / "sim"
    run = run_module("tools.sim", "--out", str(sim_out), "--quiet", timeout_s=600)
    assert run.returncode == 0, run.stdout + run.stderr
    udp = json.loads((out / "summary.json").read_text())
    local = json.loads((sim_out / "summary.json").read_text())
    assert set(local) == set(udp)
    assert (udp["transport"], local["transport"]) == ("udp", "in-process")
    assert local["verdict"] == udp["verdict"] and local["success"] and udp["success"]
    for key in ("min_clearance_m", "min_pairwise_m"):
        assert abs(local[key] - udp[key]) <= SIM_AGREEMENT_M, key
    assert local["rejected_setpoints"] == 0 and local["companion_exit"] is None


# Largest position difference between the flight over UDP and its in-process replay: measured
# 3.2 mm over the 86 s FW-3 flight (docs/benchmarks.md, "Hardware-in-the-loop flight"). The
# bound leaves room for float32 round-off to grow differently through the avoidance manoeuvre
# on another machine, and is still three orders of magnitude below the formation's scale
# (R* = 29 m): anything but round-off (a lost or late setpoint, a frame answered twice, a
# different mode choice) moves the aircraft by metres.
REPLAY_POSITION_BOUND_M = 0.05


def test_flight_over_udp_matches_its_in_process_replay(readme_flight):
    """The wire changes nothing but float32 round-off.

    From the first period where every aircraft flies OFFBOARD, the same flight is replayed in
    process (``tools.simulation.inprocess.fly``: the law driving the emulator's own dynamics and
    inner loop, no
    sockets) from the emulator's true states and the companion's virtual leader at that
    moment, with telemetry and setpoints rounded to float32 as on the wire. Both runs must stay
    together to within REPLAY_POSITION_BOUND_M for the whole flight, tower avoidance included,
    and take the same avoidance decisions.
    """
    proc, out = readme_flight
    assert proc.returncode == 0, proc.stdout + proc.stderr
    scenario = load_scenario(FW3)
    hil = hil_record(
        scenario, FW3, out / "truth.csv", out / "companion.jsonl", out / "events.jsonl"
    )
    t0_ms = round(hil.time_s[0] * 1000.0)
    rows = [r.split(",") for r in (out / "truth.csv").read_text().splitlines()[1:]]
    start = sorted(
        (r for r in rows if round(float(r[0]) * 1000.0) == t0_ms), key=lambda r: int(r[1])
    )
    states = [PlaneState(*(float(v) for v in r[2:10]), crashed=False) for r in start]
    cycle = next(
        json.loads(line)
        for line in (out / "companion.jsonl").read_text().splitlines()
        if round(json.loads(line)["t_s"] * 1000.0) == t0_ms
    )
    _, params = companion_law_params(scenario, FW3)
    replay = sim.fly(
        hil.pos_m[0],
        hil.vel_m_s[0],
        cycle["leader"]["pos_m"],
        cycle["leader"]["vel_m_s"],
        [
            Tower(tuple(c), r, h, a, b)
            for c, r, h, (a, b) in zip(
                hil.obstacle_center_m,
                hil.obstacle_radius_m,
                hil.obstacle_half_height_m,
                hil.obstacle_semi_axes_m,
                strict=True,
            )
        ],
        sim.goal_navigator(cycle["target_m"], hil.goal_radius_m),
        params,
        scenario.airframe,
        duration_s=hil.time_s[-1] - hil.time_s[0],
        goal_m=hil.goal_m,
        goal_radius_m=hil.goal_radius_m,
        config=sim.SimConfig(wire_float32=True),
        initial_states=states,
    )
    n = min(len(replay.time_s), len(hil.time_s))
    assert n > 0.95 * len(hil.time_s)
    np.testing.assert_allclose(replay.time_s[:n], hil.time_s[:n] - hil.time_s[0], atol=1e-9)
    deviation = np.linalg.norm(replay.pos_m[:n] - hil.pos_m[:n], axis=2).max()
    print(f"largest HIL/in-process position difference: {deviation:.2e} m")
    assert deviation < REPLAY_POSITION_BOUND_M
    assert (replay.mode[:n] != 0).any()  # the avoidance manoeuvre is part of the comparison
    assert (replay.mode[:n] == hil.mode[:n]).mean() > 0.999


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
        [
            row
            for row in (r / "truth.csv").read_text().splitlines()[1:]
            if float(row.split(",", 1)[0]) <= last_cycle_s
        ]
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


def test_flight_ended_before_the_goal_exits_6(tmp_path):
    """The launcher's exit status means something: a flight cut short before the goal misses
    a criterion (6, CRITERIA_FAILED), with the verdict in the summary."""
    proc = run_module(
        "tools.fly", "--out", str(tmp_path), "--quiet", "--no-plots", "--max-sim-time-s", "10",
        timeout_s=600,
    )  # fmt: skip
    assert proc.returncode == ExitCode.CRITERIA_FAILED, proc.stdout + proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["verdict"] == "goal not reached" and not summary["success"]
    assert summary["leader_goal_distance_m"] > 1000.0
    assert "FAILED (goal not reached)" in proc.stdout


def test_collision_judged_by_the_world_exits_5(tmp_path):
    """The emulator, not the companion, is the referee: a tower that the ground station never
    uploads as a fence (``[mission] fence = "none"``) is invisible to the companion, the
    formation flies into it, the world reports the collisions and the launcher exits 5."""
    (tmp_path / "fw3_tower.plan").write_text((MISSIONS / "fw3_tower.plan").read_text())
    scenario = (MISSIONS / "fw3_tower.toml").read_text()
    scenario = scenario.replace("[mission]\n", '[mission]\nfence = "none"\n', 1)
    (tmp_path / "hidden_tower.toml").write_text(scenario)
    out = tmp_path / "run"
    proc = run_module(
        "tools.fly", str(tmp_path / "hidden_tower.toml"), "--out", str(out), "--quiet",
        "--no-plots", "--max-sim-time-s", "45", timeout_s=600,
    )  # fmt: skip
    assert proc.returncode == ExitCode.COLLISION, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["verdict"] == "collision" and summary["collisions"] >= 1
    assert summary["min_clearance_m"] < 0.0  # inside the solid tower, by the truth record
    kinds = {e["kind"] for e in _events(out) if e["event"] == "collision"}
    assert "obstacle" in kinds


def test_fw5_formation_loiter_next_to_the_tower_over_udp(tmp_path):
    """FW-5 over UDP: the plan ends in NAV_LOITER_TURNS (3 turns, r = 80 m, counter-clockwise)
    beside a tower 40 m off the orbit; the companion flies it as a formation loiter and ends the
    mission itself once the leader has flown the turns.

    Criteria as the in-process FW-5: centroid orbit RMS ≤ 5 m over the judged laps (from the
    second turn after the capture), clearance ≥ 10 m by the emulator's truth, no collision.
    """
    out = tmp_path / "run"
    proc = run_module(
        "tools.fly", str(MISSIONS / "fw5_loiter.toml"), "--out", str(out), "--quiet",
        "--no-plots", timeout_s=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["verdict"] == "loiter flown" and summary["loiter_done"]
    assert summary["loiter_turns"] >= 3.0
    assert summary["orbit_rms_m"] <= 5.0
    assert summary["min_clearance_m"] >= 10.0 and summary["collisions"] == 0
    # The avoidance really ran: the follower passing the tower was inside its region.
    modes = {a["avoidance"] for line in (out / "companion.jsonl").read_text().splitlines()
             for a in json.loads(line)["aircraft"]}  # fmt: skip
    assert modes - {0}
