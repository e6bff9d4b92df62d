"""The records of a HIL flight as the :class:`tools.simulation.inprocess.TrajectoryRecord` of an
in-process run.

A flight over UDP leaves three records:

- the emulator's ``--truth`` CSV: the true state of every aircraft at every control period
  (NED, the world as it really was, not the companion's belief);
- the emulator's ``--events`` JSON lines: collisions judged by the world, mode changes, …;
- the companion's ``--log`` JSON lines: the virtual leader and every setpoint, per cycle.

Joined on simulated time (the truth row of period *k* and the companion cycle that answered the
frame of period *k*), they give the same record type the in-process simulation returns, so one
set of metrics (:mod:`tools.report.metrics`) and plots (:mod:`tools.report.plotting`) serves both,
and the two
runs can be compared sample by sample.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from companion import frames
from companion.config import CompanionConfig
from companion.law.formation import equilibrium_radius_m
from companion.law.obstacles import Obstacle
from companion.law.params import LawParams
from fake_autopilot.scenario import Scenario
from tools.simulation.inprocess import (
    TrajectoryRecord,
    envelope_from_airframe,
    law_towers,
    tower_arrays,
)

_COLLISION_EVENTS = {"collision"}


def _truth_rows(path: Path, n: int) -> dict[int, list[dict[str, str]]]:
    """Truth rows grouped by time in ms, keeping only complete periods (all n aircraft)."""
    by_ms: dict[int, list[dict[str, str]]] = {}
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            by_ms.setdefault(round(float(row["t_s"]) * 1000.0), []).append(row)
    return {
        ms: sorted(rows, key=lambda r: int(r["aircraft"]))
        for ms, rows in by_ms.items()
        if len(rows) == n
    }


def _companion_cycles(path: Path) -> dict[int, dict[str, Any]]:
    """Companion log records by the answered frame's time in ms (complete lines only)."""
    cycles: dict[int, dict[str, Any]] = {}
    with path.open() as f:
        for line in f:
            if not line.endswith("\n"):
                break  # a line cut short by a killed process
            record = json.loads(line)
            if "leader" in record:
                cycles[round(record["t_s"] * 1000.0)] = record
    return cycles


