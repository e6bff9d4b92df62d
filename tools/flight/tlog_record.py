"""A flight rebuilt from its ``.tlog``: the frames, and the trajectory record they carry.

The emulator's tlog (:mod:`fake_autopilot.tlog`) holds every frame it sent and received, each
stamped with the simulated time on a Unix origin. The truth CSV is not on the wire, so the
record is rebuilt from what is:

- per aircraft (by system id) the lockstep telemetry frame: LOCAL_POSITION_NED (position and
  ground velocity, NED about home) and ATTITUDE (roll; yaw, the heading) of one ``time_boot_ms``;
- the companion's SET_ATTITUDE_TARGET answering that frame (roll, pitch and thrust setpoints);
- the companion's ``FORMATION`` message of that cycle (:mod:`mavwire.formation_state`): the
  virtual leader, the target, the loiter's progress, the avoidance modes;
- each aircraft's mode in the order the frames tell it: HEARTBEAT, an accepted DO_SET_MODE
  (COMMAND_LONG then its COMMAND_ACK) and the offboard-loss STATUSTEXT;
- collisions from the emulator's STATUSTEXTs (``Collision: …``, ``Crash: …``).

What is not on the wire comes from the scenario file the flight flew (the run directory's copy,
``scenario/``): the obstacles, the law's R* and goal radius, the airframe's limits, the criteria.

Joined on ``time_boot_ms`` as :func:`tools.flight.hil_record.hil_record` joins the truth and the
companion's log, the record has the same samples as the flight's own: the periods every
aircraft flew in OFFBOARD between the companion's first and last cycle. Its values are the
wire's float32 (the truth CSV's are float64), and in wind its airspeed is the ground speed
(the air-relative velocity is not on the wire).

:func:`read_tlog` stops at the first record it cannot read (a flight killed mid-write, a
damaged file) and says where; everything before is kept.
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companion import frames
from fake_autopilot.services.setpoint import quaternion_to_roll_pitch
from mavwire.codec import mavlink
from mavwire.formation_state import parse_formation_state
from tools.flight.hil_record import (
    event_fields,
    leader_at,
    sample_arrays,
    sampled_fields,
    scenario_fields,
)
from tools.simulation.inprocess import TrajectoryRecord
from tools.simulation.scenario_file import ScenarioFile

__all__ = ["Tlog", "TlogFrame", "read_tlog", "tlog_record"]

_STAMP = struct.Struct(">Q")
#: PX4's main mode of OFFBOARD (HEARTBEAT.custom_mode bits 16-23, DO_SET_MODE param 2).
_PX4_OFFBOARD_MAIN = 6
_COLLISION_TEXT = (
    (re.compile(r"Collision: vehicles (\d+) and (\d+)"), "pair"),
    (re.compile(r"Collision: vehicle (\d+) hit obstacle \d+"), "obstacle"),
    (re.compile(r"Crash: vehicle (\d+) hit the ground"), "ground"),
)
_OFFBOARD_LOSS_TEXT = "Offboard signal lost"


@dataclass(frozen=True, slots=True)
class TlogFrame:
    """One tlog record: its stamp (µs since the Unix epoch), raw bytes and decoded message."""

    stamp_us: int
    raw: bytes
    msg: Any


@dataclass(slots=True)
class Tlog:
    """The readable records of a tlog and, if it stopped early, where and why.

    Attributes
    ----------
    frames : list of TlogFrame
        Every record before the first unreadable byte.
    size_bytes : int
        The file's size.
    stopped_at_byte : int or None
        Offset of the first record not read (None: the whole file was read).
    stop_reason : str
        What was wrong there.
    """

    frames: list[TlogFrame] = field(default_factory=list)
    size_bytes: int = 0
    stopped_at_byte: int | None = None
    stop_reason: str = ""

    @property
    def origin_us(self) -> int:
        """The Unix time (µs) at which simulated time was 0.

        SYSTEM_TIME gives it exactly (``time_unix_usec`` − ``time_boot_ms``); without one, the
        first record's stamp (in lockstep the start-up records are stamped at t_sim = 0).
        """
        for f in self.frames:
            if f.msg.get_type() == "SYSTEM_TIME" and f.msg.time_unix_usec:
                return int(f.msg.time_unix_usec) - int(f.msg.time_boot_ms) * 1000
        return self.frames[0].stamp_us if self.frames else 0

    @property
    def sim_time_s(self) -> float:
        """Simulated time of the last record."""
        return (self.frames[-1].stamp_us - self.origin_us) / 1e6 if self.frames else 0.0


def _frame_length(data: bytes, at: int) -> int | None:
    """Length of the MAVLink frame starting at ``data[at]``, None if no frame starts there."""
    if at >= len(data):
        return None
    magic = data[at]
    if magic == 0xFD and at + 3 <= len(data):
        signed = data[at + 2] & 0x01
        return 12 + data[at + 1] + (13 if signed else 0)
    if magic == 0xFE and at + 2 <= len(data):
        return 8 + data[at + 1]
    return None


def read_tlog(path: str | Path) -> Tlog:
    """Every record of the tlog at ``path`` up to the first that cannot be read.

    Raises
    ------
    OSError
        When the file cannot be read at all.
    """
    data = Path(path).read_bytes()
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out = Tlog(size_bytes=len(data))
    at = 0
    while at < len(data):
        length = _frame_length(data, at + _STAMP.size)
        if at + _STAMP.size > len(data) or length is None:
            out.stopped_at_byte, out.stop_reason = at, "no MAVLink frame after the timestamp"
            break
        end = at + _STAMP.size + length
        if end > len(data):
            out.stopped_at_byte, out.stop_reason = at, "the file ends inside a frame"
            break
        raw = data[at + _STAMP.size : end]
        try:
            msgs = parser.parse_buffer(raw) or []
        except mavlink.MAVError as exc:
            msgs, reason = [], str(exc)
        else:
            reason = "a frame that does not decode"
        good = [m for m in msgs if m.get_type() != "BAD_DATA"]
        if len(good) != 1:
            out.stopped_at_byte, out.stop_reason = at, reason
            break
        (stamp_us,) = _STAMP.unpack_from(data, at)
        out.frames.append(TlogFrame(stamp_us, raw, good[0]))
        at = end
    return out


@dataclass(slots=True)
class _Sample:
    """One aircraft's telemetry frame at one ``time_boot_ms`` and its mode then."""

    lpn: Any = None
    att: Any = None
    offboard: bool = False


