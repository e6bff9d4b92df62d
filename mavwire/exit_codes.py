"""One table of process exit statuses for every program of the project.

``python -m companion``, ``python -m fake_autopilot``, ``python -m tools.fly`` and
``python -m tools.sim`` all end with one of these codes, so a script or CI job reads a status the
same way whichever program it ran. ``docs/architecture.md`` lists the table for users.
"""

from __future__ import annotations

import enum


class ExitCode(enum.IntEnum):
    """Exit status of the project's programs (128 + signal number for the signals)."""

    OK = 0
    """The job was done: the mission flown to its end, every pass criterion met."""
    INTERNAL_ERROR = 1
    """A bug: a traceback is on stderr. Aircraft are put on hold if a flight had begun."""
    USAGE = 2
    """Bad arguments, or a scenario, mission or plan file that cannot be used (named on stderr)."""
    SETUP_FAILED = 3
    """The flight could not start: a program or aircraft missing, parameters unreadable, an
    upload or download failed, OFFBOARD refused, no telemetry."""
    LINK_LOST = 4
    """A link stopped during the flight (an autopilot's HEARTBEAT or the telemetry frames)."""
    COLLISION = 5
    """A collision (aircraft–obstacle, aircraft–aircraft or ground) judged by the world truth."""
    CRITERIA_FAILED = 6
    """The flight ended without a collision but a pass criterion failed (goal not reached,
    envelope violated, a clearance or formation bound missed)."""
    SIGINT = 130
    """Interrupted (Ctrl-C)."""
    SIGTERM = 143
    """Terminated by SIGTERM."""
