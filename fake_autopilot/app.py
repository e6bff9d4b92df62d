"""The emulator application: N aircraft, their links and services, one simulated clock.

This is the shell around the pure cores. For each aircraft i (sysid i+1, compid 1) it owns a
:class:`~fake_autopilot.vehicle.Vehicle`, a GCS link and an API link
(:class:`~fake_autopilot.link.Link`, ports per :class:`PortPlan`), and the sans-IO services:
per link telemetry (profiles "normal"/"onboard"), parameters, mission, command and FTP; per
aircraft heartbeat/STATUSTEXT, setpoint intake and TIMESYNC/PING.

Time (docs/architecture.md, "Clocks and the telemetry frame"): one ``t_sim``, advanced in fixed
physics steps (``--physics-rate-hz``) by the realtime driver (wall × speedup) or by the lockstep
gate (one control period per answered telemetry frame). Each physics step runs every vehicle,
judges the world truth (collisions, ground contact) and polls the sim-time streams; parameter
changes take effect at the next step boundary. Heartbeats, parameter/mission pacing and the
tlog flush run on wall time in their own task, so they keep going while ``t_sim`` stands still.

Outputs: ``READY {json}`` on stdout once every socket is bound (ports, sysids, pinned CPU);
``--events`` JSON lines (start, mode changes, collisions, rejected setpoints with reason,
lockstep timeouts, parameter changes, the final summary); ``--truth`` CSV of true states per
control period; ``--tlog`` of every frame sent and received; and, on exit, a one-line
``SUMMARY`` on stdout.
"""

from __future__ import annotations

import asyncio
import csv
import dataclasses
import json
import math
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from fake_autopilot.airframe import Airframe
from fake_autopilot.clock import ClockParams, GateDecision, LockstepGate, RealtimeClock
from fake_autopilot.dynamics import (
    AttitudeCommand,
    PlaneState,
    advance_fleet,
    command_array,
    derivatives,
    state_array,
    states_from_array,
    velocity_ned_m_s,
)
from fake_autopilot.link import Address, Link, bind_link, is_loopback
from fake_autopilot.param_table import ParamStore
from fake_autopilot.persona import FlightMode
from fake_autopilot.scenario import Scenario
from fake_autopilot.services import command as cmd_service
from fake_autopilot.services.command import CommandService, MavResult, Outcome
from fake_autopilot.services.ftp import FtpService
from fake_autopilot.services.heartbeat import HeartbeatFields, HeartbeatService
from fake_autopilot.services.mission import (
    MissionChanged,
    MissionCurrentChanged,
    MissionService,
)
from fake_autopilot.services.params import ParamBank, ParamChanged, ParamService
from fake_autopilot.services.setpoint import AttitudeSetpoint, RejectReason, SetpointService
from fake_autopilot.services.telemetry import (
    AttitudeTarget,
    TelemetryService,
    VehicleSample,
    euler_to_quaternion,
)
from fake_autopilot.services.timesync import TimesyncService
from fake_autopilot.tlog import TlogWriter
from fake_autopilot.vehicle import (
    ArmedChanged,
    MissionItemReached,
    ModeChanged,
    StatusText,
    Vehicle,
    VehicleConfig,
    VehicleEvent,
    waypoints_from_items,
)
from fake_autopilot.vehicle import MissionCurrentChanged as VehicleMissionCurrent
from fake_autopilot.world import PAIR_TREE_MIN_AIRCRAFT, Home, judge, lla_to_ned, ned_to_lla
from mavwire.codec import Codec, mavlink
from mavwire.mission_items import MissionType

COMPID = 1
#: Wall-time period of the housekeeping task (parameter pacing wants ≤ 20 ms).
HOUSEKEEPING_PERIOD_S = 0.01
#: While lockstep waits for controllers to attach, the t = 0 frame is repeated this often.
ATTACH_FRAME_PERIOD_S = 0.1

TRUTH_COLUMNS = (
    "t_s",
    "aircraft",
    "north_m",
    "east_m",
    "down_m",
    "airspeed_m_s",
    "gamma_rad",
    "heading_rad",
    "roll_rad",
    "pitch_rad",
    "thrust_frac",
    "mode",
)


class ConfigError(ValueError):
    """A bad option or scenario; the CLI exits with code 2 and this message."""


