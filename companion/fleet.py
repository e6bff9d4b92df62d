"""The aircraft as the companion sees them: what each autopilot said, and its exchanges.

:class:`Fleet` is the receiving end of every link (its :meth:`Fleet.on_message` is each
:class:`~companion.link.Link`'s callback). It dispatches by MAVLink message id to one handler
each: HEARTBEAT (mode, liveness, the OFFBOARD confirmation), LOCAL_POSITION_NED (the telemetry
frame), ATTITUDE (yaw for the setpoint), WIND_COV (the wind estimate the law's Eq. 3 inversion
subtracts; none yet or unknown: zero), HOME_POSITION, STATUSTEXT (into the log), and the
replies of the running exchanges (COMMAND_ACK, PARAM_VALUE, MISSION_COUNT/ITEM_INT/ACK) to
:class:`~companion.exchanges.Exchanges`. Start-up waits on each aircraft's futures (first
HEARTBEAT, home, telemetry); the flight waits on :meth:`Fleet.next_frame`.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from companion.exchanges import Exchanges
from companion.geo import Home
from companion.law.cycle import FollowerStates
from companion.link import Link
from companion.services.heartbeat import (
    HeartbeatState,
    Px4Mode,
    is_autopilot_heartbeat,
    observe_heartbeat,
)
from companion.services.offboard import AttitudeSetpoint, OffboardEntry, attitude_target_message
from mavwire.codec import mavlink

__all__ = ["Aircraft", "Fleet", "Telemetry"]

log = logging.getLogger("companion")

_DRAIN_ROUNDS_MAX = 50
_STATUSTEXT_LEVELS = {0: 50, 1: 50, 2: 50, 3: 40, 4: 30, 5: 20, 6: 20, 7: 10}
_EXCHANGE_REPLIES = (
    mavlink.MAVLINK_MSG_ID_COMMAND_ACK,
    mavlink.MAVLINK_MSG_ID_PARAM_VALUE,
    mavlink.MAVLINK_MSG_ID_MISSION_COUNT,
    mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT,
    mavlink.MAVLINK_MSG_ID_MISSION_ACK,
)


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One LOCAL_POSITION_NED: the autopilot's stamp, position and velocity (NED)."""

    time_boot_ms: int
    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]


class Aircraft:
    """Shell-side record of one aircraft (mutable; only the event loop touches it).

    Attributes
    ----------
    index : int
        0-based; aircraft ``index`` of the law.
    link : Link
        Its UDP link.
    exchanges : Exchanges
        The exchanges running with its autopilot.
    heartbeat, home, telemetry, yaw_ned_rad
        The latest of each from the autopilot (None before the first).
    wind_ned_m_s : (float, float, float) or None
        The latest WIND_COV wind (NED, where the air moves); None before the first and after
        one that reported it unknown (NaN).
    fresh : bool
        A LOCAL_POSITION_NED arrived since the last frame was taken.
    offboard : OffboardEntry or None
        Its OFFBOARD entry once the flight began.
    heard, homed, tracked : asyncio.Future
        Resolved by the first HEARTBEAT, HOME_POSITION and LOCAL_POSITION_NED.
    """

    def __init__(self, index: int, link: Link, clock: Callable[[], float]) -> None:
        loop = asyncio.get_running_loop()
        self.index = index
        self.link = link
        self.exchanges = Exchanges(link.send, clock)
        self.heartbeat: HeartbeatState | None = None
        self.home: Home | None = None
        self.telemetry: Telemetry | None = None
        self.yaw_ned_rad: float | None = None
        self.wind_ned_m_s: tuple[float, float, float] | None = None
        self.fresh = False
        self.offboard: OffboardEntry | None = None
        self.heard: asyncio.Future[None] = loop.create_future()
        self.homed: asyncio.Future[None] = loop.create_future()
        self.tracked: asyncio.Future[None] = loop.create_future()

    @property
    def name(self) -> str:
        """``aircraft i (sysid s)`` for the log."""
        sysid = self.link.target_system
        return f"aircraft {self.index}" + (f" (sysid {sysid})" if sysid is not None else "")


def _resolve(future: asyncio.Future[None]) -> None:
    if not future.done():
        future.set_result(None)


