"""The companion program end to end: against the emulator in a separate process, over UDP.

The emulator runs as its own process (``tests/emulator_harness.py``) on free loopback ports; a
ground station (``tools/flight/gcs.py``) uploads the plan the way a user would; then ``python -m
companion`` runs as a third process. Everything is judged from outside: exit status, stderr,
the emulator's event log and tlog, and the companion's cycle log. No wall-clock assertions: every
wait is on a condition with a generous timeout.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

from companion.__main__ import build_parser, main
from companion.config import CompanionConfig
from companion.geo import Home, enu_to_lla
from companion.law.params import AvoidanceMethod, Envelope, fixed_wing_scale
from mavwire.mission_items import MissionItem, deg_e7
from tests.emulator_harness import REPO_ROOT, running_emulator, wait_for
from tools.flight.gcs import GroundStation

# The emulator's default scenario: home at PX4's default, aircraft 60 m apart along east at
# 100 m, heading north at cruise speed.
HOME = Home(47.397742, 8.545594, 488.0)
N_AIRCRAFT = 3
# The path: straight north from the formation's centroid, one waypoint on the way to the goal.
WAYPOINT_ENU_M = (60.0, 250.0, 100.0)
GOAL_ENU_M = (60.0, 500.0, 100.0)
TOWER_ENU_M = (900.0, -900.0)  # far off the path: exercises the fence download only
TIMEOUT_S = 120.0


def _item(seq: int, command: int, enu: tuple[float, float, float], mission_type: int, p1=0.0):
    lat, lon, up = enu_to_lla(np.asarray(enu, dtype=float), HOME)
    return MissionItem(seq, 3, command, int(seq == 0), 1, p1, 0.0, 0.0, math.nan, deg_e7(lat),
                       deg_e7(lon), up, mission_type)  # fmt: skip


def _upload_plan(emu, with_mission: bool = True, path: tuple[MissionItem, ...] = ()) -> None:
    with GroundStation(port=emu.remote_gcs_port()) as gcs:
        gcs.wait_heartbeats(range(1, N_AIRCRAFT + 1), timeout_s=30.0)
        path = path or (_item(0, 16, WAYPOINT_ENU_M, 0), _item(1, 16, GOAL_ENU_M, 0))
        mission = path if with_mission else ()
        fence = (_item(0, 5004, (*TOWER_ENU_M, 80.0), 1, p1=25.0),)
        for sysid in range(1, N_AIRCRAFT + 1):
            if mission:
                gcs.upload(sysid, mission, 0)
            gcs.upload(sysid, fence, 1)


def _companion(emu, *args: str) -> subprocess.Popen[str]:
    cmd = [
        sys.executable, "-m", "companion",
        "--api-local-port", str(emu.remote_api_port(0)),
        "--connect-timeout-s", "10",
        *args,
    ]  # fmt: skip
    return subprocess.Popen(
        cmd, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _finish(proc: subprocess.Popen[str]) -> tuple[int, str]:
    _, err = proc.communicate(timeout=TIMEOUT_S)
    return proc.returncode, err


def _read_log(path: Path) -> list[dict]:
    if not path.exists():
        return []
    lines = path.read_text().splitlines()
    return [json.loads(line) for line in lines if line.endswith("}")]


def _mode_events(emu) -> list[dict]:
    return [e for e in emu.events() if e.get("event") == "mode"]


# --------------------------------------------------------------------------- refusals


def test_missing_aircraft_is_named_and_exits_3() -> None:
    with running_emulator(n_aircraft=N_AIRCRAFT, clock="realtime") as emu:
        code, err = _finish(_companion(emu, "--aircraft", "4", "--connect-timeout-s", "3"))
    assert code == 3, err
    (failure,) = [line for line in err.splitlines() if "start-up failed" in line]
    assert "aircraft 3: no HEARTBEAT" in failure
    assert not any(f"aircraft {present}" in failure for present in range(N_AIRCRAFT))
    assert "hold" not in err  # nothing was flown, so no aircraft is commanded


def test_empty_mission_is_refused_with_exit_3_and_nothing_flown() -> None:
    with running_emulator(n_aircraft=N_AIRCRAFT, clock="lockstep") as emu:
        _upload_plan(emu, with_mission=False)
        code, err = _finish(_companion(emu, "--aircraft", str(N_AIRCRAFT)))
        modes = _mode_events(emu)
    assert code == 3, err
    assert "mission has no waypoint" in err
    assert not any(e["new"] == "OFFBOARD" for e in modes)


def test_loiter_too_tight_for_the_formation_is_refused_with_exit_3() -> None:
    """A 40 m loiter leaves the formation's inner aircraft (R* ≈ 29 m) a circle far below the
    leader's minimum turn radius: refused before anything is flown, naming the numbers."""
    loiter = _item(0, 18, GOAL_ENU_M, 0, p1=2.0)  # NAV_LOITER_TURNS, 2 turns
    loiter = dataclasses.replace(loiter, param3=-40.0)
    with running_emulator(n_aircraft=N_AIRCRAFT, clock="lockstep") as emu:
        _upload_plan(emu, path=(loiter,))
        code, err = _finish(_companion(emu, "--aircraft", str(N_AIRCRAFT)))
        modes = _mode_events(emu)
    assert code == 3, err
    assert "loiter radius 40 m" in err and "plan a larger loiter radius" in err
    assert not any(e["new"] == "OFFBOARD" for e in modes)


