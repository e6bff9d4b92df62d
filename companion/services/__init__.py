"""MAVLink microservices of the companion, one module each, as sans-IO state machines.

Every request/response exchange with an autopilot (reading parameters, downloading a mission,
sending a command, entering offboard) is an object with the same small interface,
:class:`Exchange`: ``start(now_s)`` returns the first messages to send, ``handle(msg, now_s)``
consumes one message from the autopilot and returns replies, ``poll(now_s)`` returns retries when
a timer expired, and ``finished`` says when it is over (successfully or not; each exchange says
which). ``now_s`` is a monotonic wall-clock reading passed in by the shell: retry timers concern the
link, not the aircraft. None of them touches a socket or a clock; ``companion.app`` drives them.
"""

from __future__ import annotations

from typing import Protocol

from mavwire.codec import mavlink

__all__ = ["Exchange"]


class Exchange(Protocol):
    """A sans-IO request/response exchange with one autopilot."""

    @property
    def finished(self) -> bool:
        """True once the exchange succeeded or gave up."""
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
