"""What a decoded MAVLink command does to one aircraft (mode, arming, streams, mission, home).

The command service (:mod:`fake_autopilot.services.command`) decodes COMMAND_LONG/COMMAND_INT
into an effect and asks :meth:`CommandEffects.apply` for the outcome it acknowledges with.
Vehicle effects go to the aircraft's :class:`~fake_autopilot.vehicle.Vehicle` in the simulation
(which then runs its logic at the next physics step); stream effects to the telemetry service of
the link the command came in on; DO_SET_HOME moves the home every link's telemetry reports.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from fake_autopilot.services import command as cmd_service
from fake_autopilot.services.command import MavResult, Outcome
from fake_autopilot.services.mission import MissionService
from fake_autopilot.services.telemetry import TelemetryService, VehicleSample
from fake_autopilot.simulation import Simulation
from fake_autopilot.world import Home, lla_to_ned, ned_to_lla
from mavwire.codec import mavlink

__all__ = ["CommandEffects"]


class CommandEffects:
    """Carries out command effects on aircraft ``index`` of ``sim``.

    Parameters
    ----------
    sim : Simulation
        Holds the aircraft's vehicle and true state.
    index : int
        The aircraft.
    mission : MissionService
        Its mission service (told the current item a command selects).
    sample : callable
        ``sample(now_s)``: the aircraft's telemetry sample (for REQUEST_MESSAGE answers).
    """

    def __init__(
        self,
        sim: Simulation,
        index: int,
        mission: MissionService,
        sample: Callable[[float], VehicleSample],
    ) -> None:
        assert sim.vehicles is not None
        self._sim = sim
        self._index = index
        self._vehicle = sim.vehicles[index]
        self._mission = mission
        self._sample = sample
        self._telemetries: list[TelemetryService] = []
        #: The aircraft's home (the world's origin until DO_SET_HOME moves it).
        self.home = sim.world.home

    def add_telemetry(self, telemetry: TelemetryService) -> None:
        """A link's telemetry, which reports the home DO_SET_HOME sets."""
        self._telemetries.append(telemetry)

    def apply(
        self, effect: cmd_service.Effect, now_s: float, telemetry: TelemetryService
    ) -> Outcome:
        """Carry out one effect on the vehicle, or on ``telemetry`` (the command's link)."""
        v = self._vehicle
        self._sim.wake(self._index)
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
                self._mission.set_current(effect.seq)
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
        msgs = telemetry.request(effect.message_id, self._sample(now_s), now_s)
        if msgs is None:
            return Outcome(MavResult.UNSUPPORTED)
        return Outcome(MavResult.ACCEPTED, messages=tuple(msgs))

    def _set_home(self, effect: cmd_service.SetHome) -> Outcome:
        origin = self._sim.world.home
        if effect.lat_deg is None or effect.lon_deg is None or effect.alt_amsl_m is None:
            s = self._sim.state(self._index)
            lat, lon, alt = ned_to_lla(s.north_m, s.east_m, s.down_m, origin)
        else:
            lat, lon, alt = effect.lat_deg, effect.lon_deg, effect.alt_amsl_m
        try:
            home = Home(lat, lon, alt)
        except ValueError as exc:
            return Outcome(MavResult.DENIED, status_text=f"Home rejected: {exc}"[:50])
        self._vehicle.set_home_ned(*lla_to_ned(lat, lon, alt, origin))
        self.home = home
        for telemetry in self._telemetries:
            telemetry.home = home
        return Outcome(MavResult.ACCEPTED)
