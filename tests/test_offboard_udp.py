"""Offboard path and command ACKs over real UDP, the emulator in its own process.

The client is raw pymavlink (``mavutil``) listening on the API link's remote port, as a
companion computer would, with the companion's ids 191/191. It checks, on the wire:

- the offboard gate: DO_SET_MODE(OFFBOARD) is TEMPORARILY_REJECTED with a
  STATUSTEXT without a setpoint stream, and ACCEPTED after > 1 s of a 20 Hz stream;
- the loss failsafe (C15): when the stream stops, HEARTBEAT leaves OFFBOARD for AUTO.LOITER, and
  not before COM_OF_LOSS_T of simulated time; with COM_OF_LOSS_T and COM_OBL_RC_ACT set over
  PARAM_SET, later and to AUTO.RTL;
- setpoint checks (C16): a burst of NaN setpoints is rejected with a STATUSTEXT while the aircraft
  keeps flying the last good setpoint;
- command handling (C6, C7, C9, C10): ACK addressing, duplicates re-ACKed, NaN in unused params
  accepted, NaN in a used param denied, unknown commands UNSUPPORTED, other targets ignored;
  REQUEST_MESSAGE, SET_MESSAGE_INTERVAL and GET_MESSAGE_INTERVAL answered.
"""

from __future__ import annotations

import contextlib
import math
import struct
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink import mavutil

from tests.emulator_harness import running_emulator, wait_for

pytestmark = [pytest.mark.slow, pytest.mark.interop]

mavlink = mavutil.mavlink
NAN = math.nan
SYSID = 1
OFFBOARD = 0x00060000
AUTO_LOITER = 0x03040000
AUTO_RTL = 0x05040000
COM_OF_LOSS_T_S = 1.0  # PX4 default, the emulator's parameter default
TIMEOUT_S = 20.0  # generous: the machine is shared


def attitude_q(roll_rad: float, pitch_rad: float) -> list[float]:
    """Quaternion (w, x, y, z) of roll then pitch, yaw 0."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    return [cr * cp, sr * cp, cr * sp, -sr * sp]


def recv_until(
    conn: Any, types: list[str], predicate: Callable[[Any], bool], timeout_s: float = TIMEOUT_S
) -> Any:
    """Receive messages of ``types`` until one satisfies ``predicate``; fail on timeout."""
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        msg = conn.recv_match(type=types, blocking=True, timeout=min(left, 0.5))
        if msg is not None and predicate(msg):
            return msg
    raise TimeoutError(f"no {types} satisfying the condition within {timeout_s} s")


def command_ack(conn: Any, command: int) -> Any:
    return recv_until(conn, ["COMMAND_ACK"], lambda m: m.command == command)


def custom_mode_is(conn: Any, custom_mode: int) -> Any:
    return recv_until(
        conn,
        ["HEARTBEAT"],
        lambda m: (
            m.get_srcSystem() == SYSID
            and m.get_srcComponent() == 1
            and m.custom_mode == custom_mode
        ),
    )


def send_long(conn: Any, command: int, *params: float, confirmation: int = 0, target=(SYSID, 1)):
    p = [*params, *([NAN] * (7 - len(params)))]
    conn.mav.command_long_send(target[0], target[1], command, confirmation, *p)


class SetpointStream:
    """Sends SET_ATTITUDE_TARGET (type_mask 7) at ``rate_hz`` from a thread, like a companion.

    ``q`` and ``thrust`` can be changed while it runs; ``bad_burst(n)`` sends ``n`` NaN
    quaternions in place of the next ``n`` setpoints and returns once they are out.
    """

    def __init__(self, conn: Any, roll_rad: float, thrust: float, rate_hz: float = 20.0) -> None:
        self._conn = conn
        self.q = attitude_q(roll_rad, 0.05)
        self.thrust = thrust
        self._period_s = 1.0 / rate_hz
        self._stop = threading.Event()
        self._bad_left = 0
        self._bad_done = threading.Event()
        self._lock = threading.Lock()
        self.sent = 0
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> SetpointStream:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def bad_burst(self, n: int) -> None:
        with self._lock:
            self._bad_left = n
            self._bad_done.clear()
        assert self._bad_done.wait(TIMEOUT_S)

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                bad = self._bad_left > 0
                if bad:
                    self._bad_left -= 1
                    if self._bad_left == 0:
                        self._bad_done.set()
            q = [NAN, NAN, NAN, NAN] if bad else self.q
            self._conn.mav.set_attitude_target_send(0, SYSID, 1, 7, q, 0.0, 0.0, 0.0, self.thrust)
            self.sent += 1
            self._stop.wait(self._period_s)  # pacing of the sender, not a wait for a result


@contextlib.contextmanager
def companion_link(emu: Any) -> Iterator[Any]:
    """A pymavlink client on ``emu``'s API link remote port, with the companion's ids 191/191."""
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{emu.remote_api_port(0)}", source_system=191, source_component=191
    )
    try:
        hb = conn.wait_heartbeat(timeout=TIMEOUT_S)
        assert hb is not None, "no HEARTBEAT from the emulator"
        assert conn.WIRE_PROTOCOL_VERSION == "2.0"
        yield conn
    finally:
        conn.close()


@pytest.fixture
def emu() -> Iterator[Any]:
    """For the offboard tests, which change the vehicle's mode: one emulator each."""
    with running_emulator(n_aircraft=1, clock="realtime") as emulator:
        yield emulator