def test_a_goal_inside_a_fence_obstacle_is_no_safe_path_with_exit_3() -> None:
    """With --plan-path, a goal in the fence's tower is refused in one line naming it, before
    anything is flown."""
    path = (_item(0, 16, WAYPOINT_ENU_M, 0), _item(1, 16, (*TOWER_ENU_M, 100.0), 0))
    with running_emulator(n_aircraft=N_AIRCRAFT, clock="lockstep") as emu:
        _upload_plan(emu, path=path)
        code, err = _finish(_companion(emu, "--aircraft", str(N_AIRCRAFT), "--plan-path"))
        modes = _mode_events(emu)
    assert code == 3, err
    (failure,) = [line for line in err.splitlines() if "start-up failed" in line]
    assert "no safe path" in failure and "waypoint 1" in failure
    assert "inside obstacle 0" in failure
    assert not any(e["new"] == "OFFBOARD" for e in modes)


def test_bad_arguments_and_scenarios_exit_2(tmp_path: Path, capsys) -> None:
    assert main(["--aircraft", "0"]) == 2
    assert "aircraft" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text('[formation]\nr_a_m = "wide"\n[emulator]\nanything = 1\n')
    assert main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "[formation].r_a_m" in err
    bad.write_text("[companion]\nwarp_drive = true\n")
    assert main([str(bad)]) == 2
    assert "[companion].warp_drive" in capsys.readouterr().err
    bad.write_text("[formation.avoidance]\nmethod = 'teleport'\n")
    assert main([str(bad)]) == 2
    assert "[formation.avoidance].method" in capsys.readouterr().err
    bad.write_text("[companion]\nlog_path = 5\n")
    assert main([str(bad)]) == 2
    assert "log_path must be a file path" in capsys.readouterr().err
    bad.write_text("[companion]\nleader_start_m = [1.0, 2.0]\n")
    assert main([str(bad)]) == 2
    assert "leader_start_m must be 3 finite numbers" in capsys.readouterr().err
    assert main(["--log", str(tmp_path / "no" / "such" / "dir.jsonl")]) == 2
    assert "cannot write the log" in capsys.readouterr().err
    assert main([str(tmp_path / "missing.toml")]) == 2
    assert "missing.toml" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["--aircraft", "three"])
    assert exc.value.code == 2


