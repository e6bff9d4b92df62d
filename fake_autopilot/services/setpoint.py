"""Setpoint intake: SET_ATTITUDE_TARGET in, a checked roll/pitch/thrust setpoint out (sans-IO).

This is the wire side of the offboard path (docs/architecture.md "The
setpoint"). Every SET_ATTITUDE_TARGET addressed to us is decoded, checked and either

- **accepted**: turned into an :class:`AttitudeSetpoint` and handed to the shell through the
  ``deliver`` callable (the shell passes it to the vehicle, whose offboard gate and loss timer
  count it as proof of life, and to the lockstep clock, which counts its ``time_boot_ms`` as the
  controller's answer to that telemetry frame); or
- **rejected**: counted under a :class:`RejectReason`, reported through the optional
  ``on_reject`` callable (the events log), and announced by a STATUSTEXT at most once per
  ``SetpointParams.status_interval_s`` with the number of rejections since the last one, so a
  broken client cannot flood the link. The aircraft keeps flying on the last good setpoint.

Whether a setpoint is *flown* is the vehicle's decision (only in OFFBOARD); the intake checks
the message itself, whatever the mode.

Decoding (``type_mask`` bits of ATTITUDE_TARGET_TYPEMASK):

- body-rate bits (1, 2, 4) are ignored: the fixed-wing inner loop tracks attitude only;
- 128 ATTITUDE_IGNORE keeps the last accepted roll and pitch; with any body-rate bit clear it is
  a body-rate setpoint, which this airframe cannot follow → rejected (``BODY_RATES``);
- 64 THROTTLE_IGNORE keeps the last accepted thrust; 32 THRUST_BODY_SET takes the thrust from
  ``thrust_body[0]`` (the fixed-wing x axis) when the dialect decodes that extension;
- a setpoint that keeps a value before any value was accepted is rejected (``INCOMPLETE``).

``q`` (w, x, y, z) must be finite with ``|‖q‖ − 1| ≤ quat_norm_tolerance``; it is normalised and
turned into roll and pitch (ZYX Euler angles). Yaw is ignored, as PX4 fixed-wing does: a
client's yaw goes stale while the aircraft turns. ``thrust`` must lie in [0, 1] (not clamped: an
out-of-range thrust is a client bug worth reporting). SET_POSITION_TARGET_LOCAL_NED and
SET_POSITION_TARGET_GLOBAL_INT are not supported: they get no answer (MAVLink setpoints are
never ACKed) and are counted.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

from mavwire.codec import mavlink

Sender = tuple[int, int]
"""(sysid, compid) of the sender, from the frame header."""

StatusTextEncoder = Callable[[int, str], list[mavlink.MAVLink_message]]
"""``encode(severity, text) -> [STATUSTEXT, ...]`` (the heartbeat service's chunking encoder)."""

MASK_ROLL_RATE_IGNORE = 1
MASK_PITCH_RATE_IGNORE = 2
MASK_YAW_RATE_IGNORE = 4
MASK_THRUST_BODY_SET = 32
MASK_THROTTLE_IGNORE = 64
MASK_ATTITUDE_IGNORE = 128
_MASK_ALL_RATES_IGNORED = MASK_ROLL_RATE_IGNORE | MASK_PITCH_RATE_IGNORE | MASK_YAW_RATE_IGNORE


class RejectReason(Enum):
    """Why a SET_ATTITUDE_TARGET was not accepted (the value is the STATUSTEXT wording)."""

    NON_FINITE_ATTITUDE = "attitude not finite"
    NON_UNIT_QUATERNION = "quaternion not unit"
    NON_FINITE_THRUST = "thrust not finite"
    THRUST_RANGE = "thrust outside 0..1"
    BODY_RATES = "body rates unsupported"
    THRUST_BODY = "thrust_body not decoded"
    INCOMPLETE = "no earlier value to keep"
    FOREIGN_PEER = "from another peer"


@dataclass(frozen=True, slots=True)
class SetpointParams:
    """Intake tuning.

    Attributes
    ----------
    quat_norm_tolerance : float
        Largest accepted ``|‖q‖ − 1|``; float32 round-off is ~1e-7, a real client bug is far
        larger (default 0.05).
    status_interval_s : float
        Least time between two rejection STATUSTEXTs, in the time the shell passes as ``now_s``
        (default 1 s).
    """

    quat_norm_tolerance: float = 0.05
    status_interval_s: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.quat_norm_tolerance) and 0.0 < self.quat_norm_tolerance < 1.0):
            raise ValueError(
                f"quat_norm_tolerance must be in (0, 1), got {self.quat_norm_tolerance!r}"
            )
        if not (math.isfinite(self.status_interval_s) and self.status_interval_s >= 0.0):
            raise ValueError(f"status_interval_s must be ≥ 0, got {self.status_interval_s!r}")


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """An accepted attitude setpoint, NED/FRD.

    Attributes
    ----------
    roll_rad : float
        Commanded roll φ (positive right wing down).
    pitch_rad : float
        Commanded pitch θ = γ + α_cmd (positive nose up).
    thrust_frac : float
        Commanded thrust as a fraction of the maximum, in [0, 1].
    time_boot_ms : int
        The client's stamp: the ``time_boot_ms`` of the telemetry frame it answers (lockstep).
    """

    roll_rad: float
    pitch_rad: float
    thrust_frac: float
    time_boot_ms: int