def tlog_record(
    tlog: Tlog, scenario_file: ScenarioFile
) -> tuple[TrajectoryRecord, list[dict[str, Any]], dict[str, int]]:
    """The trajectory record of the flight in ``tlog``, its companion cycles and wire counts.

    Returns the record (the same samples and fields as
    :func:`tools.flight.hil_record.hil_record`), the companion's cycles rebuilt from its
    ``FORMATION`` messages (the cycle log's keys that :func:`tools.fly.companion_outcome` reads),
    and ``{"collisions": …, "offboard_losses": …}`` counted from the emulator's STATUSTEXTs.

    Raises
    ------
    ValueError
        When the tlog holds no control period flown by the companion in OFFBOARD.
    """
    scenario = scenario_file.emulator
    n = len(scenario.aircraft)
    sysids = range(1, n + 1)
    samples: dict[int, dict[int, _Sample]] = {}
    setpoints: dict[tuple[int, int], tuple[float, float, float]] = {}
    cycles: dict[int, dict[str, Any]] = {}
    offboard = dict.fromkeys(sysids, False)
    pending_mode: dict[int, bool] = {}
    events: dict[tuple[int, str], tuple[float, str, int, int]] = {}
    losses: set[tuple[int, int]] = set()
    origin_us = tlog.origin_us
    for f in tlog.frames:
        m = f.msg
        kind = m.get_type()
        src = m.get_srcSystem()
        if kind in ("LOCAL_POSITION_NED", "ATTITUDE") and src in offboard:
            sample = samples.setdefault(int(m.time_boot_ms), {}).setdefault(src, _Sample())
            if kind == "LOCAL_POSITION_NED" and sample.lpn is None:
                sample.lpn, sample.offboard = m, offboard[src]
            elif kind == "ATTITUDE" and sample.att is None:
                sample.att = m
        elif kind == "SET_ATTITUDE_TARGET" and m.target_system in offboard:
            roll, pitch = quaternion_to_roll_pitch(*m.q)
            setpoints.setdefault((m.target_system, int(m.time_boot_ms)), (roll, pitch, m.thrust))
        elif kind == "DEBUG_FLOAT_ARRAY":
            cycle = parse_formation_state(m, n)
            if cycle is not None:
                cycles.setdefault(round(cycle["t_s"] * 1000.0), cycle)
        elif kind == "HEARTBEAT" and src in offboard and m.get_srcComponent() == 1:
            offboard[src] = (m.custom_mode >> 16) & 0xFF == _PX4_OFFBOARD_MAIN
        elif kind == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_DO_SET_MODE:
            pending_mode[m.target_system] = round(m.param2) == _PX4_OFFBOARD_MAIN
        elif (
            kind == "COMMAND_ACK"
            and m.command == mavlink.MAV_CMD_DO_SET_MODE
            and m.result == mavlink.MAV_RESULT_ACCEPTED
            and src in pending_mode
        ):
            offboard[src] = pending_mode.pop(src)
        elif kind == "STATUSTEXT" and src in offboard:
            text = m.text.rstrip("\x00") if isinstance(m.text, str) else m.text.decode()
            t_s = (f.stamp_us - origin_us) / 1e6
            if text.startswith(_OFFBOARD_LOSS_TEXT):
                offboard[src] = False
                losses.add((src, f.stamp_us))
            for pattern, what in _COLLISION_TEXT:
                hit = pattern.match(text)
                if hit:
                    ids = [int(g) - 1 for g in hit.groups()]
                    other = ids[1] if len(ids) > 1 else -1
                    events.setdefault((f.stamp_us, text), (t_s, what, ids[0], other))
    return (
        _record(scenario_file, samples, setpoints, cycles, list(events.values())),
        [cycles[ms] for ms in sorted(cycles)],
        {"collisions": len(events), "offboard_losses": len(losses)},
    )


