"""Command service: COMMAND_LONG, COMMAND_INT and legacy SET_MODE in, COMMAND_ACK out (sans-IO).

The service decodes and validates a command, turns it into one or more :data:`Effect` values
(typed requests such as :class:`SetMode` or :class:`Arm`) and asks the shell to carry each one
out through the ``apply`` callable given to the constructor. The shell answers with an
:class:`Outcome`; the outcome decides the COMMAND_ACK result and may carry messages to send
after the ACK (the message a REQUEST_MESSAGE asked for) and a STATUSTEXT reason. The service
itself owns no socket, no clock and no vehicle state, so it is tested with a fake ``apply``.

Rules (the MAVLink command protocol as PX4 answers it):

- Addressing: a command is taken when ``target_system`` is 0 or ours and ``target_component`` is
  0 or ours; anything else is ignored silently and counted (``stats().ignored_target``).
- Every command that is for us gets exactly one COMMAND_ACK: ``command`` echoed,
  ``target_system/target_component`` = the requester. Unknown commands are answered
  ``UNSUPPORTED`` (silence would cost a client seconds of retries).
- Parameters: a parameter a command uses must be finite (and integral where it names an id, a
  mode or a sequence number), else the ACK is ``DENIED`` and nothing is applied. Unused
  parameters may hold anything; MAVSDK fills them with NaN.
- Duplicates: clients re-send a command whose ACK they missed, with ``confirmation`` incremented
  or byte-identical. Every effect is a "make it so" request (set this mode, be armed, set this
  interval), so applying a duplicate again changes nothing and re-ACKs with the same result;
  no duplicate cache is needed.
- Legacy SET_MODE (message 11) is handled as DO_SET_MODE and acknowledged as command 176, the
  way PX4 turns it into a DO_SET_MODE vehicle command.

Commands handled (PX4 persona):

=====================================  ======================================================
COMPONENT_ARM_DISARM (400)             :class:`Arm`; p1 1/0, p2 = 21196 forces
DO_SET_MODE (176)                      :class:`SetMode`; p1 base_mode (needs bit 1), p2 main,
                                       p3 sub (NaN → 0), decoded by the persona table;
                                       an unknown mode is DENIED
NAV_RETURN_TO_LAUNCH (20)              :class:`SetMode` AUTO_RTL
MISSION_START (300)                    :class:`SetMissionCurrent` (p1 ≥ 0) then
                                       :class:`SetMode` AUTO_MISSION
DO_SET_MISSION_CURRENT (224)           :class:`SetMissionCurrent` (p1 = −1: no change)
REQUEST_MESSAGE (512)                  :class:`RequestMessage` p1 id, p2 id-specific (NaN → 0)
REQUEST_AUTOPILOT_CAPABILITIES (520)   :class:`RequestMessage` AUTOPILOT_VERSION (148)
GET_HOME_POSITION (410)                :class:`RequestMessage` HOME_POSITION (242)
GET_MESSAGE_INTERVAL (510)             :class:`RequestMessage` MESSAGE_INTERVAL (244), p2 = id
SET_MESSAGE_INTERVAL (511)             :class:`SetMessageInterval` p1 id, p2 µs (0 default,
                                       −1 off)
DO_CHANGE_SPEED (178)                  :class:`ChangeSpeed` p1 0/1, p2 m/s (−1 keep,
                                       −2 back to cruise)
DO_SET_HOME (179)                      :class:`SetHome` p1 = 1 here, else p5 lat, p6 lon,
                                       p7 alt AMSL (COMMAND_INT: AMSL frames only)
=====================================  ======================================================

What the shell's ``apply`` must do for each effect, and the result it should give:

- :class:`SetMode`: ask the vehicle for the mode; a refused transition (e.g. the offboard
  gate) → the vehicle's result, usually ``TEMPORARILY_REJECTED``, with its STATUSTEXT as
  ``Outcome.status_text``.
- :class:`RequestMessage`: build the message once (for MESSAGE_INTERVAL, the interval of message
  ``int(param2)``) and return it in ``Outcome.messages`` with ``ACCEPTED``; a message it cannot
  build → ``UNSUPPORTED``.
- :class:`SetMessageInterval`: change the link's stream; a message that is not streamable →
  ``UNSUPPORTED``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import IntEnum

from fake_autopilot.persona import PX4, FlightMode, ModeFlag, Persona
from mavwire.codec import mavlink

Sender = tuple[int, int]
"""(sysid, compid) of the requester, from the frame header."""


class MavResult(IntEnum):
    """MAV_RESULT values (common.xml)."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8
    UNSUPPORTED_MAV_FRAME = 9


