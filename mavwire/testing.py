"""MAVLink test endpoints: a real UDP client on loopback, and an in-process codec pair.

:class:`MavClient` is one MAVLink 2 endpoint on one UDP socket on 127.0.0.1, used by tests and
tools to talk to a running autopilot (the emulator, or anything else that speaks MAVLink) the
way ArduPilot's autotest does: send a request, then block on a condition with a timeout
(:meth:`MavClient.wait_message`, :meth:`~MavClient.wait_heartbeat`, :meth:`~MavClient.wait_mode`,
:meth:`~MavClient.wait_param`, :meth:`~MavClient.send_command_long` with ``wait_ack``), and
transfer plans with the project's mission client (:meth:`~MavClient.upload_mission`,
:meth:`~MavClient.download_mission`). Every wait ends on its condition or raises
:class:`MavTimeout`; nothing sleeps.

:class:`Wire` is the same idea without a socket, for sans-IO services: a client codec and a
vehicle codec, so every message of a unit test crosses a real MAVLink 2 encode and decode.
"""

from __future__ import annotations

import collections
import math
import select
import socket
import time
from collections.abc import Callable, Iterable, Sequence

from mavwire.codec import Codec, mavlink
from mavwire.mission_client import (
    MissionDownload,
    MissionRetry,
    MissionTransfer,
    MissionUpload,
    run_transfer,
)
from mavwire.mission_items import MissionItem, MissionType

__all__ = ["HOST", "MavClient", "MavClientError", "MavTimeout", "Wire"]

HOST = "127.0.0.1"
_AUTOPILOT_COMPID = 1
_RETRY = MissionRetry()  # MAVSDK's and QGroundControl's shape: 0.5 s, 5 tries per step

Condition = Callable[[mavlink.MAVLink_message], bool]


class MavClientError(RuntimeError):
    """An exchange failed: the autopilot refused, or a transfer gave up."""


class MavTimeout(TimeoutError):
    """A condition was not met within its timeout."""


