"""Exchanges on their own deadlines (companion.exchanges) and the fleet's dispatch by message id.

The deadline of each sans-IO exchange is checked with a fake clock; the runner is checked on a
real event loop with short retry timeouts, an in-process autopilot answering (or not) through
``loop.call_soon``. Nothing asserts on wall-clock durations: each test waits for a condition.
"""

from __future__ import annotations

import asyncio
import math

from companion.exchanges import Exchanges
from companion.fleet import Fleet
from companion.link import Link
from companion.services.command import CommandRetry, CommandSender
from companion.services.heartbeat import HeartbeatState, Px4Mode
from companion.services.offboard import OffboardEntry, OffboardPolicy
from companion.services.params import ParamReader, ParamRetry
from mavwire.codec import Codec, mavlink
from mavwire.mission_client import MissionDownload, MissionRetry

AUTOPILOT = 1
COMPANION = 191
SET_MODE = mavlink.MAV_CMD_DO_SET_MODE
TIMEOUT_S = 30.0  # a generous bound on every wait; never reached when the code is right


def from_autopilot(msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    """``msg`` as the companion's codec decodes it after the autopilot packed it."""
    (decoded,) = Codec(COMPANION, COMPANION).decode(msg.pack(mavlink.MAVLink(None, AUTOPILOT, 1)))
    return decoded


def _ack(command: int, result: int) -> mavlink.MAVLink_message:
    return from_autopilot(
        mavlink.MAVLink_command_ack_message(command, result, 0, 0, COMPANION, COMPANION)
    )


def _set_mode(retry: CommandRetry | None = None) -> CommandSender:
    params = [1, 6, 0, 0, 0, 0, 0]
    return CommandSender(COMPANION, AUTOPILOT, 1, SET_MODE, params, retry or CommandRetry())


# --------------------------------------------------------------------------- deadlines (pure)


def test_command_deadline_follows_each_send_and_in_progress_then_ends() -> None:
    sender = _set_mode(CommandRetry(0.5, 2))
    assert sender.deadline_s == math.inf  # nothing sent yet
    sender.start(10.0)
    assert sender.deadline_s == 10.5
    sender.handle(_ack(SET_MODE, mavlink.MAV_RESULT_IN_PROGRESS), 10.2)
    assert sender.deadline_s == 10.7
    assert sender.poll(10.6) == [] and sender.deadline_s == 10.7
    assert len(sender.poll(10.7)) == 1 and sender.deadline_s == 11.2
    assert sender.poll(11.2) == [] and sender.finished and sender.deadline_s == math.inf


def test_param_deadline_is_the_oldest_outstanding_request() -> None:
    reader = ParamReader(AUTOPILOT, 1, ["A", "B", "C"], ParamRetry(0.5, 2, in_flight=2))
    reader.start(0.0)
    assert reader.deadline_s == 0.5
    answer = mavlink.MAVLink_param_value_message(b"A", 1.0, mavlink.MAV_PARAM_TYPE_REAL32, 3, 0)
    reader.handle(from_autopilot(answer), 0.3)  # C goes out at 0.3; B is still the oldest
    assert reader.deadline_s == 0.5
    reader.poll(0.5)  # B resent
    assert reader.deadline_s == 0.8  # now C's
    reader.poll(0.8)
    reader.poll(1.0)
    reader.poll(1.3)
    assert reader.finished and reader.failed == ["B", "C"] and reader.deadline_s == math.inf


def test_offboard_deadline_is_the_command_then_the_confirmation() -> None:
    entry = OffboardEntry(COMPANION, AUTOPILOT, OffboardPolicy(min_stream_s=1.0))
    entry.start(0.0)
    entry.on_setpoint_sent(1000)
    assert entry.on_autopilot_time(1500, 0.0) == [] and entry.deadline_s == math.inf
    (request,) = entry.on_autopilot_time(2000, 5.0)  # the stream has run 1 s: ask
    assert request.command == SET_MODE and entry.deadline_s == 5.5
    entry.handle(_ack(SET_MODE, mavlink.MAV_RESULT_ACCEPTED), 5.1)
    assert entry.deadline_s == 5.1 + entry.policy.confirm_timeout_s
    entry.on_heartbeat(HeartbeatState(5.2, Px4Mode.OFFBOARD.custom_mode, True))
    assert entry.engaged and entry.deadline_s == math.inf


def test_mission_download_deadline_restarts_with_each_request() -> None:
    timed = MissionDownload(AUTOPILOT, 1, 0, MissionRetry(0.5, 3))
    timed.start(1.0)
    assert timed.deadline_s == 1.5
    count = mavlink.MAVLink_mission_count_message(COMPANION, COMPANION, 1, 0)
    stray = mavlink.MAVLink_mission_count_message(COMPANION, COMPANION, 1, 1)  # other type
    assert timed.handle(from_autopilot(stray), 1.2) == [] and timed.deadline_s == 1.5
    (request,) = timed.handle(from_autopilot(count), 1.3)
    assert request.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT
    assert timed.deadline_s == 1.8
    assert timed.poll(1.7) == [] and timed.deadline_s == 1.8
    assert len(timed.poll(1.8)) == 1 and timed.deadline_s == 2.3
    timed.poll(2.3)
    assert timed.poll(2.8) == [] and timed.finished and timed.deadline_s == math.inf
    assert "no answer for the item 0" in (timed.error or "")


# --------------------------------------------------------------------------- the runner


def test_an_unanswered_command_is_retried_at_its_deadlines_until_it_gives_up() -> None:
    async def scenario() -> list[mavlink.MAVLink_message]:
        loop = asyncio.get_running_loop()
        sent: list[mavlink.MAVLink_message] = []
        sender = _set_mode(CommandRetry(0.01, 4))
        await asyncio.wait_for(Exchanges(sent.append, loop.time).run(sender), TIMEOUT_S)
        assert sender.finished and sender.result is None
        return sent

    sent = asyncio.run(scenario())
    assert [m.confirmation for m in sent] == [0, 1, 2, 3]


def test_an_answer_ends_the_exchange_without_waiting_for_its_deadline() -> None:
    async def scenario() -> CommandSender:
        loop = asyncio.get_running_loop()
        exchanges: Exchanges

        def autopilot(msg: mavlink.MAVLink_message) -> None:
            ack = _ack(msg.command, mavlink.MAV_RESULT_ACCEPTED)
            loop.call_soon(exchanges.handle, ack, loop.time())

        exchanges = Exchanges(autopilot, loop.time)
        sender = _set_mode(CommandRetry(3600.0, 1))  # a retry would never come in time
        await asyncio.wait_for(exchanges.run(sender), TIMEOUT_S)
        return sender

    sender = asyncio.run(scenario())
    assert sender.accepted and sender.tries == 1


def test_a_mission_download_recovers_from_lost_answers_on_its_deadlines() -> None:
    """The autopilot ignores the first request of every step: each step is retried once."""

    async def scenario() -> tuple[MissionDownload, list[int]]:
        loop = asyncio.get_running_loop()
        requests: list[int] = []
        answered: set[tuple[int, int]] = set()
        exchanges: Exchanges

        def autopilot(msg: mavlink.MAVLink_message) -> None:
            msg_id = msg.get_msgId()
            requests.append(msg_id)
            key = (msg_id, getattr(msg, "seq", -1))
            if msg_id == mavlink.MAVLINK_MSG_ID_MISSION_ACK or key not in answered:
                answered.add(key)
                return  # this one is "lost"
            if msg_id == mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST:
                answer = mavlink.MAVLink_mission_count_message(COMPANION, COMPANION, 2, 0)
            else:
                answer = mavlink.MAVLink_mission_item_int_message(
                    COMPANION, COMPANION, msg.seq, 3, 16, 0, 1, 0.0, 0.0, 0.0, 0.0,
                    473977420, 85455940 + 1000 * msg.seq, 100.0, 0,
                )  # fmt: skip
            loop.call_soon(exchanges.handle, from_autopilot(answer), loop.time())

        exchanges = Exchanges(autopilot, loop.time)
        download = MissionDownload(AUTOPILOT, 1, 0, MissionRetry(0.01, 3))
        await asyncio.wait_for(exchanges.run(download), TIMEOUT_S)
        return download, requests

    download, requests = asyncio.run(scenario())
    assert download.ok and [item.seq for item in download.items] == [0, 1]
    count, item = (
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
    )
    ack = mavlink.MAVLINK_MSG_ID_MISSION_ACK
    assert requests == [count, count, item, item, item, item, ack]


# --------------------------------------------------------------------------- the fleet


def test_the_fleet_dispatches_by_message_id() -> None:
    async def scenario() -> None:
        loop = asyncio.get_running_loop()
        fleet = Fleet(loop.time)
        ac = fleet.add(Link(0, Codec(COMPANION, COMPANION), fleet.on_message))
        heartbeat = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_PX4, 1, 0, 4, 3
        )
        fleet.on_message(0, from_autopilot(heartbeat))
        assert ac.heard.done() and ac.heartbeat is not None and not ac.homed.done()
        position = mavlink.MAVLink_local_position_ned_message(1234, 1.0, 2.0, -3.0, 4.0, 5.0, 6.0)
        fleet.on_message(0, from_autopilot(position))
        assert ac.tracked.done() and ac.telemetry is not None
        assert ac.telemetry.time_boot_ms == 1234 and ac.telemetry.vel_ned_m_s == (4.0, 5.0, 6.0)
        # A reply reaches the exchanges; a message nobody handles is dropped.
        sender = _set_mode()
        ac.exchanges.start(sender)  # nothing goes out before the autopilot is known
        fleet.on_message(0, from_autopilot(mavlink.MAVLink_system_time_message(0, 0)))
        assert not sender.finished
        fleet.on_message(0, _ack(SET_MODE, mavlink.MAV_RESULT_ACCEPTED))
        assert sender.accepted
        await asyncio.wait_for(ac.exchanges.finish(sender), TIMEOUT_S)

    asyncio.run(scenario())
