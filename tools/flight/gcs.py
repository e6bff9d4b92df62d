"""A minimal ground station on one UDP socket, for the launcher and tests.

It listens where the autopilots' GCS links send (PX4 SITL: 127.0.0.1:14550; here any port the
caller binds), learns each aircraft's address from its datagrams, keeps the latest message of each
type per aircraft, and uploads missions, fences and rally points with the MAVLink mission
protocol (:class:`mavwire.mission_client.MissionUpload`: ``MISSION_COUNT`` →
``MISSION_REQUEST_INT`` … → ``MISSION_ACK``, the count re-sent while the autopilot does not start
requesting). It uses :class:`mavwire.codec.Codec` on a plain socket. Ids: 255/190, as
QGroundControl.
"""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Iterable

from mavwire.codec import Codec, mavlink
from mavwire.mission_client import MissionRetry, MissionUpload, run_transfer
from mavwire.mission_items import MissionItem

GCS_SYSID = 255
GCS_COMPID = 190
AUTOPILOT_COMPID = 1
#: The count is resent every second until the autopilot requests, for up to 10 s.
UPLOAD_RETRY = MissionRetry(timeout_s=1.0, max_tries=10)


class GroundStationError(RuntimeError):
    """An exchange with an autopilot failed (timeout, refusal)."""


class GroundStation:
    """Blocking, single-socket ground station. Not thread-safe; meant for a launcher's main loop."""

    def __init__(self, bind_address: str = "127.0.0.1", port: int = 0) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((bind_address, port))
        self._codec = Codec(GCS_SYSID, GCS_COMPID)
        self.peers: dict[int, tuple[str, int]] = {}
        self.latest: dict[int, dict[str, mavlink.MAVLink_message]] = {}
        self.statustexts: list[tuple[int, int, str]] = []

    @property
    def port(self) -> int:
        """The UDP port this station listens on (pass it to the emulator as its GCS port)."""
        return self._sock.getsockname()[1]

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> GroundStation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def pump(self, timeout_s: float) -> list[mavlink.MAVLink_message]:
        """Receive and decode everything that arrives within ``timeout_s`` (at least one wait)."""
        out: list[mavlink.MAVLink_message] = []
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([self._sock], [], [], remaining)
            if not ready:
                return out
            data, addr = self._sock.recvfrom(65535)
            for msg in self._codec.decode(data):
                sysid = msg.get_srcSystem()
                if msg.get_srcComponent() == AUTOPILOT_COMPID:
                    self.peers[sysid] = addr
                    self.latest.setdefault(sysid, {})[msg.get_type()] = msg
                if msg.get_type() == "STATUSTEXT":
                    self.statustexts.append((sysid, msg.severity, msg.text))
                out.append(msg)
            if time.monotonic() >= deadline:
                return out

    def wait_heartbeats(self, sysids: Iterable[int], timeout_s: float) -> None:
        """Block until a HEARTBEAT from every sysid was heard, or raise GroundStationError."""
        wanted = set(sysids)
        deadline = time.monotonic() + timeout_s
        while not wanted <= {s for s, m in self.latest.items() if "HEARTBEAT" in m}:
            if time.monotonic() > deadline:
                missing = sorted(wanted - set(self.latest))
                raise GroundStationError(f"no HEARTBEAT from system(s) {missing}")
            self.pump(0.1)

    def send(self, sysid: int, msg: mavlink.MAVLink_message) -> None:
        """Encode ``msg`` and send it to the address aircraft ``sysid`` talks from."""
        if sysid not in self.peers:
            raise GroundStationError(f"system {sysid} has not been heard yet")
        self._sock.sendto(self._codec.encode(msg), self.peers[sysid])

    def upload(
        self,
        sysid: int,
        items: tuple[MissionItem, ...],
        mission_type: int,
        *,
        retry: MissionRetry = UPLOAD_RETRY,
    ) -> None:
        """Upload ``items`` of one mission type to aircraft ``sysid``; raise unless ACCEPTED."""
        upload = MissionUpload(sysid, AUTOPILOT_COMPID, items, mission_type, retry)
        run_transfer(upload, lambda msg: self.send(sysid, msg), self.pump, time.monotonic)
        if not upload.ok:
            raise GroundStationError(
                f"upload of mission type {mission_type} to system {sysid} failed: {upload.error}"
            )