@pytest.fixture
def link(emu: Any) -> Iterator[Any]:
    with companion_link(emu) as conn:
        yield conn


@pytest.fixture(scope="module")
def command_link() -> Iterator[Any]:
    """For the command tests, which leave the vehicle as they found it: one shared emulator."""
    with (
        running_emulator(n_aircraft=1, clock="realtime") as emulator,
        companion_link(emulator) as conn,
    ):
        yield conn


def test_offboard_refused_without_a_stream(link):
    send_long(link, 176, 1.0, 6.0, 0.0)
    ack = command_ack(link, 176)
    assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert (ack.target_system, ack.target_component) == (191, 191)
    text = recv_until(link, ["STATUSTEXT"], lambda m: "Offboard" in m.text)
    assert "not available" in text.text


def enter_offboard(link: Any) -> tuple[int, int]:
    """Ask for OFFBOARD until the gate opens; (first, accepted) ATTITUDE stamps in ms.

    A setpoint stream must already be running. Every refusal must be TEMPORARILY_REJECTED.
    """
    first_ms = recv_until(link, ["ATTITUDE"], lambda m: True).time_boot_ms
    while True:
        send_long(link, 176, 1.0, 6.0, 0.0)
        ack = command_ack(link, 176)
        att = recv_until(link, ["ATTITUDE"], lambda m: True)
        if ack.result == mavlink.MAV_RESULT_ACCEPTED:
            return first_ms, att.time_boot_ms
        assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED


def watch_failsafe(link: Any) -> dict[str, Any]:
    """After the stream stopped: the failsafe STATUSTEXT, the new mode and when it came.

    HEARTBEAT, STATUSTEXT and ATTITUDE are read together: the failsafe text and the new mode
    come close together and neither may be skipped while waiting for the other. ``t_stop_ms``
    and ``t_left_ms`` are ATTITUDE stamps (simulated time) at the start and at the mode change.
    """
    seen: dict[str, Any] = {"t_stop_ms": recv_until(link, ["ATTITUDE"], bool).time_boot_ms}

    def failsafe_seen(m: Any) -> bool:
        kind = m.get_type()
        if kind == "ATTITUDE":
            seen["t_ms"] = m.time_boot_ms
        elif kind == "STATUSTEXT" and "signal lost" in m.text:
            seen["text"] = m
        elif kind == "HEARTBEAT" and m.custom_mode != OFFBOARD and "mode" not in seen:
            seen["mode"], seen["t_left_ms"] = m.custom_mode, seen.get("t_ms", seen["t_stop_ms"])
        return "text" in seen and "mode" in seen

    recv_until(link, ["HEARTBEAT", "STATUSTEXT", "ATTITUDE"], failsafe_seen)
    return seen


