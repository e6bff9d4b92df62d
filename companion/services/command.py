"""Command microservice: one COMMAND_LONG with retries until its COMMAND_ACK.

The sender resends the command after ``timeout_s`` without an answer, incrementing
``confirmation`` as the MAVLink command protocol asks, and gives up after ``max_tries`` sends. An
ACK matches when it names the same command, comes from the commanded system and component, and
is addressed to the companion or broadcast (``target_system`` 0). ``MAV_RESULT_IN_PROGRESS``
restarts the timer without a resend (long-running command). Pure: time comes in as ``now_s``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mavwire.codec import mavlink
from mavwire.retry import RetryPolicy

__all__ = ["CommandRetry", "CommandSender", "result_name"]


def result_name(result: int | None) -> str:
    """Readable MAV_RESULT (``"ACCEPTED"``, ``"TEMPORARILY_REJECTED"``…; ``None`` → timeout)."""
    if result is None:
        return "NO_ACK"
    entry = mavlink.enums["MAV_RESULT"].get(int(result))
    return entry.name.removeprefix("MAV_RESULT_") if entry is not None else f"RESULT_{result}"


@dataclass(frozen=True, slots=True)
class CommandRetry(RetryPolicy):
    """Retry policy of a command (MAVSDK uses 0.5 s and 4 sends).

    Attributes
    ----------
    timeout_s : float
        Wall-clock seconds to wait for an ACK before resending.
    max_tries : int
        Total number of sends before giving up.
    """

    max_tries: int = 4


class CommandSender:
    """Send one COMMAND_LONG and wait for the matching COMMAND_ACK.

    Parameters
    ----------
    own_system : int
        The companion's sysid (an ACK addressed to another system is not ours).
    target_system, target_component : int
        The autopilot.
    command : int
        MAV_CMD id.
    params : sequence of 7 float
        param1..param7 (finite).
    retry : CommandRetry
        Timeout and number of sends.

    Attributes
    ----------
    result : int or None
        MAV_RESULT of the final ACK; None while waiting or after a timeout.
    tries : int
        Sends so far.
    """

    def __init__(
        self,
        own_system: int,
        target_system: int,
        target_component: int,
        command: int,
        params: Sequence[float],
        retry: CommandRetry = CommandRetry(),
    ) -> None:
        if len(params) != 7:
            raise ValueError(f"a COMMAND_LONG has 7 params, got {len(params)}")
        if not all(math.isfinite(float(p)) for p in params):
            raise ValueError(f"command {command} params must be finite, got {list(params)}")
        self.own_system = int(own_system)
        self.target_system = int(target_system)
        self.target_component = int(target_component)
        self.command = int(command)
        self.params = tuple(float(p) for p in params)
        self.retry = retry
        self.result: int | None = None
        self.tries = 0
        self._timed_out = False
        self._deadline_s = math.inf

    @property
    def finished(self) -> bool:
        """True once an ACK with a final result arrived or the tries ran out."""
        return self.result is not None or self._timed_out

    @property
    def deadline_s(self) -> float:
        """When the command is resent (or given up) without an answer; inf once finished."""
        return math.inf if self.finished else self._deadline_s

    @property
    def accepted(self) -> bool:
        """True when the autopilot answered ``MAV_RESULT_ACCEPTED``."""
        return self.result == mavlink.MAV_RESULT_ACCEPTED

    def start(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Send the command for the first time."""
        return [self._send(now_s)]

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[mavlink.MAVLink_message]:
        """Consume a message; a matching COMMAND_ACK ends (or extends) the wait."""
        if self.finished or not self._matches(msg):
            return []
        if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
            self._deadline_s = now_s + self.retry.timeout_s
            return []
        self.result = int(msg.result)
        return []

    def poll(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Resend after a timeout, or give up when every try is spent."""
        if self.finished or now_s < self._deadline_s:
            return []
        if self.tries >= self.retry.max_tries:
            self._timed_out = True
            return []
        return [self._send(now_s)]

    def _send(self, now_s: float) -> mavlink.MAVLink_command_long_message:
        confirmation = min(self.tries, 255)
        self.tries += 1
        self._deadline_s = now_s + self.retry.timeout_s
        return mavlink.MAVLink_command_long_message(
            self.target_system, self.target_component, self.command, confirmation, *self.params
        )

    def _matches(self, msg: mavlink.MAVLink_message) -> bool:
        return (
            msg.get_msgId() == mavlink.MAVLINK_MSG_ID_COMMAND_ACK
            and msg.command == self.command
            and msg.get_srcSystem() == self.target_system
            and (self.target_component == 0 or msg.get_srcComponent() == self.target_component)
            and msg.target_system in (0, self.own_system)
        )