class MavClient:
    """A MAVLink 2 endpoint on one UDP socket on 127.0.0.1.

    Parameters
    ----------
    port : int
        With ``listen=False`` (default) the autopilot's bound port: datagrams go there from the
        start (pymavlink's ``udpout:``). With ``listen=True`` the port to bind and listen on:
        the autopilot sends there and the client answers the address it hears the autopilot
        from (``udpin:``, as QGroundControl and MAVSDK listen on 14550/14540).
    listen : bool
        See ``port``.
    sysid, compid : int
        The client's own ids (default 255/190, a ground station).
    target_system, target_component : int
        The autopilot the requests address.
    """

    def __init__(
        self,
        port: int,
        *,
        listen: bool = False,
        sysid: int = 255,
        compid: int = 190,
        target_system: int = 1,
        target_component: int = _AUTOPILOT_COMPID,
    ) -> None:
        self.codec = Codec(sysid, compid)
        self.target_system = target_system
        self.target_component = target_component
        self.peer: tuple[str, int] | None = None if listen else (HOST, port)
        self.seen: collections.Counter[str] = collections.Counter()
        """How many messages of each type arrived (also those no wait asked for)."""
        self._pending: collections.deque[mavlink.MAVLink_message] = collections.deque()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((HOST, port if listen else 0))

    # ------------------------------------------------------------------ socket
    @property
    def local_port(self) -> int:
        """The port this client's socket is bound to."""
        return self._sock.getsockname()[1]

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()

    def __enter__(self) -> MavClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, msg: mavlink.MAVLink_message) -> None:
        """Encode ``msg`` with this client's ids and sequence and send it to the autopilot."""
        self.send_raw(self.codec.encode(msg))

    def send_raw(self, data: bytes) -> None:
        """Send one datagram as it is (hostile-input tests build their own bytes)."""
        if self.peer is None:
            raise MavClientError("the autopilot has not been heard yet (listening client)")
        self._sock.sendto(data, self.peer)

    def recv(self, timeout_s: float) -> list[mavlink.MAVLink_message]:
        """The messages that arrive within ``timeout_s`` (returns early once any arrived)."""
        if not self._pending:
            self._receive(timeout_s)
        out = list(self._pending)
        self._pending.clear()
        return out

    def drain(self) -> None:
        """Drop everything already received or waiting in the socket."""
        self._pending.clear()
        while self._receive(0.0):
            self._pending.clear()

    def _receive(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for one datagram and decode it; False if none came."""
        ready, _, _ = select.select([self._sock], [], [], max(0.0, timeout_s))
        if not ready:
            return False
        data, addr = self._sock.recvfrom(65535)
        for msg in self.codec.decode(data):
            self.seen[msg.get_type()] += 1
            if self.peer is None and msg.get_srcComponent() == self.target_component:
                self.peer = addr
            self._pending.append(msg)
        return True

    # ------------------------------------------------------------------ waits
    def wait_message(
        self,
        kind: str | Iterable[str],
        condition: Condition | None = None,
        timeout_s: float = 20.0,
    ) -> mavlink.MAVLink_message:
        """The next message of ``kind`` (one type or several) that satisfies ``condition``.

        Messages of other types, or that fail the condition, are consumed and dropped.

        Raises
        ------
        MavTimeout
            If none arrives within ``timeout_s``.
        """
        kinds = {kind} if isinstance(kind, str) else set(kind)
        deadline = time.monotonic() + timeout_s
        while True:
            while self._pending:
                msg = self._pending.popleft()
                if msg.get_type() in kinds and (condition is None or condition(msg)):
                    return msg
            left = deadline - time.monotonic()
            if left <= 0:
                raise MavTimeout(f"no {sorted(kinds)} meeting the condition within {timeout_s} s")
            self._receive(left)

    def request(
        self,
        msg: mavlink.MAVLink_message,
        kind: str | Iterable[str],
        condition: Condition | None = None,
        timeout_s: float = 20.0,
        retry_s: float = 0.5,
    ) -> mavlink.MAVLink_message:
        """Send ``msg`` every ``retry_s`` until a ``kind`` reply meets ``condition``.

        UDP may drop the request or the reply; the request is resent, the reply awaited.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            self.send(msg)
            left = deadline - time.monotonic()
            try:
                return self.wait_message(kind, condition, max(0.0, min(retry_s, left)))
            except MavTimeout:
                if time.monotonic() >= deadline:
                    raise MavTimeout(f"no {kind} reply within {timeout_s} s") from None

    def wait_heartbeat(
        self, sysid: int | None = None, timeout_s: float = 20.0
    ) -> mavlink.MAVLink_message:
        """The next HEARTBEAT of the autopilot component of ``sysid`` (default: the target)."""
        system = self.target_system if sysid is None else sysid
        return self.wait_message(
            "HEARTBEAT",
            lambda m: m.get_srcSystem() == system and m.get_srcComponent() == self.target_component,
            timeout_s,
        )

    def wait_mode(self, custom_mode: int, timeout_s: float = 20.0) -> mavlink.MAVLink_message:
        """The first HEARTBEAT of the target that reports ``custom_mode`` (PX4 main/sub mode)."""
        return self.wait_message(
            "HEARTBEAT",
            lambda m: (
                m.get_srcSystem() == self.target_system
                and m.get_srcComponent() == self.target_component
                and m.custom_mode == custom_mode
            ),
            timeout_s,
        )

    def wait_param(
        self, name: str, condition: Condition | None = None, timeout_s: float = 20.0
    ) -> mavlink.MAVLink_message:
        """Read parameter ``name`` (PARAM_REQUEST_READ, resent) until its PARAM_VALUE meets
        ``condition``; return that PARAM_VALUE (``param_value`` is the raw wire float)."""
        read = mavlink.MAVLink_param_request_read_message(
            self.target_system, self.target_component, name.encode(), -1
        )

        def wanted(m: mavlink.MAVLink_message) -> bool:
            return m.param_id == name and (condition is None or condition(m))

        return self.request(read, "PARAM_VALUE", wanted, timeout_s)

    # ------------------------------------------------------------------ commands
    def send_command_long(
        self,
        command: int,
        *params: float,
        wait_ack: bool = True,
        timeout_s: float = 20.0,
        retry_s: float = 1.0,
    ) -> mavlink.MAVLink_message | None:
        """Send COMMAND_LONG ``command`` with up to seven params (the rest NaN: "unset").

        With ``wait_ack`` the command is resent every ``retry_s`` with the confirmation field
        counting up (the MAVLink command protocol's retransmission) until its COMMAND_ACK
        arrives, which is returned; without, it is sent once and None is returned.
        """
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG has 7 params, got {len(params)}")
        values = [*params, *([math.nan] * (7 - len(params)))]

        def long(confirmation: int) -> mavlink.MAVLink_message:
            return mavlink.MAVLink_command_long_message(
                self.target_system, self.target_component, command, confirmation, *values
            )

        if not wait_ack:
            self.send(long(0))
            return None
        deadline = time.monotonic() + timeout_s
        for confirmation in range(256):
            self.send(long(confirmation))
            left = deadline - time.monotonic()
            try:
                return self.wait_message(
                    "COMMAND_ACK", lambda m: m.command == command, max(0.0, min(retry_s, left))
                )
            except MavTimeout:
                if time.monotonic() >= deadline:
                    break
        raise MavTimeout(f"no COMMAND_ACK for command {command} within {timeout_s} s")

    # ------------------------------------------------------------------ missions
    def upload_mission(
        self,
        items: Sequence[MissionItem],
        mission_type: int = MissionType.MISSION,
        retry: MissionRetry = _RETRY,
    ) -> MissionUpload:
        """Upload a plan with the mission protocol; return the finished upload (``plan_id``).

        Raises
        ------
        MavClientError
            If the autopilot refused the plan or the upload gave up.
        """
        upload = MissionUpload(
            self.target_system, self.target_component, items, mission_type, retry
        )
        self._transfer(upload)
        if not upload.ok:
            raise MavClientError(f"upload failed: {upload.error}")
        return upload

    def download_mission(
        self, mission_type: int = MissionType.MISSION, retry: MissionRetry = _RETRY
    ) -> list[MissionItem]:
        """Download a plan with the mission protocol; return its items.

        Raises
        ------
        MavClientError
            If the autopilot refused or the download gave up.
        """
        download = MissionDownload(self.target_system, self.target_component, mission_type, retry)
        self._transfer(download)
        if not download.ok:
            raise MavClientError(f"download failed: {download.error}")
        return download.items

    def _transfer(self, transfer: MissionTransfer) -> None:
        run_transfer(transfer, self.send, self.recv, time.monotonic)


class Wire:
    """A client codec and a vehicle codec: messages cross a real MAVLink 2 encode/decode.

    Parameters
    ----------
    client : (int, int)
        The client's ``(sysid, compid)``.
    vehicle : (int, int)
        The vehicle's ``(sysid, compid)``.
    """

    def __init__(self, client: tuple[int, int], vehicle: tuple[int, int]) -> None:
        self.client = Codec(*client)
        self.vehicle = Codec(*vehicle)

    def up(self, msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
        """``msg`` as the vehicle decodes it after the client sent it."""
        (decoded,) = self.vehicle.decode(self.client.encode(msg))
        return decoded

    def down(self, msgs: Iterable[mavlink.MAVLink_message]) -> list[mavlink.MAVLink_message]:
        """``msgs`` as the client decodes them after the vehicle sent them."""
        return [m for msg in msgs for m in self.client.decode(self.vehicle.encode(msg))]
