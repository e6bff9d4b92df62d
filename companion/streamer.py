"""Setpoint keep-alive, separate from the control law.

The law produces a setpoint per aircraft whenever a telemetry frame arrives; the streamer latches
it, sends it at once, and then resends the latched value every ``interval_s`` seconds of **wall**
time (default 20 Hz, far above the autopilot's 1 s offboard-loss timeout) until a new one
replaces it. A new setpoint restarts that aircraft's timer, so an aircraft whose law runs faster
than the keep-alive never gets duplicates. This is the keep-alive of MAVSDK's offboard plugin; it
keeps the link alive through a slow or stalled control cycle.

:class:`KeepAlive` is the pure schedule (time passed in); :class:`Streamer` runs it on the event
loop with absolute deadlines and hands each due setpoint to a ``send`` callback.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Callable

from companion.services.offboard import AttitudeSetpoint

__all__ = ["KeepAlive", "Streamer"]


class KeepAlive:
    """Per-aircraft latched setpoints and their resend schedule.

    Parameters
    ----------
    n_aircraft : int
        Number of aircraft.
    interval_s : float
        Wall-clock resend interval.
    """

    def __init__(self, n_aircraft: int, interval_s: float = 0.05) -> None:
        if n_aircraft < 1:
            raise ValueError(f"n_aircraft must be ≥ 1, got {n_aircraft!r}")
        if not (math.isfinite(interval_s) and interval_s > 0):
            raise ValueError(f"interval_s must be > 0, got {interval_s!r}")
        self.interval_s = float(interval_s)
        self._latched: list[AttitudeSetpoint | None] = [None] * n_aircraft
        self._due_s = [math.inf] * n_aircraft

    def latch(self, index: int, setpoint: AttitudeSetpoint, now_s: float) -> AttitudeSetpoint:
        """Latch a new setpoint for aircraft ``index``; it is to be sent now (returned)."""
        self._latched[index] = setpoint
        self._due_s[index] = now_s + self.interval_s
        return setpoint

    def latched(self, index: int) -> AttitudeSetpoint | None:
        """The setpoint currently latched for aircraft ``index`` (None before the first)."""
        return self._latched[index]

    def due(self, now_s: float) -> list[tuple[int, AttitudeSetpoint]]:
        """Setpoints whose resend time has come; their timers restart from their due time.

        A late wake-up resends once and schedules the next resend one interval after ``now_s``,
        never a burst of catch-up sends.
        """
        out = []
        for index, setpoint in enumerate(self._latched):
            if setpoint is not None and now_s >= self._due_s[index]:
                out.append((index, setpoint))
                next_s = self._due_s[index] + self.interval_s
                self._due_s[index] = next_s if next_s > now_s else now_s + self.interval_s
        return out

    def next_due_s(self) -> float:
        """Earliest resend time (inf when nothing is latched)."""
        return min(self._due_s)


class Streamer:
    """Run a :class:`KeepAlive` on the event loop.

    Parameters
    ----------
    keepalive : KeepAlive
        The schedule.
    send : callable(index, setpoint)
        Puts one setpoint on aircraft ``index``'s link.
    clock : callable() -> float
        Monotonic wall clock (the event loop's ``time``).
    """

    def __init__(
        self,
        keepalive: KeepAlive,
        send: Callable[[int, AttitudeSetpoint], None],
        clock: Callable[[], float],
    ) -> None:
        self._keepalive = keepalive
        self._send = send
        self._clock = clock
        self._changed = asyncio.Event()

    def publish(self, index: int, setpoint: AttitudeSetpoint) -> None:
        """Latch and send a new setpoint now."""
        self._send(index, self._keepalive.latch(index, setpoint, self._clock()))
        self._changed.set()

    def latched(self, index: int) -> AttitudeSetpoint | None:
        """The setpoint latched for aircraft ``index``."""
        return self._keepalive.latched(index)

    async def run(self) -> None:
        """Resend latched setpoints at their deadlines, forever (cancel to stop)."""
        while True:
            for index, setpoint in self._keepalive.due(self._clock()):
                self._send(index, setpoint)
            self._changed.clear()
            delay_s = self._keepalive.next_due_s() - self._clock()
            if delay_s > 0:
                timeout = None if math.isinf(delay_s) else delay_s
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._changed.wait(), timeout)
