"""A scenario file flown in process exactly as the companion flies it over UDP.

The same file gives the same flight as ``python -m tools.fly`` except the transport: the
followers start in the file's states, the law's parameters are the companion's
(:func:`tools.flight.hil_record.companion_law_params`), and the virtual leader flies the plan's
mission items through the navigator the companion builds (:func:`companion.startup.
build_navigator`: its configuration, the emulator's default ``NAV_ACC_RAD`` / ``NAV_LOITER_RAD``
of the airframe as the companion reads them, and with ``[companion] plan_path`` the route
planned round the obstacles), ending in the cycle where the navigator ends the mission (goal,
loiter flown, time limit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from companion.geo import Home
from companion.loiter import LoiterEnd
from companion.navigator import Navigator, NavStep
from companion.services.mission import mission_path
from companion.startup import build_navigator
from fake_autopilot.param_table import ParamStore
from fake_autopilot.wind import WindParams
from tools.flight.hil_record import companion_law_params
from tools.report.summary import MissionOutcome, flight_summary, loiter_summary
from tools.simulation.inprocess import SimConfig, TrajectoryRecord, fly, law_obstacles
from tools.simulation.scenario_file import (
    ScenarioFile,
    load_scenario_file,
    start_states,
    towers,
)

__all__ = ["FileFlight", "file_flight_summary", "fly_scenario_file", "mission_outcome"]

_DURATION_MARGIN_S = 60.0
"""Added to twice the plan's flying time when the file sets no time limit."""


@dataclass(frozen=True, slots=True)
class FileFlight:
    """One scenario file flown in process.

    Attributes
    ----------
    scenario : ScenarioFile
    record : TrajectoryRecord
        Sampled at the control rate, from the first cycle to the mission's end.
    navigator : Navigator
        The mission logic after the flight (``reason`` says why it ended; None: the run hit its
        duration first).
    loiter_captured_s, loiter_second_turn_s : float or None
        Flight time at which the leader captured a final loiter, and began its second turn.
    """

    scenario: ScenarioFile
    record: TrajectoryRecord
    navigator: Navigator
    loiter_captured_s: float | None
    loiter_second_turn_s: float | None


def _duration_s(sf: ScenarioFile, nav: Navigator, leader_m: np.ndarray) -> float:
    """The file's time limit, else twice the plan's flying time at cruise speed plus a margin."""
    if sf.time_limit_s is not None:
        return sf.time_limit_s
    points = np.vstack([leader_m, nav.points_m])
    length_m = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    cruise_m_s = sf.emulator.airframe.airspeed_cruise_m_s
    orbit = nav.orbit
    if orbit is not None:
        lap_m = 2.0 * math.pi * orbit.radius_m
        if orbit.end is LoiterEnd.TURNS:
            length_m += lap_m * orbit.amount
        elif orbit.end is LoiterEnd.TIME:
            length_m += cruise_m_s * orbit.amount
        else:
            length_m += lap_m
    return 2.0 * length_m / cruise_m_s + _DURATION_MARGIN_S


def _flight_config(config: SimConfig | None, wind: WindParams) -> SimConfig:
    """The rates and rounding asked for (default float32, as on the wire), the file's wind unless
    one is given, and the end with the mission."""
    chosen = config or SimConfig(wire_float32=True)
    return replace(
        chosen,
        stop_after_goal_s=None,
        end_with_mission=True,
        wind=wind if chosen.wind is None else chosen.wind,
    )


