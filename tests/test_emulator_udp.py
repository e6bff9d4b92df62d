"""The emulator process over real UDP on 127.0.0.1, with pymavlink as the client.

Identity and mode encoding in HEARTBEAT for both connection styles, telemetry consistency,
simulated-time stamps, SET/GET_MESSAGE_INTERVAL, and the tlog (readable by pymavlink; a
SIGKILL loses at most the last second).
"""

from __future__ import annotations

import itertools
import math
import signal
import statistics
import time

import pytest
from pymavlink import mavutil

from fake_autopilot.scenario import DEFAULT_HOME
from fake_autopilot.world import lla_to_ned
from tests.emulator_harness import HOST, running_emulator, wait_for

LOITER = 0x03040000
TIMEOUT_S = 20.0


def _listen(port: int) -> mavutil.mavfile:
    return mavutil.mavlink_connection(
        f"udpin:{HOST}:{port}", source_system=255, source_component=190, dialect="common"
    )


def _connect(port: int) -> mavutil.mavfile:
    conn = mavutil.mavlink_connection(
        f"udpout:{HOST}:{port}", source_system=255, source_component=190, dialect="common"
    )
    conn.mav.heartbeat_send(
        mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
    )
    return conn


def _recv(conn: mavutil.mavfile, kind: str | list[str], timeout_s: float = TIMEOUT_S, **fields):
    """Next message of ``kind`` whose attributes equal ``fields`` (raises on timeout)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.5)
        if msg is not None and all(getattr(msg, k) == v for k, v in fields.items()):
            return msg
    raise TimeoutError(f"no {kind} {fields} within {timeout_s} s")


def _heartbeat_from(conn: mavutil.mavfile, sysid: int):
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if msg is not None and msg.get_srcSystem() == sysid:
            return msg
    raise TimeoutError(f"no HEARTBEAT from sysid {sysid}")


def _check_identity(msg, sysid: int) -> None:
    assert msg.get_srcSystem() == sysid and msg.get_srcComponent() == 1
    assert msg.type == mavutil.mavlink.MAV_TYPE_FIXED_WING
    assert msg.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
    assert msg.custom_mode == LOITER
    assert msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # starts armed, airborne
    assert mavutil.mode_string_v10(msg) == "LOITER"


def test_heartbeat_identity_listener_and_sender_styles():
    with running_emulator(n_aircraft=2) as emu:
        # Style 1: listen on the fixed remote port (QGC / MAVProxy udp: / MAVSDK udpin://).
        gcs = _listen(emu.remote_gcs_port())
        for sysid in (1, 2):
            _check_identity(_heartbeat_from(gcs, sysid), sysid)
        # pymavlink's own decoding locks on the vehicle and names the mode.
        gcs.wait_heartbeat(timeout=TIMEOUT_S)
        assert gcs.flightmode == "LOITER"
        api = _listen(emu.remote_api_port(1))
        _check_identity(_heartbeat_from(api, 2), 2)
        # Style 2: send first to the bound port and expect the answers there (udpout:).
        out = _connect(emu.api_port(0))
        _check_identity(_heartbeat_from(out, 1), 1)
        out.mav.ping_send(42, 7, 0, 0)
        pong = _recv(out, "PING", seq=7)
        assert (pong.target_system, pong.target_component, pong.time_usec) == (255, 190, 42)
        for conn in (gcs, api, out):
            conn.close()


def _euler_of(q) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def _by_stamp(conn, kinds: list[str], count: int) -> dict[int, dict[str, object]]:
    """Collect messages of ``kinds`` by time_boot_ms until ``count`` stamps have all kinds."""
    table: dict[int, dict[str, object]] = {}

    def complete() -> list[int]:
        return [t for t, row in table.items() if len(row) == len(kinds)]

    deadline = time.monotonic() + TIMEOUT_S
    while len(complete()) < count and time.monotonic() < deadline:
        msg = conn.recv_match(type=kinds, blocking=True, timeout=0.5)
        if msg is not None:
            table.setdefault(msg.time_boot_ms, {})[msg.get_type()] = msg
    stamps = complete()
    assert len(stamps) >= count, f"only {len(stamps)} complete stamps"
    return {t: table[t] for t in stamps}


def test_telemetry_is_consistent_across_messages():
    with running_emulator(n_aircraft=1, extra_args=["--speedup", "2"]) as emu:
        api = _listen(emu.remote_api_port(0))
        rows = _by_stamp(
            api,
            ["ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"],
            10,
        )
        home = _recv(api, "HOME_POSITION")
        assert (home.latitude, home.longitude, home.altitude) == (
            round(DEFAULT_HOME.lat_deg * 1e7),
            round(DEFAULT_HOME.lon_deg * 1e7),
            round(DEFAULT_HOME.alt_amsl_m * 1000),
        )
        for row in rows.values():
            att, quat = row["ATTITUDE"], row["ATTITUDE_QUATERNION"]
            r, p, y = _euler_of((quat.q1, quat.q2, quat.q3, quat.q4))
            assert r == pytest.approx(att.roll, abs=1e-5)
            assert p == pytest.approx(att.pitch, abs=1e-5)
            assert math.remainder(y - att.yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-5)
            assert (quat.rollspeed, quat.pitchspeed, quat.yawspeed) == (
                att.rollspeed,
                att.pitchspeed,
                att.yawspeed,
            )
            lpn, gpi = row["LOCAL_POSITION_NED"], row["GLOBAL_POSITION_INT"]
            north, east, down = lla_to_ned(
                gpi.lat * 1e-7, gpi.lon * 1e-7, gpi.alt * 1e-3, DEFAULT_HOME
            )
            # 1e-7 degree is 1.1 cm of latitude; altitudes travel in millimetres.
            assert north == pytest.approx(lpn.x, abs=0.02)
            assert east == pytest.approx(lpn.y, abs=0.02)
            assert down == pytest.approx(lpn.z, abs=0.002)
            assert gpi.relative_alt == pytest.approx(-lpn.z * 1000, abs=1.0)
            for cm_s, m_s in ((gpi.vx, lpn.vx), (gpi.vy, lpn.vy), (gpi.vz, lpn.vz)):
                assert cm_s == pytest.approx(m_s * 100, abs=0.5)
            assert gpi.hdg == pytest.approx(math.degrees(att.yaw) % 360 * 100, abs=1.0)
        hud = _recv(api, "VFR_HUD")
        assert 14.0 <= hud.airspeed <= 24.0  # flying inside the airframe's band


def test_stamps_come_from_simulated_time_and_heartbeats_from_wall_time():
    """In lockstep without a controller t_sim stands at 0, yet HEARTBEAT keeps coming."""
    with running_emulator(n_aircraft=1, clock="lockstep") as emu:
        gcs = _listen(emu.remote_gcs_port())
        api = _listen(emu.remote_api_port(0))
        beats = [_heartbeat_from(gcs, 1) for _ in range(3)]
        assert len(beats) == 3
        # The API link repeats the t = 0 frame while it waits for a controller to attach.
        stamps = {_recv(api, "LOCAL_POSITION_NED").time_boot_ms for _ in range(5)}
        assert stamps == {0}
        gcs.close()
        api.close()


def _interval_command(conn, msg_id: int, interval_us: float) -> int:
    conn.mav.command_long_send(1, 1, 511, 0, msg_id, interval_us, 0, 0, 0, 0, 0)
    return _recv(conn, "COMMAND_ACK", command=511).result


def _median_period_ms(conn, kind: str, n: int) -> float:
    stamps = [_recv(conn, kind).time_boot_ms for _ in range(n)]
    return statistics.median(b - a for a, b in itertools.pairwise(stamps))


def test_set_message_interval_changes_the_rate_in_simulated_time():
    gpi = mavutil.mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    with running_emulator(n_aircraft=1, extra_args=["--speedup", "4"]) as emu:
        gcs = _connect(emu.gcs_port(0))
        assert _median_period_ms(gcs, "GLOBAL_POSITION_INT", 6) == pytest.approx(200, abs=4)
        assert _interval_command(gcs, gpi, 50_000) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        assert _median_period_ms(gcs, "GLOBAL_POSITION_INT", 20) == pytest.approx(50, abs=4)
        gcs.mav.command_long_send(1, 1, 510, 0, gpi, 0, 0, 0, 0, 0, 0)
        assert _recv(gcs, "MESSAGE_INTERVAL", message_id=gpi).interval_us == 50_000
        # -1 stops the stream: over 2 s of simulated time (ATTITUDE stamps) none arrives.
        assert _interval_command(gcs, gpi, -1) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        start = _recv(gcs, "ATTITUDE").time_boot_ms
        while (msg := _recv(gcs, ["ATTITUDE", "GLOBAL_POSITION_INT"])).get_type() == "ATTITUDE":
            if msg.time_boot_ms - start > 2000:
                break
        assert msg.get_type() == "ATTITUDE"
        # A message the link cannot stream is refused.
        assert _interval_command(gcs, 148, 100_000) == mavutil.mavlink.MAV_RESULT_UNSUPPORTED
        gcs.close()


def _tlog_messages(path) -> list:
    reader = mavutil.mavlink_connection(str(path), dialect="common")
    out = []
    while (msg := reader.recv_match()) is not None:
        out.append(msg)
    reader.close()
    return out


def test_tlog_is_readable_and_a_sigkill_loses_at_most_one_second():
    with running_emulator(n_aircraft=1, tlog=True, extra_args=["--speedup", "2"]) as emu:
        client = _connect(emu.gcs_port(0))
        client.mav.param_request_read_send(1, 1, b"NAV_LOITER_RAD", -1)
        _recv(client, "PARAM_VALUE", param_id="NAV_LOITER_RAD")
        path = emu.tlog_path
        wait_for(lambda: path.stat().st_size > 0 and len(_tlog_messages(path)) > 50)
        killed_at = time.time()
        emu.stop(signal.SIGKILL)
        msgs = _tlog_messages(path)
        kinds = {m.get_type() for m in msgs}
        # Sent and received frames are both there (our HEARTBEAT and PARAM_REQUEST_READ too).
        assert {"HEARTBEAT", "ATTITUDE", "PARAM_REQUEST_READ", "PARAM_VALUE"} <= kinds
        assert {m.get_srcSystem() for m in msgs} >= {1, 255}
        stamps = [m._timestamp for m in msgs]
        assert stamps == sorted(stamps)
        assert max(stamps) >= killed_at - 1.0
        client.close()


def test_world_truth_collision_is_announced_and_logged(tmp_path):
    """An obstacle on the loiter circle: STATUSTEXT CRITICAL on the wire, one event, counted."""
    scenario = tmp_path / "tower.toml"
    scenario.write_text(
        "[[aircraft]]\nnorth_m = 0.0\neast_m = 0.0\nalt_m = 100.0\n"
        "[[obstacles]]\nnorth_m = 80.0\neast_m = 80.0\nradius_m = 30.0\nheight_m = 200.0\n"
    )
    with running_emulator(
        n_aircraft=1, scenario=scenario, workdir=tmp_path, extra_args=["--speedup", "10"]
    ) as emu:
        gcs = _listen(emu.remote_gcs_port())
        text = _recv(gcs, "STATUSTEXT", severity=mavutil.mavlink.MAV_SEVERITY_CRITICAL)
        assert text.text == "Collision: vehicle 1 hit obstacle 1"
        event = wait_for(lambda: [e for e in emu.events() if e["event"] == "collision"])[0]
        assert (event["kind"], event["aircraft"], event["obstacle"]) == ("obstacle", [0], 0)
        north, east, _ = event["position_ned_m"]
        assert math.hypot(north - 80.0, east - 80.0) < 30.0
        assert emu.stop() == 0
        # Reported once per entry (each loiter lap enters again), and counted as often.
        logged = [e for e in emu.events() if e["event"] == "collision"]
        assert f"collisions={len(logged)}" in (emu.summary_line or "")
        gcs.close()