@dataclass(frozen=True, slots=True)
class PortPlan:
    """Where every link binds and whom it talks to first (PX4 SITL layout by default).

    Aircraft i: the GCS link binds ``gcs_local_base + i`` and sends to ``gcs_remote``; the API
    link binds ``api_local_base + i`` and sends to ``api_remote_base + i``. A base of 0 binds
    ephemeral ports (the READY line reports them); a remote port of 0 means no default remote
    (the link stays silent until a peer speaks to it).
    """

    bind_address: str = "127.0.0.1"
    remote_host: str = "127.0.0.1"
    gcs_remote_port: int = 14550
    api_remote_base: int = 14540
    api_local_base: int = 14580
    gcs_local_base: int = 18570

    def check(self, n_aircraft: int) -> None:
        """Raise :class:`ConfigError` when a port would fall outside 0..65535."""
        for name in ("api_remote_base", "api_local_base", "gcs_local_base"):
            base = getattr(self, name)
            if base < 0 or (base > 0 and base + n_aircraft - 1 > 65535):
                raise ConfigError(f"{name} {base} leaves no room for {n_aircraft} aircraft")
        if not 0 <= self.gcs_remote_port <= 65535:
            raise ConfigError(f"GCS port {self.gcs_remote_port} is not a UDP port")

    @staticmethod
    def _at(base: int, i: int) -> int:
        return 0 if base == 0 else base + i

    def gcs_local(self, i: int) -> Address:
        """Bind address of aircraft ``i``'s GCS link."""
        return (self.bind_address, self._at(self.gcs_local_base, i))

    def api_local(self, i: int) -> Address:
        """Bind address of aircraft ``i``'s API link."""
        return (self.bind_address, self._at(self.api_local_base, i))

    def gcs_remote(self) -> Address | None:
        """Default remote of every GCS link."""
        return None if self.gcs_remote_port == 0 else (self.remote_host, self.gcs_remote_port)

    def api_remote(self, i: int) -> Address | None:
        """Default remote of aircraft ``i``'s API link."""
        port = self._at(self.api_remote_base, i)
        return None if port == 0 else (self.remote_host, port)


@dataclass(frozen=True, slots=True)
class EmulatorConfig:
    """Everything the command line decides.

    Attributes
    ----------
    n_aircraft : int
        Number of aircraft (1..254).
    scenario_path : Path or None
        Scenario file; None uses the default scenario for ``n_aircraft``.
    clock_mode : {"realtime", "lockstep"}
        Which driver advances ``t_sim``.
    clock : ClockParams
        Physics/control rates, speedup and lockstep timeout.
    pin_cpu : bool
        Pin the process to one CPU (``os.sched_setaffinity``).
    ports : PortPlan
        Bind and remote addresses.
    tlog_path, events_path, truth_path : Path or None
        Optional outputs.
    duration_s : float or None
        Stop after this much simulated time (None: run until signalled).
    quiet : bool
        Print only READY and SUMMARY.
    """

    n_aircraft: int = 1
    scenario_path: Path | None = None
    clock_mode: str = "realtime"
    clock: ClockParams = field(default_factory=ClockParams)
    pin_cpu: bool = False
    ports: PortPlan = field(default_factory=PortPlan)
    tlog_path: Path | None = None
    events_path: Path | None = None
    truth_path: Path | None = None
    duration_s: float | None = None
    quiet: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.n_aircraft <= 254:
            raise ConfigError(f"--aircraft must be 1..254, got {self.n_aircraft}")
        if self.clock_mode not in ("realtime", "lockstep"):
            raise ConfigError(f"--clock must be realtime or lockstep, got {self.clock_mode!r}")
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and self.duration_s > 0
        ):
            raise ConfigError(f"--duration must be a positive number, got {self.duration_s}")
        self.ports.check(self.n_aircraft)


# --------------------------------------------------------------------------- outputs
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


class TruthLog:
    """CSV of the true state of every aircraft at every control period; optional."""

    def __init__(self, path: Path | None) -> None:
        self._file: TextIO | None = open(path, "w", newline="") if path else None  # noqa: SIM115
        self._writer = csv.writer(self._file) if self._file else None
        if self._writer is not None:
            self._writer.writerow(TRUTH_COLUMNS)

    @property
    def enabled(self) -> bool:
        """Whether rows are written at all."""
        return self._writer is not None

    def write(self, row: tuple[Any, ...]) -> None:
        """Append one row (same order as ``TRUTH_COLUMNS``)."""
        if self._writer is not None:
            self._writer.writerow(row)

    def flush(self) -> None:
        """Push buffered rows to the operating system."""
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        """Close the file."""
        if self._file is not None:
            self._file.close()


