"""UDP link shell: one asyncio datagram endpoint per MAVLink link, one socket for both ways.

A link behaves like PX4's ``mavlink start -u <local> -o <remote>``: it binds a fixed local port,
sends to a default remote address from boot, and also answers every peer that sends it valid
MAVLink. That single rule serves listeners on the remote port (QGroundControl, MAVProxy
``udp:``, MAVSDK ``udpin://``) and clients that send first to the bound port (pymavlink
``udpout:``, MAVSDK ``udpout://``). Replies must leave from the socket the request arrived on,
because every MAVLink tool answers the source address of what it received.

Datagrams from outside the loopback network are dropped unless the link was bound, explicitly,
to a non-loopback address. The link counts datagrams in and out, foreign drops, and (through its
:class:`~mavwire.codec.Codec`) bad frames, and writes every valid frame it sends or
receives to the tlog.
"""

from __future__ import annotations

import asyncio
import ipaddress
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import cast

from fake_autopilot.tlog import TlogWriter
from mavwire.codec import Codec, mavlink

Address = tuple[str, int]
MessageHandler = Callable[["Link", list[mavlink.MAVLink_message], Address], None]

#: asyncio reads with a 256 KiB buffer by default; a small one is several times faster per
#: datagram. 4 KiB holds fourteen maximum-size MAVLink 2 frames, far more than any peer batches.
RECEIVE_BUFFER_BYTES = 4096
#: Peers remembered per link; the oldest is forgotten first (bounds fan-out of every send).
MAX_PEERS = 8


@dataclass(slots=True)
class LinkCounters:
    """Datagram counters of one link (frame-level counts live in the codec)."""

    datagrams_in: int = 0
    datagrams_out: int = 0
    bytes_in: int = 0
    bytes_out: int = 0
    foreign_dropped: int = 0
    send_errors: int = 0


def is_loopback(host: str) -> bool:
    """True when ``host`` is an IPv4/IPv6 loopback address literal."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Link(asyncio.DatagramProtocol):
    """One MAVLink link: a bound UDP socket, its codec, its peers and its counters.

    Parameters
    ----------
    name : str
        Short label for logs and events, e.g. ``"gcs0"`` or ``"api2"``.
    codec : Codec
        This link's encoder/decoder (sysid/compid of the aircraft).
    default_remote : (str, int) or None
        Address sent to from boot, before any peer has spoken (None: stay silent until a peer
        speaks).
    on_messages : callable
        ``on_messages(link, messages, source_address)`` for every datagram that held at least one
        valid MAVLink 2 message.
    tlog : TlogWriter or None
        Receives every valid frame sent or received.
    accept_foreign : bool
        Accept datagrams from non-loopback sources (only when bound to such an address on
        purpose).
    """

    def __init__(
        self,
        name: str,
        codec: Codec,
        default_remote: Address | None,
        on_messages: MessageHandler,
        *,
        tlog: TlogWriter | None = None,
        accept_foreign: bool = False,
    ) -> None:
        self.name = name
        self.codec = codec
        self.default_remote = default_remote
        self.counters = LinkCounters()
        self._on_messages = on_messages
        self._tlog = tlog
        self._accept_foreign = accept_foreign
        self._peers: dict[Address, None] = {} if default_remote is None else {default_remote: None}
        self._transport: asyncio.DatagramTransport | None = None

    # -- asyncio protocol -------------------------------------------------------------------
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = cast(asyncio.DatagramTransport, transport)
        # The selector transport reads ``max_size`` bytes per recvfrom; see RECEIVE_BUFFER_BYTES.
        if hasattr(transport, "max_size"):
            transport.max_size = RECEIVE_BUFFER_BYTES

    def datagram_received(self, data: bytes, addr: tuple) -> None:
        source: Address = (addr[0], addr[1])
        if not self._accept_foreign and not is_loopback(source[0]):
            self.counters.foreign_dropped += 1
            return
        self.counters.datagrams_in += 1
        self.counters.bytes_in += len(data)
        messages = self.codec.decode(data)
        if not messages:
            return
        if self._tlog is not None:
            self._tlog.write_frames(m.get_msgbuf() for m in messages)
        self._learn(source)
        self._on_messages(self, messages, source)

    def error_received(self, exc: Exception) -> None:
        # ICMP errors (nobody listening on a peer's port) are normal for UDP; count them only.
        self.counters.send_errors += 1

    def connection_lost(self, exc: Exception | None) -> None:
        self._transport = None

    # -- sending ----------------------------------------------------------------------------
    @property
    def local_address(self) -> Address:
        """The bound (host, port) of this link's socket."""
        if self._transport is None:
            raise RuntimeError(f"link {self.name} is not open")
        host, port = self._transport.get_extra_info("sockname")[:2]
        return (host, port)

    @property
    def peers(self) -> tuple[Address, ...]:
        """Addresses every outgoing datagram goes to: the default remote and learned peers."""
        return tuple(self._peers)

    @property
    def has_peers(self) -> bool:
        """Whether anything sent now would go anywhere."""
        return bool(self._peers)

    def send(self, messages: Iterable[mavlink.MAVLink_message]) -> None:
        """Encode ``messages`` into one datagram and send it to every peer (none: no-op)."""
        if not self._peers:
            return
        frames = self.codec.encode_frames(messages)
        if frames:
            self.send_frames(frames)

    def send_frames(self, frames: list[bytes]) -> None:
        """Send already-encoded frames as one datagram to every peer (and log them)."""
        if self._transport is None or self._transport.is_closing():
            return
        datagram = b"".join(frames)
        for peer in self._peers:
            try:
                self._transport.sendto(datagram, peer)
            except OSError:
                self.counters.send_errors += 1
                continue
            self.counters.datagrams_out += 1
            self.counters.bytes_out += len(datagram)
        if self._tlog is not None:
            self._tlog.write_frames(frames)

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if self._transport is not None:
            self._transport.close()

    def _learn(self, source: Address) -> None:
        if source in self._peers:
            return
        if len(self._peers) >= MAX_PEERS:
            # Forget the oldest learned peer, never the default remote.
            for old in self._peers:
                if old != self.default_remote:
                    del self._peers[old]
                    break
        self._peers[source] = None


async def bind_link(link: Link, local: Address) -> Link:
    """Bind a UDP socket on ``local`` (port 0 = ephemeral) and attach it to ``link``."""
    loop = asyncio.get_running_loop()
    await loop.create_datagram_endpoint(lambda: link, local_addr=local)
    return link