def failsafe_events(emu: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """The emulator's last two mode events (into OFFBOARD, out by failsafe), once logged."""

    def mode_events() -> list[dict[str, Any]]:
        return [e for e in emu.events() if e["event"] == "mode"]

    modes = wait_for(lambda: (m := mode_events()) and m[-1]["reason"] == "failsafe" and m)
    entered, left = modes[-2:]
    return entered, left


def set_param(link: Any, name: str, value: float, param_type: int) -> None:
    """PARAM_SET and wait for the echo holding the new value (PX4 bytewise INT32)."""
    wire = value
    if param_type == mavlink.MAV_PARAM_TYPE_INT32:
        wire = struct.unpack("<f", struct.pack("<i", int(value)))[0]
    link.mav.param_set_send(SYSID, 1, name.encode(), wire, param_type)
    recv_until(
        link,
        ["PARAM_VALUE"],
        lambda m: (
            m.param_id == name and struct.pack("<f", m.param_value) == struct.pack("<f", wire)
        ),
    )


def test_offboard_accepted_after_a_stream_then_fails_safe_to_loiter(emu, link):
    stream = SetpointStream(link, math.radians(15.0), 0.6).start()
    try:
        first_ms, open_ms = enter_offboard(link)
        # The gate needs a second of stream: it cannot have opened earlier than that.
        assert open_ms - first_ms >= 900
        custom_mode_is(link, OFFBOARD)
        recv_until(link, ["ATTITUDE"], lambda m: abs(math.degrees(m.roll) - 15.0) < 1.0)
    finally:
        stream.stop()
    seen = watch_failsafe(link)
    assert seen["mode"] == AUTO_LOITER
    # Not before the loss timeout in simulated time (less 0.1 s of telemetry stamp granularity).
    assert seen["t_left_ms"] - seen["t_stop_ms"] >= COM_OF_LOSS_T_S * 1000 - 100
    assert seen["text"].severity <= mavlink.MAV_SEVERITY_WARNING
    assert "Hold" in seen["text"].text
    # The emulator's event log agrees, in simulated time.
    entered, left = failsafe_events(emu)
    assert (entered["new"], left["old"], left["new"]) == ("OFFBOARD", "OFFBOARD", "AUTO_LOITER")
    # Not before the timeout (a starved real-time clock can stamp both at step boundaries).
    assert left["t_sim_s"] - entered["t_sim_s"] >= COM_OF_LOSS_T_S


def test_loss_timeout_and_action_follow_the_parameters(emu, link):
    loss_s = 2.0
    set_param(link, "COM_OF_LOSS_T", loss_s, mavlink.MAV_PARAM_TYPE_REAL32)
    set_param(link, "COM_OBL_RC_ACT", 3, mavlink.MAV_PARAM_TYPE_INT32)  # 3 = Return
    stream = SetpointStream(link, math.radians(-10.0), 0.6).start()
    try:
        enter_offboard(link)
        custom_mode_is(link, OFFBOARD)
    finally:
        stream.stop()
    seen = watch_failsafe(link)
    assert seen["mode"] == AUTO_RTL
    assert seen["t_left_ms"] - seen["t_stop_ms"] >= loss_s * 1000 - 100
    assert "Return" in seen["text"].text
    entered, left = failsafe_events(emu)
    assert (left["old"], left["new"]) == ("OFFBOARD", "AUTO_RTL")
    assert left["t_sim_s"] - entered["t_sim_s"] >= loss_s


def assert_roll_held(link: Any, roll_deg: float, span_ms: int) -> None:
    """Every ATTITUDE over the next ``span_ms`` of autopilot time shows ``roll_deg`` (± 1°)."""
    t0 = recv_until(link, ["ATTITUDE"], lambda m: True).time_boot_ms
    rolls = []
    while not rolls or rolls[-1][0] < t0 + span_ms:
        att = recv_until(link, ["ATTITUDE"], lambda m: True)
        rolls.append((att.time_boot_ms, math.degrees(att.roll)))
    assert all(abs(r - roll_deg) < 1.0 for _, r in rolls), rolls


def test_nan_setpoints_are_rejected_and_the_last_good_one_is_flown(emu, link):
    roll_deg = 20.0
    stream = SetpointStream(link, math.radians(roll_deg), 0.6).start()
    try:
        enter_offboard(link)
        recv_until(link, ["ATTITUDE"], lambda m: abs(math.degrees(m.roll) - roll_deg) < 0.5)
        stream.bad_burst(6)  # 0.3 s of NaN quaternions, well inside COM_OF_LOSS_T
        text = recv_until(link, ["STATUSTEXT"], lambda m: "rejected" in m.text)
        assert "attitude not finite" in text.text
        # Flying on: still OFFBOARD, roll still the last good 20°, over the next 0.5 s.
        assert_roll_held(link, roll_deg, 500)
        custom_mode_is(link, OFFBOARD)
        rejected = [e for e in emu.events() if e["event"] == "setpoint_rejected"]
        assert [e["reason"] for e in rejected] == ["attitude not finite"] * 6
    finally:
        stream.stop()


def test_command_acks_nan_params_duplicates_and_unknown(command_link):
    # MAVSDK-style arm: NaN in every unused param; the aircraft is already armed in the air.
    send_long(command_link, 400, 1.0)
    ack = command_ack(command_link, 400)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (191, 191)
    # NaN in a used param.
    send_long(command_link, 400, NAN)
    assert command_ack(command_link, 400).result == mavlink.MAV_RESULT_DENIED
    # A retry with confirmation incremented, and a byte-identical one: each gets its ACK.
    for confirmation in (0, 1, 1):
        send_long(command_link, 176, 1.0, 4.0, 3.0, confirmation=confirmation)
        assert command_ack(command_link, 176).result == mavlink.MAV_RESULT_ACCEPTED
    custom_mode_is(command_link, AUTO_LOITER)
    # Unknown command.
    send_long(command_link, 31_010, 1.0)
    assert command_ack(command_link, 31_010).result == mavlink.MAV_RESULT_UNSUPPORTED


def test_request_message_sends_ack_then_the_message(command_link):
    send_long(command_link, 512, float(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
    assert command_ack(command_link, 512).result == mavlink.MAV_RESULT_ACCEPTED
    version = recv_until(command_link, ["AUTOPILOT_VERSION"], lambda m: True)
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert not version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_FTP
    send_long(command_link, 410)
    assert command_ack(command_link, 410).result == mavlink.MAV_RESULT_ACCEPTED
    recv_until(command_link, ["HOME_POSITION"], lambda m: True)
    # A streamable message once on request; an id the emulator cannot build is unsupported.
    send_long(command_link, 512, float(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT))
    assert command_ack(command_link, 512).result == mavlink.MAV_RESULT_ACCEPTED
    send_long(command_link, 512, 9999.0)
    assert command_ack(command_link, 512).result == mavlink.MAV_RESULT_UNSUPPORTED


def test_message_interval_set_and_get(command_link):
    vfr_hud = float(mavlink.MAVLINK_MSG_ID_VFR_HUD)
    send_long(command_link, 511, vfr_hud, 200_000.0)
    assert command_ack(command_link, 511).result == mavlink.MAV_RESULT_ACCEPTED
    send_long(command_link, 510, vfr_hud)
    assert command_ack(command_link, 510).result == mavlink.MAV_RESULT_ACCEPTED
    got = recv_until(command_link, ["MESSAGE_INTERVAL"], lambda m: m.message_id == vfr_hud)
    assert got.interval_us == 200_000
    send_long(command_link, 511, vfr_hud, 0.0)  # back to the profile default
    assert command_ack(command_link, 511).result == mavlink.MAV_RESULT_ACCEPTED


def test_commands_for_other_targets_are_not_answered(command_link):
    # Ordered on the loopback command_link: if the first were answered, its ACK would come first.
    send_long(command_link, 31_011, target=(SYSID + 7, 1))
    send_long(command_link, 31_012, target=(SYSID, 1))
    seen = []
    recv_until(
        command_link, ["COMMAND_ACK"], lambda m: seen.append(m.command) or m.command == 31_012
    )
    assert 31_011 not in seen


def test_a_second_peer_cannot_fly_the_aircraft_while_the_companion_streams(emu, link):
    """Another local process sends SET_ATTITUDE_TARGET to the API port while the companion
    flies OFFBOARD: every one of its setpoints is refused (counted, reason named), and the
    aircraft keeps flying the companion's roll."""
    roll_deg = 20.0
    stream = SetpointStream(link, math.radians(roll_deg), 0.6).start()
    intruder = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{emu.api_port(0)}", source_system=191, source_component=191
    )
    try:
        enter_offboard(link)
        recv_until(link, ["ATTITUDE"], lambda m: abs(math.degrees(m.roll) - roll_deg) < 0.5)
        q = attitude_q(math.radians(-30.0), 0.05)
        for _ in range(20):
            intruder.mav.set_attitude_target_send(0, SYSID, 1, 7, q, 0.0, 0.0, 0.0, 0.9)
        text = recv_until(link, ["STATUSTEXT"], lambda m: "rejected" in m.text)
        assert "from another peer" in text.text
        assert_roll_held(link, roll_deg, 500)
        custom_mode_is(link, OFFBOARD)
        refused = wait_for(
            lambda: (
                len(r := [e for e in emu.events() if e["event"] == "setpoint_rejected"]) == 20 and r
            )
        )
        assert {e["reason"] for e in refused} == {"from another peer"}
    finally:
        stream.stop()
        intruder.close()
