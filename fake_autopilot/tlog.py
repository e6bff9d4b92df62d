"""Telemetry log (``.tlog``) writer in pymavlink's format.

A tlog is a flat sequence of records, each an 8-byte big-endian unsigned timestamp in
microseconds since the Unix epoch followed by one raw MAVLink frame. ``mavlogdump.py``,
``mavutil.mavlink_connection(path)`` and QGroundControl read it. A batched datagram is written as
one record per frame, so readers never see two frames under one timestamp.

The writer buffers in memory and flushes to the operating system at least once per
``flush_interval_s`` of wall time (checked on every write and by :meth:`flush_if_due`, which the
application calls periodically), so a process killed with SIGKILL loses at most that much.
The wall clock is used because tlog timestamps are, by format, Unix time.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import BinaryIO

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append MAVLink frames with wall-clock timestamps to a tlog file.

    Parameters
    ----------
    path : str or Path
        File to create (truncated if it exists).
    flush_interval_s : float
        Longest wall time a record may stay in the user-space buffer.
    wall_clock : callable, optional
        Returns Unix time in seconds; injectable for tests.
    monotonic : callable, optional
        Monotonic seconds used to pace flushes; injectable for tests.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        flush_interval_s: float = 0.25,
        wall_clock: Callable[[], float] = time.time,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        if not flush_interval_s > 0.0:
            raise ValueError(f"flush_interval_s must be positive, got {flush_interval_s!r}")
        self._file: BinaryIO = open(path, "wb")  # noqa: SIM115 - lives as long as the writer
        self._flush_interval_s = flush_interval_s
        self._wall_clock = wall_clock
        self._monotonic = monotonic
        self._last_flush_s = monotonic()
        self.records = 0

    def write_frames(self, frames: Iterable[bytes | bytearray]) -> None:
        """Write each frame as one record, all stamped with the current wall time."""
        stamp = _STAMP.pack(int(self._wall_clock() * 1e6))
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
