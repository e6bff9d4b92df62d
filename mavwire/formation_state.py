"""The companion's formation state on the wire: one DEBUG_FLOAT_ARRAY per control cycle.

The virtual leader, the target the law flies to and the loiter's progress live only in the
companion, yet a flight's summary needs them (the formation error is measured about the leader,
the mission's end is the leader's). So every cycle the companion sends them to the first
aircraft's autopilot, just before its setpoints, as a DEBUG_FLOAT_ARRAY named ``FORMATION``
stamped with the frame the cycle answers (``time_usec`` = its ``time_boot_ms`` × 1000). The
autopilot ignores the message and its tlog keeps it, so a flight can be rebuilt from the tlog
alone (:mod:`tools.replay`), and MAVExplorer can plot the leader beside the aircraft.

Layout of ``data`` (float32, ENU metres about home like the companion's log):

====== =================================================================================
index  value
====== =================================================================================
0-2    leader position (m)
3-5    leader velocity (m/s)
6-8    target the law flies to (m)
9      waypoint index flown to
10-12  loiter circle centre (m); NaN outside a loiter
13     loiter radius (m); NaN outside a loiter
14     loiter turns flown after the capture
15     loiter capture time (s of autopilot time); NaN before the capture
16     1 once the loiter is flown (the plan complete), else 0
17     what ends the loiter: index into :data:`LOITER_ENDS`
18-57  avoidance mode of each aircraft (at most :data:`MAX_AIRCRAFT`)
====== =================================================================================
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from mavwire.codec import mavlink

__all__ = [
    "ARRAY_ID",
    "LOITER_ENDS",
    "MAX_AIRCRAFT",
    "NAME",
    "formation_state_message",
    "parse_formation_state",
]

NAME = "FORMATION"
ARRAY_ID = 1
#: Loiter end conditions in the order of their code (``companion.loiter.LoiterEnd`` values).
LOITER_ENDS = ("unlimited", "time", "turns")
_HEAD = 18
_SIZE = 58
#: Aircraft whose avoidance modes fit in one message.
MAX_AIRCRAFT = _SIZE - _HEAD


def formation_state_message(
    time_boot_ms: int,
    leader_pos_m: Sequence[float],
    leader_vel_m_s: Sequence[float],
    target_m: Sequence[float],
    waypoint: int,
    avoidance: Sequence[int],
    loiter: Mapping[str, Any] | None,
) -> mavlink.MAVLink_debug_float_array_message:
    """The ``FORMATION`` message of one cycle (``loiter``: the cycle log's ``loiter`` entry)."""
    modes = list(avoidance)[:MAX_AIRCRAFT]
    nan = math.nan
    if loiter is None:
        circle = [nan, nan, nan, nan, 0.0, nan, 0.0, 0.0]
    else:
        captured = loiter["captured_s"]
        circle = [
            *loiter["center_m"],
            loiter["radius_m"],
            loiter["turns"],
            nan if captured is None else captured,
            1.0 if loiter["done"] else 0.0,
            float(LOITER_ENDS.index(loiter["end"])),
        ]
    data = [*leader_pos_m, *leader_vel_m_s, *target_m, float(waypoint), *circle, *modes]
    data += [0.0] * (_SIZE - len(data))
    return mavlink.MAVLink_debug_float_array_message(
        int(time_boot_ms) * 1000, NAME.encode(), ARRAY_ID, [float(v) for v in data]
    )


def parse_formation_state(msg: Any, n_aircraft: int) -> dict[str, Any] | None:
    """The cycle record (the companion log's keys) a ``FORMATION`` message carries, else None.

    ``t_s`` is the answered frame's time; ``aircraft`` holds each aircraft's ``avoidance``.
    """
    if msg.get_type() != "DEBUG_FLOAT_ARRAY" or msg.array_id != ARRAY_ID:
        return None
    name = msg.name.decode() if isinstance(msg.name, bytes) else msg.name
    if name.rstrip("\x00") != NAME:
        return None
    d = [float(v) for v in msg.data]
    record: dict[str, Any] = {
        "t_s": round(msg.time_usec / 1000) / 1e3,
        "waypoint": round(d[9]),
        "target_m": d[6:9],
        "leader": {"pos_m": d[0:3], "vel_m_s": d[3:6]},
        "aircraft": [{"avoidance": round(v)} for v in d[_HEAD : _HEAD + n_aircraft]],
    }
    if not math.isnan(d[13]):
        record["loiter"] = {
            "center_m": d[10:13],
            "radius_m": d[13],
            "end": LOITER_ENDS[round(d[17])],
            "captured_s": None if math.isnan(d[15]) else d[15],
            "turns": d[14],
            "done": d[16] > 0.5,
        }
    return record
