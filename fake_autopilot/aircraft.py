"""One emulated aircraft on the wire: its two links and the services behind them.

An :class:`Aircraft` (sysid index + 1, compid 1) owns the per-aircraft sans-IO services
(heartbeat/STATUSTEXT, setpoint intake, TIMESYNC/PING, mission, FTP, the parameter bank) and,
per named link (``"gcs"`` and ``"api"``), the services whose state is per MAVLink instance
(telemetry streams, parameter streaming, commands). It routes each datagram's messages to them,
answers on the link a message came in on and carries what they decide into the simulation core:
setpoints and commands to its :class:`~fake_autopilot.vehicle.Vehicle`, parameter changes to its
airframe, and a :meth:`~fake_autopilot.simulation.Simulation.wake` so the vehicle logic runs at
the next physics step. It knows the emulator only through what it is given: the simulation, the
event log, the wall clock and two callbacks (a setpoint arrived; a service raised).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from fake_autopilot.command_effects import CommandEffects
from fake_autopilot.event_log import EventLog
from fake_autopilot.link import Address, Link
from fake_autopilot.persona import FlightMode
from fake_autopilot.sample import vehicle_sample
from fake_autopilot.services.command import CommandService
from fake_autopilot.services.ftp import FtpService
from fake_autopilot.services.heartbeat import HeartbeatFields, HeartbeatService
from fake_autopilot.services.mission import (
    MissionChanged,
    MissionCurrentChanged,
    MissionService,
)
from fake_autopilot.services.params import ParamBank, ParamChanged, ParamService
from fake_autopilot.services.setpoint import (
    AttitudeSetpoint,
    RejectReason,
    SetpointOwner,
    SetpointService,
)
from fake_autopilot.services.telemetry import TelemetryService, VehicleSample
from fake_autopilot.services.timesync import TimesyncService
from fake_autopilot.simulation import Simulation
from fake_autopilot.vehicle import (
    OFFBOARD_MIN_RATE_GAP_S,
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
from fake_autopilot.world import Home
from mavwire.codec import mavlink
from mavwire.mission_items import MissionType

__all__ = ["COMPID", "Aircraft", "LinkServices", "vehicle_config"]

COMPID = 1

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
    """One emulated aircraft's services and links; see the module docstring.

    Parameters
    ----------
    index : int
        0-based aircraft index in ``sim`` (sysid ``index + 1``).
    sim : Simulation
        The simulation core holding this aircraft's true state and vehicle.
    bank : ParamBank
        Its parameters (the airframe and vehicle parameters live there).
    events : EventLog
        Where service and vehicle events are recorded.
    wall_s : callable
        Wall seconds since start (the parameter and mission services pace on wall time).
    unix_epoch_s : float
        Wall time of ``t_sim = 0`` (SYSTEM_TIME).
    on_setpoint : callable
        ``on_setpoint(index, time_boot_ms)`` after a valid setpoint (the lockstep gate).
    on_internal_error : callable
        ``on_internal_error(index, message, exc)`` when a service raised on a message.
    """

    def __init__(
        self,
        index: int,
        sim: Simulation,
        bank: ParamBank,
        events: EventLog,
        wall_s: Callable[[], float],
        unix_epoch_s: float,
        on_setpoint: Callable[[int, int], None],
        on_internal_error: Callable[[int, mavlink.MAVLink_message, Exception], None],
    ) -> None:
        assert sim.vehicles is not None
        self.index = index
        self.sysid = index + 1
        self.sim = sim
        self.vehicle: Vehicle = sim.vehicles[index]
        self.bank = bank
        self.events = events
        self._wall_s = wall_s
        self._unix_epoch_s = unix_epoch_s
        self._on_setpoint = on_setpoint
        self._on_internal_error = on_internal_error
        self.heartbeat = HeartbeatService()
        self.timesync = TimesyncService()
        self.mission = MissionService(self.sysid, COMPID)
        self.ftp = FtpService(self.sysid, COMPID)
        self._setpoint_owner = SetpointOwner(
            OFFBOARD_MIN_RATE_GAP_S * self.vehicle.config.link_time_scale
        )
        self.setpoint = SetpointService(
            self.sysid,
            COMPID,
            self._deliver_setpoint,
            self.heartbeat.statustext,
            on_reject=self._setpoint_rejected,
        )
        self.effects = CommandEffects(sim, index, self.mission, self.sample)
        self.links: dict[str, LinkServices] = {}
        self._services_of: dict[int, LinkServices] = {}
        self._mission_peers: dict[tuple[int, int], LinkServices] = {}
        self._pending_airframe = False
        self._sample_key: tuple[int, float] | None = None
        self._sample: VehicleSample | None = None

    @property
    def home(self) -> Home:
        """The aircraft's home (telemetry reports it; DO_SET_HOME moves it)."""
        return self.effects.home

    # -- wiring -----------------------------------------------------------------------------
    def add_link(
        self, name: str, link: Link, profile: str, overrides_hz: dict[int, float] | None = None
    ) -> LinkServices:
        """Create the per-link services of ``link`` (known as ``name``) and its routes."""
        telemetry = TelemetryService(
            profile, self.home, self.sysid, self._unix_epoch_s, overrides_hz
        )
        services = LinkServices(
            link=link,
            telemetry=telemetry,
            params=ParamService(self.bank, self.sysid, COMPID),
            command=CommandService(
                self.sysid,
                COMPID,
                lambda effect, now_s: self.effects.apply(effect, now_s, telemetry),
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
        self.effects.add_telemetry(telemetry)
        self.links[name] = services
        self._services_of[id(link)] = services
        return services

    # -- inbound ----------------------------------------------------------------------------
    def on_link_messages(
        self, link: Link, messages: list[mavlink.MAVLink_message], source: Address
    ) -> None:
        """Link callback: one datagram's valid messages (see :meth:`on_messages`); setpoints of
        a peer other than the one streaming them are refused first (:class:`SetpointOwner`)."""
        services = self._services_of[id(link)]
        if any(m.get_msgId() == mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET for m in messages):
            messages = self._owned_setpoints(services, messages, (id(link), source))
        self.on_messages(services, messages)

    def _owned_setpoints(
        self, services: LinkServices, messages: list[mavlink.MAVLink_message], peer: object
    ) -> list[mavlink.MAVLink_message]:
        kept: list[mavlink.MAVLink_message] = []
        t_sim = self.sim.t_s
        for msg in messages:
            if (
                msg.get_msgId() != mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
                or msg.target_system not in (0, self.sysid)  # ignored by the intake
                or self._setpoint_owner.admits(peer, t_sim)
            ):
                kept.append(msg)
            else:
                services.link.send(self.setpoint.reject_foreign(t_sim))
        return kept

    def on_messages(self, services: LinkServices, messages: list[mavlink.MAVLink_message]) -> None:
        """Route one datagram's messages to the services; answer on the same link."""
        t_sim, wall = self.sim.t_s, self._wall_s()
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
                    self._on_internal_error(self.index, msg, exc)
        if replies:
            services.link.send(replies)
        self.take_service_events(t_sim)

    def poll_wall(self, wall_s: float) -> None:
        """Wall-time service output: HEARTBEAT, parameter streaming, mission re-requests."""
        beat = self.heartbeat.poll(wall_s, self.heartbeat_fields())
        for services in self.links.values():
            out = [*beat, *services.params.poll(wall_s)]
            if out:
                services.link.send(out)
        for msg in self.mission.poll(wall_s):
            self._send_to_target(msg)
        self.take_service_events(self.sim.t_s)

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
        log = self.events
        for services in self.links.values():
            for event in services.params.take_events():
                self.sim.wake(self.index)
                kind = "param_changed" if isinstance(event, ParamChanged) else "param_refused"
                self._pending_airframe |= kind == "param_changed"
                log.write(kind, t_sim, aircraft=self.index, text=event.text)
        for event in self.mission.take_events():
            self.sim.wake(self.index)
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
            if self.vehicle.mode is FlightMode.OFFBOARD:
                self.sim.wake(self.index)
            self._on_setpoint(self.index, sp.time_boot_ms)

    def _setpoint_rejected(self, reason: RejectReason, now_s: float) -> None:
        self.events.write("setpoint_rejected", now_s, aircraft=self.index, reason=reason.value)

    # -- per step ---------------------------------------------------------------------------
    def swap_airframe_if_changed(self) -> None:
        """Put parameter changes into effect (called at a physics step boundary)."""
        if self._pending_airframe:
            self._pending_airframe = False
            self.sim.set_airframe(self.index, self.bank.airframe)
            self.sim.set_wind(self.index, self.bank.wind)
            self.sim.set_gps_noise(self.index, self.bank.gps_noise)
            self.vehicle.configure(vehicle_config(self.bank, self.vehicle.config))

    def on_vehicle_event(self, ev: VehicleEvent, t: float) -> None:
        """Announce what the vehicle reported (STATUSTEXT, events, mission progress)."""
        log = self.events
        if isinstance(ev, ModeChanged):
            log.write(
                "mode", t, aircraft=self.index, old=ev.old.name, new=ev.new.name, reason=ev.reason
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

    def stream_telemetry(self, t: float, include_api: bool) -> None:
        """Send the telemetry streams due at ``t`` (the API link's too when ``include_api``)."""
        for name, services in self.links.items():
            if name == "api" and not include_api:
                continue
            telemetry = services.telemetry
            if t < telemetry.next_due_s:
                continue
            if services.link.has_peers:
                services.link.send(telemetry.poll(t, self.sample(t)))
            else:  # nobody listens: keep the schedule, build nothing
                telemetry.skip(t)

    def send_frame(self, t: float) -> None:
        """The lockstep telemetry frame at ``t`` on the API link (if anybody listens)."""
        api = self.links["api"]
        if api.link.has_peers:
            api.link.send(api.telemetry.frame(t, self.sample(t)))

    def sample(self, now_s: float) -> VehicleSample:
        """The true state as telemetry reports it (built at most once per physics step)."""
        key = (self.sim.steps, now_s)
        if self._sample_key != key or self._sample is None:
            i = self.index
            sim = self.sim
            self._sample = vehicle_sample(
                sim.state(i),
                sim.command(i),
                sim.airframe(i),
                self.vehicle,
                sim.world.home,
                sim.reported_position_ned_m(i),
                sim.reported_velocity_ned_m_s(i),
                sim.wind_ned_m_s(i),
            )
            self._sample_key = key
        return self._sample

    def heartbeat_fields(self) -> HeartbeatFields:
        """HEARTBEAT content from the vehicle (persona encodings)."""
        v = self.vehicle
        return HeartbeatFields(
            v.base_mode, v.custom_mode, v.system_status, v.persona.vehicle_type, v.persona.autopilot
        )

    def send_all(self, messages: list[mavlink.MAVLink_message]) -> None:
        """Send ``messages`` on every link."""
        if messages:
            for services in self.links.values():
                services.link.send(messages)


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
