"""Parameter microservice of the emulated PX4 autopilot (sans-IO).

The service answers the MAVLink parameter protocol from the aircraft's
:class:`ParamBank`. It never encodes bytes, touches a socket or reads a clock: the shell hands
it decoded pymavlink messages with the sender's ``(sysid, compid)`` and the wall-clock time
``now_s``, and sends the messages it returns.

API
---
``bank = ParamBank(store, base_airframe, base_wind, base_gps_noise)``
    One per aircraft: the current :class:`~fake_autopilot.param_table.ParamStore` and the
    :class:`~fake_autopilot.airframe.Airframe`, :class:`~fake_autopilot.wind.WindParams` and
    :class:`~fake_autopilot.gps_noise.GpsNoiseParams` it implies (``bank.airframe``,
    ``bank.wind``, ``bank.gps_noise``), shared by the aircraft's links.
``svc = ParamService(bank, sysid, compid=1, burst=16, rate_hz=500.0)``
    One per link (like PX4, whose parameter manager is per MAVLink instance), so that every
    message it returns belongs on the link whose traffic it handles.
``svc.handle(msg, sender, now_s) -> list[MAVLink_message]``
    PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET (ids in ``ParamService.handles``);
    anything else returns ``[]``.
``svc.poll(now_s) -> list[MAVLink_message]``
    Paced PARAM_VALUE output: the rest of a list download, and the new value of every parameter
    that another link's service changed. Call it often (every ≤ 20 ms).
``svc.take_events() -> list[ParamEvent]``
    Events since the last call: :class:`ParamChanged` (swap ``event.airframe`` in at the next
    physics step boundary), :class:`ParamRejected` and :class:`ParamUnknown` (each with a
    ``text`` worth a STATUSTEXT or an event-log line).

Behaviour
---------
- Requests are accepted when ``target_system`` is 0 or ``sysid`` and ``target_component`` is 0
  or ``compid``; others are ignored and counted in ``svc.ignored``.
- PARAM_REQUEST_LIST streams every parameter once as PARAM_VALUE with ``param_index`` 0..n−1 and
  the constant ``param_count`` n. Pacing is a token bucket: at most ``burst`` values at once and
  ``rate_hz`` values per second on average (the defaults send the whole table in ~30 ms without
  one large burst); the first burst is the reply to the request itself, the rest comes from
  :meth:`ParamService.poll`. A new PARAM_REQUEST_LIST restarts the stream from index 0. PX4's
  ``_HASH_CHECK`` pseudo-parameter is not sent.
- PARAM_REQUEST_READ with ``param_index`` ≥ 0 reads by index (the name is ignored); a negative
  index reads by ``param_id``. Unknown names or indices get no PARAM_VALUE, only a
  :class:`ParamUnknown` event.
- PARAM_SET validates the type (``param_type`` must be the parameter's INT32 or REAL32), the
  value (finite, within range) and the resulting airframe, then stores it and answers PARAM_VALUE
  with the value actually held — the new one, or the old one when rejected. An accepted change is
  also sent, from :meth:`ParamService.poll`, on the aircraft's other links.
- INT32 values use PX4's bytewise encoding: the int32's four bytes are carried as the float32
  ``param_value`` (``struct`` pack/unpack), so large integers such as 20000000 survive exactly.
"""

from __future__ import annotations

import struct
from collections import deque
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from fake_autopilot.airframe import Airframe
from fake_autopilot.gps_noise import GpsNoiseParams
from fake_autopilot.param_table import (
    PARAM_COUNT,
    PARAMETERS,
    ParamStore,
    ParamType,
    ParamValue,
    param_index,
)
from fake_autopilot.wind import WindParams

__all__ = [
    "ParamBank",
    "ParamChanged",
    "ParamEvent",
    "ParamRejected",
    "ParamService",
    "ParamUnknown",
    "decode_param_value",
    "encode_param_value",
]

Sender = tuple[int, int]

_FLOAT32 = struct.Struct("<f")
_INT32 = struct.Struct("<i")


def encode_param_value(value: ParamValue, mav_type: ParamType) -> float:
    """The float32 ``param_value`` field that carries ``value`` (PX4 bytewise for INT32)."""
    if mav_type is ParamType.INT32:
        return _FLOAT32.unpack(_INT32.pack(int(value)))[0]
    return float(value)


def decode_param_value(field: float, mav_type: ParamType) -> ParamValue:
    """Inverse of :func:`encode_param_value`: the int32 or float a ``param_value`` carries."""
    if mav_type is ParamType.INT32:
        return _INT32.unpack(_FLOAT32.pack(field))[0]
    return field


