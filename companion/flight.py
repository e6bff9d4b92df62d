"""The flight: one control cycle per telemetry frame, and the hold that ends it.

Each aircraft gets an OFFBOARD entry (:class:`~companion.services.offboard.OffboardEntry`) and
the cycles begin. One cycle per telemetry frame (every aircraft delivered a new
LOCAL_POSITION_NED), ``dt`` from aircraft 0's ``time_boot_ms``:

1. the law (:func:`~companion.law.cycle.control_cycle`) moves the virtual leader towards the
   navigator's target and gives each aircraft its setpoint;
2. the navigator (:mod:`companion.navigator`) judges where the leader got to: waypoint reached,
   loiter counted, goal, time limit;
3. the cycle is logged and its formation state (leader, target, loiter progress, avoidance
   modes) sent to the first aircraft (:mod:`mavwire.formation_state`); when the mission is
   over, every aircraft is commanded to AUTO.LOITER (hold) before the frame is answered, so a
   lockstep autopilot applies it within this very period, on every aircraft alike;
4. each setpoint, stamped with the frame it answers, is latched in the keep-alive
   (:mod:`companion.streamer`); an aircraft's OFFBOARD request goes out once its stream has run
   1.2 s of autopilot time.

The virtual leader starts where configured (else at the aircraft's centroid) with their mean
velocity.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

import numpy as np

from companion.config import CompanionConfig
from companion.cycle_log import CycleLog, loiter_record
from companion.fleet import Aircraft, Fleet, Telemetry
from companion.frames import heading_enu_rad, heading_ned_from_heading_enu, vec_enu_from_ned
from companion.law.cycle import CycleOutput, control_cycle, initial_memory
from companion.navigator import EndReason, NavStep
from companion.services.command import CommandSender, result_name
from companion.services.heartbeat import Px4Mode
from companion.services.offboard import (
    AttitudeSetpoint,
    OffboardEntry,
    OffboardPolicy,
    set_mode_command,
)
from companion.startup import Plan, StartupError
from companion.streamer import Streamer
from mavwire.formation_state import formation_state_message

__all__ = ["Flight"]

log = logging.getLogger("companion")


class Flight:
    """The flight of the formation (module docstring).

    Parameters
    ----------
    fleet : Fleet
        The aircraft.
    config : CompanionConfig
        Settings.
    streamer : Streamer
        The setpoint keep-alive.
    cycle_log : CycleLog or None
        Where each cycle is recorded.
    """

    def __init__(
        self,
        fleet: Fleet,
        config: CompanionConfig,
        streamer: Streamer,
        cycle_log: CycleLog | None,
    ) -> None:
        self.fleet = fleet
        self.config = config
        self._streamer = streamer
        self._log = cycle_log
        self._holds: list[tuple[Aircraft, CommandSender]] = []

    async def fly(self, plan: Plan) -> EndReason:
        """Fly ``plan`` until the mission is over; return why it is.

        Raises
        ------
        StartupError
            An aircraft refused OFFBOARD.
        """
        entries = []
        for ac in self.fleet.aircraft:
            assert ac.link.target_system is not None
            ac.offboard = OffboardEntry(self.config.sysid, ac.link.target_system, OffboardPolicy())
            ac.exchanges.start(ac.offboard)
            entries.append(asyncio.create_task(ac.exchanges.finish(ac.offboard)))
        self.fleet.in_flight = True
        self.fleet.last_frame_s = asyncio.get_running_loop().time()
        try:
            return await self._cycles(plan)
        finally:
            for task in entries:
                task.cancel()
            await asyncio.gather(*entries, return_exceptions=True)

    async def _cycles(self, plan: Plan) -> EndReason:
        cfg = self.config
        nav = plan.navigator
        tele, followers = await self.fleet.next_frame()
        leader_start = cfg.leader_start_m
        memory = initial_memory(
            followers.pos_m.mean(axis=0) if leader_start is None else np.array(leader_start),
            followers.vel_m_s.mean(axis=0),
            len(self.fleet.aircraft),
            len(plan.obstacles),
            plan.params,
        )
        start_ms = last_ms = tele[0].time_boot_ms
        target = nav.target_m(memory.leader.pos_m)
        while True:
            now_ms = tele[0].time_boot_ms  # dt from aircraft 0's clock, never from ours
            dt_s = max(0, now_ms - last_ms) / 1e3
            last_ms = now_ms
            out = control_cycle(memory, followers, target, plan.obstacles, plan.params, dt_s)
            memory = out.memory
            flown = nav.waypoint
            flight_s = (now_ms - start_ms) / 1e3
            step = nav.update(out.leader_pos_m, flight_s)
            self._report(step, flight_s)
            loiter = None
            if nav.orbit is not None and step.loiter is not None:
                done = step.reason is EndReason.LOITER_FLOWN
                loiter = loiter_record(nav.orbit, step.loiter, done)
            if self._log is not None:
                self._log.write(now_ms, start_ms, out, flown, target, self.fleet.aircraft, loiter)
            if step.done:
                self.begin_hold()
            self._send_state(now_ms, out, flown, target, loiter)
            self._publish(out, tele)
            self._check_offboard()
            if step.reason is not None:
                return step.reason
            target = step.target_m
            tele, followers = await self.fleet.next_frame()

    def _report(self, step: NavStep, flight_s: float) -> None:
        """Log what the navigator judged of the cycle."""
        if step.captured:
            log.info("loiter circle captured at %.1f s of flight", flight_s)
        if step.reason is EndReason.LOITER_FLOWN and step.loiter is not None:
            log.info("loiter flown (%.2f turns): mission complete", step.loiter.turns)
        if step.reason is EndReason.GOAL:
            log.info("goal reached (leader %.1f m from it): mission complete", step.distance_m)
        elif step.reached is not None:
            log.info("waypoint %d reached; next %d", step.reached, step.waypoint)
        if step.reason is EndReason.TIME_LIMIT:
            log.info("time limit of %g s reached: ending the flight", self.config.max_sim_time_s)

    def _send_state(
        self,
        now_ms: int,
        out: CycleOutput,
        waypoint: int,
        target_m: np.ndarray,
        loiter: dict[str, Any] | None,
    ) -> None:
        """Send the cycle's formation state to the first aircraft, before the setpoints.

        The autopilot's tlog keeps it (:mod:`mavwire.formation_state`), so the flight can be
        rebuilt from the tlog alone; sent first, a lockstep autopilot logs it within the period.
        """
        msg = formation_state_message(
            now_ms,
            out.leader_pos_m.tolist(),
            out.leader_vel_m_s.tolist(),
            np.asarray(target_m, dtype=float).tolist(),
            waypoint,
            [int(m) for m in out.modes],
            loiter,
        )
        self.fleet.aircraft[0].link.send(msg)

    def _publish(self, out: CycleOutput, tele: list[Telemetry]) -> None:
        """Answer the frame: each aircraft's setpoint, stamped with the frame it answers.

        Mode requests that are due go out first, on the same socket as the setpoint: a lockstep
        autopilot reads them before the answer that lets its clock advance, so every aircraft
        switches within the same period and two lockstep flights stay identical.
        """
        now_s = asyncio.get_running_loop().time()
        aircraft = self.fleet.aircraft
        for ac, t in zip(aircraft, tele, strict=True):
            assert ac.offboard is not None
            ac.offboard.on_setpoint_sent(t.time_boot_ms)
            ac.exchanges.sent_by(ac.offboard, ac.offboard.on_autopilot_time(t.time_boot_ms, now_s))
        sp = out.setpoints
        for ac, t in zip(aircraft, tele, strict=True):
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
        for ac in self.fleet.aircraft:
            entry = ac.offboard
            if entry is not None and entry.error is not None:
                raise StartupError(f"{ac.name}: OFFBOARD refused: {entry.error}")

    def begin_hold(self) -> None:
        """Send DO_SET_MODE AUTO.LOITER to every reachable aircraft (once)."""
        if self._holds:
            return
        for ac in self.fleet.aircraft:
            if ac.link.target_system is not None:
                sender = set_mode_command(
                    self.config.sysid, ac.link.target_system, Px4Mode.AUTO_LOITER
                )
                ac.exchanges.start(sender)
                self._holds.append((ac, sender))

    async def hold_all(self) -> None:
        """Hold every reachable aircraft (concurrently, with command retries) and report."""
        self.begin_hold()
        await asyncio.gather(*(ac.exchanges.finish(sender) for ac, sender in self._holds))
        for ac, sender in self._holds:
            if sender.accepted:
                log.info("%s: hold (AUTO.LOITER) accepted", ac.name)
            else:
                log.error("%s: hold refused: %s", ac.name, result_name(sender.result))
