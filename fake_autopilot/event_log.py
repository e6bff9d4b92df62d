"""The ``--events`` JSON-lines log: one object per line, flushed per line.

Each record carries ``event`` (its kind), ``t_sim_s`` (simulated time, 6 decimals) and
``wall_s`` (wall seconds since start), then the kind's own fields; non-finite floats become
``null`` so every line is strict JSON. Tools and the companion's launcher parse these lines.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

__all__ = ["EventLog"]


class EventLog:
    """JSON-lines event writer (one object per line, flushed per line); optional.

    With ``echo``, the events a person watching the console cares about (mode changes,
    collisions, STATUSTEXTs, lockstep timeouts, mission and internal errors) also go to stderr.
    """

    ECHOED = frozenset(
        {"mode", "collision", "statustext", "lockstep_timeout", "mission", "internal_error"}
    )

    def __init__(self, path: Path | None, wall: Callable[[], float], echo: bool = False) -> None:
        self._file: TextIO | None = open(path, "w") if path else None  # noqa: SIM115
        self._wall = wall
        self._echo = echo

    def write(self, kind: str, t_sim_s: float, /, **fields: Any) -> None:
        """Record an event of ``kind`` at ``t_sim_s`` with extra ``fields``."""
        if self._echo and kind in self.ECHOED:
            details = " ".join(f"{k}={v}" for k, v in fields.items())
            print(f"[t={t_sim_s:9.3f}] {kind} {details}", file=sys.stderr, flush=True)
        if self._file is None:
            return
        record = {"event": kind, "t_sim_s": round(t_sim_s, 6), "wall_s": round(self._wall(), 3)}
        record.update({k: _json_safe(v) for k, v in fields.items()})
        self._file.write(json.dumps(record, allow_nan=False, default=str) + "\n")
        self._file.flush()

    def close(self) -> None:
        """Close the file."""
        if self._file is not None:
            self._file.close()


def _json_safe(value: Any) -> Any:
    """Non-finite floats become None (strict JSON has no NaN); containers are walked."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    return value