@dataclass(slots=True)
class Summary:
    """What the run did, for the SUMMARY line and the summary event."""

    aircraft: int
    clock: str
    sim_time_s: float
    wall_time_s: float
    datagrams_in: int
    datagrams_out: int
    bad_frames: int
    rejected_setpoints: int
    lockstep_timeouts: int
    collisions: int

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else 0.0

    def line(self) -> str:
        """The one-line summary printed on exit."""
        return (
            f"SUMMARY aircraft={self.aircraft} clock={self.clock} "
            f"sim_time_s={self.sim_time_s:.3f} wall_time_s={self.wall_time_s:.3f} "
            f"x_realtime={self.realtime_factor:.2f} datagrams_in={self.datagrams_in} "
            f"datagrams_out={self.datagrams_out} bad_frames={self.bad_frames} "
            f"rejected_setpoints={self.rejected_setpoints} "
            f"lockstep_timeouts={self.lockstep_timeouts} collisions={self.collisions}"
        )

    def as_dict(self) -> dict[str, Any]:
        """Fields for the summary event."""
        return {
            "aircraft": self.aircraft,
            "clock": self.clock,
            "sim_time_s": round(self.sim_time_s, 6),
            "wall_time_s": round(self.wall_time_s, 3),
            "x_realtime": round(self.realtime_factor, 3),
            "datagrams_in": self.datagrams_in,
            "datagrams_out": self.datagrams_out,
            "bad_frames": self.bad_frames,
            "rejected_setpoints": self.rejected_setpoints,
            "lockstep_timeouts": self.lockstep_timeouts,
            "collisions": self.collisions,
        }


# --------------------------------------------------------------------------- true states
#: From this many aircraft on, the fleet hands the collision judge its positions as one (N, 3)
#: array (the judge's NumPy and tree path); below, as rows of floats (its plain-float path).
BATCH_MIN_AIRCRAFT = PAIR_TREE_MIN_AIRCRAFT


class Fleet:
    """The true states of every aircraft and the commands they fly, stepped together.

    The states live in one fleet state array (N, 9) advanced by the compiled fleet kernel
    (:func:`~fake_autopilot.dynamics.advance_fleet`): one call per physics step when every
    aircraft flies the same airframe, one per aircraft otherwise. The per-aircraft
    :class:`PlaneState` view is unpacked only when something reads it in that step.
    """

    def __init__(self, states: list[PlaneState], commands: list[AttitudeCommand]) -> None:
        self._array = state_array(states)
        self._next = self._array.copy()
        self._commands = list(commands)
        self._command_array = command_array(commands)
        self._states: list[PlaneState] | None = list(states)

    def state(self, index: int) -> PlaneState:
        """Current true state of aircraft ``index``."""
        if self._states is None:
            self._states = states_from_array(self._array)
        return self._states[index]

    def set_command(self, index: int, command: AttitudeCommand) -> None:
        """The command aircraft ``index`` flies from the next step on."""
        if command != self._commands[index]:
            self._commands[index] = command
            self._command_array[index] = (command.roll_rad, command.pitch_rad, command.thrust_frac)

    def step(self, airframes: list[Airframe], shared: Airframe | None, dt_s: float) -> None:
        """Advance every aircraft one physics step (``shared``: the common airframe, if any).

        The new states are written to a second array that replaces the current one only once
        every aircraft is done, so a step that raises leaves the fleet as it was.
        """
        if shared is not None:
            advance_fleet(self._array, self._command_array, shared, dt_s, out=self._next)
        else:
            for i, airframe in enumerate(airframes):
                row = slice(i, i + 1)
                advance_fleet(
                    self._array[row], self._command_array[row], airframe, dt_s, out=self._next[row]
                )
        self._array, self._next = self._next, self._array
        self._states = None

    def positions_ned_m(self) -> Any:
        """(N, 3) positions in the form the collision judge is fastest with for N aircraft."""
        positions = self._array[:, :3]
        return positions.tolist() if len(positions) < BATCH_MIN_AIRCRAFT else positions.copy()


# --------------------------------------------------------------------------- one aircraft
Handler = Callable[[mavlink.MAVLink_message, tuple[int, int], float], list[Any]]


@dataclass(slots=True)
class LinkServices:
    """One link of an aircraft and the services whose state is per link.

    PX4 keeps stream rates and parameter streaming per MAVLink instance; commands are answered
    on the link they came in on, so a SET_MESSAGE_INTERVAL changes that link's streams only.
    """

    link: Link
    telemetry: TelemetryService
    params: ParamService
    command: CommandService
    #: message id → [(handler, takes wall time instead of t_sim)]
    routes: dict[int, list[tuple[Handler, bool]]] = field(default_factory=dict)