def _record(
    scenario_file: ScenarioFile,
    samples: dict[int, dict[int, _Sample]],
    setpoints: dict[tuple[int, int], tuple[float, float, float]],
    cycles: dict[int, dict[str, Any]],
    events: list[tuple[float, str, int, int]],
) -> TrajectoryRecord:
    """The record of the complete OFFBOARD frames between the first and the last cycle."""
    scenario = scenario_file.emulator
    n = len(scenario.aircraft)
    cycle_ms = np.array(sorted(cycles), dtype=np.int64)
    times_ms = [
        ms
        for ms in sorted(samples)
        if cycle_ms.size
        and cycle_ms[0] <= ms <= cycle_ms[-1]
        and len(by := samples[ms]) == n
        and all(s.lpn is not None and s.att is not None and s.offboard for s in by.values())
    ]
    if not times_ms:
        raise ValueError("no control period flown by the companion in OFFBOARD")
    pos, vel, cols, mode, leader_pos, leader_vel = sample_arrays(len(times_ms), n)
    for k, ms in enumerate(times_ms):
        cycle_at, cycle = leader_at(cycles, cycle_ms, ms, leader_pos[k], leader_vel[k])
        for i in range(n):
            s = samples[ms][i + 1]
            ned = np.array([s.lpn.x, s.lpn.y, s.lpn.z], dtype=float)
            vel_ned = np.array([s.lpn.vx, s.lpn.vy, s.lpn.vz], dtype=float)
            speed = float(np.linalg.norm(vel_ned))
            pos[k, i] = frames.vec_enu_from_ned(ned)
            vel[k, i] = frames.vec_enu_from_ned(vel_ned)
            cols["airspeed"][k, i] = speed
            cols["gamma"][k, i] = math.asin(-vel_ned[2] / speed) if speed > 0.0 else 0.0
            cols["heading"][k, i] = frames.heading_enu_from_heading_ned(float(s.att.yaw))
            cols["bank"][k, i] = frames.bank_enu_from_roll_ned(float(s.att.roll))
            roll, pitch, thrust = setpoints.get((i + 1, cycle_at), (math.nan,) * 3)
            cols["roll_cmd"][k, i] = roll
            cols["pitch_cmd"][k, i] = pitch
            cols["thrust_cmd"][k, i] = thrust
            mode[k, i] = int(cycle["aircraft"][i]["avoidance"])

    events.sort()
    return TrajectoryRecord(
        **sampled_fields(times_ms, pos, vel, cols, mode, leader_pos, leader_vel),
        **scenario_fields(scenario, scenario_file.path, cycles[int(cycle_ms[-1])]),
        **event_fields(events),
    )
