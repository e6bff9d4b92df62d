"""The companion's UDP link: one socket, locked onto its autopilot."""

from __future__ import annotations

import asyncio
import contextlib
import socket

from companion.link import open_link
from mavwire.codec import Codec, mavlink


def _autopilot_frame(msg: mavlink.MAVLink_message, sysid: int = 1) -> bytes:
    return msg.pack(mavlink.MAVLink(None, sysid, 1))


def _heartbeat() -> mavlink.MAVLink_heartbeat_message:
    return mavlink.MAVLink_heartbeat_message(1, 12, 1, 0x00060000, 4, 3)


def test_link_locks_onto_first_autopilot_and_replies_to_its_address() -> None:
    """One socket per link: it learns the autopilot from its HEARTBEAT and answers that address.

    A ground station's HEARTBEAT does not lock the link, another system's messages are dropped,
    and nothing can be sent before the autopilot is known.
    """

    async def scenario() -> None:
        loop = asyncio.get_running_loop()
        received: list[tuple[int, str]] = []
        link = await open_link(
            0, "127.0.0.1", 0, Codec(191, 191), lambda i, m: received.append((i, m.get_type()))
        )
        autopilot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        autopilot.bind(("127.0.0.1", 0))
        autopilot.setblocking(False)
        stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        stranger.bind(("127.0.0.1", 0))
        try:
            assert not link.send(_heartbeat()) and link.unsent == 1
            target = ("127.0.0.1", link.local_port)
            gcs_beat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
            stranger.sendto(gcs_beat.pack(mavlink.MAVLink(None, 255, 190)), target)
            autopilot.sendto(_autopilot_frame(_heartbeat(), sysid=2), target)
            stranger.sendto(_autopilot_frame(_heartbeat(), sysid=7), target)
            deadline = loop.time() + 10.0
            while link.foreign < 2 or not received:
                assert loop.time() < deadline, "datagrams did not arrive"
                await asyncio.sleep(0.01)
            assert link.target_system == 2
            assert link.peer == autopilot.getsockname()
            assert received == [(0, "HEARTBEAT")]
            assert link.send(
                mavlink.MAVLink_command_long_message(2, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
            )
            data = b""
            while not data:
                assert loop.time() < deadline, "the reply did not reach the autopilot"
                with contextlib.suppress(BlockingIOError):
                    data = autopilot.recv(2048)
                await asyncio.sleep(0.01)
            (msg,) = Codec(2, 1).decode(data)
            assert msg.get_type() == "COMMAND_LONG" and msg.get_srcSystem() == 191
        finally:
            link.close()
            autopilot.close()
            stranger.close()

    asyncio.run(scenario())