@dataclass(frozen=True, slots=True)
class ParamChanged:
    """A parameter took a new value; ``airframe`` is the airframe all values now imply."""

    name: str
    value: ParamValue
    airframe: Airframe
    sender: Sender

    @property
    def text(self) -> str:
        """One-line description for an event log."""
        return f"param {self.name} set to {self.value:g}"


@dataclass(frozen=True, slots=True)
class ParamRejected:
    """A PARAM_SET was refused; the old value was echoed."""

    name: str
    reason: str
    sender: Sender

    @property
    def text(self) -> str:
        """Reason, suitable for a STATUSTEXT."""
        return f"param set rejected: {self.reason}"


@dataclass(frozen=True, slots=True)
class ParamUnknown:
    """A request named a parameter (or index) that does not exist; nothing was sent."""

    param_id: str
    param_index: int
    sender: Sender

    @property
    def text(self) -> str:
        """Description suitable for a STATUSTEXT."""
        if self.param_index >= 0:
            return f"unknown param index {self.param_index}"
        return f"unknown param {self.param_id!a}"


ParamEvent = ParamChanged | ParamRejected | ParamUnknown


class ParamBank:
    """The current parameter values of one aircraft and the records they imply.

    Parameters
    ----------
    store : ParamStore
        Initial values (e.g. ``ParamStore.from_airframe(scenario_airframe, sysid)``).
    base_airframe : Airframe
        Supplies the airframe fields that have no parameter.
    base_wind, base_gps_noise : WindParams, GpsNoiseParams, optional
        Supply the fields of the wind and GPS-error records that have no parameter (the seeds).

    Notes
    -----
    ``version`` counts accepted changes; every link's :class:`ParamService` compares it with
    the version it has already announced, so a change made on one link reaches all of them.
    """

    def __init__(
        self,
        store: ParamStore,
        base_airframe: Airframe,
        base_wind: WindParams | None = None,
        base_gps_noise: GpsNoiseParams | None = None,
    ) -> None:
        self._store = store
        self._base = base_airframe
        self._base_wind = WindParams() if base_wind is None else base_wind
        self._base_gps = GpsNoiseParams() if base_gps_noise is None else base_gps_noise
        self._airframe = store.to_airframe(base_airframe)
        self._wind = store.to_wind(self._base_wind)
        self._gps = store.to_gps_noise(self._base_gps)
        self._changed_indices: list[int] = []

    @property
    def store(self) -> ParamStore:
        """Current values."""
        return self._store

    @property
    def airframe(self) -> Airframe:
        """The airframe the current values imply."""
        return self._airframe

    @property
    def wind(self) -> WindParams:
        """The wind the current values imply."""
        return self._wind

    @property
    def gps_noise(self) -> GpsNoiseParams:
        """The reported-state errors the current values imply."""
        return self._gps

    @property
    def version(self) -> int:
        """Number of accepted changes so far."""
        return len(self._changed_indices)

    def changed_since(self, version: int) -> list[int]:
        """Parameter indices changed after ``version`` (each once, in table order)."""
        return sorted(set(self._changed_indices[version:]))

    def set(self, name: str, value: ParamValue) -> tuple[bool, str]:
        """Store ``value`` if the parameter accepts it and the records stay valid.

        Returns
        -------
        (accepted, message)
            ``message`` says why a value was refused ("" when accepted).
        """
        store, accepted, message = self._store.set(name, value)
        if not accepted:
            return False, message
        try:
            airframe = store.to_airframe(self._base)
            wind = store.to_wind(self._base_wind)
            gps = store.to_gps_noise(self._base_gps)
        except (TypeError, ValueError) as exc:
            return False, f"{name}: {exc}"
        self._store = store
        self._airframe = airframe
        self._wind = wind
        self._gps = gps
        index = param_index(name)
        assert index is not None  # store.set accepted the name
        self._changed_indices.append(index)
        return True, ""


class _TokenBucket:
    """At most ``burst`` tokens, refilled at ``rate_hz`` per second of ``now_s``."""

    def __init__(self, burst: int, rate_hz: float) -> None:
        self.burst = burst
        self.rate_hz = rate_hz
        self.tokens = float(burst)
        self.last_s: float | None = None

    def take(self, wanted: int, now_s: float) -> int:
        if self.last_s is not None and now_s > self.last_s:
            self.tokens = min(self.burst, self.tokens + (now_s - self.last_s) * self.rate_hz)
        if self.last_s is None or now_s > self.last_s:
            self.last_s = now_s
        granted = min(wanted, int(self.tokens))
        self.tokens -= granted
        return granted