@dataclass(frozen=True, slots=True)
class SetpointStats:
    """Counts since start.

    Attributes
    ----------
    accepted : int
        Setpoints handed to ``deliver``.
    rejected : dict
        Rejections per :class:`RejectReason` (only reasons seen so far).
    ignored_target : int
        SET_ATTITUDE_TARGET addressed to another system or component.
    unsupported : int
        SET_POSITION_TARGET_* messages (not supported, not answered).
    """

    accepted: int
    rejected: dict[RejectReason, int]
    ignored_target: int
    unsupported: int

    @property
    def rejected_total(self) -> int:
        """All rejections, whatever the reason."""
        return sum(self.rejected.values())


@dataclass(slots=True)
class SetpointOwner:
    """Which peer the offboard setpoints are taken from (pure; a peer is any hashable key, the
    shell's (link, address)).

    The first peer whose setpoint arrives owns the stream; setpoints of any other peer are
    refused while the owner keeps streaming, as only the companion talks on a real companion
    link. An owner silent for ``gap_s`` (the offboard gate's gap) loses the stream, so a
    restarted companion on a new port takes over.
    """

    gap_s: float
    owner: object | None = None
    last_s: float = -math.inf

    def admits(self, peer: object, now_s: float) -> bool:
        """Whether ``peer``'s setpoint at ``now_s`` is taken (it then owns or keeps the stream)."""
        if peer != self.owner and now_s - self.last_s < self.gap_s:
            return False
        self.owner, self.last_s = peer, now_s
        return True


