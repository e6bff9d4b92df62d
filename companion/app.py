"""The companion program: connect, read the airframe and the plan, fly the formation, hand back.

One :class:`Companion` runs everything in one ``asyncio.TaskGroup`` (cancellation reaches every
task): the link sockets, the 1 Hz own HEARTBEAT and link watch, the retry poller of the sans-IO
exchanges (:mod:`companion.services`), the setpoint keep-alive (:mod:`companion.streamer`) and
the flight itself:

1. wait for every autopilot's HEARTBEAT; request LOCAL_POSITION_NED and ATTITUDE at the control
   rate (SET_MESSAGE_INTERVAL) and HOME_POSITION (REQUEST_MESSAGE 242);
2. read the airframe parameters (→ the law's :class:`~companion.law.params.Envelope`);
3. download mission and geofence of aircraft 0 (the formation flies one plan) and convert them to
   the target path and the obstacle cylinders, ENU about aircraft 0's home;
4. one control cycle per telemetry frame (every aircraft delivered a new LOCAL_POSITION_NED),
   ``dt`` from aircraft 0's ``time_boot_ms``; each setpoint is stamped with the frame it answers
   and latched in the keep-alive; each aircraft is switched to OFFBOARD once its stream has run
   1.2 s of autopilot time;
5. the virtual leader's target walks the mission's waypoints; at the goal (or the time limit, or
   a signal) every aircraft is put in AUTO.LOITER (hold) and the program ends with a status of
   :class:`mavwire.exit_codes.ExitCode`. A plan that ends in a loiter item is flown as a
   formation loiter (:mod:`companion.loiter`): the leader's target runs round the item's
   circle, and the goal is reached when a LOITER_TIME/LOITER_TURNS item has lasted its time or
   turns (an unlimited loiter goes on until the time limit or a signal).

Every failure of the start-up raises :class:`StartupError` with a message that names the
aircraft and what was missing; losing an autopilot's HEARTBEAT in flight, like a signal, cancels
the flight. Once the flight has begun, every ending puts each aircraft that can still be reached
on hold; a start-up failure leaves the aircraft in the mode they were in.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import signal
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np

from companion.config import CompanionConfig, ConfigError
from companion.frames import heading_enu_rad, heading_ned_from_heading_enu, vec_enu_from_ned
from companion.geo import Home
from companion.law.cycle import (
    CycleOutput,
    FollowerStates,
    control_cycle,
    initial_memory,
)
from companion.law.formation import equilibrium_radius_m
from companion.law.obstacles import Obstacle
from companion.law.params import Envelope, LawParams, LeaderModel
from companion.link import Link, open_link
from companion.loiter import LoiterEnd, LoiterOrbit, LoiterProgress
from companion.services import Exchange
from companion.services.command import CommandRetry, CommandSender, result_name
from companion.services.heartbeat import (
    HeartbeatState,
    Px4Mode,
    companion_heartbeat,
    is_autopilot_heartbeat,
    observe_heartbeat,
)
from companion.services.mission import TargetPath, fence_obstacles, mission_path
from companion.services.offboard import (
    AttitudeSetpoint,
    OffboardEntry,
    OffboardPolicy,
    attitude_target_message,
    set_mode_command,
)
from companion.services.params import (
    ENVELOPE_PARAMS,
    LINK_PARAMS,
    ParamReader,
    envelope_from_params,
    with_airframe_fallback,
)
from companion.streamer import KeepAlive, Streamer
from mavwire.codec import Codec, mavlink
from mavwire.exit_codes import ExitCode
from mavwire.mission_client import MissionDownload
from mavwire.mission_items import MissionItem

__all__ = ["Companion", "StartupError"]

log = logging.getLogger("companion")

_POLL_INTERVAL_S = 0.02
_DRAIN_ROUNDS_MAX = 50
_WAYPOINT_TURN_MARGIN = 1.1
_STATUSTEXT_LEVELS = {0: 50, 1: 50, 2: 50, 3: 40, 4: 30, 5: 20, 6: 20, 7: 10}


class StartupError(RuntimeError):
    """The companion cannot start flying; the message says which aircraft and why."""


@dataclass(slots=True)
class _Telemetry:
    time_boot_ms: int
    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]


@dataclass(slots=True)
class _Aircraft:
    """Shell-side record of one aircraft (mutable; only the event loop touches it)."""

    index: int
    link: Link
    heartbeat: HeartbeatState | None = None
    home: Home | None = None
    telemetry: _Telemetry | None = None
    fresh: bool = False
    yaw_ned_rad: float | None = None
    exchanges: dict[Exchange, asyncio.Future[None]] = field(default_factory=dict)
    offboard: OffboardEntry | None = None

    @property
    def name(self) -> str:
        sysid = self.link.target_system
        return f"aircraft {self.index}" + (f" (sysid {sysid})" if sysid is not None else "")


@dataclass(frozen=True, slots=True)
class _Plan:
    """What the start-up produced: the law's parameters and world, and the path to fly."""

    params: LawParams
    path: TargetPath
    accept_radius_m: np.ndarray
    obstacles: list[Obstacle]


