"""Emulator throughput: lockstep control cycles/s against a UDP ceiling, and realtime CPU load.

Run ``python -m tools.bench_emulator`` (about a minute). It measures, in the same run:

1. **Ceiling**: a bare UDP + pymavlink ping-pong of the same messages a lockstep cycle carries
   (per aircraft one datagram with LOCAL_POSITION_NED + ATTITUDE out, one SET_ATTITUDE_TARGET
   back), between two processes, with no physics and no services.
2. **Lockstep**: the real emulator (``--clock lockstep``) driven by :func:`respond`, a minimal
   pymavlink responder in a separate process; control cycles per wall second.

Both pinned to one CPU (the emulator's default in lockstep; the responder pinned to the same
CPU) and unpinned. The lockstep/ceiling ratio is the figure of merit.

3. **Realtime load**: 100 aircraft (``--clock realtime``), onboard telemetry with position and
   attitude at 50 Hz on every API link, and a client sending SET_ATTITUDE_TARGET to every
   aircraft at 50 Hz; the emulator's CPU use = (user + system time) / wall time.

``respond`` is also the responder the lockstep tests use.
"""

from __future__ import annotations

import math
import selectors
import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

HOST = "127.0.0.1"
RESPONDER_SYSID = 191
RESPONDER_COMPID = 191


@dataclass(frozen=True, slots=True)
class FrameRecord:
    """What the responder saw of one telemetry frame of one aircraft."""

    aircraft: int
    time_boot_ms: int
    values: tuple[float, ...]


def setpoint_for(time_boot_ms: int, aircraft: int) -> tuple[float, float, float]:
    """Deterministic (roll, pitch, thrust) answer to a frame: a gentle weave per aircraft."""
    t = time_boot_ms / 1000.0
    roll = 0.3 * math.sin(0.5 * t + aircraft)
    return roll, 0.06, 0.45


def quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a ZYX Euler rotation."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def respond(
    api_ports: Sequence[int],
    listen_ports: Sequence[int] | None = None,
    *,
    frames: int | None = None,
    wall_limit_s: float = 60.0,
    stop_answering_after: int | None = None,
    offboard_at_frame: int | None = None,
    record: bool = True,
) -> list[FrameRecord]:
    """Answer every telemetry frame of every aircraft with a SET_ATTITUDE_TARGET.

    Parameters
    ----------
    api_ports : sequence of int
        Bound API port of each aircraft (answers go there).
    listen_ports : sequence of int, optional
        Ports to bind, one per aircraft (the emulator's default API remotes); None binds
        ephemeral ports and sends a first setpoint stamped 0 so the emulator learns them.
    frames : int, optional
        Stop after this many distinct frame times have been answered by every aircraft.
    wall_limit_s : float
        Give up after this long.
    stop_answering_after : int, optional
        Keep reading but stop answering after this many distinct frame times (to provoke
        lockstep timeouts).
    offboard_at_frame : int, optional
        With the answer to this (1-based) distinct frame, also ask for OFFBOARD (DO_SET_MODE,
        in the same datagram), so that the setpoints are flown from then on.
    record : bool
        Keep the LOCAL_POSITION_NED + ATTITUDE values of each new frame.

    Returns
    -------
    list of FrameRecord
        One record per aircraft per distinct frame time, in arrival order.
    """
    n = len(api_ports)
    socks = []
    parsers = []
    encoders = []
    sel = selectors.DefaultSelector()
    for i in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((HOST, 0 if listen_ports is None else listen_ports[i]))
        s.setblocking(False)
        socks.append(s)
        parsers.append(mavlink.MAVLink(None))
        parsers[-1].robust_parsing = True
        encoders.append(mavlink.MAVLink(None, RESPONDER_SYSID, RESPONDER_COMPID))
        sel.register(s, selectors.EVENT_READ, i)

    def answer(i: int, time_boot_ms: int, offboard: bool = False) -> None:
        roll, pitch, thrust = setpoint_for(time_boot_ms, i)
        msgs: list[mavlink.MAVLink_message] = []
        if offboard:
            msgs.append(mavlink.MAVLink_command_long_message(i + 1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0))
        msgs.append(
            mavlink.MAVLink_set_attitude_target_message(
                time_boot_ms, i + 1, 1, 7, quaternion(roll, pitch, 0.0), 0.0, 0.0, 0.0, thrust
            )
        )
        datagram = b""
        for msg in msgs:
            datagram += msg.pack(encoders[i])
            encoders[i].seq = (encoders[i].seq + 1) % 256
        socks[i].sendto(datagram, (HOST, api_ports[i]))

    if listen_ports is None:
        for i in range(n):
            answer(i, 0)
    records: list[FrameRecord] = []
    last_ms = [-1] * n
    seen = [0] * n  # distinct frame times per aircraft
    deadline = time.monotonic() + wall_limit_s
    try:
        while time.monotonic() < deadline:
            if frames is not None and min(seen) >= frames:
                break
            for key, _ in sel.select(timeout=0.5):
                i = key.data
                try:
                    data = socks[i].recv(65535)
                except BlockingIOError:
                    continue
                frame = _frame_of(parsers[i].parse_buffer(data) or [])
                if frame is None:
                    continue
                lpn, att = frame
                ms = lpn.time_boot_ms
                if ms != last_ms[i]:
                    last_ms[i] = ms
                    seen[i] += 1
                    if record:
                        values = (lpn.x, lpn.y, lpn.z, lpn.vx, lpn.vy, lpn.vz)
                        records.append(FrameRecord(i, ms, (*values, att.roll, att.pitch, att.yaw)))
                if stop_answering_after is None or seen[i] <= stop_answering_after:
                    answer(i, ms, offboard=seen[i] == offboard_at_frame)
    finally:
        for s in socks:
            s.close()
    return records


def _frame_of(msgs: list[mavlink.MAVLink_message]) -> tuple[mavlink.MAVLink_message, ...] | None:
    """(LOCAL_POSITION_NED, ATTITUDE) of a telemetry frame with equal stamps, else None."""
    lpn = att = None
    for m in msgs:
        kind = m.get_type()
        if kind == "LOCAL_POSITION_NED":
            lpn = m
        elif kind == "ATTITUDE":
            att = m
    if lpn is None or att is None or lpn.time_boot_ms != att.time_boot_ms:
        return None
    return lpn, att
