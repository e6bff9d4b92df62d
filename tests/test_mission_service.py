"""Mission, geofence and rally protocol of the emulator, driven in-process through the codec.

The clients are the project's own (:mod:`mavwire.mission_client`), which retry like MAVSDK and
QGroundControl (0.5 s per step, 5 tries, and during the item phase they wait for the vehicle to
re-request rather than resending); the link between them and the vehicle can lose messages with
a seeded random generator. The last test runs the same clients over UDP against the emulator
process, through :class:`mavwire.testing.MavClient`.
"""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fake_autopilot.services.mission import (
    MissionChanged,
    MissionCurrentChanged,
    MissionService,
    TransferAborted,
)
from mavwire.codec import Codec, mavlink
from mavwire.mission_client import MissionDownload, MissionTransfer, MissionUpload
from mavwire.mission_items import AltitudeReference, MissionItem, MissionType
from mavwire.mission_messages import opaque_id
from mavwire.testing import MavClient, Wire
from tests.emulator_harness import running_emulator

SYSID = 1
GCS = (255, 190)
COMPANION = (191, 191)
DT_S = 0.01
HOME_LAT_E7, HOME_LON_E7 = 473977420, 85455940

WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
LOITER_UNLIM = mavlink.MAV_CMD_NAV_LOITER_UNLIM
LOITER_TURNS = mavlink.MAV_CMD_NAV_LOITER_TURNS
TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
RTL = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
POLYGON_INCL = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
CIRCLE_INCL = mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
RALLY = mavlink.MAV_CMD_NAV_RALLY_POINT
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
REL_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MISSION_FRAME = mavlink.MAV_FRAME_MISSION


def item(
    seq: int,
    command: int = WAYPOINT,
    frame: int = REL,
    *,
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, math.nan),
    x: int | None = None,
    y: int | None = None,
    z: float = 60.0,
    mission_type: MissionType = MissionType.MISSION,
    current: int = 0,
) -> MissionItem:
    return MissionItem(
        seq=seq,
        frame=frame,
        command=command,
        current=current,
        autocontinue=1,
        param1=params[0],
        param2=params[1],
        param3=params[2],
        param4=params[3],
        x=HOME_LAT_E7 + 1000 * seq if x is None else x,
        y=HOME_LON_E7 + 2000 * seq if y is None else y,
        z=z,
        mission_type=int(mission_type),
    )


def item_int(it: MissionItem, target: tuple[int, int] = (SYSID, 1)) -> mavlink.MAVLink_message:
    return it.to_message(*target)


def same_item(a: MissionItem, b: MissionItem) -> bool:
    """Field equality with NaN equal to NaN."""
    for name in MissionItem.__slots__:
        u, v = getattr(a, name), getattr(b, name)
        if not (u == v or (isinstance(u, float) and math.isnan(u) and math.isnan(v))):
            return False
    return True


def as_downloaded(items: list[MissionItem], current_seq: int = 0) -> list[MissionItem]:
    """What a download returns: the current flag marks ``current_seq`` of a mission only."""
    return [
        MissionItem(
            **{
                **{name: getattr(it, name) for name in MissionItem.__slots__},
                "current": int(it.mission_type == MissionType.MISSION and it.seq == current_seq),
            }
        )
        for it in items
    ]


def float32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


# --------------------------------------------------------------------------- link and clients


@dataclass
class Link:
    """Vehicle ↔ clients over real MAVLink 2 frames, one DT_S step of latency each way, with
    seeded loss of chosen message types."""

    svc: MissionService
    loss: float = 0.0
    seed: int = 0
    lossy: frozenset[str] = frozenset({"MISSION_REQUEST_INT", "MISSION_ITEM_INT"})
    now_s: float = 0.0
    dropped: int = 0
    clients: dict[tuple[int, int], Client] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.rng = random.Random(self.seed)
        self.vehicle = Codec(SYSID, 1)
        self.uplink: list[tuple[Client, bytes]] = []
        self.downlink: list[bytes] = []

    def attach(self, client: Client) -> None:
        self.clients[client.ids] = client

    def _lost(self, msg: mavlink.MAVLink_message) -> bool:
        if msg.get_type() in self.lossy and self.rng.random() < self.loss:
            self.dropped += 1
            return True
        return False

    def up(self, client: Client, msgs: Iterable[mavlink.MAVLink_message]) -> None:
        self.uplink += [(client, client.codec.encode(m)) for m in msgs if not self._lost(m)]

    def down(self, msgs: Iterable[mavlink.MAVLink_message]) -> None:
        self.downlink += [self.vehicle.encode(m) for m in msgs if not self._lost(m)]

    def step(self) -> None:
        self.now_s += DT_S
        uplink, self.uplink = self.uplink, []
        for client, frame in uplink:
            for decoded in self.vehicle.decode(frame):
                self.down(self.svc.handle(decoded, client.ids, self.now_s))
        self.down(self.svc.poll(self.now_s))
        downlink, self.downlink = self.downlink, []
        for frame in downlink:
            for client in list(self.clients.values()):
                for msg in client.codec.decode(frame):
                    target = (
                        getattr(msg, "target_system", None),
                        getattr(msg, "target_component", None),
                    )
                    if target in ((None, None), client.ids):
                        self.up(client, client.on_message(msg, self.now_s))
        for client in list(self.clients.values()):
            self.up(client, client.tick(self.now_s))

    def run(self, until: Callable[[], bool], max_s: float = 60.0) -> None:
        """Advance time in DT_S steps until ``until()`` is true (fail after ``max_s``)."""
        end = self.now_s + max_s
        while not until():
            assert self.now_s < end, "transfer did not finish"
            self.step()