class ParamService:
    """PX4-style parameter protocol for one link of one aircraft.

    Parameters
    ----------
    bank : ParamBank
        The aircraft's values, shared with its other links' services.
    sysid, compid : int
        The aircraft's MAVLink ids (requests must target them or 0).
    burst : int
        Largest number of list-download PARAM_VALUEs sent at once.
    rate_hz : float
        Average list-download rate in PARAM_VALUEs per second.
    """

    handles = frozenset(
        {
            mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
            mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
            mavlink.MAVLINK_MSG_ID_PARAM_SET,
        }
    )

    def __init__(
        self,
        bank: ParamBank,
        sysid: int,
        compid: int = 1,
        *,
        burst: int = 16,
        rate_hz: float = 500.0,
    ) -> None:
        if burst < 1 or not rate_hz > 0.0:
            raise ValueError(f"burst must be >= 1 and rate_hz > 0, got {burst}, {rate_hz}")
        self.bank = bank
        self.sysid = sysid
        self.compid = compid
        self.ignored = 0
        self._bucket = _TokenBucket(burst, rate_hz)
        self._pending: deque[int] = deque()
        self._announced_version = bank.version
        self._events: list[ParamEvent] = []

    # ----------------------------------------------------------------- shell interface
    def handle(
        self, msg: mavlink.MAVLink_message, sender: Sender, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        """Answer one parameter-protocol message from ``sender`` received at ``now_s``."""
        msg_id = msg.get_msgId()
        if msg_id not in self.handles:
            return []
        if msg.target_system not in (0, self.sysid) or msg.target_component not in (
            0,
            self.compid,
        ):
            self.ignored += 1
            return []
        if msg_id == mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            self._pending = deque(range(PARAM_COUNT))
            return self._drain_list(now_s)
        if msg_id == mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            return self._read(msg, sender)
        return self._set(msg, sender)

    def poll(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Values changed on other links, then the next paced part of a list download."""
        return self._announce_changes() + self._drain_list(now_s)

    def take_events(self) -> list[ParamEvent]:
        """Events since the last call, oldest first."""
        events, self._events = self._events, []
        return events

    @property
    def streaming(self) -> bool:
        """True while a list download still has values to send."""
        return bool(self._pending)

    # ----------------------------------------------------------------- handlers
    def _read(self, msg: mavlink.MAVLink_message, sender: Sender) -> list[mavlink.MAVLink_message]:
        name = _param_name(msg.param_id)
        if msg.param_index >= 0:
            index: int | None = msg.param_index if msg.param_index < PARAM_COUNT else None
        else:
            index = param_index(name)
        if index is None:
            self._events.append(ParamUnknown(name, msg.param_index, sender))
            return []
        return [self._value_message(index)]

    def _set(self, msg: mavlink.MAVLink_message, sender: Sender) -> list[mavlink.MAVLink_message]:
        name = _param_name(msg.param_id)
        index = param_index(name)
        if index is None:
            self._events.append(ParamUnknown(name, -1, sender))
            return []
        spec = PARAMETERS[index]
        if msg.param_type != spec.mav_type:
            reason = (
                f"{name}: type {msg.param_type} does not match {spec.mav_type.name} "
                f"({int(spec.mav_type)})"
            )
            self._events.append(ParamRejected(name, reason, sender))
            return [self._value_message(index)]
        value = decode_param_value(msg.param_value, spec.mav_type)
        accepted, reason = self.bank.set(name, value)
        if not accepted:
            self._events.append(ParamRejected(name, reason, sender))
            return [self._value_message(index)]
        self._events.append(
            ParamChanged(name, self.bank.store.get(name), self.bank.airframe, sender)
        )
        return self._announce_changes()

    # ----------------------------------------------------------------- output
    def _announce_changes(self) -> list[mavlink.MAVLink_message]:
        version = self.bank.version
        if version == self._announced_version:
            return []
        indices = self.bank.changed_since(self._announced_version)
        self._announced_version = version
        return [self._value_message(i) for i in indices]

    def _drain_list(self, now_s: float) -> list[mavlink.MAVLink_message]:
        if not self._pending:
            return []
        granted = self._bucket.take(len(self._pending), now_s)
        return [self._value_message(self._pending.popleft()) for _ in range(granted)]

    def _value_message(self, index: int) -> mavlink.MAVLink_param_value_message:
        spec = PARAMETERS[index]
        value = self.bank.store.values[index]
        return mavlink.MAVLink_param_value_message(
            spec.name.encode("ascii"),
            encode_param_value(value, spec.mav_type),
            int(spec.mav_type),
            PARAM_COUNT,
            index,
        )


def _param_name(param_id: str) -> str:
    """The parameter name in a decoded ``param_id`` (pymavlink already cut it at the NUL)."""
    return param_id.split("\x00", 1)[0]
