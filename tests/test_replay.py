"""Replay of a flight from its tlog (``tools.replay``), and the tlog on simulated time.

The fast tests replay a tlog written here frame by frame, as the emulator and the companion
write it (three aircraft flying east in formation, in OFFBOARD, the companion's FORMATION
state each cycle), so every check knows the exact flight it replays; one emulator run checks
the emulator's own stamping. The slow test replays a real lockstep flight of FW-3 and compares
the replayed summary with the one the flight wrote.
"""

from __future__ import annotations

import json
import math
import socket
import threading
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from companion.frames import vec_enu_from_ned
from companion.services.heartbeat import Px4Mode
from companion.services.offboard import AttitudeSetpoint, attitude_target_message
from fake_autopilot.tlog import TlogWriter
from mavwire.codec import Codec, mavlink
from mavwire.exit_codes import ExitCode
from mavwire.formation_state import formation_state_message, parse_formation_state
from tests.processes import REPO_ROOT, run_module
from tools.flight.hil import copy_scenario
from tools.flight.tlog_record import read_tlog, tlog_record
from tools.replay import load_replay, main, send_udp
from tools.simulation.scenario_file import load_scenario_file

FW3 = REPO_ROOT / "mission_files" / "fw3_tower.toml"
ORIGIN_S = 1_700_000_000.0
PERIOD_MS = 20
COMPANION = 191


def _set_offboard(sysid: int) -> tuple[mavlink.MAVLink_message, mavlink.MAVLink_message]:
    """The companion's DO_SET_MODE OFFBOARD to ``sysid`` and the autopilot's acceptance."""
    main_mode, sub = Px4Mode.OFFBOARD.value
    params = (157, main_mode, sub, 0, 0, 0, 0)
    command = mavlink.MAVLink_command_long_message(
        sysid, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, *params
    )
    ack = mavlink.MAVLink_command_ack_message(
        mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_ACCEPTED
    )
    return command, ack


def _write_flight(directory: Path, seconds: float, speed_m_s: float = 18.0) -> Path:
    """A run directory whose tlog holds ``seconds`` of a formation flying east at
    ``speed_m_s``: 20 ms frames of three aircraft, their setpoints and the FORMATION state.

    The aircraft fly AUTO_LOITER until a DO_SET_MODE OFFBOARD is accepted after the 0.1 s frame
    has been answered (as a lockstep emulator logs it: the frame, the answer, the command).
    """
    scenario = load_scenario_file(FW3)
    copy_scenario(FW3, scenario.plan_path, directory / "scenario")
    now = [0.0]
    log = TlogWriter(directory / "emulator.tlog", clock=lambda: ORIGIN_S + now[0])
    autopilots = [Codec(i, 1) for i in (1, 2, 3)]
    companion = Codec(COMPANION, 191)
    starts = [
        vec_enu_from_ned((a.state.north_m, a.state.east_m, a.state.down_m))
        for a in scenario.emulator.aircraft
    ]
    mode = Px4Mode.AUTO_LOITER
    for k in range(round(seconds * 1000 / PERIOD_MS) + 1):
        t_ms = k * PERIOD_MS
        now[0] = t_ms / 1000.0
        east = speed_m_s * now[0]
        for codec, start in zip(autopilots, starts, strict=True):
            frame = [
                mavlink.MAVLink_local_position_ned_message(
                    t_ms, start[1], start[0] + east, -start[2], 0.0, speed_m_s, 0.0
                ),
                mavlink.MAVLink_attitude_message(t_ms, 0.0, 0.02, math.pi / 2, 0.0, 0.0, 0.0),
            ]
            if k % 50 == 0:
                frame.append(
                    mavlink.MAVLink_heartbeat_message(
                        mavlink.MAV_TYPE_FIXED_WING, 12, 157, mode.custom_mode, 4, 3
                    )
                )
            log.write_frames(codec.encode_frames(frame))
        state = formation_state_message(
            t_ms, [east, 0.0, 100.0], [speed_m_s, 0.0, 0.0], [1600.0, 0.0, 100.0], 0, [0] * 3, None
        )
        log.write_frames([companion.encode(state)])
        for sysid in (1, 2, 3):
            sp = AttitudeSetpoint(t_ms, 0.01 * sysid, 0.03, math.pi / 2, 0.5)
            log.write_frames([companion.encode(attitude_target_message(sp, sysid))])
        if t_ms == 100:
            for sysid, codec in enumerate(autopilots, 1):
                command, ack = _set_offboard(sysid)
                log.write_frames([companion.encode(command)])
                log.write_frames([codec.encode(ack)])
            mode = Px4Mode.OFFBOARD
    log.close()
    return directory


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    return _write_flight(tmp_path_factory.mktemp("flight"), 4.0)