class Companion:
    """The companion program (see the module docstring).

    Parameters
    ----------
    config : CompanionConfig
        Settings (links, gains, limits).
    """

    def __init__(self, config: CompanionConfig) -> None:
        self.config = config
        self._aircraft: list[_Aircraft] = []
        self._cycle_ready = asyncio.Event()
        self._message_seen = asyncio.Event()
        self._stop: tuple[ExitCode, str] | None = None
        self._main: asyncio.Task[Any] | None = None
        self._in_flight = False
        self._finishing = False
        self._last_cycle_s = 0.0
        self._holds: list[tuple[_Aircraft, CommandSender, asyncio.Future[None]]] = []
        self._log_file: IO[str] | None = None
        self._loop = asyncio.get_running_loop()
        self._streamer = Streamer(
            KeepAlive(config.aircraft, 1.0 / config.keepalive_hz), self._send_setpoint, self._now
        )

    def _now(self) -> float:
        return self._loop.time()

    # ------------------------------------------------------------------ program

    async def run(self) -> ExitCode:
        """Fly the mission; return the exit status. Installs SIGINT/SIGTERM handlers."""
        self._main = asyncio.current_task()
        if self.config.log_path is not None:
            try:
                self._log_file = open(self.config.log_path, "w", encoding="utf-8")  # noqa: SIM115
            except OSError as exc:
                raise ConfigError(
                    f"cannot write the log {self.config.log_path}: {exc.strerror}"
                ) from exc
        for signum in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                self._loop.add_signal_handler(signum, self._on_signal, signum)
        try:
            try:
                await self._open_links()
            except asyncio.CancelledError:
                if self._stop is None:
                    raise
                return self._stop[0]
            async with asyncio.TaskGroup() as tg:
                background = [
                    tg.create_task(self._heartbeat_loop()),
                    tg.create_task(self._poll_loop()),
                    tg.create_task(self._streamer.run()),
                ]
                try:
                    code = await self._flight()
                finally:
                    for task in background:
                        task.cancel()
            return code
        finally:
            for signum in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError, RuntimeError):
                    self._loop.remove_signal_handler(signum)
            for ac in self._aircraft:
                ac.link.close()
            if self._log_file is not None:
                self._log_file.close()

    def _on_signal(self, signum: int) -> None:
        code = ExitCode.SIGINT if signum == signal.SIGINT else ExitCode.SIGTERM
        self._abort(code, f"signal {signal.Signals(signum).name}")

    def _abort(self, code: ExitCode, reason: str) -> None:
        """End the flight from outside it (signal, lost link): cancel it, then hold.

        Ignored once the flight is ending anyway (the hold must not be interrupted).
        """
        if self._stop is None and not self._finishing and self._main is not None:
            self._stop = (code, reason)
            self._main.cancel()

    async def _flight(self) -> ExitCode:
        """Start-up, flight, and the final hold; exceptions become exit codes."""
        try:
            plan = await self._startup()
            code = await self._fly(plan)
        except asyncio.CancelledError:
            task = asyncio.current_task()
            if self._stop is None or task is None:
                raise
            task.uncancel()
            code, reason = self._stop
            level = logging.ERROR if code == ExitCode.LINK_LOST else logging.WARNING
            log.log(level, "%s: ending the flight", reason)
        except StartupError as exc:
            log.error("start-up failed: %s", exc)
            code = ExitCode.SETUP_FAILED
        except Exception:
            log.exception("internal error")
            code = ExitCode.INTERNAL_ERROR
        self._finishing = True
        if self._in_flight:
            await self._hold_all()
        return code

    async def _open_links(self) -> None:
        cfg = self.config
        for i in range(cfg.aircraft):
            codec = Codec(cfg.sysid, cfg.compid)
            port = cfg.api_port_base + i
            try:
                link = await open_link(i, cfg.bind_address, port, codec, self._on_message)
            except OSError as exc:
                for ac in self._aircraft:
                    ac.link.close()
                raise StartupError(
                    f"aircraft {i}: cannot bind {cfg.bind_address}:{port}: {exc.strerror}"
                ) from exc
            self._aircraft.append(_Aircraft(index=i, link=link))
        ports = ", ".join(str(ac.link.local_port) for ac in self._aircraft)
        log.info(
            "listening for %d autopilot(s) on %s ports %s", cfg.aircraft, cfg.bind_address, ports
        )

    # ------------------------------------------------------------------ start-up

    async def _startup(self) -> _Plan:
        cfg = self.config
        await self._wait_all(
            lambda ac: ac.heartbeat is not None,
            cfg.connect_timeout_s,
            lambda ac: f"no HEARTBEAT on {cfg.bind_address}:{cfg.api_port_base + ac.index}",
        )
        sysids = [ac.link.target_system for ac in self._aircraft]
        if len(set(sysids)) != len(sysids):
            raise StartupError(f"two links talk to the same autopilot: sysids {sysids}")
        if cfg.sysid in sysids:
            raise StartupError(f"an autopilot uses the companion's own sysid {cfg.sysid}: --sysid")
        log.info("autopilots connected: sysids %s", sysids)

        await asyncio.gather(*(self._request_streams(ac) for ac in self._aircraft))
        await self._wait_all(
            lambda ac: ac.home is not None,
            cfg.connect_timeout_s,
            lambda ac: "no HOME_POSITION",
        )
        values = await asyncio.gather(*(self._read_params(ac) for ac in self._aircraft))
        envelope = self._envelope(values)
        params = cfg.law_params(envelope)

        lead = self._aircraft[0]
        home = lead.home
        assert home is not None
        mission = await self._download(lead, mavlink.MAV_MISSION_TYPE_MISSION)
        fence = await self._download(lead, mavlink.MAV_MISSION_TYPE_FENCE)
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
        accept = self._acceptance_radii(path, values[0], params)
        log.info(
            "plan: %d waypoint(s), %d obstacle(s); goal at %s m ENU",
            len(path),
            len(obstacles),
            np.round(path.points_m[-1], 1).tolist(),
        )
        if path.loiter is not None:
            self._check_loiter(path.loiter, params, lead.name)
        await self._wait_all(
            lambda ac: ac.telemetry is not None,
            cfg.connect_timeout_s,
            lambda ac: "no LOCAL_POSITION_NED",
        )
        return _Plan(params=params, path=path, accept_radius_m=accept, obstacles=obstacles)

    async def _wait_all(
        self,
        ready: Callable[[_Aircraft], bool],
        timeout_s: float,
        what: Callable[[_Aircraft], str],
    ) -> None:
        """Wait until ``ready(ac)`` for every aircraft, else StartupError naming the missing.

        Re-checked whenever a message arrives (no polling).
        """
        deadline = self._now() + timeout_s
        while not all(ready(ac) for ac in self._aircraft):
            remaining_s = deadline - self._now()
            if remaining_s <= 0:
                missing = [ac for ac in self._aircraft if not ready(ac)]
                raise StartupError(
                    "; ".join(f"{ac.name}: {what(ac)} within {timeout_s:g} s" for ac in missing)
                )
            self._message_seen.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._message_seen.wait(), remaining_s)

    async def _request_streams(self, ac: _Aircraft) -> None:
        sysid = ac.link.target_system
        interval_us = 1e6 / self.config.control_rate_hz
        requests = {
            "LOCAL_POSITION_NED interval": (
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, interval_us, 0, 0, 0, 0, 0),
            ),
            "ATTITUDE interval": (
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                (mavlink.MAVLINK_MSG_ID_ATTITUDE, interval_us, 0, 0, 0, 0, 0),
            ),
            "HOME_POSITION request": (
                mavlink.MAV_CMD_REQUEST_MESSAGE,
                (mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0),
            ),
        }
        for what, (command, params) in requests.items():
            sender = CommandSender(self.config.sysid, sysid, 1, command, params, CommandRetry())
            await self._exchange(ac, sender)
            if not sender.accepted:
                # Streams may already run at a usable rate; missing data fails later, clearly.
                log.warning("%s: %s answered %s", ac.name, what, result_name(sender.result))

    async def _read_params(self, ac: _Aircraft) -> dict[str, float | int]:
        reader = ParamReader(ac.link.target_system, 1, ENVELOPE_PARAMS + LINK_PARAMS)
        await self._exchange(ac, reader)
        values, filled, missing = with_airframe_fallback(
            reader.values, reader.failed, self.config.airframe
        )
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

    def _envelope(self, values: list[dict[str, float | int]]) -> Envelope:
        try:
            envelopes = [envelope_from_params(v) for v in values]
        except (KeyError, ValueError) as exc:
            raise StartupError(f"airframe parameters unusable: {exc}") from exc
        for ac, env in zip(self._aircraft[1:], envelopes[1:], strict=True):
            if env != envelopes[0]:
                log.warning("%s: airframe differs from aircraft 0's, which the law uses", ac.name)
        interval_s = 1.0 / self.config.keepalive_hz
        for ac, v in zip(self._aircraft, values, strict=True):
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

    async def _download(self, ac: _Aircraft, mission_type: int) -> list[MissionItem]:
        download = MissionDownload(ac.link.target_system, 1, mission_type)
        await self._exchange(ac, download)
        kind = "mission" if mission_type == mavlink.MAV_MISSION_TYPE_MISSION else "geofence"
        if kind == "geofence" and download.refusal == mavlink.MAV_MISSION_UNSUPPORTED:
            log.warning(
                "%s: the autopilot has no geofence support: flying without obstacles", ac.name
            )
            return []
        if not download.ok:
            raise StartupError(f"{ac.name}: {kind} download failed: {download.error}")
        log.info("%s: %s of %d item(s) downloaded", ac.name, kind, len(download.items))
        return download.items

    def _acceptance_radii(
        self, path: TargetPath, values: dict[str, float | int], params: LawParams
    ) -> np.ndarray:
        """Acceptance radius per waypoint: the config's, else the item's, else NAV_ACC_RAD.

        A fixed-wing leader cannot always close in on a point inside its turning circle, so an
        intermediate waypoint's radius is never below 1.1 × the leader's minimum turn radius.
        The goal (last point) uses the goal radius as configured.
        """
        if self.config.accept_radius_m is not None:
            radii = np.full(len(path), self.config.accept_radius_m)
        else:
            fallback = float(values.get("NAV_ACC_RAD", self.config.goal_radius_m))
            radii = np.where(np.isnan(path.accept_radius_m), fallback, path.accept_radius_m)
        if params.leader.model is LeaderModel.FIXED_WING:
            radii = np.maximum(radii, _WAYPOINT_TURN_MARGIN * params.leader.turn_radius_min_m)
        radii[-1] = self.config.goal_radius_m
        return radii

    def _check_loiter(self, orbit: LoiterOrbit, params: LawParams, name: str) -> None:
        """Refuse a loiter circle the formation cannot fly; say how it will end."""
        if params.leader.model is LeaderModel.FIXED_WING:
            turn_min = params.leader.turn_radius_min_m
            inner = orbit.radius_m - equilibrium_radius_m(params.formation, len(self._aircraft))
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

    # ------------------------------------------------------------------ flight

    async def _fly(self, plan: _Plan) -> ExitCode:
        cfg = self.config
        for ac in self._aircraft:
            ac.offboard = OffboardEntry(cfg.sysid, ac.link.target_system, OffboardPolicy())
            self._exchange(ac, ac.offboard)
        self._in_flight = True
        self._last_cycle_s = self._now()
        tele, followers = await self._next_frame()
        # The virtual leader starts where configured (else at the aircraft's centroid), with
        # their mean velocity.
        leader_start = cfg.leader_start_m
        memory = initial_memory(
            followers.pos_m.mean(axis=0) if leader_start is None else np.array(leader_start),
            followers.vel_m_s.mean(axis=0),
            len(self._aircraft),
            len(plan.obstacles),
            plan.params,
        )
        start_ms = last_ms = tele[0].time_boot_ms
        waypoint = 0
        last = len(plan.path) - 1
        orbit = plan.path.loiter
        progress = LoiterProgress()
        while True:
            now_ms = tele[0].time_boot_ms  # dt from aircraft 0's clock, never from ours
            dt_s = max(0, now_ms - last_ms) / 1e3
            last_ms = now_ms
            loiter = orbit if waypoint == last else None
            target = (
                plan.path.points_m[waypoint]
                if loiter is None
                else loiter.carrot_m(memory.leader.pos_m)
            )
            out = control_cycle(memory, followers, target, plan.obstacles, plan.params, dt_s)
            memory = out.memory
            ending = None
            loiter_log = None
            if loiter is not None:
                progress, done, loiter_log = self._loiter_step(
                    loiter, progress, out.leader_pos_m, (now_ms - start_ms) / 1e3
                )
                ending = ExitCode.OK if done else None
            self._write_log(now_ms, start_ms, out, waypoint, target, loiter_log)
            distance = float(np.linalg.norm(out.leader_pos_m - target))
            if loiter is None and distance <= plan.accept_radius_m[waypoint]:
                if waypoint == last and orbit is None:
                    log.info("goal reached (leader %.1f m from it): mission complete", distance)
                    ending = ExitCode.OK
                else:
                    waypoint += 1
                    log.info("waypoint %d reached; next %d", waypoint - 1, waypoint)
            if cfg.max_sim_time_s is not None and (now_ms - start_ms) / 1e3 >= cfg.max_sim_time_s:
                log.info("time limit of %g s reached: ending the flight", cfg.max_sim_time_s)
                ending = ExitCode.OK
            if ending is not None:
                # Command the hold before answering the frame: a lockstep autopilot then applies
                # it within this very period, on every aircraft alike.
                self._begin_hold()
            self._publish(out, tele)
            self._check_offboard()
            if ending is not None:
                return ending
            tele, followers = await self._next_frame()

    def _loiter_step(
        self,
        orbit: LoiterOrbit,
        progress: LoiterProgress,
        leader_pos_m: np.ndarray,
        flight_s: float,
    ) -> tuple[LoiterProgress, bool, dict[str, Any]]:
        """Count the loiter on: (progress, whether it is over, its record for the log).

        The circle counts as captured once the leader is within the goal radius of it.
        """
        was_captured = progress.captured_s is not None
        progress = progress.update(orbit, leader_pos_m, flight_s, self.config.goal_radius_m)
        if not was_captured and progress.captured_s is not None:
            log.info("loiter circle captured at %.1f s of flight", flight_s)
        done = progress.done(orbit, flight_s)
        if done:
            log.info("loiter flown (%.2f turns): mission complete", progress.turns)
        return (
            progress,
            done,
            {
                "center_m": list(orbit.center_m),
                "radius_m": orbit.radius_m,
                "end": orbit.end.value,
                "captured_s": progress.captured_s,
                "turns": round(progress.turns, 4),
                "done": done,
            },
        )

    async def _next_frame(self) -> tuple[list[_Telemetry], FollowerStates]:
        """Wait until every aircraft delivered a new LOCAL_POSITION_NED; take the newest frame.

        A cycle that ran late (a loaded machine, a fast ``--speedup``) finds several frames
        queued on the sockets, and a datagram endpoint reads one per socket per loop iteration.
        Flying them all in order would fall further behind for ever; so before taking the frame,
        let the loop read what is already queued (until an iteration brings nothing new) and fly
        the newest — ``dt`` from the autopilot's stamps covers the frames skipped. In lockstep
        nothing is ever queued and no frame is skipped.
        """
        self._cycle_ready.clear()
        if not all(ac.fresh for ac in self._aircraft):
            await self._cycle_ready.wait()
        for _ in range(_DRAIN_ROUNDS_MAX):  # bounded: a flooding peer must not starve the law
            seen = sum(ac.link.datagrams_in for ac in self._aircraft)
            # Two yields: the reads polled in one iteration run after this task's own step.
            await asyncio.sleep(0)
            await asyncio.sleep(0)
            if sum(ac.link.datagrams_in for ac in self._aircraft) == seen:
                break
        self._last_cycle_s = self._now()
        tele = []
        for ac in self._aircraft:
            assert ac.telemetry is not None
            tele.append(ac.telemetry)
            ac.fresh = False
        followers = FollowerStates.from_ned(
            np.array([t.pos_ned_m for t in tele]), np.array([t.vel_ned_m_s for t in tele])
        )
        return tele, followers

    def _publish(self, out: CycleOutput, tele: list[_Telemetry]) -> None:
        """Answer the frame: each aircraft's setpoint, stamped with the frame it answers.

        Mode requests that are due go out first, on the same socket as the setpoint: a lockstep
        autopilot reads them before the answer that lets its clock advance, so every aircraft
        switches within the same period and two lockstep flights stay identical.
        """
        now = self._now()
        for ac, t in zip(self._aircraft, tele, strict=True):
            assert ac.offboard is not None
            ac.offboard.on_setpoint_sent(t.time_boot_ms)
            self._send_all(ac, ac.offboard.on_autopilot_time(t.time_boot_ms, now))
        sp = out.setpoints
        for ac, t in zip(self._aircraft, tele, strict=True):
            i = ac.index
            yaw = ac.yaw_ned_rad
            if yaw is None:
                vel_enu = vec_enu_from_ned(np.array(t.vel_ned_m_s))
                yaw = float(heading_ned_from_heading_enu(heading_enu_rad(vel_enu)))
            setpoint = AttitudeSetpoint(
                time_boot_ms=t.time_boot_ms,
                roll_ned_rad=float(sp.roll_ned_rad[i]),
                pitch_rad=float(sp.pitch_rad[i]),
                yaw_ned_rad=yaw,
                thrust_frac=float(np.clip(sp.thrust_frac[i], 0.0, 1.0)),
            )
            self._streamer.publish(i, setpoint)

    def _check_offboard(self) -> None:
        for ac in self._aircraft:
            entry = ac.offboard
            if entry is not None and entry.error is not None:
                raise StartupError(f"{ac.name}: OFFBOARD refused: {entry.error}")

    def _send_setpoint(self, index: int, setpoint: AttitudeSetpoint) -> None:
        ac = self._aircraft[index]
        if ac.link.target_system is not None:
            ac.link.send(attitude_target_message(setpoint, ac.link.target_system))

    def _write_log(
        self,
        now_ms: int,
        start_ms: int,
        out: CycleOutput,
        waypoint: int,
        target: np.ndarray,
        loiter: dict[str, Any] | None,
    ) -> None:
        if self._log_file is None:
            return
        sp = out.setpoints
        record: dict[str, Any] = {
            "t_s": now_ms / 1e3,
            "flight_s": (now_ms - start_ms) / 1e3,
            "waypoint": waypoint,
            "target_m": np.round(target, 3).tolist(),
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
                for ac in self._aircraft
            ],
            "notes": list(out.diagnostics.notes),
        }
        if loiter is not None:
            record["loiter"] = loiter
        self._log_file.write(json.dumps(record) + "\n")
        self._log_file.flush()

    def _begin_hold(self) -> None:
        """Send DO_SET_MODE AUTO.LOITER to every reachable aircraft (once)."""
        if self._holds:
            return
        for ac in self._aircraft:
            if ac.link.target_system is not None:
                sender = set_mode_command(
                    self.config.sysid, ac.link.target_system, Px4Mode.AUTO_LOITER
                )
                self._holds.append((ac, sender, self._exchange(ac, sender)))

    async def _hold_all(self) -> None:
        """Hold every reachable aircraft (concurrently, with command retries) and report."""
        self._begin_hold()
        await asyncio.gather(*(future for _, _, future in self._holds))
        for ac, sender, _ in self._holds:
            if sender.accepted:
                log.info("%s: hold (AUTO.LOITER) accepted", ac.name)
            else:
                log.error("%s: hold refused: %s", ac.name, result_name(sender.result))

    # ------------------------------------------------------------------ exchanges

    def _exchange(self, ac: _Aircraft, exchange: Exchange) -> asyncio.Future[None]:
        """Start an exchange with ``ac``; the future resolves when it has finished.

        Every exchange gives up by itself (its retries are bounded), so awaiting it never hangs.
        """
        future: asyncio.Future[None] = self._loop.create_future()
        ac.exchanges[exchange] = future
        self._send_all(ac, exchange.start(self._now()))
        self._settle(ac, exchange)
        return future

    def _settle(self, ac: _Aircraft, exchange: Exchange) -> None:
        if exchange.finished and exchange in ac.exchanges:
            future = ac.exchanges.pop(exchange)
            if not future.done():
                future.set_result(None)

    def _send_all(self, ac: _Aircraft, messages: list[mavlink.MAVLink_message]) -> None:
        for msg in messages:
            ac.link.send(msg)

    async def _poll_loop(self) -> None:
        while True:
            now = self._now()
            for ac in self._aircraft:
                for exchange in list(ac.exchanges):
                    self._send_all(ac, exchange.poll(now))
                    self._settle(ac, exchange)
            await asyncio.sleep(_POLL_INTERVAL_S)

    async def _heartbeat_loop(self) -> None:
        """Own HEARTBEAT at 1 Hz; in flight, a silent autopilot or a stalled frame is a lost link.

        Without new frames the keep-alive would go on resending a stale setpoint, so a flight
        whose telemetry stops for ``link_timeout_s`` ends like one whose HEARTBEAT stops.
        """
        beat = companion_heartbeat()
        while True:
            now = self._now()
            stalled_s = now - self._last_cycle_s
            if self._in_flight and stalled_s > self.config.link_timeout_s:
                self._abort(ExitCode.LINK_LOST, f"no telemetry frame for {stalled_s:.1f} s")
            for ac in self._aircraft:
                ac.link.send(beat)
                if (
                    self._in_flight
                    and ac.heartbeat is not None
                    and ac.heartbeat.is_lost(now, self.config.link_timeout_s)
                ):
                    silent_s = now - ac.heartbeat.last_seen_s
                    self._abort(ExitCode.LINK_LOST, f"{ac.name}: no HEARTBEAT for {silent_s:.1f} s")
            await asyncio.sleep(min(1.0, self.config.link_timeout_s / 3))

    # ------------------------------------------------------------------ incoming

    def _on_message(self, index: int, msg: mavlink.MAVLink_message) -> None:
        ac = self._aircraft[index]
        now = self._now()
        self._message_seen.set()
        kind = msg.get_type()
        if kind == "HEARTBEAT" and is_autopilot_heartbeat(msg):
            previous = ac.heartbeat
            ac.heartbeat, changed = observe_heartbeat(previous, msg, now)
            if changed:
                level = logging.INFO
                if previous is not None and previous.in_mode(Px4Mode.OFFBOARD) and self._in_flight:
                    level = logging.WARNING
                old = previous.mode if previous is not None else "-"
                log.log(level, "%s: mode %s -> %s", ac.name, old, ac.heartbeat.mode)
            if ac.offboard is not None:
                ac.offboard.on_heartbeat(ac.heartbeat)
        elif kind == "LOCAL_POSITION_NED":
            values = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
            if all(math.isfinite(v) for v in values):
                ac.telemetry = _Telemetry(
                    int(msg.time_boot_ms), (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
                )
                ac.fresh = True
                if all(a.fresh for a in self._aircraft):
                    self._cycle_ready.set()
        elif kind == "ATTITUDE":
            if math.isfinite(msg.yaw):
                ac.yaw_ned_rad = float(msg.yaw)
        elif kind == "HOME_POSITION":
            self._on_home(ac, msg)
        elif kind == "STATUSTEXT":
            level = _STATUSTEXT_LEVELS.get(int(msg.severity), logging.INFO)
            log.log(level, "%s says: %s", ac.name, msg.text)
        for exchange in list(ac.exchanges):
            self._send_all(ac, exchange.handle(msg, now))
            self._settle(ac, exchange)

    def _on_home(self, ac: _Aircraft, msg: mavlink.MAVLink_message) -> None:
        try:
            home = Home(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        except ValueError as exc:
            log.warning("%s: ignoring HOME_POSITION: %s", ac.name, exc)
            return
        if ac.home is None:
            log.info(
                "%s: home %.7f, %.7f, %.1f m AMSL",
                ac.name,
                home.lat_deg,
                home.lon_deg,
                home.alt_amsl_m,
            )
        elif home != ac.home and not self._in_flight:
            log.info("%s: home moved to %s", ac.name, home)
        if not self._in_flight:
            ac.home = home
