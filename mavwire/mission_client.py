"""Client side of the MAVLink mission microservice: upload and download of mission, fence, rally.

Two sans-IO state machines with the same small interface (``start(now_s)`` → messages to send,
``handle(msg, now_s)`` → replies, ``poll(now_s)`` → retries whose timer expired, ``finished``),
so any shell drives them; :func:`run_transfer` is the blocking one of the ground station and the
test client, and the companion drives them among its other exchanges. Time comes in as
``now_s``, a monotonic wall-clock reading: the retry timers concern the link, not the aircraft.

Download::

    → MISSION_REQUEST_LIST(type)      ← MISSION_COUNT(count, opaque_id)
    → MISSION_REQUEST_INT(seq) …      ← MISSION_ITEM_INT(seq) …
    → MISSION_ACK(ACCEPTED)

The last request is resent after ``timeout_s`` of silence (a lost request or a lost answer look
the same), up to ``max_tries`` sends per step. Items that are not the one asked for (duplicates,
stray late answers) are ignored.

Upload::

    → MISSION_COUNT(count)            ← MISSION_REQUEST_INT(seq) (or MISSION_REQUEST) …
    → MISSION_ITEM_INT(seq) …         ← MISSION_ACK(result, opaque_id)

The count is resent after ``timeout_s`` until the autopilot asks for the first item; from then
on the autopilot drives the transfer and re-requests what it misses (PX4 after 250 ms), so the
client only answers, and gives up after ``max_tries`` periods of silence. This is what
QGroundControl and MAVSDK do. In both directions a MISSION_ACK with an error from the autopilot
ends the transfer; its MAV_MISSION_RESULT is kept in ``refusal``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink

from mavwire.mission_items import MissionItem
from mavwire.mission_messages import opaque_id
from mavwire.retry import RetryPolicy

__all__ = [
    "MissionDownload",
    "MissionRetry",
    "MissionTransfer",
    "MissionUpload",
    "mission_result_name",
    "run_transfer",
]

_REQUESTS = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST"})


@dataclass(frozen=True, slots=True)
class MissionRetry(RetryPolicy):
    """Retry policy of a transfer (the mission protocol suggests 1.5 s × 5; PX4 answers in ms).

    Attributes
    ----------
    timeout_s : float
        Wall-clock seconds of silence before the last request is resent (download) or the
        count is resent / a silent period is counted (upload).
    max_tries : int
        Sends (or silent periods) per step before the transfer fails.
    """


class MissionTransfer(Protocol):
    """What a shell needs of a transfer (both classes of this module have it)."""

    @property
    def finished(self) -> bool:
        """True once the transfer succeeded or failed."""
        ...

    def start(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Begin; return the messages to send now."""
        ...

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[mavlink.MAVLink_message]:
        """Consume one message from the autopilot; return replies."""
        ...

    def poll(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Return retransmissions whose timer expired (and give up when out of tries)."""
        ...


class _Transfer:
    """Target, type, retry timer and outcome shared by upload and download."""

    def __init__(
        self, target_system: int, target_component: int, mission_type: int, retry: MissionRetry
    ) -> None:
        self.target_system = int(target_system)
        self.target_component = int(target_component)
        self.mission_type = int(mission_type)
        self.retry = retry
        self.error: str | None = None
        """Why the transfer failed, or None."""
        self.refusal: int | None = None
        """The MAV_MISSION_RESULT of the autopilot's MISSION_ACK when it ended the transfer
        with an error (e.g. ``MAV_MISSION_UNSUPPORTED`` from an autopilot without geofence)."""
        self.plan_id: int | None = None
        """The autopilot's opaque id of the plan (from its COUNT or final ACK)."""
        self._done = False
        self._tries = 0
        self._deadline_s = math.inf

    @property
    def finished(self) -> bool:
        """True once the transfer succeeded or failed."""
        return self._done or self.error is not None

    @property
    def ok(self) -> bool:
        """True when the transfer completed."""
        return self._done and self.error is None

    @property
    def deadline_s(self) -> float:
        """When the retry timer next fires (a resend, or failure when out of tries); inf once
        finished, so a shell can sleep until then instead of polling."""
        return math.inf if self.finished else self._deadline_s

    def _accepts(self, msg: mavlink.MAVLink_message) -> bool:
        """True for a message of this transfer's type from its autopilot while it runs."""
        return (
            not self.finished
            and msg.get_srcSystem() == self.target_system
            and getattr(msg, "mission_type", None) == self.mission_type
        )

    def _refused(self, msg: mavlink.MAVLink_message, what: str) -> None:
        self.refusal = int(msg.type)
        self.error = f"autopilot aborted the {what}: {mission_result_name(msg.type)}"

    def _arm(self, now_s: float) -> None:
        self._tries += 1
        self._deadline_s = now_s + self.retry.timeout_s

    def _expired(self, now_s: float, step: str, tries: str) -> bool:
        """True when the timer expired and a try is left (counting it); fails when none is.

        ``step`` and ``tries`` name what is awaited and what a try is, for :attr:`error`.
        """
        if self.finished or now_s < self._deadline_s:
            return False
        if self._tries >= self.retry.max_tries:
            self.error = f"no answer for the {step} after {self._tries} {tries}"
            return False
        self._arm(now_s)
        return True

    def _ack(self, result: int) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_mission_ack_message(
            self.target_system, self.target_component, result, self.mission_type
        )


class MissionDownload(_Transfer):
    """Download every item of one mission type from one autopilot.

    Parameters
    ----------
    target_system, target_component : int
        The autopilot.
    mission_type : int
        MAV_MISSION_TYPE (0 mission, 1 fence, 2 rally).
    retry : MissionRetry
        Timeout and tries per step.

    Attributes
    ----------
    items : list of MissionItem
        The plan, in order, once :attr:`ok` (``current`` marks the autopilot's current item).
    """

    def __init__(
        self,
        target_system: int,
        target_component: int,
        mission_type: int,
        retry: MissionRetry = MissionRetry(),
    ) -> None:
        super().__init__(target_system, target_component, mission_type, retry)
        self.items: list[MissionItem] = []
        self._count: int | None = None
        self._last_request: mavlink.MAVLink_message | None = None

    def start(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Ask for the item count."""
        request = mavlink.MAVLink_mission_request_list_message(
            self.target_system, self.target_component, self.mission_type
        )
        return [self._send(request, now_s)]

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[mavlink.MAVLink_message]:
        """Consume MISSION_COUNT / MISSION_ITEM_INT / MISSION_ACK from the autopilot."""
        if not self._accepts(msg):
            return []
        kind = msg.get_type()
        if kind == "MISSION_ACK":
            if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                self._refused(msg, "download")
            return []
        if kind == "MISSION_COUNT":
            if self._count is not None:
                return []  # a duplicate answer to a resent request
            self._count = int(msg.count)
            self.plan_id = opaque_id(msg)
            return self._next(now_s)
        if kind != "MISSION_ITEM_INT" or self._count is None or msg.seq != len(self.items):
            return []  # not the item asked for
        self.items.append(MissionItem.from_message(msg))
        return self._next(now_s)

    def poll(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Resend the last request after a silence; fail when out of tries."""
        step = "count" if self._count is None else f"item {len(self.items)}"
        if self._last_request is None or not self._expired(now_s, step, "requests"):
            return []
        return [self._last_request]

    def _next(self, now_s: float) -> list[mavlink.MAVLink_message]:
        assert self._count is not None
        self._tries = 0
        if len(self.items) >= self._count:
            self._done = True
            self._deadline_s = math.inf
            return [self._ack(mavlink.MAV_MISSION_ACCEPTED)]
        request = mavlink.MAVLink_mission_request_int_message(
            self.target_system, self.target_component, len(self.items), self.mission_type
        )
        return [self._send(request, now_s)]

    def _send(self, request: mavlink.MAVLink_message, now_s: float) -> mavlink.MAVLink_message:
        self._arm(now_s)
        self._last_request = request
        return request


class MissionUpload(_Transfer):
    """Upload the items of one mission type to one autopilot.

    Parameters
    ----------
    target_system, target_component, mission_type, retry
        As for :class:`MissionDownload`.
    items : sequence of MissionItem
        The plan, ``seq`` 0..n-1 in order (an empty plan clears that type on the autopilot).

    Attributes
    ----------
    ack : MAVLink_message or None
        The autopilot's MISSION_ACK that ended the upload.
    requests : list of (float, int)
        ``(now_s, seq)`` of every item request the autopilot sent, in order.
    """

    def __init__(
        self,
        target_system: int,
        target_component: int,
        items: Sequence[MissionItem],
        mission_type: int,
        retry: MissionRetry = MissionRetry(),
    ) -> None:
        super().__init__(target_system, target_component, mission_type, retry)
        self.items = tuple(items)
        self.ack: mavlink.MAVLink_message | None = None
        self.requests: list[tuple[float, int]] = []

    def start(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Announce the item count."""
        self._arm(now_s)
        return [self._count()]

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[mavlink.MAVLink_message]:
        """Answer item requests; the MISSION_ACK ends the upload."""
        if not self._accepts(msg):
            return []
        kind = msg.get_type()
        if kind == "MISSION_ACK":
            self.ack = msg
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                self._done = True
                self.plan_id = opaque_id(msg)
            else:
                self._refused(msg, "upload")
            return []
        if kind not in _REQUESTS:
            return []
        self.requests.append((now_s, int(msg.seq)))
        if not 0 <= msg.seq < len(self.items):
            self.error = f"autopilot requested item {msg.seq} of a {len(self.items)}-item plan"
            return []
        self._tries = 0
        self._arm(now_s)
        return [self.items[msg.seq].to_message(self.target_system, self.target_component)]

    def poll(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Resend the count until the first request; count silent periods; fail when out."""
        if self.requests:
            self._expired(now_s, "next item request", "silent periods")
            return []
        if not self._expired(now_s, "count", "counts"):
            return []
        return [self._count()]

    def _count(self) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_mission_count_message(
            self.target_system, self.target_component, len(self.items), self.mission_type
        )


def mission_result_name(result: int) -> str:
    """The MAV_MISSION_RESULT name of ``result`` (for messages to people)."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(int(result))
    return entry.name if entry is not None else f"result {result}"


def run_transfer(
    transfer: MissionTransfer,
    send: Callable[[mavlink.MAVLink_message], None],
    receive: Callable[[float], list[mavlink.MAVLink_message]],
    now_s: Callable[[], float],
    poll_interval_s: float = 0.05,
) -> None:
    """Drive ``transfer`` to its end over a blocking link.

    Parameters
    ----------
    transfer : MissionUpload or MissionDownload
        The state machine; read its outcome (``ok``, ``error``, ``items``…) afterwards.
    send : callable
        Sends one message to the autopilot.
    receive : callable
        ``receive(timeout_s)`` returns the messages that arrived within ``timeout_s``.
    now_s : callable
        The monotonic clock of the retry timers.
    poll_interval_s : float
        Longest wait for a message before the retry timers are checked.

    Every transfer gives up by itself (its retries are bounded), so this never hangs.
    """
    for msg in transfer.start(now_s()):
        send(msg)
    while not transfer.finished:
        for msg in receive(poll_interval_s):
            for reply in transfer.handle(msg, now_s()):
                send(reply)
        for msg in transfer.poll(now_s()):
            send(msg)