def test_scenario_tables_override_the_preset_and_the_command_line_wins(tmp_path: Path) -> None:
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(
        "[home]\nlat_deg = 1.0\n"  # the emulator's table: ignored here
        "[formation]\nr_a_m = 30\nk_v_per_s = 0.8\n"
        "[formation.leader]\nturn_radius_min_m = 70.0\n"
        "[formation.avoidance]\nmethod = 'general_apf'\n"
        "[companion]\ngoal_radius_m = 40.0\nobstacle_height_m = 90.0\n"
        "leader_start_m = [200, 100.5, 200]\n"
    )
    config = CompanionConfig.build(scenario, {"goal_radius_m": 55.0, "aircraft": None})
    assert config.goal_radius_m == 55.0  # command line over file
    assert config.obstacle_height_m == 90.0  # file over default
    assert config.aircraft == CompanionConfig().aircraft
    assert config.leader_start_m == (200.0, 100.5, 200.0)
    envelope = Envelope(airspeed_cruise_m_s=20.0)
    params = config.law_params(envelope)
    preset = fixed_wing_scale(envelope)
    assert params.formation.r_a_m == 30.0 and params.formation.k_v_per_s == 0.8
    assert params.formation.k_s == preset.formation.k_s  # untouched fields keep the preset
    assert params.leader.turn_radius_min_m == 70.0
    assert params.leader.speed_m_s == 20.0  # the preset was built for the envelope
    assert params.avoidance.method is AvoidanceMethod.GENERAL_APF
    assert params.envelope == envelope


def test_help_documents_every_option_and_exit_code() -> None:
    text = build_parser().format_help()
    for action in build_parser()._actions:
        for flag in action.option_strings:
            assert flag in text
    for code in ("0 ", "2 ", "3 ", "4 ", "130", "143"):
        assert f"\n  {code}" in text


# --------------------------------------------------------------------------- flights


def _stream_before_offboard_request(tlog: Path) -> tuple[list[int], int | None]:
    """What the tlog shows before the companion's first DO_SET_MODE(OFFBOARD).

    Returns the stamps of the companion's SET_ATTITUDE_TARGETs before it and the autopilot time
    (latest LOCAL_POSITION_NED stamp sent) at the request, None if there was no request.
    """
    log = mavutil.mavlink_connection(str(tlog))
    stamps: list[int] = []
    autopilot_ms = 0
    kinds = ["SET_ATTITUDE_TARGET", "COMMAND_LONG", "LOCAL_POSITION_NED"]
    while (msg := log.recv_match(type=kinds)) is not None:
        if msg.get_type() == "LOCAL_POSITION_NED":
            autopilot_ms = max(autopilot_ms, msg.time_boot_ms)
        elif msg.get_srcSystem() != 191:
            continue
        elif msg.get_type() == "SET_ATTITUDE_TARGET":
            stamps.append(msg.time_boot_ms)
        elif msg.command == 176 and int(msg.param2) == 6:
            return stamps, autopilot_ms
    return stamps, None