def _events(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    with path.open() as f:
        return [json.loads(line) for line in f if line.endswith("\n")]


def companion_law_params(
    scenario: Scenario, scenario_path: Path
) -> tuple[CompanionConfig, LawParams]:
    """The configuration and law parameters the companion flies ``scenario_path`` with.

    The companion builds them from the same file and from the airframe it reads through the
    parameter protocol, which equals the scenario's airframe.
    """
    config = CompanionConfig.build(scenario_path, {})
    return config, config.law_params(envelope_from_airframe(scenario.airframe))


def sample_arrays(n_samples: int, n: int) -> tuple[Any, ...]:
    """Empty per-sample arrays of a record of ``n`` aircraft: positions and velocities
    (S, N, 3), the per-aircraft columns (S, N) by name, the avoidance modes, the leader's
    position and velocity (S, 3)."""
    shape = (n_samples, n)
    cols = {
        k: np.empty(shape)
        for k in ("airspeed", "heading", "gamma", "bank", "roll_cmd", "pitch_cmd", "thrust_cmd")
    }
    return (
        np.empty((*shape, 3)),
        np.empty((*shape, 3)),
        cols,
        np.zeros(shape, dtype=np.int64),
        np.empty((n_samples, 3)),
        np.empty((n_samples, 3)),
    )


def leader_at(
    cycles: dict[int, dict[str, Any]], cycle_ms: Any, ms: int, pos_out: Any, vel_out: Any
) -> tuple[int, dict[str, Any]]:
    """The companion cycle in force at ``ms`` (the latest at or before it), with its time in
    ms; its virtual leader carried forward to ``ms`` is written to ``pos_out``/``vel_out``."""
    cycle_at = int(cycle_ms[np.searchsorted(cycle_ms, ms, side="right") - 1])
    cycle = cycles[cycle_at]
    vel_out[:] = cycle["leader"]["vel_m_s"]
    pos_out[:] = np.asarray(cycle["leader"]["pos_m"]) + vel_out * ((ms - cycle_at) / 1000.0)
    return cycle_at, cycle


def sampled_fields(
    times_ms: list[int], pos: Any, vel: Any, cols: dict[str, Any], mode: Any, *leader: Any
) -> dict[str, Any]:
    """The sampled fields of a record from :func:`sample_arrays`' arrays, filled. The load
    factor is not on the wire nor in the truth file (the emulator enforces n_max): NaN."""
    leader_pos, leader_vel = leader
    return {
        "time_s": np.array(times_ms, dtype=float) / 1000.0,
        "leader_pos_m": leader_pos,
        "leader_vel_m_s": leader_vel,
        "pos_m": pos,
        "vel_m_s": vel,
        "airspeed_m_s": cols["airspeed"],
        "heading_rad": cols["heading"],
        "gamma_rad": cols["gamma"],
        "bank_rad": cols["bank"],
        "load_factor": np.full(mode.shape, math.nan),
        "roll_cmd_ned_rad": cols["roll_cmd"],
        "pitch_cmd_rad": cols["pitch_cmd"],
        "thrust_frac_cmd": cols["thrust_cmd"],
        "mode": mode,
    }


def hil_record(
    scenario: Scenario,
    scenario_path: Path,
    truth_path: Path,
    companion_log_path: Path,
    events_path: Path,
    *,
    offboard_only: bool = True,
) -> TrajectoryRecord:
    """Build the trajectory record of a HIL flight.

    Parameters
    ----------
    scenario : Scenario
        The emulator's scenario (airframe, obstacles, home).
    scenario_path : Path
        The same file, for the companion's ``[formation]``/``[companion]`` tables (R*, goal).
    truth_path, companion_log_path, events_path : Path
        The emulator's truth CSV, the companion's log and the emulator's events.
    offboard_only : bool
        Keep only the samples where every aircraft flew OFFBOARD (the formation law in control),
        dropping the start-up seconds in AUTO.LOITER.
    """
    n = len(scenario.aircraft)
    truth = _truth_rows(truth_path, n)
    cycles = _companion_cycles(companion_log_path)
    cycle_ms = np.array(sorted(cycles), dtype=np.int64)
    # Each truth row is paired with the companion cycle in force at its time: in lockstep the
    # cycle stamped with the same period (it answered that very frame); in realtime the latest
    # cycle at or before it, whose leader state is carried forward to the row's time.
    times_ms = [
        ms
        for ms in sorted(truth)
        if cycle_ms.size
        and cycle_ms[0] <= ms <= cycle_ms[-1]
        and (not offboard_only or all(r["mode"] == "OFFBOARD" for r in truth[ms]))
    ]
    if not times_ms:
        raise ValueError(f"{truth_path}: no control period flown by {companion_log_path}")

    pos, vel, cols, mode, leader_pos, leader_vel = sample_arrays(len(times_ms), n)
    for k, ms in enumerate(times_ms):
        _, cycle = leader_at(cycles, cycle_ms, ms, leader_pos[k], leader_vel[k])
        for i, row in enumerate(truth[ms]):
            ned = np.array([float(row["north_m"]), float(row["east_m"]), float(row["down_m"])])
            v, gamma, psi = (float(row[c]) for c in ("airspeed_m_s", "gamma_rad", "heading_rad"))
            vel_ned = v * np.array(
                [math.cos(gamma) * math.cos(psi), math.cos(gamma) * math.sin(psi), -math.sin(gamma)]
            )
            pos[k, i] = frames.vec_enu_from_ned(ned)
            vel[k, i] = frames.vec_enu_from_ned(vel_ned)
            cols["airspeed"][k, i] = v
            cols["gamma"][k, i] = gamma
            cols["heading"][k, i] = frames.heading_enu_from_heading_ned(psi)
            cols["bank"][k, i] = frames.bank_enu_from_roll_ned(float(row["roll_rad"]))
            sp = cycle["aircraft"][i]
            cols["roll_cmd"][k, i] = sp["roll_ned_rad"]
            cols["pitch_cmd"][k, i] = sp["pitch_rad"]
            cols["thrust_cmd"][k, i] = sp["thrust_frac"]
            mode[k, i] = int(sp.get("avoidance", 0))

    events = [e for e in _events(events_path) if e.get("event") in _COLLISION_EVENTS]
    return TrajectoryRecord(
        **sampled_fields(times_ms, pos, vel, cols, mode, leader_pos, leader_vel),
        **scenario_fields(scenario, scenario_path, cycles[int(cycle_ms[-1])]),
        **event_fields(
            [
                (
                    e["t_sim_s"],
                    e.get("kind", "collision"),
                    e["aircraft"][0],
                    e["aircraft"][1] if len(e["aircraft"]) > 1 else -1,
                )
                for e in events
            ]
        ),
    )


def scenario_fields(
    scenario: Scenario, scenario_path: Path, last_cycle: dict[str, Any]
) -> dict[str, Any]:
    """The record's fields that come from the scenario and the companion's last cycle.

    The obstacles as the law's towers, the goal (the last target; for a plan ending in a
    loiter the circle, whose carrot, the target, runs round it), R* and the airframe's limits.
    """
    config, params = companion_law_params(scenario, scenario_path)
    obstacles = [
        Obstacle(
            frames.vec_enu_from_ned(np.array([c.north_m, c.east_m, -c.height_m / 2.0])),
            c.radius_m,
            c.height_m / 2.0,
        )
        for c in scenario.world.obstacles
    ]
    towers = law_towers(obstacles, params.avoidance)
    loiter = last_cycle.get("loiter")
    airframe = scenario.airframe
    return {
        **tower_arrays(towers),
        "goal_m": np.asarray(
            last_cycle["target_m"] if loiter is None else loiter["center_m"], dtype=float
        ),
        "goal_radius_m": config.goal_radius_m if loiter is None else float(loiter["radius_m"]),
        "formation_radius_m": equilibrium_radius_m(params.formation, len(scenario.aircraft)),
        "airspeed_min_m_s": airframe.airspeed_min_m_s,
        "airspeed_max_m_s": airframe.airspeed_max_m_s,
        "bank_max_rad": airframe.bank_max_rad,
        "load_factor_max": airframe.load_factor_max,
    }


def event_fields(events: list[tuple[float, str, int, int]]) -> dict[str, Any]:
    """The record's collision fields from ``(t_s, kind, aircraft, other or -1)`` tuples."""
    return {
        "event_time_s": np.array([e[0] for e in events], dtype=float),
        "event_kind": np.array([e[1] for e in events], dtype="<U16"),
        "event_aircraft": np.array([e[2] for e in events], dtype=np.int64),
        "event_other": np.array([e[3] for e in events], dtype=np.int64),
    }
