"""One UDP link to one autopilot: an ``asyncio.DatagramProtocol`` around :class:`Codec`.

The link binds one socket where the autopilot's offboard-API link sends (PX4 SITL: aircraft i
sends to 127.0.0.1:14540+i) and uses the same socket to answer, replying to the address the
autopilot's datagrams come from (a real tool must send from the socket it listens on). It locks
onto the first autopilot that sends it a HEARTBEAT: that system id and that source address.
Messages from other systems are counted and dropped, so a stray ground station on the port cannot
steer the companion. Until the autopilot is known, nothing can be sent.

The link does no protocol work; it hands every message of its autopilot to ``on_message``.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import cast

from companion.services.heartbeat import is_autopilot_heartbeat
from mavwire.codec import Codec, mavlink

__all__ = ["Link", "open_link"]

log = logging.getLogger(__name__)

_RECEIVE_SIZE = 8192  # several batched frames; asyncio's default is 256 KiB per recvfrom


class Link(asyncio.DatagramProtocol):
    """Datagram endpoint of aircraft ``index``.

    Parameters
    ----------
    index : int
        Aircraft index (0-based), for logs.
    codec : Codec
        Encoder/decoder with the companion's ids.
    on_message : callable(index, msg)
        Called for every message from the locked autopilot.

    Attributes
    ----------
    target_system : int or None
        The autopilot's sysid, once its HEARTBEAT was heard.
    peer : tuple or None
        The autopilot's (host, port).
    datagrams_in, datagrams_out, foreign, unsent : int
        Counters: received, sent, dropped from other systems, dropped before the peer was known.
    """

    def __init__(
        self,
        index: int,
        codec: Codec,
        on_message: Callable[[int, mavlink.MAVLink_message], None],
    ) -> None:
        self.index = index
        self.codec = codec
        self._on_message = on_message
        self._transport: asyncio.DatagramTransport | None = None
        self.target_system: int | None = None
        self.peer: tuple[str, int] | None = None
        self.datagrams_in = 0
        self.datagrams_out = 0
        self.foreign = 0
        self.unsent = 0

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = cast(asyncio.DatagramTransport, transport)
        # Selector transports read at most max_size bytes per datagram; keep it small and fast.
        if hasattr(transport, "max_size"):
            transport.max_size = _RECEIVE_SIZE

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.datagrams_in += 1
        for msg in self.codec.decode(data):
            sysid = msg.get_srcSystem()
            if self.target_system in (None, sysid) and is_autopilot_heartbeat(msg):
                if self.target_system is None:
                    log.info("aircraft %d: autopilot sysid %d at %s:%d", self.index, sysid, *addr)
                # Follow the autopilot's address (it may restart on another port).
                self.target_system = sysid
                self.peer = (addr[0], addr[1])
            if sysid != self.target_system:
                self.foreign += 1
                continue
            try:
                self._on_message(self.index, msg)
            except Exception:  # a handler bug must not drop the rest of the datagram
                log.exception("aircraft %d: error handling %s", self.index, msg.get_type())

    def error_received(self, exc: Exception) -> None:
        log.debug("aircraft %d: socket error %s", self.index, exc)

    def send(self, msg: mavlink.MAVLink_message) -> bool:
        """Encode and send to the autopilot; False (and counted) when it is not known yet."""
        if self._transport is None or self.peer is None or self._transport.is_closing():
            self.unsent += 1
            return False
        self._transport.sendto(self.codec.encode(msg), self.peer)
        self.datagrams_out += 1
        return True

    @property
    def local_port(self) -> int:
        """The bound UDP port."""
        assert self._transport is not None
        return int(self._transport.get_extra_info("sockname")[1])

    def close(self) -> None:
        """Close the socket."""
        if self._transport is not None:
            self._transport.close()


async def open_link(
    index: int,
    bind_address: str,
    port: int,
    codec: Codec,
    on_message: Callable[[int, mavlink.MAVLink_message], None],
) -> Link:
    """Bind aircraft ``index``'s socket on ``(bind_address, port)`` and return its link.

    Raises
    ------
    OSError
        When the address cannot be bound (in use, not local).
    """
    loop = asyncio.get_running_loop()
    _, protocol = await loop.create_datagram_endpoint(
        lambda: Link(index, codec, on_message), local_addr=(bind_address, port)
    )
    return protocol