@pytest.mark.slow
def test_flight_to_goal_streams_first_then_offboard_then_hold(tmp_path: Path) -> None:
    log_path = tmp_path / "cycles.jsonl"
    with running_emulator(n_aircraft=N_AIRCRAFT, clock="lockstep", tlog=True) as emu:
        _upload_plan(emu)
        args = ("--aircraft", str(N_AIRCRAFT), "--log", str(log_path), "--max-sim-time-s", "200")
        code, err = _finish(_companion(emu, *args))
        # The emulator applies (and logs) mode changes at its next step: wait for the holds.
        wait_for(lambda: len(_mode_events(emu)) >= 2 * N_AIRCRAFT, timeout_s=30.0)
        emu.stop()
        modes = _mode_events(emu)
        (summary,) = [e for e in emu.events() if e["event"] == "summary"]
        stamps, request_ms = _stream_before_offboard_request(emu.tlog_path)
    assert code == 0, err
    # The emulator's world truth: nobody collided, and it took every setpoint.
    assert summary["collisions"] == 0 and summary["rejected_setpoints"] == 0
    assert "goal reached" in err
    assert "downloaded" in err and "1 obstacle(s)" in err

    # Streaming came first: the request went out 1.2 s of autopilot time after the first
    # setpoint, every control period of that second answered (PX4 wants > 2 Hz for > 1 s).
    assert request_ms is not None and stamps
    assert request_ms - min(stamps) >= 1200
    assert set(range(0, 1200, 20)) <= set(stamps)
    # Each aircraft: OFFBOARD by command after ≥ 1.2 s of simulated time, hold at the end, and
    # in lockstep every aircraft switches in the same control period (requests precede answers).
    assert len({e["t_sim_s"] for e in modes if e["new"] == "OFFBOARD"}) == 1
    assert len({e["t_sim_s"] for e in modes if e["new"] == "AUTO_LOITER"}) == 1
    for i in range(N_AIRCRAFT):
        own = [e for e in modes if e["aircraft"] == i]
        entered = [e for e in own if e["new"] == "OFFBOARD"]
        assert len(entered) == 1 and entered[0]["t_sim_s"] >= 1.2
        assert own[-1]["old"] == "OFFBOARD" and own[-1]["new"] == "AUTO_LOITER"
        assert own[-1]["reason"] == "command"

    records = _read_log(log_path)
    t = np.array([r["t_s"] for r in records])
    # One cycle per lockstep frame: consecutive cycles are one control period apart.
    assert np.allclose(np.diff(t), 0.02, atol=1e-9)
    last = records[-1]
    assert math.dist(last["leader"]["pos_m"], GOAL_ENU_M) <= 30.0 + 1e-6
    # The target walked the mission: the waypoint first, then the goal, never back.
    targets = [r["waypoint"] for r in records]
    assert targets[0] == 0 and targets[-1] == 1 and targets == sorted(targets)
    path = (WAYPOINT_ENU_M, GOAL_ENU_M)  # 1e-7° on the wire is about a centimetre
    assert all(math.dist(r["target_m"], path[r["waypoint"]]) < 0.05 for r in records)
    switch = next(r for r in records if r["waypoint"] == 1)
    assert math.dist(switch["leader"]["pos_m"], WAYPOINT_ENU_M) < 100.0
    assert all(a["mode"] == "OFFBOARD" for a in last["aircraft"])
    assert all(0.0 <= a["thrust_frac"] <= 1.0 for r in records for a in r["aircraft"])


@contextlib.contextmanager
def _flying_offboard(log_path: Path) -> Iterator[tuple[Any, subprocess.Popen[str]]]:
    """A realtime emulator with the plan uploaded and a companion that has every aircraft in
    OFFBOARD (judged from its cycle log at ``log_path``); yields (emulator, companion process)."""

    def all_offboard() -> bool:
        records = _read_log(log_path)
        return bool(records) and all(a["mode"] == "OFFBOARD" for a in records[-1]["aircraft"])

    with running_emulator(n_aircraft=N_AIRCRAFT, clock="realtime") as emu:
        _upload_plan(emu)
        proc = _companion(emu, "--aircraft", str(N_AIRCRAFT), "--log", str(log_path))
        wait_for(all_offboard, timeout_s=TIMEOUT_S)
        yield emu, proc


@pytest.mark.slow
def test_sigterm_in_flight_holds_every_aircraft_and_exits_143(tmp_path: Path) -> None:
    with _flying_offboard(tmp_path / "cycles.jsonl") as (emu, proc):
        proc.send_signal(signal.SIGTERM)
        code, err = _finish(proc)
        wait_for(lambda: len(_mode_events(emu)) >= 2 * N_AIRCRAFT, timeout_s=30.0)
        modes = _mode_events(emu)
    assert code == 143, err
    for i in range(N_AIRCRAFT):
        last = [e for e in modes if e["aircraft"] == i][-1]
        assert (last["old"], last["new"], last["reason"]) == ("OFFBOARD", "AUTO_LOITER", "command")


@pytest.mark.slow
def test_autopilot_silence_in_flight_is_a_lost_link_exit_4(tmp_path: Path) -> None:
    with _flying_offboard(tmp_path / "cycles.jsonl") as (emu, proc):
        emu.proc.kill()
        code, err = _finish(proc)
    assert code == 4, err
    # Frames and heartbeats stop together; whichever watchdog fires first names the loss.
    assert "no HEARTBEAT for" in err or "no telemetry frame for" in err
    assert "hold refused: NO_ACK" in err  # nobody is left to acknowledge the hold