class Aircraft:
    """One emulated aircraft: true state, vehicle logic, parameters, mission and two links."""

    def __init__(
        self, emulator: Emulator, index: int, initial_state: PlaneState, vehicle: Vehicle
    ) -> None:
        self.emulator = emulator
        self.index = index
        self.sysid = index + 1
        self.initial_state = initial_state
        self.vehicle = vehicle
        self.bank = ParamBank(
            ParamStore.from_airframe(emulator.base_airframe, self.sysid), emulator.base_airframe
        )
        self.airframe = self.bank.airframe
        vehicle.configure(vehicle_config(self.bank, vehicle.config))
        self.home = emulator.world.home
        self.last_command = vehicle.command(initial_state, self.airframe, 0.0)
        #: A command, an offboard setpoint, a parameter or a mission changed what the vehicle
        #: flies: run its logic at the next physics step, not at the control-period boundary.
        self.dirty = True
        self.heartbeat = HeartbeatService()
        self.timesync = TimesyncService()
        self.mission = MissionService(self.sysid, COMPID)
        self.ftp = FtpService(self.sysid, COMPID)
        self.setpoint = SetpointService(
            self.sysid,
            COMPID,
            self._deliver_setpoint,
            self.heartbeat.statustext,
            on_reject=self._setpoint_rejected,
        )
        self.links: list[LinkServices] = []
        self._services_of: dict[int, LinkServices] = {}
        self._mission_peers: dict[tuple[int, int], LinkServices] = {}
        self._pending_airframe = False
        self._sample_key: tuple[int, float] | None = None
        self._sample: VehicleSample | None = None

    @property
    def state(self) -> PlaneState:
        """The aircraft's true state now."""
        return self.emulator.fleet.state(self.index)

    # -- wiring -----------------------------------------------------------------------------
    def add_link(
        self, link: Link, profile: str, overrides_hz: dict[int, float] | None = None
    ) -> LinkServices:
        """Create the per-link services of ``link`` and its message routes."""
        telemetry = TelemetryService(
            profile, self.home, self.sysid, self.emulator.unix_epoch_s, overrides_hz
        )
        services = LinkServices(
            link=link,
            telemetry=telemetry,
            params=ParamService(self.bank, self.sysid, COMPID),
            command=CommandService(
                self.sysid,
                COMPID,
                lambda effect, now_s: self._apply(effect, now_s, telemetry),
                self.heartbeat.statustext,
            ),
        )
        table: list[tuple[Any, bool]] = [
            (services.command, False),
            (self.setpoint, False),
            (self.timesync, False),
            (services.params, True),
            (self.mission, True),
            (self.ftp, True),
        ]
        for svc, uses_wall in table:
            for msg_id in svc.handles:
                services.routes.setdefault(msg_id, []).append((svc.handle, uses_wall))
        self.links.append(services)
        self._services_of[id(link)] = services
        return services

    # -- inbound ----------------------------------------------------------------------------
    def on_link_messages(
        self, link: Link, messages: list[mavlink.MAVLink_message], _source: Address
    ) -> None:
        """Link callback: one datagram's valid messages (see :meth:`on_messages`)."""
        self.on_messages(self._services_of[id(link)], messages)

    def on_messages(self, services: LinkServices, messages: list[mavlink.MAVLink_message]) -> None:
        """Route one datagram's messages to the services; answer on the same link."""
        t_sim, wall = self.emulator.t_sim_s, self.emulator.wall_s()
        self._sample_key = None  # what a message changes shows in the next sample
        replies: list[mavlink.MAVLink_message] = []
        for msg in messages:
            msg_id = msg.get_msgId()
            handlers = services.routes.get(msg_id)
            if not handlers:
                continue
            sender = (msg.get_srcSystem(), msg.get_srcComponent())
            if msg_id in self.mission.handles:
                self._mission_peers[sender] = services
            for handle, uses_wall in handlers:
                try:
                    replies.extend(handle(msg, sender, wall if uses_wall else t_sim))
                except Exception as exc:  # a service bug must not take the aircraft down
                    self.emulator.internal_error(self.index, msg, exc)
        if replies:
            services.link.send(replies)
        self.take_service_events(t_sim)

    def poll_wall(self, wall_s: float) -> None:
        """Wall-time service output: HEARTBEAT, parameter streaming, mission re-requests."""
        beat = self.heartbeat.poll(wall_s, self.heartbeat_fields())
        for services in self.links:
            out = [*beat, *services.params.poll(wall_s)]
            if out:
                services.link.send(out)
        for msg in self.mission.poll(wall_s):
            self._send_to_target(msg)
        self.take_service_events(self.emulator.t_sim_s)

    def _send_to_target(self, msg: mavlink.MAVLink_message) -> None:
        """Send a service message on the link of the peer it is addressed to (else on all)."""
        target = (getattr(msg, "target_system", None), getattr(msg, "target_component", None))
        services = self._mission_peers.get(target)  # type: ignore[arg-type]
        if services is not None:
            services.link.send([msg])
        else:
            self.send_all([msg])

    def take_service_events(self, t_sim: float) -> None:
        """Apply what the parameter and mission services report (at most once per event)."""
        log = self.emulator.events
        for services in self.links:
            for event in services.params.take_events():
                self.dirty = True
                kind = "param_changed" if isinstance(event, ParamChanged) else "param_refused"
                self._pending_airframe |= kind == "param_changed"
                log.write(kind, t_sim, aircraft=self.index, text=event.text)
        for event in self.mission.take_events():
            self.dirty = True
            if isinstance(event, MissionChanged):
                if event.mission_type == MissionType.MISSION:
                    try:
                        waypoints = waypoints_from_items(event.items, self.home)
                    except ValueError as exc:
                        log.write("mission_refused", t_sim, aircraft=self.index, text=str(exc))
                        continue
                    self.vehicle.set_mission(waypoints, t_sim)
            elif isinstance(event, MissionCurrentChanged):
                self.vehicle.set_mission_current(event.seq, t_sim)
            log.write("mission", t_sim, aircraft=self.index, text=event.text)

    def _deliver_setpoint(self, sp: AttitudeSetpoint, now_s: float) -> None:
        if self.vehicle.on_attitude_setpoint(sp.roll_rad, sp.pitch_rad, sp.thrust_frac, now_s):
            # Flown at once in OFFBOARD; in other modes it only feeds the offboard gate.
            self.dirty |= self.vehicle.mode is FlightMode.OFFBOARD
            self.emulator.on_setpoint(self.index, sp.time_boot_ms)

    def _setpoint_rejected(self, reason: RejectReason, now_s: float) -> None:
        self.emulator.events.write(
            "setpoint_rejected", now_s, aircraft=self.index, reason=reason.value
        )

    # -- commands ---------------------------------------------------------------------------
    def _apply(
        self, effect: cmd_service.Effect, now_s: float, telemetry: TelemetryService
    ) -> Outcome:
        """Carry out one command effect on the vehicle, or on ``telemetry`` (the command's link)."""
        v = self.vehicle
        self.dirty = True
        if isinstance(effect, cmd_service.SetMode | cmd_service.Arm):
            if isinstance(effect, cmd_service.SetMode):
                res = v.request_mode(effect.mode, now_s)
            else:
                res = v.arm(effect.arm, effect.force, now_s)
            return Outcome(int(res.result_code), res.statustext)
        if isinstance(effect, cmd_service.RequestMessage):
            return self._request_message(effect, now_s, telemetry)
        if isinstance(effect, cmd_service.SetMessageInterval):
            return Outcome(telemetry.set_interval(effect.message_id, effect.interval_us, now_s))
        if isinstance(effect, cmd_service.SetMissionCurrent):
            ok = v.set_mission_current(effect.seq, now_s)
            if ok:
                self.mission.set_current(effect.seq)
            return Outcome(MavResult.ACCEPTED if ok else MavResult.DENIED)
        if isinstance(effect, cmd_service.ChangeSpeed):
            ok = v.set_airspeed_target(effect.airspeed_m_s)
            return Outcome(MavResult.ACCEPTED if ok else MavResult.DENIED)
        if isinstance(effect, cmd_service.SetHome):
            return self._set_home(effect)
        return Outcome(MavResult.UNSUPPORTED)

    def _request_message(
        self, effect: cmd_service.RequestMessage, now_s: float, telemetry: TelemetryService
    ) -> Outcome:
        if effect.message_id == mavlink.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            asked = effect.param2
            if not (math.isfinite(asked) and 0 <= asked < 2**24 and asked == int(asked)):
                return Outcome(MavResult.DENIED)
            return Outcome(MavResult.ACCEPTED, messages=(telemetry.message_interval(int(asked)),))
        msgs = telemetry.request(effect.message_id, self.sample(now_s), now_s)
        if msgs is None:
            return Outcome(MavResult.UNSUPPORTED)
        return Outcome(MavResult.ACCEPTED, messages=tuple(msgs))

    def _set_home(self, effect: cmd_service.SetHome) -> Outcome:
        origin = self.emulator.world.home
        if effect.lat_deg is None or effect.lon_deg is None or effect.alt_amsl_m is None:
            s = self.state
            lat, lon, alt = ned_to_lla(s.north_m, s.east_m, s.down_m, origin)
        else:
            lat, lon, alt = effect.lat_deg, effect.lon_deg, effect.alt_amsl_m
        try:
            home = Home(lat, lon, alt)
        except ValueError as exc:
            return Outcome(MavResult.DENIED, status_text=f"Home rejected: {exc}"[:50])
        self.vehicle.set_home_ned(*lla_to_ned(lat, lon, alt, origin))
        self.home = home
        for services in self.links:
            services.telemetry.home = home
        return Outcome(MavResult.ACCEPTED)

    # -- per step ---------------------------------------------------------------------------
    def swap_airframe_if_changed(self) -> None:
        """Put parameter changes into effect (called at a physics step boundary)."""
        if self._pending_airframe:
            self._pending_airframe = False
            self.airframe = self.bank.airframe
            self.vehicle.configure(vehicle_config(self.bank, self.vehicle.config))
            self.emulator.airframes_changed()

    def on_vehicle_events(self, events: list[VehicleEvent], t: float) -> None:
        """Announce what the vehicle reported this step (STATUSTEXT, events, mission)."""
        log = self.emulator.events
        for ev in events:
            if isinstance(ev, ModeChanged):
                log.write(
                    "mode",
                    t,
                    aircraft=self.index,
                    old=ev.old.name,
                    new=ev.new.name,
                    reason=ev.reason,
                )
            elif isinstance(ev, StatusText):
                self.send_all(self.heartbeat.statustext(int(ev.severity), ev.text))
                log.write("statustext", t, aircraft=self.index, text=ev.text)
            elif isinstance(ev, MissionItemReached):
                self.send_all([mavlink.MAVLink_mission_item_reached_message(ev.seq)])
                log.write("mission_item_reached", t, aircraft=self.index, seq=ev.seq)
            elif isinstance(ev, VehicleMissionCurrent):
                self.mission.set_current(ev.seq)
            elif isinstance(ev, ArmedChanged):
                log.write("armed", t, aircraft=self.index, armed=ev.armed, forced=ev.forced)

    def sample(self, now_s: float) -> VehicleSample:
        """The true state as telemetry reports it (built at most once per physics step)."""
        key = (self.emulator.steps, now_s)
        if self._sample_key != key:
            self._sample = self._build_sample()
            self._sample_key = key
        assert self._sample is not None
        return self._sample

    def _build_sample(self) -> VehicleSample:
        s, v = self.state, self.vehicle
        vn, ve, vd = velocity_ned_m_s(s)
        lat, lon, alt = ned_to_lla(s.north_m, s.east_m, s.down_m, self.emulator.world.home)
        rates = derivatives(s, self.last_command, self.airframe)
        target = None
        if v.last_setpoint is not None:
            q = euler_to_quaternion(
                v.last_setpoint.roll_rad, v.last_setpoint.pitch_rad, s.heading_rad
            )
            target = AttitudeTarget(7, q, (0.0, 0.0, 0.0), v.last_setpoint.thrust_frac)
        seq = v.mission_current_seq
        return VehicleSample(
            pos_ned_m=(s.north_m, s.east_m, s.down_m),
            vel_ned_m_s=(float(vn), float(ve), float(vd)),
            lat_deg=lat,
            lon_deg=lon,
            alt_amsl_m=alt,
            roll_rad=s.roll_rad,
            pitch_rad=s.pitch_rad,
            yaw_rad=s.heading_rad,
            body_rates_rad_s=body_rates(
                s.roll_rad, s.pitch_rad, rates.roll_rad_s, rates.pitch_rad_s, rates.heading_rad_s
            ),
            airspeed_m_s=s.airspeed_m_s,
            throttle_frac=self.last_command.thrust_frac,
            in_air=not s.crashed,
            mission_seq=0 if seq is None else seq,
            mission_total=len(v.mission),
            mission_state=mission_state(v),
            attitude_target=target,
        )

    def heartbeat_fields(self) -> HeartbeatFields:
        """HEARTBEAT content from the vehicle (persona encodings)."""
        v = self.vehicle
        return HeartbeatFields(
            v.base_mode,
            v.custom_mode,
            v.system_status,
            v.persona.vehicle_type,
            v.persona.autopilot,
        )

    def truth_row(self, t_s: float) -> tuple[Any, ...]:
        """One ``--truth`` CSV row (columns of ``TRUTH_COLUMNS``)."""
        s = self.state
        return (
            f"{t_s:.6f}",
            self.index,
            f"{s.north_m:.4f}",
            f"{s.east_m:.4f}",
            f"{s.down_m:.4f}",
            f"{s.airspeed_m_s:.4f}",
            f"{s.gamma_rad:.6f}",
            f"{s.heading_rad:.6f}",
            f"{s.roll_rad:.6f}",
            f"{s.pitch_rad:.6f}",
            f"{self.last_command.thrust_frac:.4f}",
            self.vehicle.mode.name,
        )

    def send_all(self, messages: list[mavlink.MAVLink_message]) -> None:
        """Send ``messages`` on both links."""
        if messages:
            for services in self.links:
                services.link.send(messages)