def fly_scenario_file(
    path: str | Path, config: SimConfig | None = None, max_sim_time_s: float | None = None
) -> FileFlight:
    """Fly the scenario file ``path`` in process (module docstring).

    Parameters
    ----------
    path : str or Path
    config : SimConfig, optional
        Rates and float32 rounding (default: float32 as on the wire); the run always ends with
        the mission.
    max_sim_time_s : float, optional
        End the flight after this much simulated time (the launcher's ``--max-sim-time-s``);
        default the file's ``[mission] time_limit_s``.

    Raises
    ------
    ScenarioFileError
        A bad scenario file.
    companion.planner.NoSafePath
        ``[companion] plan_path`` is on and no route reaches the goal.
    """
    sf = load_scenario_file(path)
    emu = sf.emulator
    companion, law = companion_law_params(emu, sf.path)
    limit_s = max_sim_time_s if max_sim_time_s is not None else sf.time_limit_s
    if limit_s is not None:
        sf = replace(sf, time_limit_s=limit_s)
        companion = replace(companion, max_sim_time_s=limit_s)
    store = ParamStore.from_airframe(emu.airframe, 1)
    home = Home(emu.home.lat_deg, emu.home.lon_deg, emu.home.alt_amsl_m)
    pos, vel, leader, leader_vel = start_states(sf)
    solid = towers(emu.world.obstacles, companion, emu.airframe)
    path = mission_path(list(sf.plan.mission), home, float(store.get("NAV_LOITER_RAD")))
    nav = build_navigator(
        path,
        law_obstacles(solid),
        law,
        companion,
        float(store.get("NAV_ACC_RAD")),
        leader,
        len(pos),
    )
    if nav.orbit is not None:
        goal_m, goal_radius_m = np.asarray(nav.orbit.center_m), nav.orbit.radius_m
    else:
        goal_m, goal_radius_m = nav.points_m[-1], companion.goal_radius_m
    captured: list[float] = []
    second_turn: list[float] = []

    def on_step(t_s: float, step: NavStep) -> None:
        if step.loiter is None:
            return
        if step.captured:
            captured.append(t_s)
        if step.loiter.turns >= 1.0 and not second_turn:
            second_turn.append(t_s)

    record = fly(
        np.array(pos, dtype=float),
        np.array(vel, dtype=float),
        leader,
        leader_vel,
        solid,
        nav,
        law,
        emu.airframe,
        _duration_s(sf, nav, np.asarray(leader)),
        goal_m,
        goal_radius_m,
        _flight_config(config, emu.wind),
        initial_states=[a.state for a in emu.aircraft],
        on_step=on_step,
    )
    return FileFlight(
        sf,
        record,
        nav,
        captured[0] if captured else None,
        second_turn[0] if second_turn else None,
    )


def mission_outcome(flight: FileFlight) -> MissionOutcome:
    """How the navigator ended the mission (the companion's own judgement)."""
    nav, record = flight.navigator, flight.record
    reason = None if nav.reason is None else nav.reason.name
    if nav.orbit is not None:
        orbit = nav.orbit
        done = reason == "LOITER_FLOWN"
        loiter = loiter_summary(
            record,
            orbit.center_m,
            orbit.radius_m,
            flight.loiter_captured_s,
            flight.loiter_second_turn_s,
            nav.progress.turns,
            done,
        )
        unlimited = orbit.end.name == "UNLIMITED"
        reached = done or (unlimited and flight.loiter_captured_s is not None)
        return MissionOutcome(reached, loiter["loiter_captured_s"], None, loiter)
    reached = reason == "GOAL"
    distance_m = math.dist(record.leader_pos_m[-1], nav.points_m[-1])
    return MissionOutcome(
        reached, float(record.time_s[-1]) if reached else float("inf"), distance_m
    )


def file_flight_summary(flight: FileFlight, wall_time_s: float) -> dict[str, Any]:
    """The flight's summary (:func:`tools.report.summary.flight_summary`), judged by the file's
    ``[criteria]``, with the keys of a flight over UDP."""
    record = flight.record
    sim_s = float(record.time_s[-1] - record.time_s[0])
    return flight_summary(
        record,
        flight.scenario.criteria,
        mission_outcome(flight),
        transport="in-process",
        scenario=str(flight.scenario.path),
        sim_time_s=sim_s,
        wall_time_s=wall_time_s,
        x_realtime=sim_s / wall_time_s if wall_time_s > 0.0 else math.inf,
    )
