"""The ``--truth`` CSV: the true state of every aircraft at every control period.

Columns (:data:`TRUTH_COLUMNS`): simulated time, aircraft index, NED position, airspeed, flight
path angle, heading, roll, pitch (NED, radians), the thrust fraction flown and the flight mode's
name. Tools compare flights by these rows, so the columns and their formats are fixed.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, TextIO

from fake_autopilot.dynamics import PlaneState

__all__ = ["TRUTH_COLUMNS", "TruthLog", "truth_row"]

TRUTH_COLUMNS = (
    "t_s",
    "aircraft",
    "north_m",
    "east_m",
    "down_m",
    "airspeed_m_s",
    "gamma_rad",
    "heading_rad",
    "roll_rad",
    "pitch_rad",
    "thrust_frac",
    "mode",
)


def truth_row(
    t_s: float, index: int, state: PlaneState, thrust_frac: float, mode: str
) -> tuple[Any, ...]:
    """One row (columns of :data:`TRUTH_COLUMNS`) of aircraft ``index`` at ``t_s``."""
    s = state
    return (
        f"{t_s:.6f}",
        index,
        f"{s.north_m:.4f}",
        f"{s.east_m:.4f}",
        f"{s.down_m:.4f}",
        f"{s.airspeed_m_s:.4f}",
        f"{s.gamma_rad:.6f}",
        f"{s.heading_rad:.6f}",
        f"{s.roll_rad:.6f}",
        f"{s.pitch_rad:.6f}",
        f"{thrust_frac:.4f}",
        mode,
    )


class TruthLog:
    """CSV of the true state of every aircraft at every control period; optional."""

    def __init__(self, path: Path | None) -> None:
        self._file: TextIO | None = open(path, "w", newline="") if path else None  # noqa: SIM115
        self._writer = csv.writer(self._file) if self._file else None
        if self._writer is not None:
            self._writer.writerow(TRUTH_COLUMNS)

    @property
    def enabled(self) -> bool:
        """Whether rows are written at all."""
        return self._writer is not None

    def write(self, row: tuple[Any, ...]) -> None:
        """Append one row (same order as ``TRUTH_COLUMNS``)."""
        if self._writer is not None:
            self._writer.writerow(row)

    def flush(self) -> None:
        """Push buffered rows to the operating system."""
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        """Close the file."""
        if self._file is not None:
            self._file.close()