def body_rates(
    roll_rad: float, pitch_rad: float, roll_dot: float, pitch_dot: float, yaw_dot: float
) -> tuple[float, float, float]:
    """Body rates (p, q, r) from ZYX Euler angle rates (standard kinematic relation)."""
    sr, cr = math.sin(roll_rad), math.cos(roll_rad)
    sp, cp = math.sin(pitch_rad), math.cos(pitch_rad)
    return (
        roll_dot - yaw_dot * sp,
        pitch_dot * cr + yaw_dot * sr * cp,
        -pitch_dot * sr + yaw_dot * cr * cp,
    )


def mission_state(vehicle: Vehicle) -> int:
    """MISSION_STATE of the vehicle's mission (no mission / not started / active / complete)."""
    if not vehicle.mission:
        return mavlink.MISSION_STATE_NO_MISSION
    if vehicle.mission_finished:
        return mavlink.MISSION_STATE_COMPLETE
    if vehicle.mode is FlightMode.AUTO_MISSION:
        return mavlink.MISSION_STATE_ACTIVE
    return mavlink.MISSION_STATE_NOT_STARTED


def vehicle_config(bank: ParamBank, base: VehicleConfig) -> VehicleConfig:
    """The vehicle parameters held in ``bank`` (COM_OF_LOSS_T, COM_OBL_RC_ACT, NAV_*_RAD)."""
    store = bank.store
    return dataclasses.replace(
        base,
        offboard_loss_timeout_s=float(store.get("COM_OF_LOSS_T")),
        offboard_loss_action=int(store.get("COM_OBL_RC_ACT")),
        loiter_radius_m=float(store.get("NAV_LOITER_RAD")),
        acceptance_radius_m=float(store.get("NAV_ACC_RAD")),
    )