class MavCmd(IntEnum):
    """MAV_CMD ids this service understands (common.xml)."""

    NAV_RETURN_TO_LAUNCH = 20
    DO_SET_MODE = 176
    DO_CHANGE_SPEED = 178
    DO_SET_HOME = 179
    DO_SET_MISSION_CURRENT = 224
    MISSION_START = 300
    COMPONENT_ARM_DISARM = 400
    GET_HOME_POSITION = 410
    GET_MESSAGE_INTERVAL = 510
    SET_MESSAGE_INTERVAL = 511
    REQUEST_MESSAGE = 512
    REQUEST_AUTOPILOT_CAPABILITIES = 520


FORCE_MAGIC = 21196
"""COMPONENT_ARM_DISARM param2 that forces the (dis)arm (PX4)."""

MSG_ID_AUTOPILOT_VERSION = mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
MSG_ID_HOME_POSITION = mavlink.MAVLINK_MSG_ID_HOME_POSITION
MSG_ID_MESSAGE_INTERVAL = mavlink.MAVLINK_MSG_ID_MESSAGE_INTERVAL

_LEGACY_SET_MODE = -mavlink.MAVLINK_MSG_ID_SET_MODE  # handler key; no MAV_CMD is negative
_MAX_MSG_ID = 0xFFFFFF  # MAVLink 2 message ids are 24 bits
_AMSL_FRAMES = frozenset({0, 5})  # MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT
_GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})  # lat/lon as int32 degE7 in COMMAND_INT


# --------------------------------------------------------------------------- effects


@dataclass(frozen=True, slots=True)
class SetMode:
    """Switch to flight mode ``mode``.

    The SAFETY_ARMED bit clients put into DO_SET_MODE's base_mode is not an arming request (PX4
    arms only through COMPONENT_ARM_DISARM), so only the mode travels.
    """

    mode: FlightMode


@dataclass(frozen=True, slots=True)
class Arm:
    """Arm (``arm=True``) or disarm; ``force`` bypasses the checks (param2 = 21196)."""

    arm: bool
    force: bool


@dataclass(frozen=True, slots=True)
class RequestMessage:
    """Send message ``message_id`` once to the requester.

    Attributes
    ----------
    message_id : int
        MAVLink message id (e.g. 148 AUTOPILOT_VERSION, 242 HOME_POSITION).
    param2 : float
        The message-specific REQUEST_MESSAGE param2 (an index, or for MESSAGE_INTERVAL the id
        whose interval is asked); 0.0 when the client left it unset.
    """

    message_id: int
    param2: float = 0.0


@dataclass(frozen=True, slots=True)
class SetMessageInterval:
    """Set the stream interval of ``message_id`` on the link the command came in on.

    Attributes
    ----------
    message_id : int
        MAVLink message id to stream.
    interval_us : int
        Interval in microseconds; 0 = back to the profile default, −1 = stop the stream.
    """

    message_id: int
    interval_us: int


@dataclass(frozen=True, slots=True)
class SetMissionCurrent:
    """Make mission item ``seq`` the current one."""

    seq: int


@dataclass(frozen=True, slots=True)
class ChangeSpeed:
    """Change the airspeed target; ``airspeed_m_s`` None means back to the cruise (trim) speed.

    Ground speed requests (DO_CHANGE_SPEED p1 = 1) arrive here too: the emulated air has no
    wind, so the two are the same.
    """

    airspeed_m_s: float | None


@dataclass(frozen=True, slots=True)
class SetHome:
    """Move home: to the aircraft's position when ``lat_deg`` is None, else to the point given.

    Attributes
    ----------
    lat_deg, lon_deg : float or None
        WGS-84 latitude and longitude in degrees.
    alt_amsl_m : float or None
        Altitude above mean sea level in metres.
    """

    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None


Effect = (
    SetMode | Arm | RequestMessage | SetMessageInterval | SetMissionCurrent | ChangeSpeed | SetHome
)
"""Everything the service may ask the shell to do."""


