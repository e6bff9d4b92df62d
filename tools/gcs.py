"""A minimal ground station on one UDP socket, for the launcher and tests.

It listens where the autopilots' GCS links send (PX4 SITL: 127.0.0.1:14550; here any port the
caller binds), learns each aircraft's address from its datagrams, keeps the latest message of each
type per aircraft, and uploads missions, fences and rally points with the MAVLink mission
protocol (``MISSION_COUNT`` → ``MISSION_REQUEST_INT`` … → ``MISSION_ACK``), re-sending the count
when the autopilot does not start requesting. It uses pymavlink's generated MAVLink 2 codec on a
plain socket, not ``mavutil`` connection objects. Ids: 255/190, as QGroundControl.
"""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Iterable

from pymavlink.dialects.v20 import common as mavlink2

from tools.mission_io import PlanItem

GCS_SYSID = 255
GCS_COMPID = 190
AUTOPILOT_COMPID = 1


class GroundStationError(RuntimeError):
    """An exchange with an autopilot failed (timeout, refusal)."""


class GroundStation:
    """Blocking, single-socket ground station. Not thread-safe; meant for a launcher's main loop."""

    def __init__(self, bind_address: str = "127.0.0.1", port: int = 0) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((bind_address, port))
        self._mav = mavlink2.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self._mav.robust_parsing = True
        self.peers: dict[int, tuple[str, int]] = {}
        self.latest: dict[int, dict[str, mavlink2.MAVLink_message]] = {}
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

    def pump(self, timeout_s: float) -> list[mavlink2.MAVLink_message]:
        """Receive and decode everything that arrives within ``timeout_s`` (at least one wait)."""
        out: list[mavlink2.MAVLink_message] = []
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([self._sock], [], [], remaining)
            if not ready:
                return out
            data, addr = self._sock.recvfrom(65535)
            for msg in self._mav.parse_buffer(data) or ():
                if msg.get_type() == "BAD_DATA":
                    continue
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

    def send(self, sysid: int, msg: mavlink2.MAVLink_message) -> None:
        """Encode ``msg`` and send it to the address aircraft ``sysid`` talks from."""
        if sysid not in self.peers:
            raise GroundStationError(f"system {sysid} has not been heard yet")
        self._sock.sendto(msg.pack(self._mav), self.peers[sysid])

    def upload(
        self,
        sysid: int,
        items: tuple[PlanItem, ...],
        mission_type: int,
        *,
        timeout_s: float = 10.0,
        count_retry_s: float = 1.0,
    ) -> None:
        """Upload ``items`` of one mission type to aircraft ``sysid``; raise unless ACCEPTED."""
        count = mavlink2.MAVLink_mission_count_message(
            sysid, AUTOPILOT_COMPID, len(items), mission_type
        )
        self.send(sysid, count)
        deadline = time.monotonic() + timeout_s
        last_progress = time.monotonic()
        while time.monotonic() < deadline:
            for msg in self.pump(0.05):
                if msg.get_srcSystem() != sysid or getattr(msg, "mission_type", 0) != mission_type:
                    continue
                kind = msg.get_type()
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                    if not 0 <= msg.seq < len(items):
                        raise GroundStationError(f"system {sysid} requested bad seq {msg.seq}")
                    self.send(sysid, _item_message(sysid, items[msg.seq]))
                    last_progress = time.monotonic()
                elif kind == "MISSION_ACK":
                    if msg.type != mavlink2.MAV_MISSION_ACCEPTED:
                        raise GroundStationError(
                            f"system {sysid} refused mission type {mission_type}: "
                            f"MAV_MISSION_RESULT {msg.type}"
                        )
                    return
            if time.monotonic() - last_progress > count_retry_s:
                self.send(sysid, count)
                last_progress = time.monotonic()
        raise GroundStationError(f"upload of mission type {mission_type} to {sysid} timed out")


def _item_message(sysid: int, item: PlanItem) -> mavlink2.MAVLink_mission_item_int_message:
    return mavlink2.MAVLink_mission_item_int_message(
        sysid,
        AUTOPILOT_COMPID,
        item.seq,
        item.frame,
        item.command,
        item.current,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x_int(),
        item.y_int(),
        item.z,
        item.mission_type,
    )
