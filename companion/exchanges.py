"""Running the sans-IO exchanges of one link on the event loop, each on its own deadline.

An exchange (:class:`~companion.services.Exchange`: a command, a parameter read, a mission
download, the OFFBOARD entry) says what to send and when its next timer expires; this shell sends
what it says, hands it the autopilot's replies and, when nothing comes, calls ``poll`` at that
deadline (``asyncio.timeout_at`` on the loop's clock). Nothing ticks while no timer is armed.
Every exchange gives up by itself (its retries are bounded), so awaiting one never hangs.

:meth:`Exchanges.start` sends an exchange's first messages at once, in the order of the calls
(a lockstep autopilot must read a hold command before the setpoint that answers its frame), and
:meth:`Exchanges.finish` then waits for its end; :meth:`Exchanges.run` does both.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable

from companion.services import Exchange
from mavwire.codec import mavlink

__all__ = ["Exchanges"]


class Exchanges:
    """The exchanges running on one link.

    Parameters
    ----------
    send : callable(msg)
        Puts one message on the link.
    clock : callable() -> float
        The event loop's ``time`` (the deadlines are on its scale).
    """

    def __init__(
        self, send: Callable[[mavlink.MAVLink_message], object], clock: Callable[[], float]
    ) -> None:
        self._send = send
        self._clock = clock
        self._wakes: dict[Exchange, asyncio.Event] = {}

    def start(self, exchange: Exchange) -> None:
        """Begin ``exchange``: its first messages go out now."""
        self._wakes[exchange] = asyncio.Event()
        self.sent_by(exchange, exchange.start(self._clock()))

    async def finish(self, exchange: Exchange) -> None:
        """Wait until a started exchange is over, polling it at each of its deadlines."""
        wake = self._wakes[exchange]
        try:
            while not exchange.finished:
                wake.clear()
                deadline_s = exchange.deadline_s
                try:
                    async with asyncio.timeout_at(None if math.isinf(deadline_s) else deadline_s):
                        await wake.wait()
                except TimeoutError:
                    self.sent_by(exchange, exchange.poll(self._clock()))
        finally:
            del self._wakes[exchange]

    async def run(self, exchange: Exchange) -> None:
        """Start ``exchange`` and wait for its end."""
        self.start(exchange)
        await self.finish(exchange)

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        """A reply from the autopilot: every running exchange sees it and may answer."""
        for exchange in list(self._wakes):
            self.sent_by(exchange, exchange.handle(msg, now_s))

    def sent_by(self, exchange: Exchange, messages: list[mavlink.MAVLink_message]) -> None:
        """Send what ``exchange`` asked for, and re-arm its wait on its (maybe new) deadline.

        Also for messages a caller got from driving an exchange directly (the OFFBOARD entry's
        :meth:`~companion.services.offboard.OffboardEntry.on_autopilot_time`).
        """
        for msg in messages:
            self._send(msg)
        wake = self._wakes.get(exchange)
        if wake is not None:
            wake.set()