@dataclass(frozen=True, slots=True)
class Outcome:
    """The shell's answer to one effect.

    Attributes
    ----------
    result : int
        A :class:`MavResult`; anything but ACCEPTED stops the command and becomes its ACK.
    status_text : str or None
        Reason to send as a STATUSTEXT after the ACK (e.g. "Switching to Offboard is currently
        not available").
    severity : int
        MAV_SEVERITY of that STATUSTEXT (default 4, WARNING).
    messages : tuple of MAVLink_message
        Messages to send after the ACK, to the requester (a requested message).
    """

    result: int
    status_text: str | None = None
    severity: int = mavlink.MAV_SEVERITY_WARNING
    messages: tuple[mavlink.MAVLink_message, ...] = ()


ACCEPTED = Outcome(MavResult.ACCEPTED)
"""The outcome of an effect carried out with nothing else to say."""

ApplyEffect = Callable[[Effect, float], Outcome]
"""``apply(effect, now_s) -> Outcome``: carried out by the shell on the vehicle and streams."""


@dataclass(frozen=True, slots=True)
class CommandStats:
    """Counts since start, for the run summary and the bad-input tests.

    Attributes
    ----------
    received : int
        Command messages addressed to us (COMMAND_LONG, COMMAND_INT, SET_MODE).
    ignored_target : int
        Command messages addressed to another system or component (not answered).
    accepted : int
        ACKs with ACCEPTED.
    refused : int
        ACKs with DENIED, TEMPORARILY_REJECTED, FAILED or a frame error.
    unsupported : int
        ACKs with UNSUPPORTED (unknown command, or an effect the shell cannot carry out).
    """

    received: int = 0
    ignored_target: int = 0
    accepted: int = 0
    refused: int = 0
    unsupported: int = 0


# --------------------------------------------------------------------------- decoding