# ------------------------------------------------------------------ formation state on the wire

_finite = st.floats(-5000.0, 5000.0, allow_nan=False, width=32)


@settings(max_examples=60, deadline=None)
@given(
    t_ms=st.integers(0, 10**9),
    vectors=st.lists(_finite, min_size=9, max_size=9),
    modes=st.lists(st.integers(0, 3), min_size=1, max_size=40),
    loiter=st.none()
    | st.tuples(
        _finite,
        st.floats(1.0, 500.0, width=32),
        st.sampled_from(["unlimited", "time", "turns"]),
        st.none() | st.floats(0.0, 1e4, width=32),
        st.booleans(),
    ),
)
def test_formation_state_round_trips_through_a_frame(t_ms, vectors, modes, loiter):
    ring = None
    if loiter is not None:
        c, radius, end, captured, done = loiter
        ring = {
            "center_m": [c, -c, 100.0],
            "radius_m": radius,
            "end": end,
            "captured_s": captured,
            "turns": 1.5,
            "done": done,
        }
    msg = formation_state_message(t_ms, vectors[0:3], vectors[3:6], vectors[6:9], 2, modes, ring)
    (back,) = Codec(COMPANION, 191).decode(Codec(COMPANION, 191).encode(msg))
    got = parse_formation_state(back, len(modes))
    assert got is not None
    assert got["t_s"] == t_ms / 1000.0
    assert got["leader"]["pos_m"] == vectors[0:3] and got["leader"]["vel_m_s"] == vectors[3:6]
    assert got["target_m"] == vectors[6:9] and got["waypoint"] == 2
    assert [a["avoidance"] for a in got["aircraft"]] == modes
    assert got.get("loiter") == ring


def test_other_debug_arrays_are_not_formation_states():
    other = mavlink.MAVLink_debug_float_array_message(5, b"OTHER", 1, [0.0] * 58)
    assert parse_formation_state(other, 3) is None


# ------------------------------------------------------------------ record and summary


def test_replay_rebuilds_the_offboard_samples_and_the_summary(flight, tmp_path):
    replay = load_replay(flight)
    record = replay.record
    # Frames from the first sample after the accepted OFFBOARD (its own frame precedes the
    # acknowledgement) to the last cycle.
    assert record.time_s[0] == pytest.approx(0.12) and record.time_s[-1] == pytest.approx(4.0)
    assert record.time_s.size == round((4.0 - 0.12) * 1000 / PERIOD_MS) + 1
    assert record.pos_m[-1, 0, 0] == pytest.approx(29.0 * 0 + 18.0 * 4.0, abs=1e-3)
    assert record.airspeed_m_s == pytest.approx(18.0)
    assert record.heading_rad == pytest.approx(0.0, abs=1e-6)  # east, in ENU
    assert record.roll_cmd_ned_rad[:, 2] == pytest.approx(0.03, abs=1e-6)
    assert replay.summary["formation_radius_m"] == pytest.approx(29.094, abs=1e-3)
    assert replay.summary["sim_time_s"] == pytest.approx(4.0)
    assert replay.summary["goal_reached"] is False
    assert replay.summary["companion_exit"] is None and replay.summary["wall_time_s"] is None
    assert (
        main([str(flight), "--out", str(tmp_path / "out"), "--quiet"]) == ExitCode.CRITERIA_FAILED
    )
    written = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert written["formation_rms_m"] == pytest.approx(replay.summary["formation_rms_m"])
    assert sorted(Path(p).name for p in written["plots"])[0] == "fw3_tower_3d.png"


def test_collision_statustexts_count_once_per_collision(tmp_path):
    run = _write_flight(tmp_path / "run", 1.0)
    log_path = run / "emulator.tlog"
    log = TlogWriter(tmp_path / "extra.tlog", clock=lambda: ORIGIN_S + 0.5)
    text = "Collision: vehicles 1 and 2 (3.2 m)"
    for sysid in (1, 2):
        codec = Codec(sysid, 1)
        for _ in range(2):  # on the aircraft's two links
            log.write_frames([codec.encode(mavlink.MAVLink_statustext_message(2, text.encode()))])
    log.close()
    log_path.write_bytes(log_path.read_bytes() + (tmp_path / "extra.tlog").read_bytes())
    tlog = read_tlog(log_path)
    record, _, counts = tlog_record(tlog, load_scenario_file(run / "scenario" / "fw3_tower.toml"))
    assert counts["collisions"] == 1
    assert record.event_kind.tolist() == ["pair"] and record.event_other.tolist() == [1]