def quaternion_to_roll_pitch(w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """Roll and pitch (rad) of a unit quaternion, ZYX (yaw-pitch-roll) Euler convention.

    Pitch is taken from ``asin`` of a value clipped to [−1, 1] so round-off at ±90° cannot
    produce NaN.
    """
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch


class SetpointService:
    """SET_ATTITUDE_TARGET intake for one aircraft.

    Parameters
    ----------
    sysid, compid : int
        The aircraft's own ids; setpoints for other targets are ignored and counted.
    deliver : callable
        ``deliver(setpoint, now_s)``, called for every accepted setpoint.
    statustext : callable
        ``statustext(severity, text) -> list of STATUSTEXT`` (``HeartbeatService.statustext``).
    params : SetpointParams
        Tolerances and the STATUSTEXT rate limit.
    on_reject : callable, optional
        ``on_reject(reason, now_s)``, called for every rejection (e.g. to log an event).
    """

    handles = frozenset(
        {
            mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
            mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
            mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT,
        }
    )

    def __init__(
        self,
        sysid: int,
        compid: int,
        deliver: Callable[[AttitudeSetpoint, float], object],
        statustext: StatusTextEncoder,
        params: SetpointParams | None = None,
        on_reject: Callable[[RejectReason, float], object] | None = None,
    ) -> None:
        self._sysid = sysid
        self._compid = compid
        self._deliver = deliver
        self._statustext = statustext
        self._params = params if params is not None else SetpointParams()
        self._on_reject = on_reject
        self._last: AttitudeSetpoint | None = None
        self._accepted = 0
        self._rejected: dict[RejectReason, int] = {}
        self._ignored_target = 0
        self._unsupported = 0
        self._last_status_s: float | None = None
        self._unreported = 0

    @property
    def last(self) -> AttitudeSetpoint | None:
        """The last accepted setpoint (None before the first)."""
        return self._last

    def stats(self) -> SetpointStats:
        """A snapshot of the counters."""
        return SetpointStats(
            self._accepted, dict(self._rejected), self._ignored_target, self._unsupported
        )

    def handle(
        self, msg: mavlink.MAVLink_message, sender: Sender, now_s: float
    ) -> list[mavlink.MAVLink_message]:
        """Take one setpoint message.

        Parameters
        ----------
        msg : MAVLink_message
            SET_ATTITUDE_TARGET (or an unsupported SET_POSITION_TARGET_*).
        sender : tuple of int
            (sysid, compid) of the sender (setpoints are not answered; kept for the uniform
            service signature).
        now_s : float
            Simulated time; stamps the delivery and paces the rejection STATUSTEXT.

        Returns
        -------
        list of MAVLink_message
            Empty, or one rejection STATUSTEXT (chunks) when one is due.
        """
        msg_id = msg.get_msgId()
        if msg_id != mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET:
            if msg_id in self.handles:
                self._unsupported += 1
            return []
        if msg.target_system not in (0, self._sysid) or msg.target_component not in (
            0,
            self._compid,
        ):
            self._ignored_target += 1
            return []
        decoded = self._decode(msg)
        if isinstance(decoded, RejectReason):
            return self._reject(decoded, now_s)
        self._last = decoded
        self._accepted += 1
        self._deliver(decoded, now_s)
        return []

    def _decode(self, msg: mavlink.MAVLink_message) -> AttitudeSetpoint | RejectReason:
        mask = msg.type_mask
        last = self._last
        if mask & MASK_ATTITUDE_IGNORE:
            if mask & _MASK_ALL_RATES_IGNORED != _MASK_ALL_RATES_IGNORED:
                return RejectReason.BODY_RATES
            if last is None:
                return RejectReason.INCOMPLETE
            roll, pitch = last.roll_rad, last.pitch_rad
        else:
            attitude = self._roll_pitch(msg.q)
            if isinstance(attitude, RejectReason):
                return attitude
            roll, pitch = attitude
        if mask & MASK_THROTTLE_IGNORE:
            if last is None:
                return RejectReason.INCOMPLETE
            thrust = last.thrust_frac
        else:
            if mask & MASK_THRUST_BODY_SET:
                thrust_body = getattr(msg, "thrust_body", None)
                if thrust_body is None:
                    return RejectReason.THRUST_BODY
                thrust = thrust_body[0]
            else:
                thrust = msg.thrust
            if not math.isfinite(thrust):
                return RejectReason.NON_FINITE_THRUST
            if not 0.0 <= thrust <= 1.0:
                return RejectReason.THRUST_RANGE
        return AttitudeSetpoint(roll, pitch, float(thrust), int(msg.time_boot_ms))

    def _roll_pitch(self, q: list[float]) -> tuple[float, float] | RejectReason:
        if len(q) != 4 or not all(math.isfinite(c) for c in q):
            return RejectReason.NON_FINITE_ATTITUDE
        norm = math.sqrt(sum(c * c for c in q))
        if abs(norm - 1.0) > self._params.quat_norm_tolerance:
            return RejectReason.NON_UNIT_QUATERNION
        w, x, y, z = (c / norm for c in q)
        return quaternion_to_roll_pitch(w, x, y, z)

    def reject_foreign(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Count a setpoint refused because another peer owns the stream (:class:`SetpointOwner`);
        the paced rejection STATUSTEXT when one is due."""
        return self._reject(RejectReason.FOREIGN_PEER, now_s)

    def _reject(self, reason: RejectReason, now_s: float) -> list[mavlink.MAVLink_message]:
        self._rejected[reason] = self._rejected.get(reason, 0) + 1
        if self._on_reject is not None:
            self._on_reject(reason, now_s)
        self._unreported += 1
        due = (
            self._last_status_s is None
            or now_s - self._last_status_s >= self._params.status_interval_s
        )
        if not due:
            return []
        # One line per report, naming the latest reason and how many were rejected since the
        # previous report (this one included).
        text = f"Setpoints rejected ({self._unreported}): {reason.value}"
        self._last_status_s = now_s
        self._unreported = 0
        return self._statustext(mavlink.MAV_SEVERITY_WARNING, text)
