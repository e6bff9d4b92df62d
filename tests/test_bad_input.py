"""Hostile input over UDP does not crash or wedge the emulator, and is counted.

Thousands of malformed datagrams — random bytes, truncated frames, bad CRCs, MAVLink 1, frames
for another system, NaN/inf in SET_ATTITUDE_TARGET and COMMAND_LONG — go to both links of a
running emulator (a separate process). Afterwards it still answers PARAM_REQUEST_READ and PING,
keeps its HEARTBEAT, and its summary counts the drops and the rejected setpoints.

Each round ends with a PING whose answer the test waits for, so nothing is lost to a full socket
buffer and the counts can be checked exactly.
"""

from __future__ import annotations

import math
import random
import re
import signal

import pytest

from mavwire.codec import mavlink
from mavwire.testing import MavClient
from tests.emulator_harness import running_emulator, wait_for

ROUNDS = 300  # × 10 kinds of bad datagram × 2 links = 6000 datagrams


def _frame(client: MavClient, msg: mavlink.MAVLink_message, mavlink1: bool = False) -> bytes:
    """``msg`` framed with the client's ids and next sequence (MAVLink 1 if asked)."""
    if not mavlink1:
        return client.codec.encode(msg)
    mav = client.codec.mav
    raw = msg.pack(mav, force_mavlink1=True)
    mav.seq = (mav.seq + 1) % 256
    return raw


def _fields(**fields: object):
    return lambda m: all(getattr(m, k) == v for k, v in fields.items())


def _attitude_target(q, thrust: float, target: int = 1) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_set_attitude_target_message(0, target, 1, 7, q, 0.0, 0.0, 0.0, thrust)


def _bad_datagrams(client: MavClient, rng: random.Random) -> list[bytes]:
    """One datagram of each hostile kind."""
    good = _frame(client, mavlink.MAVLink_param_request_read_message(1, 1, b"NAV_LOITER_RAD", -1))
    corrupt = bytearray(good)
    corrupt[rng.randrange(10, len(corrupt))] ^= 1 + rng.randrange(255)
    nan, inf = math.nan, math.inf
    return [
        rng.randbytes(rng.randrange(1, 600)),
        bytes([0xFD]) + rng.randbytes(rng.randrange(0, 40)),
        good[: rng.randrange(1, len(good))],  # truncated
        bytes(corrupt),  # bad CRC (or a mangled header)
        _frame(client, mavlink.MAVLink_ping_message(1, 2, 0, 0), mavlink1=True),
        _frame(client, mavlink.MAVLink_param_request_read_message(99, 1, b"NAV_LOITER_RAD", -1)),
        _frame(client, _attitude_target((nan, 0.0, 0.0, 0.0), 0.5)),
        _frame(client, _attitude_target((1.0, 0.0, 0.0, 0.0), inf)),
        _frame(client, _attitude_target((1.0, 0.0, 0.0, 0.0), 0.5, target=42)),
        _frame(client, mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, nan, 0, 0, 0, 0, inf)),
    ]


@pytest.mark.slow
def test_thousands_of_malformed_datagrams_neither_crash_nor_wedge_the_emulator():
    rng = random.Random(20261212)
    with running_emulator(n_aircraft=1) as emu:
        clients = [MavClient(emu.api_port(0)), MavClient(emu.gcs_port(0))]
        for client in clients:
            client.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
            client.wait_heartbeat()
        for n in range(ROUNDS):
            for client in clients:
                for datagram in _bad_datagrams(client, rng):
                    client.send_raw(datagram)
                client.send(mavlink.MAVLink_ping_message(n, n % 256, 0, 0))
                client.wait_message("PING", _fields(seq=n % 256, time_usec=n))
        # Nothing answered the request addressed to system 99.
        assert all(client.seen["PARAM_VALUE"] == 0 for client in clients)
        assert emu.proc.poll() is None, emu.stderr_text
        for client in clients:
            client.drain()
            value = client.wait_param("NAV_LOITER_RAD")
            assert value.param_value == 80.0
            ping = mavlink.MAVLink_ping_message(123, 45, 0, 0)
            client.request(ping, "PING", _fields(seq=45, time_usec=123))
            client.wait_heartbeat()
        # The DO_SET_MODE with NaN mode was refused, not applied.
        beat = clients[0].wait_heartbeat()
        assert beat.custom_mode == 0x03040000
        rejected = wait_for(lambda: [e for e in emu.events() if e["event"] == "setpoint_rejected"])
        assert {e["reason"] for e in rejected} >= {"attitude not finite", "thrust not finite"}
        assert emu.stop(signal.SIGTERM) == 0
        fields = dict(re.findall(r"(\w+)=(\S+)", emu.summary_line or ""))
        # Per round and link the codec drops at least the random bytes, the 0xFD-prefixed noise,
        # the truncated frame, the corrupted frame and the MAVLink 1 frame.
        assert int(fields["bad_frames"]) >= 5 * ROUNDS * len(clients)
        # Exactly the NaN-quaternion and the infinite-thrust setpoints were rejected (the one
        # for system 42 is ignored, not rejected).
        assert int(fields["rejected_setpoints"]) == 2 * ROUNDS * len(clients)
        for client in clients:
            client.close()
