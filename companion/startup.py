"""The companion's start-up: from the first HEARTBEAT to a plan the formation can fly.

1. wait for every autopilot's HEARTBEAT; request LOCAL_POSITION_NED and ATTITUDE at the control
   rate and the wind estimate WIND_COV at ``WIND_RATE_HZ`` (SET_MESSAGE_INTERVAL), and
   HOME_POSITION (REQUEST_MESSAGE 242);
2. read the airframe parameters (→ the law's :class:`~companion.law.params.Envelope`);
3. download mission and geofence of aircraft 0 (the formation flies one plan) and convert them to
   the navigator's path (:mod:`companion.navigator`) and the obstacle cylinders, ENU about
   aircraft 0's home;
4. wait for every aircraft's first LOCAL_POSITION_NED; with ``plan_path``, plan the virtual
   leader's route round the obstacles from where it starts (:mod:`companion.planner`): a plan
   with no safe route (a waypoint inside an inflated obstacle, no passage even for one
   aircraft) is a :class:`StartupError` saying ``no safe path`` and why.

Each exchange runs with its own retries and deadline (:mod:`companion.exchanges`); each wait for
the autopilots ends after ``connect_timeout_s``. Every failure raises :class:`StartupError` with
a message that names the aircraft and what was missing.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.config import CompanionConfig
from companion.fleet import Aircraft, Fleet
from companion.frames import vec_enu_from_ned
from companion.law.formation import equilibrium_radius_m
from companion.law.obstacles import Obstacle
from companion.law.params import Envelope, LawParams, LeaderModel
from companion.loiter import LoiterEnd, LoiterOrbit
from companion.navigator import Navigator, NavigatorParams
from companion.planner import NoSafePath, plan_inflations_m
from companion.services.command import CommandRetry, CommandSender, result_name
from companion.services.mission import TargetPath, fence_obstacles, mission_path
from companion.services.params import (
    ENVELOPE_PARAMS,
    LINK_PARAMS,
    ParamReader,
    envelope_from_params,
    with_airframe_fallback,
)
from mavwire.codec import mavlink
from mavwire.mission_client import MissionDownload
from mavwire.mission_items import MissionItem

__all__ = ["WIND_RATE_HZ", "Plan", "StartupError", "build_navigator", "start_up"]

log = logging.getLogger("companion")

WIND_RATE_HZ = 2.0
"""Rate of the WIND_COV stream asked for: a wind estimate changes slowly (an autopilot that
never sends it is flown in still air, docs/companion.md)."""


class StartupError(RuntimeError):
    """The companion cannot start flying; the message says which aircraft and why."""


@dataclass(frozen=True, slots=True)
class Plan:
    """What the start-up produced: the law's parameters and world, and the mission to fly."""

    params: LawParams
    navigator: Navigator
    obstacles: list[Obstacle]


async def start_up(fleet: Fleet, config: CompanionConfig) -> Plan:
    """Run the start-up (module docstring) on the aircraft of ``fleet``."""
    cfg = config
    await _wait_all(
        fleet,
        lambda ac: ac.heard,
        cfg.connect_timeout_s,
        lambda ac: f"no HEARTBEAT on {cfg.bind_address}:{cfg.api_port_base + ac.index}",
    )
    sysids = [ac.link.target_system for ac in fleet.aircraft]
    if len(set(sysids)) != len(sysids):
        raise StartupError(f"two links talk to the same autopilot: sysids {sysids}")
    if cfg.sysid in sysids:
        raise StartupError(f"an autopilot uses the companion's own sysid {cfg.sysid}: --sysid")
    log.info("autopilots connected: sysids %s", sysids)

    await asyncio.gather(*(_request_streams(ac, cfg) for ac in fleet.aircraft))
    await _wait_all(
        fleet, lambda ac: ac.homed, cfg.connect_timeout_s, lambda ac: "no HOME_POSITION"
    )
    values = await asyncio.gather(*(_read_params(ac, cfg) for ac in fleet.aircraft))
    params = cfg.law_params(_envelope(fleet.aircraft, values, cfg))

    lead = fleet.aircraft[0]
    home = lead.home
    assert home is not None
    mission = await _download(lead, mavlink.MAV_MISSION_TYPE_MISSION)
    fence = await _download(lead, mavlink.MAV_MISSION_TYPE_FENCE)
    try:
        path = mission_path(mission, home, float(values[0].get("NAV_LOITER_RAD", math.nan)))
    except ValueError as exc:
        raise StartupError(f"{lead.name}: bad mission: {exc}") from exc
    if len(path) == 0:
        raise StartupError(
            f"{lead.name}: the mission has no waypoint to fly "
            f"({len(mission)} item(s)); upload one first"
        )
    try:
        obstacles = fence_obstacles(fence, home, cfg.obstacle_height_m)
    except ValueError as exc:
        raise StartupError(f"{lead.name}: bad geofence: {exc}") from exc
    log.info(
        "plan: %d waypoint(s), %d obstacle(s); goal at %s m ENU",
        len(path),
        len(obstacles),
        np.round(path.points_m[-1], 1).tolist(),
    )
    if path.loiter is not None:
        _check_loiter(path.loiter, params, len(fleet.aircraft), lead.name)
    await _wait_all(
        fleet, lambda ac: ac.tracked, cfg.connect_timeout_s, lambda ac: "no LOCAL_POSITION_NED"
    )
    default_accept = values[0].get("NAV_ACC_RAD")
    try:
        navigator = build_navigator(
            path,
            obstacles,
            params,
            cfg,
            None if default_accept is None else float(default_accept),
            _leader_start_m(fleet, cfg) if cfg.plan_path else None,
            len(fleet.aircraft),
        )
    except NoSafePath as exc:
        raise StartupError(f"{lead.name}: no safe path: {exc}") from exc
    except ValueError as exc:
        raise StartupError(f"{lead.name}: {exc}") from exc
    route = navigator.route
    if route is not None:
        log.info(
            "route planned from %s m round %d obstacle(s), %.0f m clear of them: %d point(s), "
            "%.0f m%s",
            np.round(route.start_m, 1).tolist(),
            len(route.obstacles),
            route.inflation_m,
            len(route.points_m),
            route.length_m,
            "; split: no passage for the formation, the aircraft pass in file"
            if route.split
            else "",
        )
    return Plan(params=params, navigator=navigator, obstacles=obstacles)