class Client:
    """One client of the link: its ids, codec and transfer, and the STATUSTEXTs it heard."""

    def __init__(self, ids: tuple[int, int], transfer: MissionTransfer) -> None:
        self.ids = ids
        self.codec = Codec(*ids)
        self.transfer = transfer
        self.statustexts: list[str] = []

    def start(self, now_s: float) -> list[mavlink.MAVLink_message]:
        return self.transfer.start(now_s)

    def on_message(
        self, msg: mavlink.MAVLink_message, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        if msg.get_type() == "STATUSTEXT":
            self.statustexts.append(msg.text)
        return self.transfer.handle(msg, now_s)

    def tick(self, now_s: float) -> list[mavlink.MAVLink_message]:
        return self.transfer.poll(now_s)


def run(link: Link, ids: tuple[int, int], transfer: MissionTransfer) -> Client:
    client = Client(ids, transfer)
    link.attach(client)
    link.up(client, client.start(link.now_s))
    link.run(lambda: transfer.finished)
    return client


def upload(
    link: Link, items: list[MissionItem], mission_type: MissionType, ids=GCS
) -> MissionUpload:
    transfer = MissionUpload(SYSID, 1, items, mission_type)
    run(link, ids, transfer)
    return transfer


def download(link: Link, mission_type: MissionType, ids=GCS) -> MissionDownload:
    transfer = MissionDownload(SYSID, 1, mission_type)
    run(link, ids, transfer)
    return transfer


# --------------------------------------------------------------------------- plans

MISSION = [
    item(0, TAKEOFF, params=(15.0, 0.0, 0.0, math.nan), z=40.0, current=1),
    item(1, WAYPOINT, z=60.0),
    item(2, LOITER_TURNS, params=(2.0, 0.0, 80.0, math.nan), z=80.0),
    item(3, DO_CHANGE_SPEED, MISSION_FRAME, params=(0.0, 20.0, -1.0, 0.0), x=0, y=0, z=0.0),
    item(4, RTL, MISSION_FRAME, params=(0.0, 0.0, 0.0, 0.0), x=0, y=0, z=0.0),
]
FENCE = [
    item(i, POLYGON_INCL, params=(4.0, 0.0, 0.0, 0.0), z=0.0, mission_type=MissionType.FENCE)
    for i in range(4)
] + [item(4, CIRCLE_INCL, params=(1500.0, 0.0, 0.0, 0.0), mission_type=MissionType.FENCE)]
RALLY_POINTS = [item(i, RALLY, mission_type=MissionType.RALLY) for i in range(3)]
PLANS = {MissionType.MISSION: MISSION, MissionType.FENCE: FENCE, MissionType.RALLY: RALLY_POINTS}


@pytest.mark.parametrize("mission_type", list(PLANS))
def test_upload_download_round_trip(mission_type: MissionType) -> None:
    link = Link(MissionService(SYSID))
    items = PLANS[mission_type]
    up = upload(link, items, mission_type)
    assert up.ok and up.ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert up.ack.mission_type == mission_type
    plan_id = getattr(link.svc.plan_ids, mission_type.name.lower())
    assert plan_id != 0
    assert up.plan_id == opaque_id(up.ack) == plan_id
    stored = {
        MissionType.MISSION: link.svc.mission_items,
        MissionType.FENCE: link.svc.fence_items,
        MissionType.RALLY: link.svc.rally_items,
    }[mission_type]
    assert len(stored) == len(items) and all(map(same_item, stored, items))
    (changed,) = [e for e in link.svc.take_events() if isinstance(e, MissionChanged)]
    assert changed.mission_type == mission_type and changed.plan_id == plan_id
    assert changed.sender == GCS
    down = download(link, mission_type, ids=COMPANION)
    assert down.ok
    assert down.plan_id == plan_id
    assert len(down.items) == len(items)
    assert all(map(same_item, down.items, as_downloaded(items)))
    assert not link.svc.uploading


def test_other_plans_are_untouched_by_an_upload() -> None:
    link = Link(MissionService(SYSID))
    upload(link, FENCE, MissionType.FENCE)
    upload(link, MISSION, MissionType.MISSION)
    assert len(link.svc.fence_items) == len(FENCE)
    assert link.svc.plan_ids.rally == 0


@pytest.mark.parametrize("seed", range(6))
def test_lossy_link_still_completes_both_ways(seed: int) -> None:
    items = [item(i, WAYPOINT, z=50.0 + i) for i in range(60)]
    link = Link(MissionService(SYSID), loss=0.05, seed=seed)
    up = upload(link, items, MissionType.MISSION)
    assert up.ok
    down = download(link, MissionType.MISSION)
    assert down.ok
    assert len(down.items) == len(items)
    assert all(map(same_item, down.items, as_downloaded(items)))
    assert link.dropped > 0  # the loss really happened


def test_lossy_link_recovery_uses_the_250_ms_re_request() -> None:
    items = [item(i) for i in range(40)]
    link = Link(MissionService(SYSID), loss=0.05, seed=3, lossy=frozenset({"MISSION_ITEM_INT"}))
    up = upload(link, items, MissionType.MISSION)
    assert up.ok
    assert link.dropped > 0
    assert len(up.requests) == len(items) + link.dropped  # one re-request per lost item
    repeats = [
        t1 - t0
        for (t0, seq0), (t1, seq1) in zip(up.requests, up.requests[1:], strict=False)
        if seq0 == seq1
    ]
    assert len(repeats) == link.dropped
    # Re-requested 250 ms after the request whose item was lost (to the simulation step).
    assert all(0.25 - 1e-9 <= gap <= 0.25 + DT_S + 1e-9 for gap in repeats), repeats


PLAIN_FLOATS = st.floats(
    allow_nan=False, allow_infinity=False, width=32, min_value=-1e6, max_value=1e6
)
POSITIONAL_ITEM = st.builds(
    lambda cmd, frame, p, lat, lon, z: (cmd, frame, p, lat, lon, z),
    st.sampled_from([WAYPOINT, LOITER_UNLIM, TAKEOFF]),
    st.sampled_from([0, 3, 5, 6, 10, 11]),
    st.tuples(PLAIN_FLOATS, PLAIN_FLOATS, PLAIN_FLOATS, PLAIN_FLOATS | st.just(math.nan)),
    st.integers(-900_000_000, 900_000_000),
    st.integers(-1_800_000_000, 1_800_000_000),
    PLAIN_FLOATS,
)
OTHER_ITEM = st.builds(
    lambda cmd, p, x, y: (cmd, MISSION_FRAME, p, x, y, 0.0),
    st.sampled_from([RTL, DO_CHANGE_SPEED]),
    st.tuples(PLAIN_FLOATS, PLAIN_FLOATS, PLAIN_FLOATS, PLAIN_FLOATS),
    st.integers(-(2**31), 2**31 - 1),
    st.integers(-(2**31), 2**31 - 1),
)


@settings(max_examples=40, deadline=None)
@given(
    specs=st.lists(POSITIONAL_ITEM | OTHER_ITEM, min_size=1, max_size=25),
    seed=st.integers(0, 2**16),
)
def test_random_missions_round_trip_over_a_lossy_link(specs: list[tuple], seed: int) -> None:
    items = [
        MissionItem(i, frame, cmd, 0, 1, *params, x, y, z, 0)
        for i, (cmd, frame, params, x, y, z) in enumerate(specs)
    ]
    link = Link(MissionService(SYSID), loss=0.05, seed=seed)
    assert upload(link, items, MissionType.MISSION).ok
    down = download(link, MissionType.MISSION)
    assert down.ok
    assert len(down.items) == len(items)
    assert all(map(same_item, down.items, as_downloaded(items)))


def _fields(it: MissionItem) -> dict[str, object]:
    return {name: getattr(it, name) for name in MissionItem.__slots__}


# --------------------------------------------------------------------------- upload details


class Scripted:
    """Hand-driven exchange: send one message at a time, inspect the replies."""

    def __init__(self, svc: MissionService | None = None) -> None:
        self.svc = svc or MissionService(SYSID)
        self.wires = {peer: Wire(peer, (SYSID, 1)) for peer in (GCS, COMPANION)}

    def send(
        self, msg: mavlink.MAVLink_message, now_s: float = 0.0, sender=GCS
    ) -> list[mavlink.MAVLink_message]:
        wire = self.wires[sender]
        return wire.down(self.svc.handle(wire.up(msg), sender, now_s))

    def poll(self, now_s: float) -> list[mavlink.MAVLink_message]:
        return self.wires[GCS].down(self.svc.poll(now_s))


def count(n: int, mission_type: int = 0) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_mission_count_message(SYSID, 1, n, mission_type)


def one(replies: list[mavlink.MAVLink_message], kind: str) -> mavlink.MAVLink_message:
    assert [m.get_type() for m in replies] == [kind], replies
    return replies[0]


def test_duplicate_items_are_dropped_silently() -> None:
    s = Scripted()
    assert one(s.send(count(3)), "MISSION_REQUEST_INT").seq == 0
    assert one(s.send(item_int(item(0))), "MISSION_REQUEST_INT").seq == 1
    assert s.send(item_int(item(0, z=999.0))) == []  # duplicate: ignored, not stored
    assert one(s.send(item_int(item(1))), "MISSION_REQUEST_INT").seq == 2
    ack = one(s.send(item_int(item(2))), "MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert [it.z for it in s.svc.mission_items] == [60.0, 60.0, 60.0]


def test_item_ahead_of_sequence_is_dropped_and_expected_re_requested() -> None:
    s = Scripted()
    s.send(count(3))
    assert one(s.send(item_int(item(2))), "MISSION_REQUEST_INT").seq == 0
    assert one(s.send(item_int(item(0))), "MISSION_REQUEST_INT").seq == 1


def test_expected_item_is_re_requested_after_250_ms_of_silence() -> None:
    s = Scripted()
    s.send(count(2), now_s=10.0)
    assert s.poll(10.2) == []
    assert one(s.poll(10.26), "MISSION_REQUEST_INT").seq == 0
    assert s.poll(10.4) == []
    assert one(s.poll(10.52), "MISSION_REQUEST_INT").seq == 0
    s.send(item_int(item(0)), now_s=10.6)
    assert one(s.poll(10.9), "MISSION_REQUEST_INT").seq == 1


def test_silent_uploader_is_abandoned_after_5_s() -> None:
    s = Scripted()
    upload(Link(s.svc), MISSION[:2], MissionType.MISSION)
    s.svc.take_events()
    s.send(count(3), now_s=100.0)
    s.send(item_int(item(0)), now_s=101.0)
    replies = [m for t in range(1, 400) for m in s.poll(101.0 + t * 0.01)]
    assert all(m.get_type() == "MISSION_REQUEST_INT" for m in replies)
    assert s.svc.uploading
    (text,) = s.poll(106.0)
    assert text.get_type() == "STATUSTEXT" and text.text == "Operation timeout"
    assert text.severity == mavlink.MAV_SEVERITY_CRITICAL
    assert not s.svc.uploading
    assert len(s.svc.mission_items) == 2  # the old mission stays
    (event,) = s.svc.take_events()
    assert isinstance(event, TransferAborted) and event.reason == "timeout"
    assert s.poll(107.0) == []


def test_second_uploader_is_denied_while_busy() -> None:
    link = Link(MissionService(SYSID))
    first = Client(GCS, MissionUpload(SYSID, 1, MISSION, MissionType.MISSION))
    second = Client(COMPANION, MissionUpload(SYSID, 1, RALLY_POINTS, MissionType.RALLY))
    link.attach(first)
    link.attach(second)
    link.up(first, first.start(0.0))
    link.step()
    link.up(second, second.start(link.now_s))
    link.run(lambda: second.transfer.finished)
    assert second.transfer.refusal == mavlink.MAV_MISSION_DENIED
    assert not first.transfer.finished
    ack = second.transfer.ack
    assert (ack.target_system, ack.target_component) == COMPANION
    link.run(lambda: first.transfer.finished)
    assert first.transfer.ok
    assert link.svc.rally_items == ()
    assert upload(link, RALLY_POINTS, MissionType.RALLY, ids=COMPANION).ok


def test_clear_all_from_another_peer_during_an_upload_is_denied() -> None:
    s = Scripted()
    s.send(count(2))
    clear = mavlink.MAVLink_mission_clear_all_message(SYSID, 1, 0)
    assert one(s.send(clear, sender=COMPANION), "MISSION_ACK").type == mavlink.MAV_MISSION_DENIED
    assert s.svc.uploading


def test_repeated_count_asks_again_for_the_first_item() -> None:
    s = Scripted()
    assert one(s.send(count(3)), "MISSION_REQUEST_INT").seq == 0
    assert one(s.send(count(3)), "MISSION_REQUEST_INT").seq == 0  # our request was lost
    assert s.svc.take_events() == []


def test_count_in_mid_transfer_restarts_the_upload() -> None:
    s = Scripted()
    s.send(count(2))
    s.send(item_int(item(0, z=10.0)))
    assert one(s.send(count(2)), "MISSION_REQUEST_INT").seq == 0
    assert isinstance(s.svc.take_events()[0], TransferAborted)
    s.send(item_int(item(0, z=20.0)))
    assert one(s.send(item_int(item(1, z=21.0))), "MISSION_ACK").type == 0
    assert [it.z for it in s.svc.mission_items] == [20.0, 21.0]  # no item of the first attempt


def test_repeated_last_item_after_completion_is_acked_again() -> None:
    s = Scripted()
    s.send(count(1))
    first = one(s.send(item_int(item(0))), "MISSION_ACK")
    again = one(s.send(item_int(item(0))), "MISSION_ACK")
    assert first.type == again.type == mavlink.MAV_MISSION_ACCEPTED
    assert opaque_id(again) == opaque_id(first) == s.svc.plan_ids.mission


def test_count_zero_and_clear_all() -> None:
    link = Link(MissionService(SYSID))
    for mission_type, items in PLANS.items():
        upload(link, items, mission_type)
    s = Scripted(link.svc)
    ack = one(s.send(count(0, mission_type=1)), "MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and ack.mission_type == 1
    assert link.svc.fence_items == () and link.svc.plan_ids.fence == 0
    clear = mavlink.MAVLink_mission_clear_all_message(SYSID, 1, 0)
    assert one(s.send(clear), "MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
    assert link.svc.mission_items == () and len(link.svc.rally_items) == 3
    clear_all = mavlink.MAVLink_mission_clear_all_message(SYSID, 1, 255)
    ack = one(s.send(clear_all), "MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and ack.mission_type == 255
    assert link.svc.rally_items == () and link.svc.plan_ids.rally == 0
    assert download(link, MissionType.RALLY).items == []


def test_set_current() -> None:
    link = Link(MissionService(SYSID))
    upload(link, MISSION, MissionType.MISSION)
    assert link.svc.current_seq == 0  # item 0 was flagged current
    link.svc.take_events()
    s = Scripted(link.svc)
    assert s.send(mavlink.MAVLink_mission_set_current_message(SYSID, 1, 2)) == []
    assert link.svc.current_seq == 2
    assert link.svc.take_events() == [MissionCurrentChanged(2, GCS)]
    flags = [it.current for it in download(link, MissionType.MISSION).items]
    assert flags == [0, 0, 1, 0, 0]
    text = one(s.send(mavlink.MAVLink_mission_set_current_message(SYSID, 1, 5)), "STATUSTEXT")
    assert "not in list" in text.text
    assert link.svc.current_seq == 2
    assert link.svc.set_current(4) and link.svc.current_seq == 4
    assert not link.svc.set_current(-1)


def _bad(mission_type: MissionType = MissionType.MISSION, **changes: object) -> MissionItem:
    base = {MissionType.MISSION: MISSION[1], MissionType.FENCE: FENCE[0]}[mission_type]
    return MissionItem(**{**_fields(base), "seq": 0, **changes})


@pytest.mark.parametrize(
    ("bad", "mission_type", "result"),
    [
        (_bad(x=900_000_001), 0, mavlink.MAV_MISSION_INVALID_PARAM5_X),
        (_bad(y=-1_800_000_001), 0, mavlink.MAV_MISSION_INVALID_PARAM6_Y),
        (_bad(z=math.nan), 0, mavlink.MAV_MISSION_INVALID_PARAM7),
        (_bad(z=math.inf), 0, mavlink.MAV_MISSION_INVALID_PARAM7),
        (_bad(param1=math.inf), 0, mavlink.MAV_MISSION_INVALID_PARAM1),
        (_bad(param3=-math.inf), 0, mavlink.MAV_MISSION_INVALID_PARAM3),
        (_bad(command=LOITER_TURNS, param1=math.nan), 0, mavlink.MAV_MISSION_INVALID_PARAM1),
        (_bad(command=DO_CHANGE_SPEED, frame=2, param2=math.nan), 0, 7),  # INVALID_PARAM2
        (_bad(frame=mavlink.MAV_FRAME_LOCAL_NED), 0, mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        (_bad(frame=MISSION_FRAME), 0, mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
        (_bad(command=12345), 0, mavlink.MAV_MISSION_UNSUPPORTED),
        (_bad(command=RALLY), 0, mavlink.MAV_MISSION_UNSUPPORTED),
        (_bad(command=WAYPOINT, mission_type=1), 1, mavlink.MAV_MISSION_UNSUPPORTED),
        (_bad(MissionType.FENCE, param1=2.0), 1, mavlink.MAV_MISSION_INVALID_PARAM1),
        (_bad(MissionType.FENCE, param1=3.5), 1, mavlink.MAV_MISSION_INVALID_PARAM1),
        (
            _bad(MissionType.FENCE, command=CIRCLE_INCL, param1=0.0),
            1,
            mavlink.MAV_MISSION_INVALID_PARAM1,
        ),
        (_bad(seq=5), 0, mavlink.MAV_MISSION_INVALID_SEQUENCE),
    ],
)
def test_invalid_item_is_rejected_with_its_result(
    bad: MissionItem, mission_type: int, result: int
) -> None:
    link = Link(MissionService(SYSID))
    upload(link, PLANS[MissionType(mission_type)], MissionType(mission_type))
    before = (link.svc.mission_items, link.svc.fence_items, link.svc.plan_ids)
    link.svc.take_events()
    s = Scripted(link.svc)
    s.send(count(2, mission_type))
    ack = one(s.send(item_int(bad)), "MISSION_ACK")
    assert ack.type == result and ack.mission_type == mission_type
    assert not link.svc.uploading
    assert (link.svc.mission_items, link.svc.fence_items, link.svc.plan_ids) == before
    assert isinstance(link.svc.take_events()[0], TransferAborted)


def test_nan_in_unused_params_is_accepted() -> None:
    s = Scripted()
    s.send(count(1))
    wp = item(0, params=(math.nan, math.nan, math.nan, math.nan))
    assert one(s.send(item_int(wp)), "MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED


def test_too_many_items_get_no_space() -> None:
    s = Scripted(MissionService(SYSID, capacity={t: 4 for t in list(MissionType)[:3]}))
    assert one(s.send(count(5)), "MISSION_ACK").type == mavlink.MAV_MISSION_NO_SPACE
    assert not s.svc.uploading
    assert one(s.send(count(4)), "MISSION_REQUEST_INT").seq == 0


@pytest.mark.parametrize("kind", ["count", "list", "clear"])
def test_unknown_mission_type_is_unsupported(kind: str) -> None:
    msg = {
        "count": count(2, mission_type=7),
        "list": mavlink.MAVLink_mission_request_list_message(SYSID, 1, 7),
        "clear": mavlink.MAVLink_mission_clear_all_message(SYSID, 1, 7),
    }[kind]
    ack = one(Scripted().send(msg), "MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_UNSUPPORTED and ack.mission_type == 7


def test_messages_for_another_vehicle_are_ignored() -> None:
    s = Scripted()
    assert s.send(mavlink.MAVLink_mission_count_message(SYSID + 1, 1, 2, 0)) == []
    assert s.send(mavlink.MAVLink_mission_count_message(SYSID, 77, 2, 0)) == []
    assert s.svc.ignored == 2 and not s.svc.uploading
    # Broadcast and QGC's MISSIONPLANNER component id are accepted, as PX4 does.
    assert one(s.send(mavlink.MAVLink_mission_request_list_message(0, 0, 0)), "MISSION_COUNT")
    assert one(s.send(mavlink.MAVLink_mission_request_list_message(SYSID, 190, 0)), "MISSION_COUNT")


# --------------------------------------------------------------------------- legacy and download


def test_legacy_mission_item_upload_switches_to_mission_request() -> None:
    s = Scripted()
    s.send(count(2))
    lat, lon = 47.3977419, 8.5455940
    legacy = mavlink.MAVLink_mission_item_message(
        SYSID, 1, 0, REL, WAYPOINT, 0, 1, 0.0, 0.0, 0.0, math.nan, lat, lon, 50.0, 0
    )
    assert one(s.send(legacy), "MISSION_REQUEST").seq == 1
    assert one(s.poll(1.0), "MISSION_REQUEST").seq == 1  # re-requests keep the legacy kind
    assert s.svc.mission_items == ()  # not complete yet
    s.send(item_int(item(1)))
    first = s.svc.mission_items[0]
    # The legacy message carries float32 degrees; they are stored as degrees × 1e7.
    assert (first.x, first.y) == (round(float32(lat) * 1e7), round(float32(lon) * 1e7))
    assert first.lat_deg == pytest.approx(lat, abs=2e-6)  # float32 resolution at 47°


def test_client_refusing_request_int_gets_mission_request() -> None:
    s = Scripted()
    s.send(count(2))
    unsupported = mavlink.MAVLink_mission_ack_message(SYSID, 1, mavlink.MAV_MISSION_UNSUPPORTED, 0)
    assert one(s.send(unsupported), "MISSION_REQUEST").seq == 0


def test_legacy_download_answers_mission_request_with_mission_item() -> None:
    link = Link(MissionService(SYSID))
    upload(link, MISSION, MissionType.MISSION)
    s = Scripted(link.svc)
    one(s.send(mavlink.MAVLink_mission_request_list_message(SYSID, 1, 0)), "MISSION_COUNT")
    wp = one(s.send(mavlink.MAVLink_mission_request_message(SYSID, 1, 1, 0)), "MISSION_ITEM")
    assert (wp.x, wp.y) == (float32(MISSION[1].lat_deg), float32(MISSION[1].lon_deg))
    speed = one(s.send(mavlink.MAVLink_mission_request_message(SYSID, 1, 3, 0)), "MISSION_ITEM")
    assert speed.command == DO_CHANGE_SPEED and speed.param2 == 20.0


def test_two_peers_download_at_once() -> None:
    link = Link(MissionService(SYSID))
    upload(link, MISSION, MissionType.MISSION)
    a = MissionDownload(SYSID, 1, MissionType.MISSION)
    b = MissionDownload(SYSID, 1, MissionType.MISSION)
    for ids, transfer in ((GCS, a), (COMPANION, b)):
        client = Client(ids, transfer)
        link.attach(client)
        link.up(client, client.start(link.now_s))
    link.run(lambda: a.finished and b.finished)
    assert a.ok and b.ok
    assert all(map(same_item, a.items, b.items)) and len(a.items) == len(MISSION)


def test_download_request_beyond_the_plan_is_an_invalid_sequence() -> None:
    s = Scripted()
    one(s.send(mavlink.MAVLink_mission_request_list_message(SYSID, 1, 0)), "MISSION_COUNT")
    ack = one(s.send(mavlink.MAVLink_mission_request_int_message(SYSID, 1, 0, 0)), "MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE


def test_request_outside_a_download_is_ignored() -> None:
    s = Scripted()
    assert s.send(mavlink.MAVLink_mission_request_int_message(SYSID, 1, 0, 0)) == []


def test_download_without_final_ack_expires_quietly() -> None:
    link = Link(MissionService(SYSID))
    upload(link, MISSION, MissionType.MISSION)
    # MAVProxy sends no final ACK: on this link every MISSION_ACK is lost.
    quiet = Link(link.svc, loss=1.0, lossy=frozenset({"MISSION_ACK"}), now_s=link.now_s)
    client = run(quiet, GCS, MissionDownload(SYSID, 1, MissionType.MISSION))
    assert len(client.transfer.items) == len(MISSION)
    quiet.run(lambda: quiet.now_s > 20.0)
    assert client.statustexts == []


def test_abandoned_download_times_out_with_a_statustext() -> None:
    s = Scripted()
    link = Link(s.svc)
    upload(link, MISSION, MissionType.MISSION)
    s.send(mavlink.MAVLink_mission_request_list_message(SYSID, 1, 0), now_s=50.0)
    s.send(mavlink.MAVLink_mission_request_int_message(SYSID, 1, 0, 0), now_s=50.5)
    assert s.poll(55.0) == []
    assert one(s.poll(55.6), "STATUSTEXT").text == "Operation timeout"


# --------------------------------------------------------------------------- frames


@pytest.mark.parametrize(
    ("frame", "z", "reference", "rel_m"),
    [
        (mavlink.MAV_FRAME_GLOBAL, 548.0, AltitudeReference.AMSL, 60.0),
        (mavlink.MAV_FRAME_GLOBAL_INT, 548.0, AltitudeReference.AMSL, 60.0),
        (REL, 60.0, AltitudeReference.RELATIVE, 60.0),
        (REL_INT, 60.0, AltitudeReference.RELATIVE, 60.0),
        (mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, 60.0, AltitudeReference.TERRAIN, 60.0),
        (mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, 60.0, AltitudeReference.TERRAIN, 60.0),
    ],
)
def test_frames_give_altitude_above_home(
    frame: int, z: float, reference: AltitudeReference, rel_m: float
) -> None:
    wp = item(1, WAYPOINT, frame, z=z)
    assert wp.altitude_reference is reference
    assert wp.altitude_rel_home_m(home_alt_amsl_m=488.0) == pytest.approx(rel_m)


def test_same_waypoint_in_int_and_plain_frames_uploads_alike() -> None:
    link = Link(MissionService(SYSID))
    upload(link, [item(0, frame=REL), item(1, frame=REL_INT)], MissionType.MISSION)
    a, b = link.svc.mission_items
    assert a.altitude_rel_home_m(488.0) == b.altitude_rel_home_m(488.0)
    assert (a.lat_deg, a.lon_deg) != (b.lat_deg, b.lon_deg)  # distinct points, same geometry rules
    assert a.frame == REL and b.frame == REL_INT  # downloads show what was uploaded


def test_non_positional_item_has_no_altitude() -> None:
    rtl = MISSION[4]
    assert not rtl.is_positional
    assert rtl.altitude_reference is AltitudeReference.NONE
    with pytest.raises(ValueError, match="no altitude"):
        rtl.altitude_rel_home_m(488.0)


def test_service_rejects_inconsistent_timers() -> None:
    with pytest.raises(ValueError, match="retry_s"):
        MissionService(SYSID, retry_s=5.0, timeout_s=1.0)


# --------------------------------------------------------------------------- hostile input

ANY_FLOAT = st.floats(width=32)
ANY_PEER = st.sampled_from([GCS, COMPANION, (1, 1)])
MISSION_TYPES = st.sampled_from([0, 1, 2, 3, 255])
SMALL_SEQ = st.integers(0, 6)
HOSTILE = st.one_of(
    st.builds(
        lambda n, t: mavlink.MAVLink_mission_count_message(SYSID, 1, n, t),
        st.integers(0, 8) | st.just(65535),
        MISSION_TYPES,
    ),
    st.builds(
        lambda seq, frame, cmd, p, x, y, z, t: mavlink.MAVLink_mission_item_int_message(
            SYSID, 1, seq, frame, cmd, 0, 1, *p, x, y, z, t
        ),
        SMALL_SEQ,
        st.integers(0, 255),
        st.sampled_from([16, 17, 18, 20, 177, 178, 5001, 5003, 5100, 0, 65535]),
        st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT),
        st.integers(-(2**31), 2**31 - 1),
        st.integers(-(2**31), 2**31 - 1),
        ANY_FLOAT,
        MISSION_TYPES,
    ),
    st.builds(
        lambda seq, cmd, x, y, z, t: mavlink.MAVLink_mission_item_message(
            SYSID, 1, seq, 3, cmd, 0, 1, 0.0, 0.0, 0.0, 0.0, x, y, z, t
        ),
        SMALL_SEQ,
        st.sampled_from([16, 20]),
        ANY_FLOAT,
        ANY_FLOAT,
        ANY_FLOAT,
        MISSION_TYPES,
    ),
    st.builds(lambda t: mavlink.MAVLink_mission_request_list_message(SYSID, 1, t), MISSION_TYPES),
    st.builds(
        lambda seq, t: mavlink.MAVLink_mission_request_int_message(SYSID, 1, seq, t),
        SMALL_SEQ,
        MISSION_TYPES,
    ),
    st.builds(
        lambda seq, t: mavlink.MAVLink_mission_request_message(SYSID, 1, seq, t),
        SMALL_SEQ,
        MISSION_TYPES,
    ),
    st.builds(
        lambda r, t: mavlink.MAVLink_mission_ack_message(SYSID, 1, r, t),
        st.integers(0, 15),
        MISSION_TYPES,
    ),
    st.builds(lambda t: mavlink.MAVLink_mission_clear_all_message(SYSID, 1, t), MISSION_TYPES),
    st.builds(
        lambda seq: mavlink.MAVLink_mission_set_current_message(SYSID, 1, seq),
        st.integers(0, 65535),
    ),
)


@settings(max_examples=100, deadline=None)
@given(script=st.lists(st.tuples(HOSTILE, ANY_PEER, st.floats(0.0, 3.0)), min_size=1, max_size=40))
def test_arbitrary_message_sequences_never_break_the_service(script: list[tuple]) -> None:
    svc = MissionService(SYSID, capacity={t: 5 for t in list(MissionType)[:3]})
    wire = Wire(GCS, (SYSID, 1))
    now_s = 0.0
    for msg, peer, dt_s in script:
        now_s += dt_s
        out = svc.handle(wire.up(msg), peer, now_s) + svc.poll(now_s)
        for reply in out:
            wire.vehicle.encode(reply)  # every reply is a well-formed message
            target = getattr(reply, "target_system", None), getattr(reply, "target_component", None)
            assert target in ((None, None), peer) or reply.get_type() in (
                "MISSION_REQUEST_INT",
                "MISSION_REQUEST",
                "MISSION_ACK",
            )
        for plan in (svc.mission_items, svc.fence_items, svc.rally_items):
            assert len(plan) <= 5
            assert [it.seq for it in plan] == list(range(len(plan)))
            for it in plan:
                assert not math.isinf(it.z) and -(2**31) <= it.x < 2**31
        assert 0 <= svc.current_seq < max(1, len(svc.mission_items))
        svc.take_events()


# --------------------------------------------------------------------------- over UDP


@pytest.mark.slow
def test_plans_round_trip_over_udp_and_the_mission_can_be_flown() -> None:
    """The test client listens where the emulator's GCS link sends (as QGroundControl does on
    14550), uploads and downloads each plan type, and switches to AUTO.MISSION."""
    auto_mission = 0x04040000  # PX4 main mode 4 (AUTO), sub mode 4 (MISSION)
    with (
        running_emulator(n_aircraft=1) as emu,
        MavClient(emu.remote_gcs_port(), listen=True) as gcs,
    ):
        gcs.wait_heartbeat()
        for mission_type, items in PLANS.items():
            upload = gcs.upload_mission(items, mission_type)
            assert upload.plan_id not in (None, 0)
            down = gcs.download_mission(mission_type)
            assert len(down) == len(items)
            assert all(map(same_item, down, as_downloaded(items)))
        ack = gcs.send_command_long(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 4)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        gcs.wait_mode(auto_mission)
