"""Mission (plan) microservice of the emulated PX4 autopilot (sans-IO).

One :class:`MissionService` per aircraft stores its mission, geofence and rally points and speaks
the MAVLink mission protocol for all three. It never
encodes bytes, touches a socket or reads a clock: the shell passes each decoded pymavlink
message with the sender's ``(sysid, compid)`` and the wall-clock time ``now_s`` (protocol retry
timers count wall time), and sends what comes back.

API
---
``svc = MissionService(sysid, compid=1, *, capacity=DEFAULT_CAPACITY, retry_s=0.25,
timeout_s=5.0)``
``svc.handle(msg, sender, now_s) -> list[MAVLink_message]``
    Every mission-protocol message (ids in ``MissionService.handles``).
``svc.poll(now_s) -> list[MAVLink_message]``
    Re-requests after ``retry_s`` of silence during an upload, and the abort after
    ``timeout_s`` (STATUSTEXT "Operation timeout"). Call it often (every ≤ 50 ms).
``svc.take_events() -> list[MissionEvent]``
    :class:`MissionChanged` (a plan was stored or cleared: hand it to the vehicle),
    :class:`MissionCurrentChanged` (MISSION_SET_CURRENT accepted), :class:`TransferAborted`.
``svc.set_current(seq) -> bool``
    For MAV_CMD_DO_SET_MISSION_CURRENT and for the vehicle's own progress, so that downloads
    flag the right item as current. Emits no event (the caller already knows).
Accessors: ``mission_items``, ``fence_items``, ``rally_items`` (tuples of :class:`MissionItem`),
``plan_ids`` (:class:`PlanIds`), ``current_seq``, ``uploading``.

Routing: every reply carries ``target_system/target_component`` of the peer it is meant for;
only STATUSTEXT (no target) is for every link.

Protocol behaviour
------------------
Upload: MISSION_COUNT → MISSION_REQUEST_INT(seq) … → MISSION_ACK ACCEPTED, whose ``opaque_id``
extension carries the new plan id (a CRC-32 of the items, 0 for an empty plan; it is also sent
in MISSION_COUNT on download). Count 0 clears that plan. Without an item for ``retry_s`` the
expected item is requested again; without any message from the uploader for ``timeout_s`` the
transfer is abandoned with STATUSTEXT "Operation timeout" (PX4: 250 ms, 5 s). An item ahead of
the expected one is dropped and the expected one re-requested at once; a duplicate of an item
already stored is dropped silently (the retry timer covers a loss; answering every duplicate
with a request would double the traffic for the rest of the transfer). A repeated last item
after the upload completed is answered with the ACK again (the client missed it). A second
uploader while one is busy gets MISSION_ACK DENIED; a repeated MISSION_COUNT from the uploader
re-requests item 0 if no item has arrived yet, and otherwise restarts the upload from item 0 (so
two versions of a plan are never mixed); so does a MISSION_CLEAR_ALL from another
peer during an upload. Uploads of more than ``capacity[type]`` items get NO_SPACE.

Legacy messages: a MISSION_ITEM (float lat/lon in degrees) is accepted like MISSION_ITEM_INT and
switches the re-requests of that upload to MISSION_REQUEST; a client that answers our request
with MISSION_ACK UNSUPPORTED gets the other request kind (as PX4 does). A download request by
MISSION_REQUEST is answered with MISSION_ITEM, by MISSION_REQUEST_INT with MISSION_ITEM_INT.

Download: MISSION_REQUEST_LIST → MISSION_COUNT(opaque_id) → item per request → the client's
MISSION_ACK ends it (MAVProxy sends none; a download whose items were all requested simply
expires). Several peers may download at once, each from a snapshot, even during an upload.

Validation of each uploaded item, answered with MISSION_ACK and the end of the transfer: a
command not supported for the plan type → UNSUPPORTED; a frame that is not global (0/3/5/6/10/11)
for a positional command, or not global/MISSION (2) for others → UNSUPPORTED_FRAME; an infinite
param1..4 or a NaN in a param the command uses → INVALID_PARAM1..4; latitude outside ±90° →
INVALID_PARAM5_X; longitude outside ±180° → INVALID_PARAM6_Y; non-finite altitude of a positional
item → INVALID_PARAM7; seq ≥ count → INVALID_SEQUENCE; a fence polygon vertex count below 3 or a
circle radius ≤ 0 → INVALID_PARAM1.

Items are :class:`mavwire.mission_items.MissionItem` (frames and altitudes are resolved there);
the opaque plan ids travel in :mod:`mavwire.mission_messages`' MISSION_COUNT and MISSION_ACK.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

from mavwire.codec import mavlink
from mavwire.mission_items import FRAME_REFERENCE, MissionItem, MissionType
from mavwire.mission_messages import MissionAck, MissionCount

__all__ = [
    "DEFAULT_CAPACITY",
    "MissionChanged",
    "MissionCurrentChanged",
    "MissionEvent",
    "MissionService",
    "PlanIds",
    "TransferAborted",
]

Sender = tuple[int, int]

_PLAN_TYPES = (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)

#: Largest plan accepted per type (PX4 has similar fixed storage sizes).
DEFAULT_CAPACITY: dict[MissionType, int] = {
    MissionType.MISSION: 1000,
    MissionType.FENCE: 64,
    MissionType.RALLY: 16,
}

_GLOBAL_FRAMES = frozenset(FRAME_REFERENCE)
_NON_POSITIONAL_FRAMES = _GLOBAL_FRAMES | {mavlink.MAV_FRAME_MISSION}

# Commands whose x/y/z are a position, per plan type, with the 1-based params (1..4) each one
# uses (a NaN there is invalid; elsewhere NaN means "default").
_POSITIONAL: dict[MissionType, dict[int, tuple[int, ...]]] = {
    MissionType.MISSION: {
        mavlink.MAV_CMD_NAV_WAYPOINT: (),
        mavlink.MAV_CMD_NAV_LOITER_UNLIM: (),
        mavlink.MAV_CMD_NAV_LOITER_TURNS: (1,),
        mavlink.MAV_CMD_NAV_LOITER_TIME: (1,),
        mavlink.MAV_CMD_NAV_LAND: (),
        mavlink.MAV_CMD_NAV_TAKEOFF: (),
        mavlink.MAV_CMD_NAV_LOITER_TO_ALT: (),
        mavlink.MAV_CMD_DO_SET_ROI_LOCATION: (),
    },
    MissionType.FENCE: {
        mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT: (),
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: (1,),
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: (1,),
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: (1,),
        mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: (1,),
    },
    MissionType.RALLY: {mavlink.MAV_CMD_NAV_RALLY_POINT: ()},
}
# Mission commands without a position (x/y are plain parameters 5 and 6).
_NON_POSITIONAL: dict[int, tuple[int, ...]] = {
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: (),
    mavlink.MAV_CMD_NAV_DELAY: (1,),
    mavlink.MAV_CMD_CONDITION_DELAY: (1,),
    mavlink.MAV_CMD_DO_JUMP: (1, 2),
    mavlink.MAV_CMD_DO_CHANGE_SPEED: (2,),
    mavlink.MAV_CMD_DO_LAND_START: (),
    mavlink.MAV_CMD_DO_SET_CAM_TRIGG_DIST: (1,),
}
_POLYGON_VERTEX = frozenset(
    {
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    }
)
_CIRCLE = frozenset(
    {mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
)
_INVALID_PARAM = (
    mavlink.MAV_MISSION_INVALID_PARAM1,
    mavlink.MAV_MISSION_INVALID_PARAM2,
    mavlink.MAV_MISSION_INVALID_PARAM3,
    mavlink.MAV_MISSION_INVALID_PARAM4,
)
_LAT_LIMIT_E7 = 900_000_000
_LON_LIMIT_E7 = 1_800_000_000
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1
_SEVERITY_CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
_ACCEPTED_TARGET_COMPONENTS = (0, mavlink.MAV_COMP_ID_MISSIONPLANNER)


@dataclass(frozen=True, slots=True)
class PlanIds:
    """Opaque ids of the stored plans (0 = empty), as MISSION_CURRENT reports them."""

    mission: int = 0
    fence: int = 0
    rally: int = 0


@dataclass(frozen=True, slots=True)
class MissionChanged:
    """A plan was stored (upload completed) or cleared (count 0, CLEAR_ALL)."""

    mission_type: MissionType
    items: tuple[MissionItem, ...]
    plan_id: int
    current_seq: int
    sender: Sender

    @property
    def text(self) -> str:
        """One-line description for an event log."""
        return f"{self.mission_type.name.lower()} plan: {len(self.items)} items"


@dataclass(frozen=True, slots=True)
class MissionCurrentChanged:
    """MISSION_SET_CURRENT selected item ``seq`` of the mission."""

    seq: int
    sender: Sender

    @property
    def text(self) -> str:
        """One-line description for an event log."""
        return f"mission current item set to {self.seq}"


@dataclass(frozen=True, slots=True)
class TransferAborted:
    """An upload or download ended without success."""

    mission_type: MissionType
    partner: Sender
    reason: str

    @property
    def text(self) -> str:
        """One-line description for an event log."""
        return (
            f"{self.mission_type.name.lower()} transfer with {self.partner} aborted: {self.reason}"
        )


MissionEvent = MissionChanged | MissionCurrentChanged | TransferAborted


@dataclass(slots=True)
class _Upload:
    partner: Sender
    mission_type: MissionType
    count: int
    items: list[MissionItem]
    int_mode: bool
    last_recv_s: float
    last_request_s: float


@dataclass(slots=True)
class _Download:
    mission_type: MissionType
    items: tuple[MissionItem, ...]
    last_recv_s: float
    served_last: bool = False


@dataclass(frozen=True, slots=True)
class _Completed:
    partner: Sender
    mission_type: MissionType
    count: int
    plan_id: int


class MissionService:
    """PX4-style mission, geofence and rally storage and transfer protocol for one aircraft.

    Parameters
    ----------
    sysid, compid : int
        The aircraft's MAVLink ids; requests must target ``sysid`` (or 0) and ``compid``,
        0 or 190 (MAV_COMP_ID_MISSIONPLANNER, which PX4 also accepts).
    capacity : dict
        Largest plan per :class:`MissionType`.
    retry_s : float
        Silence after which the expected upload item is requested again (wall time).
    timeout_s : float
        Silence from the peer after which a transfer is abandoned (wall time).
    """

    handles = frozenset(
        {
            mavlink.MAVLINK_MSG_ID_MISSION_COUNT,
            mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT,
            mavlink.MAVLINK_MSG_ID_MISSION_ITEM,
            mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
            mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
            mavlink.MAVLINK_MSG_ID_MISSION_REQUEST,
            mavlink.MAVLINK_MSG_ID_MISSION_ACK,
            mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL,
            mavlink.MAVLINK_MSG_ID_MISSION_SET_CURRENT,
        }
    )

    def __init__(
        self,
        sysid: int,
        compid: int = 1,
        *,
        capacity: dict[MissionType, int] | None = None,
        retry_s: float = 0.25,
        timeout_s: float = 5.0,
    ) -> None:
        if not 0.0 < retry_s < timeout_s:
            raise ValueError(f"need 0 < retry_s < timeout_s, got {retry_s}, {timeout_s}")
        self.sysid = sysid
        self.compid = compid
        self.capacity = dict(DEFAULT_CAPACITY if capacity is None else capacity)
        self.retry_s = retry_s
        self.timeout_s = timeout_s
        self.ignored = 0
        self._plans: dict[MissionType, tuple[MissionItem, ...]] = {t: () for t in _PLAN_TYPES}
        self._plan_ids: dict[MissionType, int] = {t: 0 for t in _PLAN_TYPES}
        self._current_seq = 0
        self._upload: _Upload | None = None
        self._completed: _Completed | None = None
        self._downloads: dict[Sender, _Download] = {}
        self._events: list[MissionEvent] = []

    # ----------------------------------------------------------------- accessors
    @property
    def mission_items(self) -> tuple[MissionItem, ...]:
        """The stored mission."""
        return self._plans[MissionType.MISSION]

    @property
    def fence_items(self) -> tuple[MissionItem, ...]:
        """The stored geofence items."""
        return self._plans[MissionType.FENCE]

    @property
    def rally_items(self) -> tuple[MissionItem, ...]:
        """The stored rally points."""
        return self._plans[MissionType.RALLY]

    @property
    def plan_ids(self) -> PlanIds:
        """Opaque ids of the three stored plans."""
        ids = self._plan_ids
        return PlanIds(ids[MissionType.MISSION], ids[MissionType.FENCE], ids[MissionType.RALLY])

    @property
    def current_seq(self) -> int:
        """The mission item flagged as current."""
        return self._current_seq

    @property
    def uploading(self) -> bool:
        """True while an upload is in progress."""
        return self._upload is not None

    def set_current(self, seq: int) -> bool:
        """Make mission item ``seq`` current; False (and no change) if there is no such item."""
        if not 0 <= seq < len(self.mission_items):
            return False
        self._current_seq = seq
        return True

    def take_events(self) -> list[MissionEvent]:
        """Events since the last call, oldest first."""
        events, self._events = self._events, []
        return events

    # ----------------------------------------------------------------- shell interface
    def handle(
        self, msg: mavlink.MAVLink_message, sender: Sender, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        """Answer one mission-protocol message from ``sender`` received at ``now_s``."""
        msg_id = msg.get_msgId()
        if msg_id not in self.handles:
            return []
        if msg.target_system not in (0, self.sysid) or msg.target_component not in (
            self.compid,
            *_ACCEPTED_TARGET_COMPONENTS,
        ):
            self.ignored += 1
            return []
        if msg_id == mavlink.MAVLINK_MSG_ID_MISSION_COUNT:
            return self._on_count(msg, sender, now_s)
        if msg_id in (mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM):
            return self._on_item(msg, sender, now_s)
        if msg_id == mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST:
            return self._on_request_list(msg, sender, now_s)
        if msg_id in (
            mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
            mavlink.MAVLINK_MSG_ID_MISSION_REQUEST,
        ):
            return self._on_request(msg, sender, now_s)
        if msg_id == mavlink.MAVLINK_MSG_ID_MISSION_ACK:
            return self._on_ack(msg, sender, now_s)
        if msg_id == mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL:
            return self._on_clear_all(msg, sender)
        return self._on_set_current(msg, sender)

    def poll(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Upload re-requests and timeouts; expiry of finished or stalled downloads."""
        out: list[mavlink.MAVLink_message] = []
        upload = self._upload
        if upload is not None:
            if now_s - upload.last_recv_s >= self.timeout_s:
                self._abort_upload("timeout")
                out.append(_statustext("Operation timeout"))
            elif now_s - upload.last_request_s >= self.retry_s:
                out.append(self._request(upload, now_s))
        for partner, download in list(self._downloads.items()):
            if now_s - download.last_recv_s >= self.timeout_s:
                del self._downloads[partner]
                if not download.served_last:
                    self._events.append(
                        TransferAborted(download.mission_type, partner, "download timeout")
                    )
                    out.append(_statustext("Operation timeout"))
        return out

    # ----------------------------------------------------------------- upload
    def _on_count(
        self, msg: mavlink.MAVLink_message, sender: Sender, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        plan_type = _plan_type(msg.mission_type)
        if plan_type is None:
            return [_ack(sender, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)]
        upload = self._upload
        if upload is not None:
            if upload.partner != sender:
                return [_ack(sender, mavlink.MAV_MISSION_DENIED, plan_type)]
            upload.last_recv_s = now_s
            same = upload.mission_type == plan_type and upload.count == msg.count
            if same and not upload.items:
                return [self._request(upload, now_s)]  # our first request was lost: ask again
            # Mid-transfer, a new COUNT means the peer started over (perhaps with other items):
            # start over too rather than mix two plans.
            self._abort_upload("restarted by the uploader")
        if msg.count > self.capacity[plan_type]:
            return [_ack(sender, mavlink.MAV_MISSION_NO_SPACE, plan_type)]
        if msg.count == 0:
            self._store(plan_type, (), sender)
            return [_ack(sender, mavlink.MAV_MISSION_ACCEPTED, plan_type, 0)]
        self._completed = None
        self._upload = _Upload(sender, plan_type, msg.count, [], True, now_s, now_s)
        return [self._request(self._upload, now_s)]

    def _on_item(
        self, msg: mavlink.MAVLink_message, sender: Sender, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        upload = self._upload
        if upload is None or upload.partner != sender:
            done = self._completed
            if (
                done is not None
                and done.partner == sender
                and done.mission_type == msg.mission_type
                and msg.seq == done.count - 1
            ):
                return [_ack(sender, mavlink.MAV_MISSION_ACCEPTED, done.mission_type, done.plan_id)]
            self.ignored += 1
            return []
        upload.last_recv_s = now_s
        if msg.mission_type != upload.mission_type:
            return self._fail_upload(mavlink.MAV_MISSION_ERROR, "item of another plan type")
        upload.int_mode = msg.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT
        expected = len(upload.items)
        if msg.seq >= upload.count:
            return self._fail_upload(mavlink.MAV_MISSION_INVALID_SEQUENCE, f"seq {msg.seq}")
        if msg.seq < expected:
            return []  # duplicate of a stored item
        if msg.seq > expected:
            return [self._request(upload, now_s)]
        item, result = _parse_item(msg, upload.mission_type, upload.int_mode)
        if item is None:
            return self._fail_upload(result, f"item {msg.seq} invalid (result {result})")
        upload.items.append(item)
        if len(upload.items) < upload.count:
            return [self._request(upload, now_s)]
        self._upload = None
        items = tuple(upload.items)
        plan_id = self._store(upload.mission_type, items, sender)
        self._completed = _Completed(sender, upload.mission_type, upload.count, plan_id)
        return [_ack(sender, mavlink.MAV_MISSION_ACCEPTED, upload.mission_type, plan_id)]

    def _request(self, upload: _Upload, now_s: float) -> mavlink.MAVLink_message:
        upload.last_request_s = now_s
        kind = (
            mavlink.MAVLink_mission_request_int_message
            if upload.int_mode
            else mavlink.MAVLink_mission_request_message
        )
        return kind(*upload.partner, len(upload.items), int(upload.mission_type))

    def _fail_upload(self, result: int, reason: str) -> list[mavlink.MAVLink_message]:
        upload = self._upload
        assert upload is not None
        self._abort_upload(reason)
        return [_ack(upload.partner, result, upload.mission_type)]

    def _abort_upload(self, reason: str) -> None:
        upload = self._upload
        assert upload is not None
        self._upload = None
        self._events.append(TransferAborted(upload.mission_type, upload.partner, reason))

    def _store(self, plan_type: MissionType, items: tuple[MissionItem, ...], sender: Sender) -> int:
        plan_id = _plan_id(items)
        self._completed = None  # a stray repeat of an earlier upload's last item is not re-ACKed
        self._plans[plan_type] = items
        self._plan_ids[plan_type] = plan_id
        if plan_type is MissionType.MISSION:
            flagged = [item.seq for item in items if item.current]
            self._current_seq = flagged[-1] if flagged else 0
        self._events.append(MissionChanged(plan_type, items, plan_id, self._current_seq, sender))
        return plan_id

    # ----------------------------------------------------------------- download
    def _on_request_list(
        self, msg: mavlink.MAVLink_message, sender: Sender, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        plan_type = _plan_type(msg.mission_type)
        if plan_type is None:
            return [_ack(sender, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)]
        items = self._plans[plan_type]
        self._downloads[sender] = _Download(plan_type, items, now_s, served_last=not items)
        return [MissionCount(*sender, len(items), int(plan_type), self._plan_ids[plan_type])]

    def _on_request(
        self, msg: mavlink.MAVLink_message, sender: Sender, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        download = self._downloads.get(sender)
        if download is None or download.mission_type != msg.mission_type:
            self.ignored += 1  # PX4 ignores requests outside a download silently
            return []
        download.last_recv_s = now_s
        if msg.seq >= len(download.items):
            del self._downloads[sender]
            self._events.append(
                TransferAborted(download.mission_type, sender, f"request for seq {msg.seq}")
            )
            return [_ack(sender, mavlink.MAV_MISSION_INVALID_SEQUENCE, download.mission_type)]
        if msg.seq == len(download.items) - 1:
            download.served_last = True
        item = download.items[msg.seq]
        current = int(
            download.mission_type is MissionType.MISSION and item.seq == self._current_seq
        )
        if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT:
            return [item.to_message(*sender, current)]
        return [item.to_float_message(*sender, current)]

    def _on_ack(
        self, msg: mavlink.MAVLink_message, sender: Sender, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        download = self._downloads.get(sender)
        if download is not None and download.mission_type == msg.mission_type:
            del self._downloads[sender]
            if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                self._events.append(
                    TransferAborted(download.mission_type, sender, f"client result {msg.type}")
                )
            return []
        upload = self._upload
        if upload is None or upload.partner != sender or upload.mission_type != msg.mission_type:
            self.ignored += 1
            return []
        upload.last_recv_s = now_s
        if msg.type == mavlink.MAV_MISSION_UNSUPPORTED:
            upload.int_mode = not upload.int_mode  # the client wants the other request kind
            return [self._request(upload, now_s)]
        if msg.type != mavlink.MAV_MISSION_ACCEPTED:
            self._abort_upload(f"client result {msg.type}")
        return []

    # ----------------------------------------------------------------- clear and current
    def _on_clear_all(
        self, msg: mavlink.MAVLink_message, sender: Sender
    ) -> list[mavlink.MAVLink_message]:
        if msg.mission_type == MissionType.ALL:
            cleared: tuple[MissionType, ...] = _PLAN_TYPES
        else:
            plan_type = _plan_type(msg.mission_type)
            if plan_type is None:
                return [_ack(sender, mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)]
            cleared = (plan_type,)
        upload = self._upload
        if upload is not None:
            if upload.partner != sender:
                return [_ack(sender, mavlink.MAV_MISSION_DENIED, msg.mission_type)]
            self._abort_upload("cleared by the uploader")
        for plan_type in cleared:
            self._store(plan_type, (), sender)
        return [_ack(sender, mavlink.MAV_MISSION_ACCEPTED, msg.mission_type, 0)]

    def _on_set_current(
        self, msg: mavlink.MAVLink_message, sender: Sender
    ) -> list[mavlink.MAVLink_message]:
        if not self.set_current(msg.seq):
            return [_statustext(f"WP CURR CMD: seq {msg.seq} not in list")]
        self._events.append(MissionCurrentChanged(msg.seq, sender))
        return []


# --------------------------------------------------------------------------- helpers


def _plan_type(value: int) -> MissionType | None:
    """The storable plan type ``value`` names (ALL and unknown values give None)."""
    return MissionType(value) if value in (0, 1, 2) else None


def _plan_id(items: tuple[MissionItem, ...]) -> int:
    """CRC-32 of the items' wire fields; 0 only for an empty plan."""
    if not items:
        return 0
    crc = 0
    for it in items:
        crc = zlib.crc32(
            struct.pack(
                "<HHHBBddddiidB",
                it.seq,
                it.frame,
                it.command,
                it.current,
                it.autocontinue,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x,
                it.y,
                it.z,
                it.mission_type,
            ),
            crc,
        )
    return crc or 1


def _parse_item(
    msg: mavlink.MAVLink_message, plan_type: MissionType, int_mode: bool
) -> tuple[MissionItem | None, int]:
    """Validate a MISSION_ITEM(_INT) for ``plan_type``; (item, ACCEPTED) or (None, result)."""
    positional = _POSITIONAL[plan_type]
    if msg.command in positional:
        used = positional[msg.command]
        frames = _GLOBAL_FRAMES
    elif plan_type is MissionType.MISSION and msg.command in _NON_POSITIONAL:
        used = _NON_POSITIONAL[msg.command]
        frames = _NON_POSITIONAL_FRAMES
    else:
        return None, mavlink.MAV_MISSION_UNSUPPORTED
    if msg.frame not in frames:
        return None, mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    params = (msg.param1, msg.param2, msg.param3, msg.param4)
    for number, value in enumerate(params, start=1):
        if math.isinf(value) or (number in used and math.isnan(value)):
            return None, _INVALID_PARAM[number - 1]
    if msg.command in _POLYGON_VERTEX and not (msg.param1 >= 3 and float(msg.param1).is_integer()):
        return None, mavlink.MAV_MISSION_INVALID_PARAM1
    if msg.command in _CIRCLE and not msg.param1 > 0.0:
        return None, mavlink.MAV_MISSION_INVALID_PARAM1
    is_positional = msg.command in positional
    x, y, result = _coordinates(msg.x, msg.y, is_positional, int_mode)
    if result != mavlink.MAV_MISSION_ACCEPTED:
        return None, result
    if math.isinf(msg.z) or (is_positional and math.isnan(msg.z)):
        return None, mavlink.MAV_MISSION_INVALID_PARAM7
    item = MissionItem(
        seq=msg.seq,
        frame=msg.frame,
        command=msg.command,
        current=1 if msg.current else 0,
        autocontinue=1 if msg.autocontinue else 0,
        param1=msg.param1,
        param2=msg.param2,
        param3=msg.param3,
        param4=msg.param4,
        x=x,
        y=y,
        z=msg.z,
        mission_type=int(plan_type),
    )
    return item, mavlink.MAV_MISSION_ACCEPTED


def _coordinates(x: float, y: float, positional: bool, int_mode: bool) -> tuple[int, int, int]:
    """x/y as stored integers and a MAV_MISSION_RESULT.

    MISSION_ITEM_INT carries integers already; MISSION_ITEM carries degrees (positional) or
    plain floats, converted to degrees × 1e7 or rounded.
    """
    if not int_mode:
        if not math.isfinite(x):
            return 0, 0, mavlink.MAV_MISSION_INVALID_PARAM5_X
        if not math.isfinite(y):
            return 0, 0, mavlink.MAV_MISSION_INVALID_PARAM6_Y
        scale = 1e7 if positional else 1.0
        x, y = round(x * scale), round(y * scale)
    if positional:
        if abs(x) > _LAT_LIMIT_E7:
            return 0, 0, mavlink.MAV_MISSION_INVALID_PARAM5_X
        if abs(y) > _LON_LIMIT_E7:
            return 0, 0, mavlink.MAV_MISSION_INVALID_PARAM6_Y
    if not _INT32_MIN <= x <= _INT32_MAX:
        return 0, 0, mavlink.MAV_MISSION_INVALID_PARAM5_X
    if not _INT32_MIN <= y <= _INT32_MAX:
        return 0, 0, mavlink.MAV_MISSION_INVALID_PARAM6_Y
    return int(x), int(y), mavlink.MAV_MISSION_ACCEPTED


def _ack(partner: Sender, result: int, mission_type: int, opaque_id: int = 0) -> MissionAck:
    return MissionAck(*partner, result, int(mission_type), opaque_id)


def _statustext(text: str) -> mavlink.MAVLink_statustext_message:
    return mavlink.MAVLink_statustext_message(_SEVERITY_CRITICAL, text.encode("ascii"))
