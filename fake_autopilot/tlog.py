"""Telemetry log (``.tlog``) writer in pymavlink's format.

A tlog is a flat sequence of records, each an 8-byte big-endian unsigned timestamp in
microseconds since the Unix epoch followed by one raw MAVLink frame. ``mavlogdump.py``,
``mavutil.mavlink_connection(path)`` and QGroundControl read it. A batched datagram is written as
one record per frame, so readers never see two frames under one timestamp.

Each record is stamped by the ``clock`` the writer is given, in Unix seconds. The emulator
stamps with its simulated time on a fixed Unix origin (the wall time at which ``t_sim`` was 0,
the same origin as SYSTEM_TIME's ``time_unix_usec``): a record's stamp is ``origin + t_sim`` of
the instant the frame was sent or received, in lockstep as in realtime, so pymavlink's tools
(``mavflightmodes.py``, ``mavgraph.py``, MAVExplorer) see the flight on its simulated timeline.
Frames exchanged while ``t_sim`` stands still (the lockstep start-up) share one stamp.

The writer buffers in memory and flushes to the operating system at least once per
``flush_interval_s`` of wall time (checked on every write and by :meth:`flush_if_due`, which the
application calls periodically), so a process killed with SIGKILL loses at most that much.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import BinaryIO

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append MAVLink frames, each stamped with ``clock()``, to a tlog file.

    Parameters
    ----------
    path : str or Path
        File to create (truncated if it exists).
    flush_interval_s : float
        Longest wall time a record may stay in the user-space buffer.
    clock : callable, optional
        Returns the Unix time in seconds to stamp the next records with (default: the wall
        clock; the emulator passes its simulated time on a Unix origin).
    monotonic : callable, optional
        Monotonic seconds used to pace flushes; injectable for tests.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        flush_interval_s: float = 0.25,
        clock: Callable[[], float] = time.time,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        if not flush_interval_s > 0.0:
            raise ValueError(f"flush_interval_s must be positive, got {flush_interval_s!r}")
        self._file: BinaryIO = open(path, "wb")  # noqa: SIM115 - lives as long as the writer
        self._flush_interval_s = flush_interval_s
        self._clock = clock
        self._monotonic = monotonic
        self._last_flush_s = monotonic()
        self.records = 0

    def write_frames(self, frames: Iterable[bytes | bytearray]) -> None:
        """Write each frame as one record, all stamped with ``clock()`` now (µs, rounded)."""
        stamp = _STAMP.pack(round(self._clock() * 1e6))
        f = self._file
        for frame in frames:
            f.write(stamp)
            f.write(frame)
            self.records += 1
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Flush to the operating system if the last flush is older than the interval."""
        now = self._monotonic()
        if now - self._last_flush_s >= self._flush_interval_s:
            self._file.flush()
            self._last_flush_s = now

    def close(self) -> None:
        """Flush and close the file; further writes raise ``ValueError``."""
        if not self._file.closed:
            self._file.flush()
            self._file.close()