def _leader_start_m(fleet: Fleet, cfg: CompanionConfig) -> NDArray[np.float64]:
    """Where the virtual leader starts (as the flight starts it): configured, else the centroid
    of the aircraft's latest positions, ENU."""
    if cfg.leader_start_m is not None:
        return np.array(cfg.leader_start_m, dtype=float)
    pos_ned = [ac.telemetry.pos_ned_m for ac in fleet.aircraft if ac.telemetry is not None]
    return vec_enu_from_ned(np.array(pos_ned, dtype=float)).mean(axis=0)


async def _wait_all(
    fleet: Fleet,
    future_of: Callable[[Aircraft], asyncio.Future[None]],
    timeout_s: float,
    what: Callable[[Aircraft], str],
) -> None:
    """Wait until ``future_of(ac)`` resolved for every aircraft, else StartupError naming the
    missing ones after ``timeout_s``."""
    futures = [future_of(ac) for ac in fleet.aircraft]
    await asyncio.wait(futures, timeout=timeout_s)
    missing = [ac for ac, future in zip(fleet.aircraft, futures, strict=True) if not future.done()]
    if missing:
        raise StartupError(
            "; ".join(f"{ac.name}: {what(ac)} within {timeout_s:g} s" for ac in missing)
        )


async def _request_streams(ac: Aircraft, cfg: CompanionConfig) -> None:
    sysid = ac.link.target_system
    assert sysid is not None
    interval_us = 1e6 / cfg.control_rate_hz
    requests = {
        "LOCAL_POSITION_NED interval": (
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, interval_us, 0, 0, 0, 0, 0),
        ),
        "ATTITUDE interval": (
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            (mavlink.MAVLINK_MSG_ID_ATTITUDE, interval_us, 0, 0, 0, 0, 0),
        ),
        "WIND_COV interval": (
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            (mavlink.MAVLINK_MSG_ID_WIND_COV, 1e6 / WIND_RATE_HZ, 0, 0, 0, 0, 0),
        ),
        "HOME_POSITION request": (
            mavlink.MAV_CMD_REQUEST_MESSAGE,
            (mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0),
        ),
    }
    for what, (command, params) in requests.items():
        sender = CommandSender(cfg.sysid, sysid, 1, command, params, CommandRetry())
        await ac.exchanges.run(sender)
        if not sender.accepted:
            # Streams may already run at a usable rate; missing data fails later, clearly.
            log.warning("%s: %s answered %s", ac.name, what, result_name(sender.result))


async def _read_params(ac: Aircraft, cfg: CompanionConfig) -> dict[str, float | int]:
    assert ac.link.target_system is not None
    reader = ParamReader(ac.link.target_system, 1, ENVELOPE_PARAMS + LINK_PARAMS)
    await ac.exchanges.run(reader)
    values, filled, missing = with_airframe_fallback(reader.values, reader.failed, cfg.airframe)
    if missing:
        raise StartupError(
            f"{ac.name}: cannot read parameter(s) {', '.join(missing)}; an autopilot without "
            "them (a real PX4 has no SIM_* lift-curve parameters) needs their values in the "
            "scenario's [companion.airframe] table"
        )
    for name in filled:
        log.info(
            "%s: %s not on the autopilot; %s from [companion.airframe]",
            ac.name,
            name,
            values[name],
        )
    for name in set(reader.failed) - set(filled) - set(ENVELOPE_PARAMS):
        log.warning("%s: parameter %s unreadable; using the companion's default", ac.name, name)
    return values