@dataclass(frozen=True, slots=True)
class _Request:
    """A command normalised from COMMAND_LONG, COMMAND_INT or SET_MODE (as DO_SET_MODE)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None  # COMMAND_INT only
    target_system: int
    target_component: int


class _Refused(Exception):
    """Raised by a parameter check; carries the ACK result (never escapes the service)."""

    def __init__(self, result: MavResult) -> None:
        super().__init__(result)
        self.result = result


def _request_from(msg: mavlink.MAVLink_message) -> _Request | None:
    msg_id = msg.get_msgId()
    if msg_id == mavlink.MAVLINK_MSG_ID_COMMAND_LONG:
        params = (
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
        )
        return _Request(msg.command, params, None, msg.target_system, msg.target_component)
    if msg_id == mavlink.MAVLINK_MSG_ID_COMMAND_INT:
        scale = 1e-7 if msg.frame in _GLOBAL_FRAMES else 1.0
        params = (
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.x * scale,
            msg.y * scale,
            msg.z,
        )
        return _Request(msg.command, params, msg.frame, msg.target_system, msg.target_component)
    if msg_id == mavlink.MAVLINK_MSG_ID_SET_MODE:
        # Carried as (base_mode, custom_mode) under an internal key and acknowledged as
        # DO_SET_MODE. SET_MODE has no target component: it is meant for the autopilot.
        params = (float(msg.base_mode), float(msg.custom_mode), *(math.nan,) * 5)
        return _Request(_LEGACY_SET_MODE, params, None, msg.target_system, 0)
    return None


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise _Refused(MavResult.DENIED)
    return value


def _integer(value: float, low: int, high: int) -> int:
    """A parameter that names an id, a mode or an index: finite, integral, within [low, high]."""
    if not math.isfinite(value) or value != math.floor(value) or not low <= value <= high:
        raise _Refused(MavResult.DENIED)
    return int(value)


def _unset(value: float) -> bool:
    return math.isnan(value)


# --------------------------------------------------------------------------- handlers


_Handler = Callable[[_Request, Persona], list[Effect]]


def _arm(req: _Request, persona: Persona) -> list[Effect]:
    arm = _integer(req.params[0], 0, 1)
    return [Arm(arm=bool(arm), force=req.params[1] == FORCE_MAGIC)]


def _set_mode(req: _Request, persona: Persona) -> list[Effect]:
    # None: no CUSTOM_MODE_ENABLED bit, non-integral values, or a mode the table lacks.
    mode = persona.decode_do_set_mode(*req.params[:3])
    if mode is None:
        raise _Refused(MavResult.DENIED)
    return [SetMode(mode)]


def _legacy_set_mode(req: _Request, persona: Persona) -> list[Effect]:
    base_mode, custom_mode = int(req.params[0]), int(req.params[1])
    mode = (
        persona.mode_from_custom_mode(custom_mode)
        if base_mode & ModeFlag.CUSTOM_MODE_ENABLED
        else None
    )
    if mode is None:
        raise _Refused(MavResult.DENIED)
    return [SetMode(mode)]


def _return_to_launch(req: _Request, persona: Persona) -> list[Effect]:
    return [SetMode(FlightMode.AUTO_RTL)]


def _mission_start(req: _Request, persona: Persona) -> list[Effect]:
    first = req.params[0]
    effects: list[Effect] = []
    if not _unset(first) and first >= 0:
        effects.append(SetMissionCurrent(_integer(first, 0, 0xFFFF)))
    effects.append(SetMode(FlightMode.AUTO_MISSION))
    return effects


def _set_mission_current(req: _Request, persona: Persona) -> list[Effect]:
    seq = _integer(req.params[0], -1, 0xFFFF)
    return [] if seq == -1 else [SetMissionCurrent(seq)]


def _request_message(req: _Request, persona: Persona) -> list[Effect]:
    message_id = _integer(req.params[0], 0, _MAX_MSG_ID)
    param2 = 0.0 if _unset(req.params[1]) else _finite(req.params[1])
    return [RequestMessage(message_id, param2)]


def _request_autopilot_version(req: _Request, persona: Persona) -> list[Effect]:
    return [RequestMessage(MSG_ID_AUTOPILOT_VERSION)]


def _get_home_position(req: _Request, persona: Persona) -> list[Effect]:
    return [RequestMessage(MSG_ID_HOME_POSITION)]


def _get_message_interval(req: _Request, persona: Persona) -> list[Effect]:
    message_id = _integer(req.params[0], 0, _MAX_MSG_ID)
    return [RequestMessage(MSG_ID_MESSAGE_INTERVAL, float(message_id))]


def _set_message_interval(req: _Request, persona: Persona) -> list[Effect]:
    message_id = _integer(req.params[0], 0, _MAX_MSG_ID)
    interval = _finite(req.params[1])
    if interval < -1.0 or -1.0 < interval < 0.0 or interval > 2**31 - 1:
        raise _Refused(MavResult.DENIED)
    # Clients compute 1e6 / rate; keep any positive request positive after rounding.
    interval_us = -1 if interval == -1.0 else (0 if interval == 0.0 else max(1, round(interval)))
    return [SetMessageInterval(message_id, interval_us)]


def _change_speed(req: _Request, persona: Persona) -> list[Effect]:
    speed_type = _integer(req.params[0], 0, 3)
    if speed_type > 1:
        raise _Refused(MavResult.UNSUPPORTED)  # climb/descent speeds: not a fixed-wing target
    speed = _finite(req.params[1])
    if speed == -1.0:
        return []
    if speed == -2.0:
        return [ChangeSpeed(None)]
    if speed <= 0.0:
        raise _Refused(MavResult.DENIED)
    return [ChangeSpeed(speed)]


def _set_home(req: _Request, persona: Persona) -> list[Effect]:
    use_current = 0 if _unset(req.params[0]) else _integer(req.params[0], 0, 1)
    if use_current:
        return [SetHome()]
    if req.frame is not None and req.frame not in _AMSL_FRAMES:
        raise _Refused(MavResult.UNSUPPORTED_MAV_FRAME)
    lat = _finite(req.params[4])
    lon = _finite(req.params[5])
    alt = _finite(req.params[6])
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise _Refused(MavResult.DENIED)
    return [SetHome(lat, lon, alt)]


_HANDLERS: dict[int, _Handler] = {
    MavCmd.COMPONENT_ARM_DISARM: _arm,
    MavCmd.DO_SET_MODE: _set_mode,
    _LEGACY_SET_MODE: _legacy_set_mode,
    MavCmd.NAV_RETURN_TO_LAUNCH: _return_to_launch,
    MavCmd.MISSION_START: _mission_start,
    MavCmd.DO_SET_MISSION_CURRENT: _set_mission_current,
    MavCmd.REQUEST_MESSAGE: _request_message,
    MavCmd.REQUEST_AUTOPILOT_CAPABILITIES: _request_autopilot_version,
    MavCmd.GET_HOME_POSITION: _get_home_position,
    MavCmd.GET_MESSAGE_INTERVAL: _get_message_interval,
    MavCmd.SET_MESSAGE_INTERVAL: _set_message_interval,
    MavCmd.DO_CHANGE_SPEED: _change_speed,
    MavCmd.DO_SET_HOME: _set_home,
}


# --------------------------------------------------------------------------- service


StatusTextEncoder = Callable[[int, str], list[mavlink.MAVLink_message]]
"""``encode(severity, text) -> [STATUSTEXT, ...]`` (the heartbeat service's chunking encoder)."""


class CommandService:
    """Answers commands for one aircraft.

    Parameters
    ----------
    sysid, compid : int
        The aircraft's own ids; commands for other targets are ignored.
    apply : callable
        ``apply(effect, now_s) -> Outcome``, carried out by the shell (see module docstring).
    statustext : callable
        ``statustext(severity, text) -> list of STATUSTEXT``, e.g.
        ``HeartbeatService.statustext``, which numbers the chunks of long texts.
    persona : Persona
        The firmware's mode table (default PX4).
    """

    handles = frozenset(
        {
            mavlink.MAVLINK_MSG_ID_COMMAND_LONG,
            mavlink.MAVLINK_MSG_ID_COMMAND_INT,
            mavlink.MAVLINK_MSG_ID_SET_MODE,
        }
    )

    def __init__(
        self,
        sysid: int,
        compid: int,
        apply: ApplyEffect,
        statustext: StatusTextEncoder,
        persona: Persona = PX4,
    ) -> None:
        self._sysid = sysid
        self._compid = compid
        self._apply = apply
        self._statustext = statustext
        self._persona = persona
        self._received = 0
        self._ignored_target = 0
        self._accepted = 0
        self._refused = 0
        self._unsupported = 0

    def stats(self) -> CommandStats:
        """A snapshot of the counters."""
        return CommandStats(
            self._received, self._ignored_target, self._accepted, self._refused, self._unsupported
        )

    def handle(
        self, msg: mavlink.MAVLink_message, sender: Sender, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        """Handle one command message.

        Parameters
        ----------
        msg : MAVLink_message
            COMMAND_LONG, COMMAND_INT or SET_MODE (anything else is ignored).
        sender : tuple of int
            (sysid, compid) of the requester; the ACK is addressed to it.
        now_s : float
            Simulated time, passed on to ``apply``.

        Returns
        -------
        list of MAVLink_message
            The COMMAND_ACK, then any messages the outcome carries, then the STATUSTEXT if the
            outcome gave a reason. Empty when the command was not for us.
        """
        req = _request_from(msg)
        if req is None:
            return []
        if req.target_system not in (0, self._sysid) or req.target_component not in (
            0,
            self._compid,
        ):
            self._ignored_target += 1
            return []
        self._received += 1
        outcome = self._run(req, now_s)
        self._count(outcome.result)
        ack = mavlink.MAVLink_command_ack_message(
            _ack_command(req), int(outcome.result), 0, 0, sender[0], sender[1]
        )
        out: list[mavlink.MAVLink_message] = [ack, *outcome.messages]
        if outcome.status_text:
            out.extend(self._statustext(outcome.severity, outcome.status_text))
        return out

    def _run(self, req: _Request, now_s: float) -> Outcome:
        handler = _HANDLERS.get(req.command)
        if handler is None:
            return Outcome(MavResult.UNSUPPORTED)
        try:
            effects = handler(req, self._persona)
        except _Refused as refused:
            return Outcome(refused.result)
        return _apply_all(self._apply, effects, now_s)

    def _count(self, result: int) -> None:
        if result == MavResult.ACCEPTED:
            self._accepted += 1
        elif result == MavResult.UNSUPPORTED:
            self._unsupported += 1
        else:
            self._refused += 1


def _ack_command(req: _Request) -> int:
    return MavCmd.DO_SET_MODE if req.command == _LEGACY_SET_MODE else req.command


def _apply_all(apply: ApplyEffect, effects: Sequence[Effect], now_s: float) -> Outcome:
    """Apply effects in order; the first refusal stops the rest and is the command's outcome."""
    messages: list[mavlink.MAVLink_message] = []
    last = ACCEPTED
    for effect in effects:
        last = apply(effect, now_s)
        messages.extend(last.messages)
        if last.result != MavResult.ACCEPTED:
            break
    return Outcome(last.result, last.status_text, last.severity, tuple(messages))
