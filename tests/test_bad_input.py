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
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from tests.emulator_harness import HOST, running_emulator, wait_for

ROUNDS = 300  # × 10 kinds of bad datagram × 2 links = 6000 datagrams


class Client:
    """A raw pymavlink client on one UDP socket (no mavutil)."""

    def __init__(self, port: int) -> None:
        self.dest = (HOST, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((HOST, 0))
        self.sock.settimeout(0.2)
        self.tx = mavlink.MAVLink(None, 255, 190)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True

    def frame(self, msg: mavlink.MAVLink_message, **pack: bool) -> bytes:
        raw = msg.pack(self.tx, **pack)
        self.tx.seq = (self.tx.seq + 1) % 256
        return raw

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.dest)

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.send_raw(self.frame(msg))

    def wait(self, kind: str, timeout_s: float = 20.0, **fields: object) -> mavlink.MAVLink_message:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            for msg in self.rx.parse_buffer(data) or []:
                if msg.get_type() == kind and all(getattr(msg, k) == v for k, v in fields.items()):
                    return msg
        raise TimeoutError(f"no {kind} {fields}")

    def wait_collecting(self, kind: str, seen: set[str], **fields: object) -> set[str]:
        """Like :meth:`wait`, also returning the types of every message received meanwhile."""
        deadline = time.monotonic() + 20.0
        kinds = set(seen)
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            for msg in self.rx.parse_buffer(data) or []:
                kinds.add(msg.get_type())
                if msg.get_type() == kind and all(getattr(msg, k) == v for k, v in fields.items()):
                    return kinds
        raise TimeoutError(f"no {kind} {fields}")

    def ask(self, msg: mavlink.MAVLink_message, kind: str, **fields: object):
        """Send ``msg`` every 0.5 s until a ``kind`` reply arrives (UDP may drop either)."""
        for _ in range(40):
            self.send(msg)
            try:
                return self.wait(kind, timeout_s=0.5, **fields)
            except TimeoutError:
                continue
        raise TimeoutError(f"no {kind} {fields} after 40 tries")

    def drain(self) -> None:
        self.sock.settimeout(0.0)
        try:
            while True:
                self.sock.recv(65535)
        except (BlockingIOError, TimeoutError):
            pass
        finally:
            self.sock.settimeout(0.2)


def _attitude_target(q, thrust: float, target: int = 1) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_set_attitude_target_message(0, target, 1, 7, q, 0.0, 0.0, 0.0, thrust)


def _bad_datagrams(client: Client, rng: random.Random) -> list[bytes]:
    """One datagram of each hostile kind."""
    good = client.frame(mavlink.MAVLink_param_request_read_message(1, 1, b"NAV_LOITER_RAD", -1))
    corrupt = bytearray(good)
    corrupt[rng.randrange(10, len(corrupt))] ^= 1 + rng.randrange(255)
    nan, inf = math.nan, math.inf
    return [
        rng.randbytes(rng.randrange(1, 600)),
        bytes([0xFD]) + rng.randbytes(rng.randrange(0, 40)),
        good[: rng.randrange(1, len(good))],  # truncated
        bytes(corrupt),  # bad CRC (or a mangled header)
        client.frame(mavlink.MAVLink_ping_message(1, 2, 0, 0), force_mavlink1=True),
        client.frame(mavlink.MAVLink_param_request_read_message(99, 1, b"NAV_LOITER_RAD", -1)),
        client.frame(_attitude_target((nan, 0.0, 0.0, 0.0), 0.5)),
        client.frame(_attitude_target((1.0, 0.0, 0.0, 0.0), inf)),
        client.frame(_attitude_target((1.0, 0.0, 0.0, 0.0), 0.5, target=42)),
        client.frame(mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, nan, 0, 0, 0, 0, inf)),
    ]


@pytest.mark.slow
def test_thousands_of_malformed_datagrams_neither_crash_nor_wedge_the_emulator():
    rng = random.Random(20261212)
    with running_emulator(n_aircraft=1) as emu:
        clients = [Client(emu.api_port(0)), Client(emu.gcs_port(0))]
        for client in clients:
            client.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
            client.wait("HEARTBEAT")
        replies: set[str] = set()
        for n in range(ROUNDS):
            for client in clients:
                for datagram in _bad_datagrams(client, rng):
                    client.send_raw(datagram)
                client.send(mavlink.MAVLink_ping_message(n, n % 256, 0, 0))
                replies |= client.wait_collecting("PING", replies, seq=n % 256, time_usec=n)
        # Nothing answered the request addressed to system 99.
        assert "PARAM_VALUE" not in replies
        assert emu.proc.poll() is None, emu.stderr_text
        for client in clients:
            client.drain()
            request = mavlink.MAVLink_param_request_read_message(1, 1, b"NAV_LOITER_RAD", -1)
            value = client.ask(request, "PARAM_VALUE", param_id="NAV_LOITER_RAD")
            assert value.param_value == 80.0
            client.ask(mavlink.MAVLink_ping_message(123, 45, 0, 0), "PING", seq=45, time_usec=123)
            client.wait("HEARTBEAT")
        # The DO_SET_MODE with NaN mode was refused, not applied.
        beat = clients[0].wait("HEARTBEAT")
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
            client.sock.close()