class Fleet:
    """Every aircraft and what their autopilots send (see the module docstring).

    Parameters
    ----------
    clock : callable() -> float
        The event loop's ``time``.

    Attributes
    ----------
    aircraft : list of Aircraft
        In link order.
    in_flight : bool
        The flight has begun: mode changes out of OFFBOARD are warnings, home is frozen.
    last_frame_s : float
        Wall time the last telemetry frame was taken.
    """

    def __init__(self, clock: Callable[[], float]) -> None:
        self._clock = clock
        self.aircraft: list[Aircraft] = []
        self.in_flight = False
        self.last_frame_s = 0.0
        self._frame_ready = asyncio.Event()
        self._handlers: dict[int, Callable[[Aircraft, mavlink.MAVLink_message, float], None]] = {
            mavlink.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._on_local_position,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: self._on_attitude,
            mavlink.MAVLINK_MSG_ID_WIND_COV: self._on_wind,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION: self._on_home,
            mavlink.MAVLINK_MSG_ID_STATUSTEXT: self._on_statustext,
        }
        for msg_id in _EXCHANGE_REPLIES:
            self._handlers[msg_id] = self._on_reply

    def add(self, link: Link) -> Aircraft:
        """Record the aircraft behind ``link`` (the next index)."""
        ac = Aircraft(len(self.aircraft), link, self._clock)
        self.aircraft.append(ac)
        return ac

    def close(self) -> None:
        """Close every link."""
        for ac in self.aircraft:
            ac.link.close()

    def send_setpoint(self, index: int, setpoint: AttitudeSetpoint) -> None:
        """Put a setpoint on aircraft ``index``'s link (the streamer's ``send``)."""
        ac = self.aircraft[index]
        if ac.link.target_system is not None:
            ac.link.send(attitude_target_message(setpoint, ac.link.target_system))

    async def next_frame(self) -> tuple[list[Telemetry], FollowerStates]:
        """Wait until every aircraft delivered a new LOCAL_POSITION_NED; take the newest frame.

        A cycle that ran late (a loaded machine, a fast ``--speedup``) finds several frames
        queued on the sockets, and a datagram endpoint reads one per socket per loop iteration.
        Flying them all in order would fall further behind for ever; so before taking the frame,
        let the loop read what is already queued (until an iteration brings nothing new) and fly
        the newest — ``dt`` from the autopilot's stamps covers the frames skipped. In lockstep
        nothing is ever queued and no frame is skipped.
        """
        self._frame_ready.clear()
        if not all(ac.fresh for ac in self.aircraft):
            await self._frame_ready.wait()
        for _ in range(_DRAIN_ROUNDS_MAX):  # bounded: a flooding peer must not starve the law
            seen = sum(ac.link.datagrams_in for ac in self.aircraft)
            # Two yields: the reads polled in one iteration run after this task's own step.
            await asyncio.sleep(0)
            await asyncio.sleep(0)
            if sum(ac.link.datagrams_in for ac in self.aircraft) == seen:
                break
        self.last_frame_s = self._clock()
        tele = []
        for ac in self.aircraft:
            assert ac.telemetry is not None
            tele.append(ac.telemetry)
            ac.fresh = False
        winds = [ac.wind_ned_m_s for ac in self.aircraft]
        wind = None  # no estimate from anyone: still air, the law's floats of a windless flight
        if any(w is not None for w in winds):
            wind = np.array([(0.0, 0.0, 0.0) if w is None else w for w in winds])
        followers = FollowerStates.from_ned(
            np.array([t.pos_ned_m for t in tele]), np.array([t.vel_ned_m_s for t in tele]), wind
        )
        return tele, followers

    # ------------------------------------------------------------------ incoming

    def on_message(self, index: int, msg: mavlink.MAVLink_message) -> None:
        """Every message of aircraft ``index``'s autopilot (the links' callback)."""
        handler = self._handlers.get(msg.get_msgId())
        if handler is not None:
            handler(self.aircraft[index], msg, self._clock())

    def _on_heartbeat(self, ac: Aircraft, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if not is_autopilot_heartbeat(msg):
            return
        previous = ac.heartbeat
        ac.heartbeat, changed = observe_heartbeat(previous, msg, now_s)
        _resolve(ac.heard)
        if changed:
            level = logging.INFO
            if previous is not None and previous.in_mode(Px4Mode.OFFBOARD) and self.in_flight:
                level = logging.WARNING
            old = previous.mode if previous is not None else "-"
            log.log(level, "%s: mode %s -> %s", ac.name, old, ac.heartbeat.mode)
        if ac.offboard is not None:
            ac.offboard.on_heartbeat(ac.heartbeat)
            ac.exchanges.sent_by(ac.offboard, [])

    def _on_local_position(self, ac: Aircraft, msg: mavlink.MAVLink_message, now_s: float) -> None:
        values = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        if not all(math.isfinite(v) for v in values):
            return
        ac.telemetry = Telemetry(
            int(msg.time_boot_ms), (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
        )
        ac.fresh = True
        _resolve(ac.tracked)
        if all(a.fresh for a in self.aircraft):
            self._frame_ready.set()

    def _on_attitude(self, ac: Aircraft, msg: mavlink.MAVLink_message, now_s: float) -> None:
        if math.isfinite(msg.yaw):
            ac.yaw_ned_rad = float(msg.yaw)

    def _on_wind(self, ac: Aircraft, msg: mavlink.MAVLink_message, now_s: float) -> None:
        wind = (msg.wind_x, msg.wind_y, msg.wind_z)
        ac.wind_ned_m_s = wind if all(math.isfinite(w) for w in wind) else None

    def _on_statustext(self, ac: Aircraft, msg: mavlink.MAVLink_message, now_s: float) -> None:
        level = _STATUSTEXT_LEVELS.get(int(msg.severity), logging.INFO)
        log.log(level, "%s says: %s", ac.name, msg.text)

    def _on_reply(self, ac: Aircraft, msg: mavlink.MAVLink_message, now_s: float) -> None:
        ac.exchanges.handle(msg, now_s)

    def _on_home(self, ac: Aircraft, msg: mavlink.MAVLink_message, now_s: float) -> None:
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
        elif home != ac.home and not self.in_flight:
            log.info("%s: home moved to %s", ac.name, home)
        if not self.in_flight:
            ac.home = home
            _resolve(ac.homed)
