"""An asyncio sleep that ends at a loop-time deadline or as soon as someone calls :meth:`wake`.

The emulator's drivers sleep until the next physics step (realtime) or until the lockstep gate
may open (a deadline); a setpoint that completes the gate, or a stop request, wakes them at
once instead of at the deadline.
"""

from __future__ import annotations

import asyncio

__all__ = ["Waker"]


class Waker:
    """One sleeper at a time, woken by its deadline or by :meth:`wake`."""

    def __init__(self) -> None:
        self._wake: asyncio.Future[None] | None = None

    def wake(self) -> None:
        """End the current sleep now (no effect when nobody sleeps)."""
        if self._wake is not None and not self._wake.done():
            self._wake.set_result(None)

    async def sleep_until(self, deadline_s: float) -> None:
        """Sleep until loop time ``deadline_s`` or until :meth:`wake` is called."""
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[None] = loop.create_future()
        self._wake = fut
        handle = loop.call_at(deadline_s, self.wake)
        try:
            await fut
        finally:
            handle.cancel()
            self._wake = None
