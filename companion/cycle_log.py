"""The companion's cycle log (``--log``, ``companion.jsonl``): one JSON record per control cycle.

A record holds the autopilot time of the frame (``t_s``) and of the flight (``flight_s``), the
waypoint flown to and the target (ENU metres about home), the virtual leader's position and
velocity, per aircraft its sysid, frame stamp, setpoint (roll, pitch, thrust), believed mode and
avoidance mode, the law's notes, and in a loiter cycle the loiter's circle and progress. Each
record is flushed as it is written, so a run that is killed leaves every cycle it flew.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from companion.fleet import Aircraft
from companion.law.cycle import CycleOutput
from companion.loiter import LoiterOrbit, LoiterProgress

__all__ = ["CycleLog", "loiter_record"]


def loiter_record(orbit: LoiterOrbit, progress: LoiterProgress, done: bool) -> dict[str, Any]:
    """The ``loiter`` entry of a loiter cycle's record."""
    return {
        "center_m": list(orbit.center_m),
        "radius_m": orbit.radius_m,
        "end": orbit.end.value,
        "captured_s": progress.captured_s,
        "turns": round(progress.turns, 4),
        "done": done,
    }


class CycleLog:
    """An open cycle log.

    Parameters
    ----------
    path : str
        Where to write (truncated).

    Raises
    ------
    OSError
        When the file cannot be written.
    """

    def __init__(self, path: str) -> None:
        self._file: IO[str] = open(path, "w", encoding="utf-8")  # noqa: SIM115

    def write(
        self,
        now_ms: int,
        start_ms: int,
        out: CycleOutput,
        waypoint: int,
        target_m: NDArray[np.float64],
        aircraft: Sequence[Aircraft],
        loiter: dict[str, Any] | None,
    ) -> None:
        """Write the record of the cycle that answered the frame stamped ``now_ms``."""
        sp = out.setpoints
        record: dict[str, Any] = {
            "t_s": now_ms / 1e3,
            "flight_s": (now_ms - start_ms) / 1e3,
            "waypoint": waypoint,
            "target_m": np.round(target_m, 3).tolist(),
            "leader": {
                "pos_m": np.round(out.leader_pos_m, 3).tolist(),
                "vel_m_s": np.round(out.leader_vel_m_s, 3).tolist(),
            },
            "aircraft": [
                {
                    "sysid": ac.link.target_system,
                    "time_boot_ms": ac.telemetry.time_boot_ms if ac.telemetry else None,
                    "roll_ned_rad": round(float(sp.roll_ned_rad[ac.index]), 5),
                    "pitch_rad": round(float(sp.pitch_rad[ac.index]), 5),
                    "thrust_frac": round(float(sp.thrust_frac[ac.index]), 5),
                    "mode": ac.heartbeat.mode if ac.heartbeat else None,
                    "avoidance": int(out.modes[ac.index]),
                }
                for ac in aircraft
            ],
            "notes": list(out.diagnostics.notes),
        }
        if loiter is not None:
            record["loiter"] = loiter
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()

    def close(self) -> None:
        """Close the file."""
        self._file.close()