def _envelope(
    aircraft: list[Aircraft], values: list[dict[str, float | int]], cfg: CompanionConfig
) -> Envelope:
    try:
        envelopes = [envelope_from_params(v) for v in values]
    except (KeyError, ValueError) as exc:
        raise StartupError(f"airframe parameters unusable: {exc}") from exc
    for ac, env in zip(aircraft[1:], envelopes[1:], strict=True):
        if env != envelopes[0]:
            log.warning("%s: airframe differs from aircraft 0's, which the law uses", ac.name)
    interval_s = 1.0 / cfg.keepalive_hz
    for ac, v in zip(aircraft, values, strict=True):
        loss_s = float(v.get("COM_OF_LOSS_T", math.inf))
        if 0.0 < loss_s < 4.0 * interval_s:
            log.warning(
                "%s: keep-alive interval %.3f s is not well inside the offboard loss "
                "timeout COM_OF_LOSS_T = %.3f s; raise --keepalive-hz",
                ac.name,
                interval_s,
                loss_s,
            )
    return envelopes[0]


def build_navigator(
    path: TargetPath,
    obstacles: Sequence[Obstacle],
    params: LawParams,
    cfg: CompanionConfig,
    default_accept_radius_m: float | None,
    leader_start_m: Sequence[float] | NDArray[np.float64] | None,
    n_aircraft: int,
) -> Navigator:
    """The flight's mission logic, as the companion builds it from its configuration (pure).

    ``default_accept_radius_m`` is the autopilot's NAV_ACC_RAD; with ``cfg.plan_path`` the
    route is planned from ``leader_start_m`` round ``obstacles`` (:mod:`companion.planner`).
    An in-process simulation calls this too, so both fly the same navigator.

    Raises
    ------
    NoSafePath
        Planning found no route.
    ValueError
        A plan without a waypoint, or bad radii.
    """
    inflation_m = split_m = None
    if cfg.plan_path:
        inflation_m, split_m = plan_inflations_m(params, n_aircraft)
    return Navigator(
        path,
        NavigatorParams.for_law(
            params,
            goal_radius_m=cfg.goal_radius_m,
            accept_radius_m=cfg.accept_radius_m,
            default_accept_radius_m=default_accept_radius_m,
            time_limit_s=cfg.max_sim_time_s,
            plan_inflation_m=inflation_m,
            plan_split_inflation_m=split_m,
        ),
        obstacles,
        leader_start_m,
    )


async def _download(ac: Aircraft, mission_type: int) -> list[MissionItem]:
    assert ac.link.target_system is not None
    download = MissionDownload(ac.link.target_system, 1, mission_type)
    await ac.exchanges.run(download)
    kind = "mission" if mission_type == mavlink.MAV_MISSION_TYPE_MISSION else "geofence"
    if kind == "geofence" and download.refusal == mavlink.MAV_MISSION_UNSUPPORTED:
        log.warning("%s: the autopilot has no geofence support: flying without obstacles", ac.name)
        return []
    if not download.ok:
        raise StartupError(f"{ac.name}: {kind} download failed: {download.error}")
    log.info("%s: %s of %d item(s) downloaded", ac.name, kind, len(download.items))
    return download.items


def _check_loiter(orbit: LoiterOrbit, params: LawParams, n_aircraft: int, name: str) -> None:
    """Refuse a loiter circle the formation cannot fly; say how it will end."""
    if params.leader.model is LeaderModel.FIXED_WING:
        turn_min = params.leader.turn_radius_min_m
        inner = orbit.radius_m - equilibrium_radius_m(params.formation, n_aircraft)
        if inner < turn_min:
            raise StartupError(
                f"{name}: loiter radius {orbit.radius_m:.0f} m leaves the inner aircraft "
                f"a {inner:.0f} m circle, below the {turn_min:.0f} m minimum turn radius; "
                "plan a larger loiter radius"
            )
    until = {
        LoiterEnd.UNLIMITED: "until the time limit or a signal",
        LoiterEnd.TIME: f"for {orbit.amount:g} s",
        LoiterEnd.TURNS: f"for {orbit.amount:g} turn(s)",
    }[orbit.end]
    log.info(
        "plan ends in a %s formation loiter, radius %.0f m, %s",
        "clockwise" if orbit.clockwise else "counter-clockwise",
        orbit.radius_m,
        until,
    )
