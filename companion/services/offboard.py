"""Offboard microservice: the attitude setpoint on the wire, and entering/leaving OFFBOARD.

The setpoint is a standard SET_ATTITUDE_TARGET (docs/architecture.md "The setpoint"):
``type_mask = 7`` (body rates ignored), ``q`` the quaternion of (roll φ_ned, pitch θ, yaw), the
yaw being the aircraft's current heading (a fixed-wing autopilot ignores it), ``thrust`` the
thrust fraction, and ``time_boot_ms`` the stamp of the telemetry frame the setpoint answers.

:class:`OffboardEntry` switches one aircraft into OFFBOARD the way PX4 wants it: only after the
setpoint stream has run for ``min_stream_s`` seconds of **autopilot** time (the autopilot's
``time_boot_ms``, so it works unchanged at any simulation speed, lockstep included), then
DO_SET_MODE(176, p1 = CUSTOM_MODE_ENABLED | SAFETY_ARMED, p2 = 6, p3 = 0) with command retries,
then the autopilot's HEARTBEAT must report OFFBOARD. A rejection is retried after another
``retry_after_s`` of streaming, up to ``attempts`` times. Pure: time comes in as arguments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from companion.services.command import CommandRetry, CommandSender, result_name
from companion.services.heartbeat import HeartbeatState, Px4Mode
from mavwire.attitude import euler_to_quaternion
from mavwire.codec import mavlink

__all__ = [
    "AttitudeSetpoint",
    "OffboardEntry",
    "OffboardPolicy",
    "attitude_target_message",
    "set_mode_command",
]

_TYPE_MASK_ATTITUDE_THRUST = 7  # ignore body roll, pitch and yaw rates
_SET_MODE_BASE = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """One aircraft's setpoint, as latched by the streamer.

    Attributes
    ----------
    time_boot_ms : int
        Stamp of the telemetry frame this setpoint answers.
    roll_ned_rad, pitch_rad, yaw_ned_rad : float
        Attitude in NED/FRD Euler angles (yaw = current heading, ignored by fixed wings).
    thrust_frac : float
        Thrust as a fraction of the maximum, in [0, 1].
    """

    time_boot_ms: int
    roll_ned_rad: float
    pitch_rad: float
    yaw_ned_rad: float
    thrust_frac: float

    def __post_init__(self) -> None:
        values = (self.roll_ned_rad, self.pitch_rad, self.yaw_ned_rad, self.thrust_frac)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"setpoint must be finite, got {self}")
        if not 0.0 <= self.thrust_frac <= 1.0:
            raise ValueError(f"thrust_frac {self.thrust_frac} is outside [0, 1]")
        if not 0 <= self.time_boot_ms <= 0xFFFFFFFF:
            raise ValueError(f"time_boot_ms {self.time_boot_ms} does not fit uint32")


def attitude_target_message(
    setpoint: AttitudeSetpoint, target_system: int, target_component: int = 1
) -> mavlink.MAVLink_set_attitude_target_message:
    """SET_ATTITUDE_TARGET carrying ``setpoint`` to one autopilot."""
    return mavlink.MAVLink_set_attitude_target_message(
        time_boot_ms=setpoint.time_boot_ms,
        target_system=target_system,
        target_component=target_component,
        type_mask=_TYPE_MASK_ATTITUDE_THRUST,
        q=list(
            euler_to_quaternion(setpoint.roll_ned_rad, setpoint.pitch_rad, setpoint.yaw_ned_rad)
        ),
        body_roll_rate=0.0,
        body_pitch_rate=0.0,
        body_yaw_rate=0.0,
        thrust=setpoint.thrust_frac,
    )


def set_mode_command(
    own_system: int,
    target_system: int,
    mode: Px4Mode,
    retry: CommandRetry | None = None,
) -> CommandSender:
    """A DO_SET_MODE(176) to a PX4 mode: p1 = CUSTOM_MODE_ENABLED|SAFETY_ARMED, p2 main, p3 sub."""
    main, sub = mode.value
    params = (float(_SET_MODE_BASE), float(main), float(sub), 0.0, 0.0, 0.0, 0.0)
    return CommandSender(
        own_system, target_system, 1, mavlink.MAV_CMD_DO_SET_MODE, params, retry or CommandRetry()
    )


@dataclass(frozen=True, slots=True)
class OffboardPolicy:
    """How the companion enters OFFBOARD.

    Attributes
    ----------
    min_stream_s : float
        Autopilot seconds of setpoint streaming before the first request (PX4 wants > 1 s).
    retry_after_s : float
        Further autopilot seconds of streaming before a rejected request is repeated.
    attempts : int
        Mode requests before giving up.
    confirm_timeout_s : float
        Wall seconds after an ACCEPTED for a HEARTBEAT to report OFFBOARD (1 Hz heartbeats).
    command : CommandRetry
        Retries of each DO_SET_MODE.
    """

    min_stream_s: float = 1.2
    retry_after_s: float = 0.5
    attempts: int = 3
    confirm_timeout_s: float = 3.5
    command: CommandRetry = field(default_factory=CommandRetry)

    def __post_init__(self) -> None:
        for name in ("min_stream_s", "retry_after_s", "confirm_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be ≥ 0, got {value!r}")
        if self.attempts < 1:
            raise ValueError(f"attempts must be ≥ 1, got {self.attempts!r}")


class OffboardEntry:
    """Bring one aircraft into OFFBOARD once its setpoint stream is old enough.

    Feed it the stamps of the setpoints sent (:meth:`on_setpoint_sent`), the autopilot's time
    (:meth:`on_autopilot_time`), its messages (:meth:`handle`) and its wall-clock deadline
    (:meth:`poll` at :attr:`deadline_s`). It is an :class:`~companion.services.Exchange`
    whose :meth:`start` sends nothing (the stream must run first).

    Attributes
    ----------
    engaged : bool
        The HEARTBEAT reported OFFBOARD after the request.
    error : str or None
        Why entering OFFBOARD failed.
    requests : int
        DO_SET_MODE exchanges started.
    """

    def __init__(
        self, own_system: int, target_system: int, policy: OffboardPolicy = OffboardPolicy()
    ) -> None:
        self.own_system = int(own_system)
        self.target_system = int(target_system)
        self.policy = policy
        self.engaged = False
        self.error: str | None = None
        self.requests = 0
        self._stream_start_ms: int | None = None
        self._next_request_ms: int | None = None
        self._command: CommandSender | None = None
        self._confirm_deadline_s: float | None = None
        self._autopilot_ms = 0

    @property
    def finished(self) -> bool:
        """True once OFFBOARD was confirmed or given up."""
        return self.engaged or self.error is not None

    @property
    def deadline_s(self) -> float:
        """When the mode command is resent, or the confirmation is given up (inf: no timer).

        The request itself waits on the autopilot's time (:meth:`on_autopilot_time`), not on a
        wall-clock deadline.
        """
        if self.finished:
            return math.inf
        if self._command is not None:
            return self._command.deadline_s
        return math.inf if self._confirm_deadline_s is None else self._confirm_deadline_s

    def start(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Nothing to send until the stream has run long enough."""
        return []

    def on_setpoint_sent(self, time_boot_ms: int) -> None:
        """Record a setpoint stamp; the first one starts the stream clock."""
        if self._stream_start_ms is None:
            self._stream_start_ms = int(time_boot_ms)
            self._next_request_ms = self._stream_start_ms + round(self.policy.min_stream_s * 1e3)

    def on_autopilot_time(self, time_boot_ms: int, now_s: float) -> list[mavlink.MAVLink_message]:
        """The autopilot's clock moved on; request OFFBOARD when the stream is old enough."""
        self._autopilot_ms = max(self._autopilot_ms, int(time_boot_ms))
        if (
            self.finished
            or self._command is not None
            or self._confirm_deadline_s is not None
            or self._next_request_ms is None
            or time_boot_ms < self._next_request_ms
        ):
            return []
        self.requests += 1
        self._command = set_mode_command(
            self.own_system, self.target_system, Px4Mode.OFFBOARD, self.policy.command
        )
        return self._command.start(now_s)

    def handle(self, msg: mavlink.MAVLink_message, now_s: float) -> list[mavlink.MAVLink_message]:
        """Consume COMMAND_ACK (via the command) and HEARTBEAT (the confirmation)."""
        if self.finished:
            return []
        if self._command is not None:
            out = self._command.handle(msg, now_s)
            self._after_command(now_s)
            return out
        return []

    def on_heartbeat(self, state: HeartbeatState) -> None:
        """An autopilot HEARTBEAT arrived; OFFBOARD in it after our request confirms the switch."""
        if self._confirm_deadline_s is not None and state.in_mode(Px4Mode.OFFBOARD):
            self.engaged = True
            self._confirm_deadline_s = None

    def poll(self, now_s: float) -> list[mavlink.MAVLink_message]:
        """Command retries and the confirmation deadline."""
        if self.finished:
            return []
        if self._command is not None:
            out = self._command.poll(now_s)
            self._after_command(now_s)
            return out
        if self._confirm_deadline_s is not None and now_s > self._confirm_deadline_s:
            self._confirm_deadline_s = None
            self._refused("the HEARTBEAT never reported OFFBOARD after the autopilot accepted")
        return []

    def _after_command(self, now_s: float) -> None:
        command = self._command
        if command is None or not command.finished:
            return
        self._command = None
        if command.accepted:
            self._confirm_deadline_s = now_s + self.policy.confirm_timeout_s
        else:
            self._refused(f"DO_SET_MODE(OFFBOARD) answered {result_name(command.result)}")

    def _refused(self, reason: str) -> None:
        if self.requests >= self.policy.attempts:
            self.error = f"{reason} ({self.requests} attempts)"
            return
        self._next_request_ms = self._autopilot_ms + round(self.policy.retry_after_s * 1e3)
