"""Parameter microservice: read named parameters from the autopilot, with retries.

:class:`ParamReader` asks for each name with PARAM_REQUEST_READ (``param_index = -1``, lookup by
name), keeps a few requests in flight at once so the link is not flooded, resends a request after
``timeout_s`` without its PARAM_VALUE, and gives a name up after ``max_tries`` sends. PX4 packs
integer parameters **bytewise** into PARAM_VALUE's float field; :func:`decode_param_value` undoes
that from the frame's raw bytes (not from the float, whose NaN patterns a float conversion may
alter). Pure: time comes in as ``now_s``.

:func:`envelope_from_params` turns the values read into the law's airframe constants
(docs/architecture.md "Parameters the companion reads").
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from companion.law.params import Envelope
from mavwire.codec import mavlink
from mavwire.retry import RetryPolicy

__all__ = [
    "ENVELOPE_PARAMS",
    "LINK_PARAMS",
    "ParamReader",
    "ParamRetry",
    "decode_param_value",
    "envelope_from_params",
    "with_airframe_fallback",
]

ENVELOPE_PARAMS = (
    "FW_AIRSPD_MIN",
    "FW_AIRSPD_TRIM",
    "FW_AIRSPD_MAX",
    "FW_R_LIM",
    "FW_P_LIM_MAX",
    "FW_P_LIM_MIN",
    "SIM_MASS",
    "SIM_WING_AREA",
    "SIM_RHO",
    "SIM_CL0",
    "SIM_CLA",
    "SIM_CLMAX",
    "SIM_CD0",
    "SIM_CDK",
    "SIM_THR_MAX",
    "SIM_NMAX",
)
"""Parameters that make up the law's :class:`~companion.law.params.Envelope`."""

LINK_PARAMS = ("COM_OF_LOSS_T", "NAV_ACC_RAD", "NAV_LOITER_RAD")
"""Parameters the companion needs besides the envelope: offboard loss timeout, acceptance radius,
the default loiter radius (for a loiter item that gives none)."""

_PAYLOAD_OFFSET = 10  # MAVLink 2 header length; PARAM_VALUE's float is the first payload field


def decode_param_value(msg: mavlink.MAVLink_message) -> float | int:
    """Value of a PARAM_VALUE, integers decoded with PX4's bytewise encoding.

    Parameters
    ----------
    msg : MAVLink_param_value_message
        As decoded by :class:`mavwire.codec.Codec` (a MAVLink 2 frame).

    Returns
    -------
    float or int
        REAL32 → float; INT8..UINT32 → int reinterpreted from the float field's four bytes.

    Raises
    ------
    ValueError
        For 64-bit types (not representable in PARAM_VALUE's float) or an unknown type.
    """
    ptype = int(msg.param_type)
    if ptype == mavlink.MAV_PARAM_TYPE_REAL32:
        return float(msg.param_value)
    raw = bytes(msg.get_msgbuf()[_PAYLOAD_OFFSET : _PAYLOAD_OFFSET + 4]).ljust(4, b"\0")
    formats = {
        mavlink.MAV_PARAM_TYPE_UINT8: ("<B", 1),
        mavlink.MAV_PARAM_TYPE_INT8: ("<b", 1),
        mavlink.MAV_PARAM_TYPE_UINT16: ("<H", 2),
        mavlink.MAV_PARAM_TYPE_INT16: ("<h", 2),
        mavlink.MAV_PARAM_TYPE_UINT32: ("<I", 4),
        mavlink.MAV_PARAM_TYPE_INT32: ("<i", 4),
    }
    if ptype not in formats:
        raise ValueError(f"parameter {msg.param_id!r} has unsupported type {ptype}")
    fmt, size = formats[ptype]
    return int(struct.unpack(fmt, raw[:size])[0])


@dataclass(frozen=True, slots=True)
class ParamRetry(RetryPolicy):
    """Retry policy of parameter reads (MAVSDK: 0.5 s, 5 tries).

    Attributes
    ----------
    timeout_s : float
        Wall-clock seconds before a request is resent.
    max_tries : int
        Sends per name before it is given up.
    in_flight : int
        Requests outstanding at once.
    """

    in_flight: int = 4

    def __post_init__(self) -> None:
        RetryPolicy.__post_init__(self)
        if self.in_flight < 1:
            raise ValueError(f"in_flight must be ≥ 1, got {self.in_flight!r}")