# --------------------------------------------------------------------------- the emulator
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
        self.world = scenario.world
        self.base_airframe = scenario.airframe
        self.unix_epoch_s = time.time()
        self.steps = 0
        self.t_sim_s = 0.0
        self._wall0 = time.monotonic()
        self.events = EventLog(config.events_path, self.wall_s, echo=not config.quiet)
        self.truth = TruthLog(config.truth_path)
        self.tlog = TlogWriter(config.tlog_path) if config.tlog_path else None
        self.gate = (
            LockstepGate(config.n_aircraft, config.clock.lockstep_timeout_s)
            if config.clock_mode == "lockstep"
            else None
        )
        self.aircraft: list[Aircraft] = []
        self.fleet = Fleet([], [])
        self._shared_airframe: Airframe | None = None
        self.collisions = 0
        self._ongoing: frozenset[Any] = frozenset()
        self._stop: asyncio.Event | None = None
        self._wake: asyncio.Future[None] | None = None
        self._links: list[Link] = []
        self.pinned_cpu: int | None = None
        self.internal_errors = 0
        self._errors_seen: set[tuple[str, str]] = set()

    def wall_s(self) -> float:
        """Monotonic wall seconds since the emulator was built."""
        return time.monotonic() - self._wall0

    # -- start-up ---------------------------------------------------------------------------
    async def open(self) -> dict[str, Any]:
        """Build the aircraft, bind every link and return the READY description."""
        cfg, ports = self.config, self.config.ports
        accept_foreign = not is_loopback(ports.bind_address)
        period_hz = 1.0 / cfg.clock.control_period_s
        onboard_overrides = {
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: period_hz,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: period_hz,
        }
        described = []
        self.aircraft = [self._build_aircraft(i) for i in range(cfg.n_aircraft)]
        self._build_fleet()
        for i, ac in enumerate(self.aircraft):
            for kind, local, remote, profile, overrides in (
                ("gcs", ports.gcs_local(i), ports.gcs_remote(), "normal", {}),
                ("api", ports.api_local(i), ports.api_remote(i), "onboard", onboard_overrides),
            ):
                link = Link(
                    f"{kind}{i}",
                    Codec(ac.sysid, COMPID),
                    remote,
                    ac.on_link_messages,
                    tlog=self.tlog,
                    accept_foreign=accept_foreign,
                )
                try:
                    await bind_link(link, local)
                except OSError as exc:
                    raise ConfigError(
                        f"cannot bind the {kind} link of aircraft {i} to {local}: {exc}"
                    ) from exc
                self._links.append(link)
                ac.add_link(link, profile, overrides)
            gcs, api = ac.links
            described.append(
                {
                    "index": i,
                    "sysid": ac.sysid,
                    "gcs_port": gcs.link.local_address[1],
                    "api_port": api.link.local_address[1],
                    "gcs_remote": list(gcs.link.default_remote or ()) or None,
                    "api_remote": list(api.link.default_remote or ()) or None,
                }
            )
        return {
            "pid": os.getpid(),
            "clock": cfg.clock_mode,
            "bind_address": ports.bind_address,
            "cpu": self.pinned_cpu,
            "physics_rate_hz": cfg.clock.physics_rate_hz,
            "control_rate_hz": cfg.clock.control_rate_hz,
            "aircraft": described,
        }

    def _build_aircraft(self, i: int) -> Aircraft:
        spec = self.scenario.aircraft[i]
        # A realtime run at speedup K sees a wall-clock setpoint stream K times sparser in
        # simulated time: the offboard link timers stretch by K (PX4 SITL does the same).
        # Lockstep waits for every answer, so its timers are plain simulated time.
        scale = self.config.clock.speedup if self.config.clock_mode == "realtime" else 1.0
        config = VehicleConfig(link_time_scale=scale)
        return Aircraft(self, i, spec.state, Vehicle.initial(spec.mode, config=config))

    def _build_fleet(self) -> None:
        self.fleet = Fleet(
            [ac.initial_state for ac in self.aircraft], [ac.last_command for ac in self.aircraft]
        )
        self.airframes_changed()

    # -- clock hooks ------------------------------------------------------------------------
    def on_setpoint(self, index: int, time_boot_ms: int) -> None:
        """A valid setpoint of aircraft ``index`` arrived (lockstep: maybe open the gate)."""
        gate = self.gate
        if gate is None:
            return
        gate.on_setpoint(index, time_boot_ms)
        if gate.complete:
            self._wake_up()

    def _wake_up(self) -> None:
        if self._wake is not None and not self._wake.done():
            self._wake.set_result(None)

    async def _sleep_until(self, deadline_s: float) -> None:
        """Sleep until loop time ``deadline_s`` or until :meth:`_wake_up` is called."""
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[None] = loop.create_future()
        self._wake = fut
        handle = loop.call_at(deadline_s, self._wake_up)
        try:
            await fut
        finally:
            handle.cancel()
            self._wake = None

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
        self._wake_up()

    @property
    def stopping(self) -> bool:
        """True once a stop was requested or the duration is reached."""
        return self._stop is not None and self._stop.is_set()

    # -- physics ----------------------------------------------------------------------------
    def airframes_changed(self) -> None:
        """Recompute whether every aircraft flies the same airframe (the batch path needs it)."""
        first = self.aircraft[0].airframe
        self._shared_airframe = first if all(ac.airframe == first for ac in self.aircraft) else None

    def physics_step(self, stream_api: bool) -> None:
        """One fixed step for every aircraft, then world truth and sim-time streams.

        The vehicle logic (failsafe timers, mission progress, the command it flies) runs at
        each control-period boundary, like an autopilot's navigation loop, and at once after
        anything reached the aircraft; the physics integrates the held command every step.
        """
        dt = self.config.clock.physics_dt_s
        t = self.t_sim_s
        boundary = self.steps % self.config.clock.steps_per_period == 0
        for ac in self.aircraft:
            ac.swap_airframe_if_changed()
            if boundary or ac.dirty:
                ac.dirty = False
                state = ac.state
                ac.on_vehicle_events(ac.vehicle.tick(state, t), t)
                ac.last_command = ac.vehicle.command(state, ac.airframe, t)
                self.fleet.set_command(ac.index, ac.last_command)
        self.fleet.step([ac.airframe for ac in self.aircraft], self._shared_airframe, dt)
        self.steps += 1
        self.t_sim_s = t = self.steps * dt
        self._judge_world(t)
        for ac in self.aircraft:
            for services in ac.links if stream_api else ac.links[:1]:
                telemetry = services.telemetry
                if t < telemetry.next_due_s:
                    continue
                if services.link.has_peers:
                    services.link.send(telemetry.poll(t, ac.sample(t)))
                else:  # nobody listens: keep the schedule, build nothing
                    telemetry.skip(t)
        if self.steps % self.config.clock.steps_per_period == 0 and self.truth.enabled:
            for ac in self.aircraft:
                self.truth.write(ac.truth_row(t))
        if self.config.duration_s is not None and t >= self.config.duration_s - 1e-9:
            self.stop()

    def _judge_world(self, t: float) -> None:
        judgement = judge(self.fleet.positions_ned_m(), self.world, t, self._ongoing)
        self._ongoing = judgement.ongoing
        for ev in judgement.events:
            self.collisions += 1
            for index in ev.aircraft:
                ac = self.aircraft[index]
                ac.send_all(ac.heartbeat.statustext(mavlink.MAV_SEVERITY_CRITICAL, ev.statustext))
            self.events.write(
                "collision",
                t,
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
            api = ac.links[1]
            if api.link.has_peers:
                api.link.send(api.telemetry.frame(t, ac.sample(t)))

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
            await self._sleep_until(clock.next_step_wall_s())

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
                await self._sleep_until(deadline)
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
        codec_bad = sum(link.codec.counters.bad_frames for link in self._links)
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
            bad_frames=codec_bad,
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