# ------------------------------------------------------------------ damaged tlogs


@settings(max_examples=25, deadline=None)
@given(cut=st.floats(0.05, 0.999))
def test_a_cut_tlog_keeps_every_frame_before_the_cut(flight, tmp_path_factory, cut):
    whole = read_tlog(flight / "emulator.tlog")
    data = (flight / "emulator.tlog").read_bytes()
    at = int(len(data) * cut)
    path = tmp_path_factory.mktemp("cut") / "emulator.tlog"
    path.write_bytes(data[:at])
    got = read_tlog(path)
    ends, total = [], 0
    for f in whole.frames:
        total += 8 + len(f.raw)
        ends.append(total)
    kept = sum(1 for e in ends if e <= at)
    assert [f.raw for f in got.frames] == [f.raw for f in whole.frames[:kept]]
    assert got.stopped_at_byte == (None if at in (0, *ends) else ends[kept - 1] if kept else 0)


def test_a_cut_run_is_replayed_up_to_the_damage_with_one_line(flight, tmp_path):
    run = tmp_path / "cut"
    (run / "scenario").mkdir(parents=True)
    for f in (flight / "scenario").iterdir():
        (run / "scenario" / f.name).write_bytes(f.read_bytes())
    data = (flight / "emulator.tlog").read_bytes()
    (run / "emulator.tlog").write_bytes(data[: len(data) // 2 + 7])
    done = run_module("tools.replay", str(run), "--no-plots", "--quiet", timeout_s=120)
    assert done.returncode == ExitCode.CRITERIA_FAILED, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "stopped at byte" in lines[0], done.stderr
    summary = json.loads((run / "replay" / "summary.json").read_text())
    assert 1.0 < summary["sim_time_s"] < 3.0
    assert summary["tlog_stopped_at_byte"] is not None


def test_a_missing_input_exits_2_with_one_line(tmp_path, capsys):
    assert main([str(tmp_path / "nothing.tlog")]) == ExitCode.USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing.tlog" in err[0]


def test_a_tlog_without_its_scenario_exits_2(flight, tmp_path, capsys):
    bare = tmp_path / "bare.tlog"
    bare.write_bytes((flight / "emulator.tlog").read_bytes())
    assert main([str(bare)]) == ExitCode.USAGE
    assert "--scenario" in capsys.readouterr().err
    assert main([str(bare), "--scenario", str(FW3), "--no-plots", "--quiet"]) == 6
    assert (tmp_path / "bare-replay" / "summary.json").exists()


# ------------------------------------------------------------------ compare


def test_compare_puts_two_flights_in_one_table_and_one_figure(flight, tmp_path, capsys):
    slower = _write_flight(tmp_path / "slower", 3.0, speed_m_s=16.0)
    out = tmp_path / "cmp"
    assert main(["--compare", str(flight), str(slower), "--out", str(out)]) == ExitCode.OK
    table = (out / "compare.md").read_text().splitlines()
    assert table[0] == f"| metric | {flight.name} | slower |"
    sim_row = next(line for line in table if line.startswith("| simulated time"))
    assert sim_row == "| simulated time [s] | 4.0 | 3.0 |"
    assert (out / "compare.png").stat().st_size > 10_000
    assert "| simulated time [s] | 4.0 | 3.0 |" in capsys.readouterr().out


# ------------------------------------------------------------------ UDP


def test_send_udp_keeps_the_recorded_timing_scaled_by_speed(flight):
    frames = read_tlog(flight / "emulator.tlog").frames[:400]
    now = [0.0]
    asked: list[float] = []

    def sleep(seconds: float) -> None:
        asked.append(now[0] + seconds)
        now[0] += seconds

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        send_udp(frames, sink.getsockname(), 4.0, clock=lambda: now[0], sleep=sleep)
    stamps = sorted({(f.stamp_us - frames[0].stamp_us) / 4e6 for f in frames} - {0.0})
    assert asked == pytest.approx(stamps)


def test_udp_replay_sends_every_frame_in_order(tmp_path):
    """A receiver on its own thread gets every frame, in the tlog's order, at speed 2."""
    run = _write_flight(tmp_path / "run", 1.0)
    frames = read_tlog(run / "emulator.tlog").frames
    rx = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=250)
    port = rx.port.getsockname()[1]
    got: list[tuple[str, int, int]] = []

    def receive() -> None:
        while len(got) < len(frames):
            m = rx.recv_match(blocking=True, timeout=10.0)
            if m is None:
                return
            got.append((m.get_type(), m.get_srcSystem(), m.get_seq()))

    receiver = threading.Thread(target=receive)
    receiver.start()
    assert main([str(run), "--udp", f"127.0.0.1:{port}", "--speed", "2", "--quiet"]) == 0
    receiver.join(30.0)
    rx.close()
    assert got == [(f.msg.get_type(), f.msg.get_srcSystem(), f.msg.get_seq()) for f in frames]


def test_udp_replay_at_speed_1000_finishes(flight, capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        port = sink.getsockname()[1]
        assert main([str(flight), "--udp", f"127.0.0.1:{port}", "--speed", "1000"]) == 0
    frames = len(read_tlog(flight / "emulator.tlog").frames)
    assert capsys.readouterr().out.strip() == f"replay: sent {frames} frames to 127.0.0.1:{port}"


# ------------------------------------------------------------------ the emulator's stamps


def test_emulator_tlog_is_stamped_with_simulated_time(tmp_path):
    tlog = tmp_path / "e.tlog"
    done = run_module(
        "fake_autopilot",
        str(FW3),
        "--aircraft",
        "1",
        "--clock",
        "realtime",
        "--speedup",
        "20",
        "--max-sim-time-s",
        "4",
        "--tlog",
        str(tlog),
        "--gcs-local-port",
        "0",
        "--api-local-port",
        "0",
        "--quiet",
        timeout_s=120,
    )
    assert done.returncode == 0, done.stderr
    reader = mavutil.mavlink_connection(str(tlog))
    stamps, boot = [], []
    while (m := reader.recv_match()) is not None:
        stamps.append(m._timestamp)
        if hasattr(m, "time_boot_ms"):
            boot.append((m._timestamp, m.time_boot_ms / 1000.0))
    assert stamps == sorted(stamps)
    assert stamps[-1] - stamps[0] == pytest.approx(4.0, abs=0.02)  # one control period
    origin = boot[0][0] - boot[0][1]
    assert all(abs(stamp - origin - t) < 1e-3 for stamp, t in boot)


@pytest.mark.slow
def test_a_replayed_flight_matches_the_summary_the_flight_wrote(tmp_path):
    """FW-3 for 30 s in lockstep: the replay from the tlog alone gives the flight's summary.

    Keys from the record agree to the wire's float32 (the flight's record is the truth CSV's
    float64); the process facts not on the wire are null; the tlog spans the simulated time.
    """
    out = tmp_path / "run"
    fly_done = run_module(
        "tools.fly",
        str(FW3),
        "--out",
        str(out),
        "--max-sim-time-s",
        "30",
        "--quiet",
        timeout_s=600,
    )
    flown = json.loads((out / "summary.json").read_text())
    assert fly_done.returncode == flown["exit_status"]
    reader = mavutil.mavlink_connection(str(out / "emulator.tlog"))
    stamps = []
    while (m := reader.recv_match()) is not None:
        stamps.append(m._timestamp)
    assert stamps == sorted(stamps)
    assert stamps[-1] - stamps[0] == pytest.approx(flown["sim_time_s"], abs=0.02)

    done = run_module("tools.replay", str(out), "--quiet", timeout_s=300)
    assert done.returncode == flown["exit_status"], done.stderr
    replayed = json.loads((out / "replay" / "summary.json").read_text())
    not_on_wire = {
        "companion_exit",
        "emulator_exit",
        "rejected_setpoints",
        "lockstep_timeouts",
        "wall_time_s",
        "x_realtime",
    }
    paths = {"scenario", "plots", "replayed_from", "tlog_stopped_at_byte"}
    for key, value in flown.items():
        if key in not_on_wire:
            assert replayed[key] is None, key
        elif key in paths:
            continue
        elif isinstance(value, float):
            assert replayed[key] == pytest.approx(value, rel=1e-5, abs=1e-3), key
        else:
            assert replayed[key] == value, key
    assert [Path(p).name for p in replayed["plots"]] == [Path(p).name for p in flown["plots"]]
