"""The emulator application: the shell that moves bytes, clocks and files around the simulation.

The simulation core (:class:`~fake_autopilot.simulation.Simulation`: N aircraft with their
vehicle logic, the world and ``t_sim``) does the flying; this shell binds for each aircraft i
(sysid i+1, compid 1, :class:`~fake_autopilot.aircraft.Aircraft`) a ``"gcs"`` and an ``"api"``
link (ports per :class:`~fake_autopilot.config.PortPlan`), drives the core's clock and fans its
results out: STATUSTEXTs and events of each step, telemetry streams, the truth CSV.

Time (docs/architecture.md, "Clocks and the telemetry frame"): ``t_sim`` advances in fixed
physics steps (``--physics-rate-hz``) by the realtime driver (wall × speedup) or by the lockstep
gate (one control period per answered telemetry frame). After each physics step the shell polls
the sim-time streams; parameter changes take effect at the next step boundary. Heartbeats,
parameter/mission pacing and the tlog flush run on wall time in their own task, so they keep
going while ``t_sim`` stands still; the tlog's records are stamped with ``t_sim`` on the Unix
origin ``unix_epoch_s`` (:mod:`~fake_autopilot.tlog`).

Outputs: ``READY {json}`` on stdout once every socket is bound (ports, sysids, pinned CPU);
``--events`` JSON lines (:mod:`~fake_autopilot.event_log`: start, mode changes, collisions,
rejected setpoints with reason, lockstep timeouts, parameter changes, the final summary);
``--truth`` CSV (:mod:`~fake_autopilot.truth_log`) of true states per control period; ``--tlog``
of every frame sent and received; and, on exit, a one-line ``SUMMARY`` on stdout.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable
from typing import Any

from fake_autopilot.aircraft import Aircraft, vehicle_config
from fake_autopilot.bind import bind_links
from fake_autopilot.clock import GateDecision, LockstepGate, RealtimeClock
from fake_autopilot.config import ConfigError, EmulatorConfig, PortPlan
from fake_autopilot.event_log import EventLog
from fake_autopilot.link import Link
from fake_autopilot.param_table import ParamStore
from fake_autopilot.scenario import Scenario
from fake_autopilot.services.params import ParamBank
from fake_autopilot.simulation import Simulation, StepResult
from fake_autopilot.summary import Summary
from fake_autopilot.tlog import TlogWriter
from fake_autopilot.truth_log import TruthLog, truth_row
from fake_autopilot.vehicle import Vehicle, VehicleConfig
from fake_autopilot.waker import Waker
from mavwire.codec import mavlink

__all__ = ["ConfigError", "Emulator", "EmulatorConfig", "PortPlan", "pin_to_one_cpu", "run"]

#: Wall-time period of the housekeeping task (parameter pacing wants ≤ 20 ms).
HOUSEKEEPING_PERIOD_S = 0.01
#: While lockstep waits for controllers to attach, the t = 0 frame is repeated this often.
ATTACH_FRAME_PERIOD_S = 0.1


class Emulator:
    """N aircraft on one simulated clock; see the module docstring.

    Parameters
    ----------
    config : EmulatorConfig
        Command-line choices.
    scenario : Scenario
        Home, initial aircraft, airframe, obstacles.
    """

    def __init__(self, config: EmulatorConfig, scenario: Scenario) -> None:
        if len(scenario.aircraft) < config.n_aircraft:
            raise ConfigError(
                f"the scenario defines {len(scenario.aircraft)} aircraft, "
                f"--aircraft asks for {config.n_aircraft}"
            )
        self.config = config
        self.scenario = scenario
        self.unix_epoch_s = time.time()
        self._wall0 = time.monotonic()
        self.events = EventLog(config.events_path, self.wall_s, echo=not config.quiet)
        self.truth = TruthLog(config.truth_path)
        # Tlog records on simulated time: the Unix origin at which t_sim was 0, plus t_sim.
        self.tlog = (
            TlogWriter(config.tlog_path, clock=lambda: self.unix_epoch_s + self.sim.t_s)
            if config.tlog_path
            else None
        )
        self.gate = (
            LockstepGate(config.n_aircraft, config.clock.lockstep_timeout_s)
            if config.clock_mode == "lockstep"
            else None
        )
        self.sim, self.aircraft = self._build_aircraft()
        self.collisions = 0
        self._stop: asyncio.Event | None = None
        self._waker = Waker()
        self._links: list[Link] = []
        self.pinned_cpu: int | None = None
        self.internal_errors = 0
        self._errors_seen: set[tuple[str, str]] = set()

    @property
    def t_sim_s(self) -> float:
        """Simulated time now."""
        return self.sim.t_s

    def wall_s(self) -> float:
        """Monotonic wall seconds since the emulator was built."""
        return time.monotonic() - self._wall0

    # -- start-up ---------------------------------------------------------------------------
    def _build_aircraft(self) -> tuple[Simulation, list[Aircraft]]:
        cfg, scenario = self.config, self.scenario
        # A realtime run at speedup K sees a wall-clock setpoint stream K times sparser in
        # simulated time: the offboard link timers stretch by K (PX4 SITL does the same).
        # Lockstep waits for every answer, so its timers are plain simulated time.
        scale = cfg.clock.speedup if cfg.clock_mode == "realtime" else 1.0
        banks, vehicles = [], []
        for i, spec in enumerate(scenario.aircraft[: cfg.n_aircraft]):
            store = ParamStore.from_airframe(
                scenario.airframe, i + 1, scenario.wind, scenario.gps_noise
            )
            bank = ParamBank(store, scenario.airframe, scenario.wind, scenario.gps_noise)
            vehicle = Vehicle.initial(spec.mode, config=VehicleConfig(link_time_scale=scale))
            vehicle.configure(vehicle_config(bank, vehicle.config))
            banks.append(bank)
            vehicles.append(vehicle)
        sim = Simulation(
            scenario.world,
            [bank.airframe for bank in banks],
            [spec.state for spec in scenario.aircraft[: cfg.n_aircraft]],
            cfg.clock.physics_dt_s,
            vehicles=vehicles,
            steps_per_period=cfg.clock.steps_per_period,
            winds=[bank.wind for bank in banks],
            gps_noise=[bank.gps_noise for bank in banks],
        )
        aircraft = [
            Aircraft(
                i,
                sim,
                bank,
                self.events,
                self.wall_s,
                self.unix_epoch_s,
                self.on_setpoint,
                self.internal_error,
            )
            for i, bank in enumerate(banks)
        ]
        return sim, aircraft

    async def open(self) -> dict[str, Any]:
        """Bind every link and return the READY description."""
        cfg = self.config
        self._links, described = await bind_links(
            self.aircraft, cfg.ports, 1.0 / cfg.clock.control_period_s, self.tlog
        )
        return {
            "pid": os.getpid(),
            "clock": cfg.clock_mode,
            "bind_address": cfg.ports.bind_address,
            "cpu": self.pinned_cpu,
            "physics_rate_hz": cfg.clock.physics_rate_hz,
            "control_rate_hz": cfg.clock.control_rate_hz,
            "aircraft": described,
        }

    # -- hooks the aircraft call ------------------------------------------------------------
    def on_setpoint(self, index: int, time_boot_ms: int) -> None:
        """A valid setpoint of aircraft ``index`` arrived (lockstep: maybe open the gate)."""
        gate = self.gate
        if gate is None:
            return
        gate.on_setpoint(index, time_boot_ms)
        if gate.complete:
            self._waker.wake()

    def internal_error(self, index: int, msg: mavlink.MAVLink_message, exc: Exception) -> None:
        """A service raised on a message: count it, log it once per kind, keep running."""
        self.internal_errors += 1
        kind = (type(exc).__name__, msg.get_type())
        if kind not in self._errors_seen:
            self._errors_seen.add(kind)
            traceback.print_exception(exc, file=sys.stderr)
        self.events.write(
            "internal_error", self.t_sim_s, aircraft=index, message=msg.get_type(), error=repr(exc)
        )

    def stop(self) -> None:
        """Ask the run loop to finish (signal handlers call this)."""
        if self._stop is not None:
            self._stop.set()
        self._waker.wake()

    @property
    def stopping(self) -> bool:
        """True once a stop was requested or the duration is reached."""
        return self._stop is not None and self._stop.is_set()

    # -- one physics step -------------------------------------------------------------------
    def physics_step(self, stream_api: bool) -> None:
        """One fixed step of the simulation, then its events, streams and truth rows out."""
        for ac in self.aircraft:
            ac.swap_airframe_if_changed()
        result = self.sim.step()
        self._publish(result)
        t = result.t_s
        for ac in self.aircraft:
            ac.stream_telemetry(t, stream_api)
        if self.sim.steps % self.config.clock.steps_per_period == 0 and self.truth.enabled:
            sim = self.sim
            for i, ac in enumerate(self.aircraft):
                thrust = sim.command(i).thrust_frac
                self.truth.write(truth_row(t, i, sim.state(i), thrust, ac.vehicle.mode.name))
        if self.config.duration_s is not None and t >= self.config.duration_s - 1e-9:
            self.stop()

    def _publish(self, result: StepResult) -> None:
        """STATUSTEXTs and events of what the step reported."""
        for report in result.vehicle_events:
            self.aircraft[report.aircraft].on_vehicle_event(report.event, report.t_s)
        for ev in result.collisions:
            self.collisions += 1
            for index in ev.aircraft:
                ac = self.aircraft[index]
                ac.send_all(ac.heartbeat.statustext(mavlink.MAV_SEVERITY_CRITICAL, ev.statustext))
            self.events.write(
                "collision",
                result.t_s,
                kind=ev.kind.value,
                aircraft=list(ev.aircraft),
                obstacle=ev.obstacle,
                position_ned_m=[round(x, 3) for x in ev.position_ned_m],
                distance_m=ev.distance_m,
                text=ev.statustext,
            )

    def send_frames(self) -> None:
        """The lockstep telemetry frame on every API link."""
        t = self.t_sim_s
        for ac in self.aircraft:
            ac.send_frame(t)

    # -- drivers ----------------------------------------------------------------------------
    async def _run_realtime(self) -> None:
        loop = asyncio.get_running_loop()
        clock = RealtimeClock(self.config.clock, loop.time())
        while not self.stopping:
            due = clock.steps_due(loop.time())
            for _ in range(due):
                self.physics_step(stream_api=True)
                clock.advance(1)
                if self.stopping:
                    return
            await self._waker.sleep_until(clock.next_step_wall_s())

    async def _run_lockstep(self) -> None:
        loop = asyncio.get_running_loop()
        gate = self.gate
        assert gate is not None
        steps = self.config.clock.steps_per_period
        self.send_frames()
        gate.frame_sent(0, loop.time())
        last_frame_s = loop.time()
        while not self.stopping:
            now = loop.time()
            decision = gate.decide(now)
            if decision is GateDecision.WAIT:
                deadline = gate.deadline_wall_s()
                if deadline is None:  # not every controller attached yet: repeat frame 0
                    if now - last_frame_s >= ATTACH_FRAME_PERIOD_S:
                        self.send_frames()
                        gate.frame_sent(0, now)
                        last_frame_s = now
                    deadline = last_frame_s + ATTACH_FRAME_PERIOD_S
                await self._waker.sleep_until(deadline)
                continue
            if decision is GateDecision.TIMEOUT:
                self.events.write(
                    "lockstep_timeout",
                    self.t_sim_s,
                    frame_time_ms=gate.frame_time_ms,
                    missing=list(gate.last_missing),
                )
            for _ in range(steps):
                self.physics_step(stream_api=False)
            self.send_frames()
            last_frame_s = loop.time()
            gate.frame_sent(round(self.t_sim_s * 1000.0), last_frame_s)

    async def _housekeeping(self) -> None:
        """Wall-time duties: heartbeats, parameter/mission pacing, log flushes."""
        while not self.stopping:
            wall = self.wall_s()
            for ac in self.aircraft:
                ac.poll_wall(wall)
            if self.tlog is not None:
                self.tlog.flush_if_due()
            self.truth.flush()
            await asyncio.sleep(HOUSEKEEPING_PERIOD_S)

    # -- run --------------------------------------------------------------------------------
    async def run(self, on_ready: Callable[[dict[str, Any]], None]) -> Summary:
        """Open everything, announce READY, run until stopped, close, return the summary."""
        loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self.stop)
        try:
            ready = await self.open()
            self.events.write("start", 0.0, **ready)
            on_ready(ready)
            self._wall0 = time.monotonic()
            driver = self._run_lockstep if self.gate is not None else self._run_realtime
            housekeeping = asyncio.create_task(self._housekeeping())
            try:
                await driver()
            finally:
                self.stop()
                await housekeeping
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)
            summary = self.summary()
            self.events.write("summary", self.t_sim_s, **summary.as_dict())
            self.close()
        return summary

    def summary(self) -> Summary:
        """Counters of the run so far."""
        rejected = sum(
            ac.setpoint.stats().rejected_total + ac.vehicle.setpoints_rejected
            for ac in self.aircraft
        )
        return Summary(
            aircraft=self.config.n_aircraft,
            clock=self.config.clock_mode,
            sim_time_s=self.t_sim_s,
            wall_time_s=self.wall_s(),
            datagrams_in=sum(link.counters.datagrams_in for link in self._links),
            datagrams_out=sum(link.counters.datagrams_out for link in self._links),
            bad_frames=sum(link.codec.counters.bad_frames for link in self._links),
            rejected_setpoints=rejected,
            lockstep_timeouts=0 if self.gate is None else self.gate.timeouts,
            collisions=self.collisions,
        )

    def close(self) -> None:
        """Close sockets and files (idempotent)."""
        for link in self._links:
            link.close()
        if self.tlog is not None:
            self.tlog.close()
        self.truth.close()
        self.events.close()


def pin_to_one_cpu() -> int | None:
    """Pin this process to the lowest CPU it may run on; returns it (None if unsupported)."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def run(config: EmulatorConfig, scenario: Scenario) -> int:
    """Run the emulator to completion; returns the process exit code (0 clean)."""
    emulator = Emulator(config, scenario)
    if config.pin_cpu:
        emulator.pinned_cpu = pin_to_one_cpu()

    def announce(ready: dict[str, Any]) -> None:
        print("READY " + json.dumps(ready), flush=True)

    summary = asyncio.run(emulator.run(announce))
    print(summary.line(), flush=True)
    return 0