class ParamReader:
    """Read a set of parameters by name from one autopilot.

    Parameters
    ----------
    target_system, target_component : int
        The autopilot.
    names : iterable of str
        Parameter ids (≤ 16 characters each).
    retry : ParamRetry
        Timeout, tries, requests in flight.

    Attributes
    ----------
    values : dict
        Name → decoded value, filled as PARAM_VALUEs arrive.
    failed : list of str
        Names given up after every try.
    """

    def __init__(
        self,
        target_system: int,
        target_component: int,
        names: Iterable[str],
        retry: ParamRetry = ParamRetry(),
    ) -> None:
        self.names = tuple(dict.fromkeys(names))
        for name in self.names:
            if not 0 < len(name) <= 16:
                raise ValueError(f"parameter id {name!r} must be 1..16 characters")
        self.target_system = int(target_system)
        self.target_component = int(target_component)
        self.retry = retry
        self.values: dict[str, float | int] = {}
        self.failed: list[str] = []
        self._queue = list(self.names)
        self._pending: dict[str, tuple[int, float]] = {}  # name -> (tries, deadline_s)

    @property
    def finished(self) -> bool:
        """True once every name was read or given up."""
        return not self._queue and not self._pending

    @property
    def deadline_s(self) -> float:
        """When the oldest outstanding request is resent or given up (inf with none)."""
        return min((deadline_s for _, deadline_s in self._pending.values()), default=math.inf)

    @property
    def ok(self) -> bool:
        """True when finished with every value read."""
        return self.finished and not self.failed

    def start(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Send the first window of requests."""
        return self._fill(now_s)

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[mavlink.MAVLink_message]:
        """Record a PARAM_VALUE we asked for; send the next request in its place."""
        if (
            msg.get_msgId() != mavlink.MAVLINK_MSG_ID_PARAM_VALUE
            or msg.get_srcSystem() != self.target_system
        ):
            return []
        name = msg.param_id
        if name not in self._pending:
            return []
        try:
            value = decode_param_value(msg)
        except ValueError:
            return []  # keep waiting; the retry timer decides
        if isinstance(value, float) and not math.isfinite(value):
            return []
        self.values[name] = value
        del self._pending[name]
        return self._fill(now_s)

    def poll(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Resend overdue requests; give up names out of tries."""
        out = []
        for name, (tries, deadline_s) in list(self._pending.items()):
            if now_s < deadline_s:
                continue
            if tries >= self.retry.max_tries:
                del self._pending[name]
                self.failed.append(name)
            else:
                out.append(self._request(name, tries + 1, now_s))
        return out + self._fill(now_s)

    def _fill(self, now_s: float) -> list[mavlink.MAVLink_message]:
        out = []
        while self._queue and len(self._pending) < self.retry.in_flight:
            out.append(self._request(self._queue.pop(0), 1, now_s))
        return out

    def _request(self, name: str, tries: int, now_s: float) -> mavlink.MAVLink_message:
        self._pending[name] = (tries, now_s + self.retry.timeout_s)
        return mavlink.MAVLink_param_request_read_message(
            self.target_system, self.target_component, name.encode("ascii"), -1
        )


def envelope_from_params(values: Mapping[str, float | int]) -> Envelope:
    """The law's airframe constants from the autopilot's parameters.

    Every name of :data:`ENVELOPE_PARAMS` must be present: an envelope half made of defaults
    would fly a different aircraft than the one on the link. The mapping itself (units, degrees
    to radians) is :meth:`Envelope.from_autopilot_params`; the flight-path limit is the tighter of
    ``FW_P_LIM_MAX`` and ``−FW_P_LIM_MIN`` (the envelope is symmetric in γ, as the autopilot's).

    Raises
    ------
    KeyError
        Naming the missing parameters.
    ValueError
        From :class:`Envelope` for non-finite or inconsistent values.
    """
    missing = [name for name in ENVELOPE_PARAMS if name not in values]
    if missing:
        raise KeyError(f"missing parameters: {', '.join(missing)}")
    v = {name: float(values[name]) for name in ENVELOPE_PARAMS}
    gamma_max_deg = min(v["FW_P_LIM_MAX"], -v["FW_P_LIM_MIN"])
    return Envelope.from_autopilot_params(v, gamma_max_rad=math.radians(gamma_max_deg))


def with_airframe_fallback(
    read: Mapping[str, float | int], failed: Iterable[str], fallback: Mapping[str, float]
) -> tuple[dict[str, float | int], list[str], list[str]]:
    """Complete the parameters read from an autopilot with configured airframe values.

    The autopilot's own values always win; a configured value fills only a parameter the
    autopilot could not give (a real PX4 has no ``SIM_*`` lift-curve parameters).

    Returns
    -------
    values : dict
        ``read`` plus the fallback value of every failed name that has one.
    filled : list of str
        Names taken from ``fallback``.
    missing : list of str
        Envelope parameters (:data:`ENVELOPE_PARAMS`) neither read nor configured.
    """
    values = dict(read)
    filled: list[str] = []
    missing: list[str] = []
    for name in failed:
        if name in fallback:
            values[name] = fallback[name]
            filled.append(name)
        elif name in ENVELOPE_PARAMS:
            missing.append(name)
    return values, filled, missing
