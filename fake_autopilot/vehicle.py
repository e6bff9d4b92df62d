"""The autopilot's state machine for one aircraft: modes, arming, offboard, mission (pure).

A :class:`Vehicle` is a mutable object owned by the emulator shell. It never reads a clock and
does no I/O: every method that depends on time takes ``now_s`` (simulated seconds), and what the
shell must announce comes back as values (:class:`ModeResult`, :class:`ArmResult`, events).

API
---
``Vehicle.initial(mode=FlightMode.AUTO_LOITER, armed=True, config=VehicleConfig())``
    A new aircraft. Aircraft start airborne, armed and in AUTO.LOITER: a fixed wing cannot
    hover, so there is no "on the ground, disarmed" start.
``vehicle.request_mode(mode, now_s) -> ModeResult``
    DO_SET_MODE. OFFBOARD is refused (TEMPORARILY_REJECTED + STATUSTEXT "Switching to Offboard is
    currently not available") unless setpoints have arrived at more than 2 Hz (no gap of 0.5 s or
    more) for at least 1 s of simulated time and the last one is younger than 0.5 s (PX4's
    offboard rules). AUTO.MISSION is refused (TEMPORARILY_REJECTED) without a mission. AUTO.TAKEOFF,
    AUTO.LAND and ACRO are not emulated (UNSUPPORTED). Requesting the current mode is accepted
    and changes nothing.
``vehicle.arm(arm, force, now_s) -> ArmResult``
    Arming is always accepted. Disarming in the air is refused (TEMPORARILY_REJECTED, "Disarming
    denied: not landed") unless forced (param2 = 21196); after a crash it is accepted. A
    disarmed aircraft keeps its guidance attitude with zero thrust (it glides).
``vehicle.on_attitude_setpoint(roll_rad, pitch_rad, thrust_frac, now_s) -> bool``
    A decoded SET_ATTITUDE_TARGET. Non-finite values, |roll| > π, |pitch| > π/2 and thrust outside
    [0, 1] are rejected and counted by reason (:attr:`Vehicle.rejected_setpoints`); the last good
    setpoint stays. A valid setpoint is proof of life for the offboard gate in any mode, and is
    flown only in OFFBOARD. Returns whether it was valid.
``vehicle.tick(state, now_s) -> list[VehicleEvent]``
    Call once per physics step (or control period) with the true state: runs the offboard-loss
    failsafe (no setpoint for COM_OF_LOSS_T → AUTO.LOITER, or AUTO.RTL when COM_OBL_RC_ACT = 3,
    plus a STATUSTEXT) and the mission progress (MissionItemReached, MissionCurrentChanged), and
    returns those events together with those recorded since the last tick by ``request_mode``,
    ``arm`` and the mission setters (ModeChanged, ArmedChanged, ...).
``vehicle.command(state, airframe, now_s) -> AttitudeCommand``
    What the inner loop flies this step: the last setpoint in OFFBOARD, else the built-in
    guidance (`fake_autopilot.guidance`) for the mode; zero thrust when disarmed.
``vehicle.set_mission(waypoints, now_s)``, ``vehicle.set_mission_current(seq, now_s) -> bool``,
``vehicle.set_airspeed_target(m_s | None) -> bool``, ``vehicle.set_home_ned(n, e, d)``,
``vehicle.configure(config)``
    Mission (local NED waypoints, see :func:`waypoints_from_items`), DO_CHANGE_SPEED, DO_SET_HOME
    and parameter changes (COM_OF_LOSS_T, COM_OBL_RC_ACT, NAV_LOITER_RAD, NAV_ACC_RAD).

Targets that depend on where the aircraft is when a mode starts (the loiter centre, chosen so
the aircraft is already on the circle; the RTL and hold altitudes; the first mission leg) are
fixed from the state at the first ``tick`` or ``command`` after the mode change.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import Enum, IntEnum
from typing import Any

from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import AttitudeCommand, PlaneState
from fake_autopilot.guidance import (
    DEFAULT_GAINS,
    GuidanceGains,
    GuidanceTarget,
    LegTarget,
    LevelTarget,
    LoiterTarget,
    guide,
    loiter_entry_center,
)
from fake_autopilot.persona import PX4, FlightMode, Persona
from fake_autopilot.world import Home, lla_to_ned
from mavwire.mission_items import MissionItem

__all__ = [
    "INITIAL_MODES",
    "ArmResult",
    "ArmedChanged",
    "CommandResult",
    "MissionCurrentChanged",
    "MissionItemReached",
    "MissionProgress",
    "MissionWaypoint",
    "ModeChanged",
    "ModeResult",
    "Severity",
    "StatusText",
    "Vehicle",
    "VehicleConfig",
    "VehicleEvent",
    "WaypointKind",
    "waypoints_from_items",
]

OFFBOARD_MIN_RATE_GAP_S = 0.5
"""A gap this long (or longer) between setpoints breaks the "> 2 Hz" stream."""
OFFBOARD_STREAM_MIN_S = 1.0
"""The stream must have lasted this long before OFFBOARD is allowed."""
FORCE_DISARM_MAGIC = 21196
"""COMPONENT_ARM_DISARM param2 value that forces a disarm (PX4)."""
RTL_ACTION = 3
"""COM_OBL_RC_ACT value that selects AUTO.RTL on offboard loss (any other value: AUTO.LOITER)."""


class CommandResult(IntEnum):
    """MAV_RESULT values the vehicle answers with (common.xml)."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class Severity(IntEnum):
    """MAV_SEVERITY of a STATUSTEXT."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


# --------------------------------------------------------------------------- results and events
@dataclass(frozen=True, slots=True)
class ModeResult:
    """Answer to a mode request: the COMMAND_ACK result and the STATUSTEXT to send, if any."""

    accepted: bool
    result_code: CommandResult
    statustext: str | None = None


@dataclass(frozen=True, slots=True)
class ArmResult:
    """Answer to an arm/disarm request."""

    accepted: bool
    result_code: CommandResult
    statustext: str | None = None


@dataclass(frozen=True, slots=True)
class ModeChanged:
    """The flight mode changed (``reason``: "command", "failsafe" or "mission")."""

    old: FlightMode
    new: FlightMode
    reason: str
    time_s: float


@dataclass(frozen=True, slots=True)
class ArmedChanged:
    """The armed state changed."""

    armed: bool
    forced: bool
    time_s: float


@dataclass(frozen=True, slots=True)
class StatusText:
    """A STATUSTEXT the shell should send (≤ 50 characters)."""

    severity: Severity
    text: str


@dataclass(frozen=True, slots=True)
class MissionItemReached:
    """Mission item ``seq`` was reached (MISSION_ITEM_REACHED)."""

    seq: int
    time_s: float


@dataclass(frozen=True, slots=True)
class MissionCurrentChanged:
    """The current mission item is now ``seq`` (MISSION_CURRENT on change)."""

    seq: int
    time_s: float


VehicleEvent = ModeChanged | ArmedChanged | StatusText | MissionItemReached | MissionCurrentChanged


# --------------------------------------------------------------------------- configuration
@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """Vehicle parameters (PX4 names in brackets).

    Attributes
    ----------
    offboard_loss_timeout_s : float
        [COM_OF_LOSS_T] OFFBOARD without a setpoint for longer than this → failsafe.
    offboard_loss_action : int
        [COM_OBL_RC_ACT] 3 → AUTO.RTL, anything else → AUTO.LOITER.
    loiter_radius_m : float
        [NAV_LOITER_RAD] radius of AUTO.LOITER, RTL and end-of-mission circles (clockwise).
    acceptance_radius_m : float
        [NAV_ACC_RAD] horizontal distance at which a waypoint counts as reached.
    gains : GuidanceGains
        Gains of the built-in guidance.
    link_time_scale : float
        Simulated seconds per wall second of the offboard controller's clock: the speedup of a
        realtime emulator (1 in lockstep, where the controller answers every frame). The timers
        that judge whether an offboard stream is alive — the gate's 0.5 s gap and
        COM_OF_LOSS_T — are multiplied by it, as PX4 SITL does at a speed factor, because a
        controller streaming at a fixed wall-clock rate sends K times fewer setpoints per
        simulated second at speedup K.
    """

    offboard_loss_timeout_s: float = 1.0
    offboard_loss_action: int = 0
    loiter_radius_m: float = 80.0
    acceptance_radius_m: float = 10.0
    gains: GuidanceGains = DEFAULT_GAINS
    link_time_scale: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.link_time_scale) and self.link_time_scale > 0.0):
            raise ValueError(
                f"link_time_scale must be finite and > 0, got {self.link_time_scale!r}"
            )
        if not (math.isfinite(self.offboard_loss_timeout_s) and self.offboard_loss_timeout_s >= 0):
            raise ValueError(
                f"offboard_loss_timeout_s must be finite and >= 0, got "
                f"{self.offboard_loss_timeout_s!r}"
            )
        if isinstance(self.offboard_loss_action, bool) or not isinstance(
            self.offboard_loss_action, int
        ):
            raise ValueError(
                f"offboard_loss_action must be an int, got {self.offboard_loss_action!r}"
            )
        for name in ("loiter_radius_m", "acceptance_radius_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")


# --------------------------------------------------------------------------- mission
class WaypointKind(Enum):
    """How a mission item is flown."""

    WAYPOINT = "waypoint"  # fly to it, then go on
    LOITER = "loiter"  # fly to it and circle there for ever (NAV_LOITER_UNLIM)
    RETURN = "return"  # switch to AUTO.RTL (NAV_RETURN_TO_LAUNCH; no position)


@dataclass(frozen=True, slots=True)
class MissionWaypoint:
    """A mission item in local coordinates.

    Attributes
    ----------
    seq : int
        Sequence number of the mission item it came from.
    north_m, east_m : float
        Horizontal position about home (NED).
    altitude_m : float
        Altitude above home.
    kind : WaypointKind
        How it is flown.
    acceptance_radius_m : float | None
        Item-specific acceptance radius (None: NAV_ACC_RAD).
    loiter_radius_m : float | None
        Item-specific loiter radius for LOITER items (None: NAV_LOITER_RAD).
    """

    seq: int
    north_m: float
    east_m: float
    altitude_m: float
    kind: WaypointKind = WaypointKind.WAYPOINT
    acceptance_radius_m: float | None = None
    loiter_radius_m: float | None = None

    def __post_init__(self) -> None:
        for name in ("north_m", "east_m", "altitude_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"MissionWaypoint.{name} must be finite")
        for name in ("acceptance_radius_m", "loiter_radius_m"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"MissionWaypoint.{name} must be finite and > 0, got {value!r}")


_NAV_WAYPOINT = 16
_NAV_LOITER_UNLIM = 17
_NAV_RETURN_TO_LAUNCH = 20
# Positional NAV commands flown as "go there and go on" (loiter turns/time, land, takeoff,
# loiter-to-altitude are not emulated beyond reaching their position).
_FLY_THROUGH = frozenset({_NAV_WAYPOINT, 18, 19, 21, 22, 31})
_AMSL_FRAMES = frozenset({0, 5})  # GLOBAL, GLOBAL_INT
_RELATIVE_FRAMES = frozenset({3, 6, 10, 11})  # RELATIVE_ALT(_INT), TERRAIN_ALT(_INT) as relative


def waypoints_from_items(items: Iterable[MissionItem], home: Home) -> tuple[MissionWaypoint, ...]:
    """Convert mission items (MISSION_ITEM_INT layout) into local waypoints.

    ``x``/``y`` are latitude/longitude in degrees × 1e7; ``z`` is metres AMSL (frames 0, 5) or
    above home (frames 3, 6, and terrain frames 10, 11 taken as above home). NAV_WAYPOINT's
    param2 is its acceptance radius, NAV_LOITER_UNLIM's |param3| its loiter radius (0: default).
    NAV_RETURN_TO_LAUNCH becomes a RETURN item; other non-positional items (DO_* commands) are
    skipped. Raises ValueError for a positional item in another frame.
    """
    out: list[MissionWaypoint] = []
    for item in items:
        if item.command == _NAV_RETURN_TO_LAUNCH:
            out.append(MissionWaypoint(item.seq, 0.0, 0.0, 0.0, WaypointKind.RETURN))
            continue
        if item.command not in _FLY_THROUGH and item.command != _NAV_LOITER_UNLIM:
            continue
        if item.frame in _AMSL_FRAMES:
            alt_amsl = float(item.z)
        elif item.frame in _RELATIVE_FRAMES:
            alt_amsl = home.alt_amsl_m + float(item.z)
        else:
            raise ValueError(f"mission item {item.seq}: frame {item.frame} is not supported")
        north, east, down = lla_to_ned(item.x * 1e-7, item.y * 1e-7, alt_amsl, home)
        acceptance = None
        loiter = None
        kind = WaypointKind.WAYPOINT
        if item.command == _NAV_WAYPOINT and math.isfinite(item.param2) and item.param2 > 0:
            acceptance = float(item.param2)
        if item.command == _NAV_LOITER_UNLIM:
            kind = WaypointKind.LOITER
            if math.isfinite(item.param3) and item.param3 != 0:
                loiter = abs(float(item.param3))
        out.append(MissionWaypoint(item.seq, north, east, -down, kind, acceptance, loiter))
    return tuple(out)


@dataclass(slots=True)
class MissionProgress:
    """Where a vehicle is in its mission: the current item, whether it is done, the leg's start.

    Pure AUTO.MISSION bookkeeping: the guidance target of the current item (a leg from where the
    previous item was reached, or a circle for a loiter item and once the mission is done, as
    PX4 fixed wing circles its last item) and when an item counts as reached (NAV_ACC_RAD, plus
    the loiter radius for a loiter item).

    Attributes
    ----------
    waypoints : tuple[MissionWaypoint, ...]
        The mission being flown.
    index : int
        Index into ``waypoints`` of the current item.
    finished : bool
        The last item (or a loiter item) was reached; the aircraft circles it.
    leg_start_ne : tuple[float, float] | None
        Start of the current leg (None: where the aircraft is when the leg is first flown).
    """

    waypoints: tuple[MissionWaypoint, ...] = ()
    index: int = 0
    finished: bool = False
    leg_start_ne: tuple[float, float] | None = None

    @property
    def current_seq(self) -> int | None:
        """Sequence number of the current item (None without a mission)."""
        if not self.waypoints:
            return None
        return self.waypoints[min(self.index, len(self.waypoints) - 1)].seq

    def restart(self, index: int) -> int | None:
        """Make item ``index`` current and not yet reached; returns its seq (None: no mission)."""
        self.index = index
        self.finished = False
        self.leg_start_ne = None
        return self.current_seq

    def target(
        self, state: PlaneState, config: VehicleConfig, airspeed_m_s: float | None
    ) -> GuidanceTarget:
        """What the guidance flies for the current item."""
        wp = self.waypoints[min(self.index, len(self.waypoints) - 1)]
        if self.finished or wp.kind is WaypointKind.LOITER:
            radius = wp.loiter_radius_m or config.loiter_radius_m
            return LoiterTarget(wp.north_m, wp.east_m, wp.altitude_m, radius, True, airspeed_m_s)
        start = self.leg_start_ne or (state.north_m, state.east_m)
        return LegTarget(start[0], start[1], wp.north_m, wp.east_m, wp.altitude_m, airspeed_m_s)

    def advance(
        self, state: PlaneState, config: VehicleConfig, now_s: float
    ) -> tuple[list[VehicleEvent], bool]:
        """Check the current item against the true state.

        Returns the events (MissionItemReached, MissionCurrentChanged) and whether the reached
        item asks for AUTO.RTL (a RETURN item).
        """
        if self.finished or not self.waypoints:
            return [], False
        wp = self.waypoints[self.index]
        if wp.kind is WaypointKind.RETURN:
            self.finished = True
            return [MissionItemReached(wp.seq, now_s)], True
        distance = math.hypot(state.north_m - wp.north_m, state.east_m - wp.east_m)
        acceptance = wp.acceptance_radius_m or config.acceptance_radius_m
        if wp.kind is WaypointKind.LOITER:
            acceptance += wp.loiter_radius_m or config.loiter_radius_m
        if distance > acceptance:
            return [], False
        events: list[VehicleEvent] = [MissionItemReached(wp.seq, now_s)]
        if wp.kind is WaypointKind.LOITER or self.index == len(self.waypoints) - 1:
            self.finished = True
            return events, False
        self.index += 1
        self.leg_start_ne = (wp.north_m, wp.east_m)
        events.append(MissionCurrentChanged(self.waypoints[self.index].seq, now_s))
        return events, False


# --------------------------------------------------------------------------- the vehicle
_MANUAL_LIKE = frozenset(
    {FlightMode.MANUAL, FlightMode.STABILIZED, FlightMode.ALTCTL, FlightMode.POSCTL}
)
_UNSUPPORTED = frozenset({FlightMode.AUTO_TAKEOFF, FlightMode.AUTO_LAND, FlightMode.ACRO})
INITIAL_MODES = frozenset({FlightMode.AUTO_LOITER, FlightMode.AUTO_RTL}) | _MANUAL_LIKE
"""Modes an aircraft may start in (no setpoint stream or mission exists yet)."""


def _check_time(now_s: float) -> None:
    if not math.isfinite(now_s):
        raise ValueError(f"now_s must be finite, got {now_s!r}")


@dataclass(slots=True)
class _Stream:
    """Setpoint proof-of-life bookkeeping."""

    started_s: float | None = None
    last_s: float | None = None

    def add(self, now_s: float, time_scale: float) -> None:
        if self.last_s is None or now_s - self.last_s >= OFFBOARD_MIN_RATE_GAP_S * time_scale:
            self.started_s = now_s
        self.last_s = now_s

    def healthy(self, now_s: float, time_scale: float) -> bool:
        return (
            self.last_s is not None
            and self.started_s is not None
            and now_s - self.last_s < OFFBOARD_MIN_RATE_GAP_S * time_scale
            and now_s - self.started_s >= OFFBOARD_STREAM_MIN_S
        )


@dataclass(slots=True)
class Vehicle:
    """One aircraft's autopilot state; build it with :meth:`Vehicle.initial`.

    Attributes (read them; change them only through the methods)
    ----------
    mode : FlightMode
        Current flight mode.
    armed : bool
        Motor armed (HEARTBEAT SAFETY_ARMED).
    config : VehicleConfig
        Current vehicle parameters.
    persona : Persona
        Wire encoding of modes (PX4 by default).
    home_ned_m : tuple[float, float, float]
        Home in local NED (the origin unless DO_SET_HOME moved it).
    in_air : bool
        False once the aircraft has crashed (from the state given to :meth:`tick`).
    in_failsafe : bool
        True after the offboard-loss failsafe until the next mode change.
    progress : MissionProgress
        The mission flown in AUTO.MISSION and how far it has got.
    airspeed_target_m_s : float | None
        Airspeed the auto modes hold (None: the airframe's cruise).
    last_setpoint, last_setpoint_s : AttitudeCommand | None, float | None
        Last valid attitude setpoint and its simulated receive time.
    setpoints_accepted : int
        Number of valid setpoints.
    rejected_setpoints : dict[str, int]
        Rejected setpoints by reason.
    """

    mode: FlightMode
    armed: bool
    config: VehicleConfig
    persona: Persona = PX4
    home_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    in_air: bool = True
    in_failsafe: bool = False
    progress: MissionProgress = field(default_factory=MissionProgress)
    airspeed_target_m_s: float | None = None
    last_setpoint: AttitudeCommand | None = None
    last_setpoint_s: float | None = None
    setpoints_accepted: int = 0
    rejected_setpoints: dict[str, int] = field(default_factory=dict)
    _stream: _Stream = field(default_factory=_Stream)
    _pending: list[VehicleEvent] = field(default_factory=list)
    _target: GuidanceTarget | None = None
    _needs_latch: bool = True

    # ----------------------------------------------------------------- construction
    @classmethod
    def initial(
        cls,
        mode: FlightMode = FlightMode.AUTO_LOITER,
        *,
        armed: bool = True,
        config: VehicleConfig | None = None,
        persona: Persona = PX4,
    ) -> Vehicle:
        """A new airborne aircraft in ``mode`` (AUTO.LOITER, AUTO.RTL or a manual mode)."""
        if mode not in INITIAL_MODES:
            raise ValueError(
                f"an aircraft cannot start in {mode.name}; use one of "
                f"{sorted(m.name for m in INITIAL_MODES)}"
            )
        return cls(mode=mode, armed=armed, config=config or VehicleConfig(), persona=persona)

    # ----------------------------------------------------------------- read-only views
    @property
    def setpoints_rejected(self) -> int:
        """Number of rejected setpoints (all reasons)."""
        return sum(self.rejected_setpoints.values())

    @property
    def mission(self) -> tuple[MissionWaypoint, ...]:
        """The mission flown in AUTO.MISSION."""
        return self.progress.waypoints

    @property
    def mission_current_seq(self) -> int | None:
        """Sequence number of the current mission item (None without a mission)."""
        return self.progress.current_seq

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode of the current mode (persona encoding)."""
        return self.persona.custom_mode(self.mode)

    @property
    def base_mode(self) -> int:
        """HEARTBEAT.base_mode (persona flags, SAFETY_ARMED when armed)."""
        return self.persona.base_mode(self.mode, self.armed)

    @property
    def system_status(self) -> int:
        """MAV_STATE: EMERGENCY (6) crashed, CRITICAL (5) failsafe, ACTIVE (4), STANDBY (3)."""
        if not self.in_air:
            return 6
        if self.in_failsafe:
            return 5
        return 4 if self.armed else 3

    def offboard_available(self, now_s: float) -> bool:
        """Whether a switch to OFFBOARD would be accepted now (the PX4 gate)."""
        return self._stream.healthy(now_s, self.config.link_time_scale)

    # ----------------------------------------------------------------- configuration
    def configure(self, config: VehicleConfig) -> None:
        """Swap in new parameters; they take effect at once (a loiter or RTL circle in progress
        keeps its centre and takes the new radius)."""
        self.config = config
        if isinstance(self._target, LoiterTarget):
            self._target = dataclasses.replace(self._target, radius_m=config.loiter_radius_m)

    def set_home_ned(self, north_m: float, east_m: float, down_m: float) -> None:
        """Move home (DO_SET_HOME), the point AUTO.RTL returns to."""
        values = (north_m, east_m, down_m)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"home position must be finite, got {values!r}")
        self.home_ned_m = (float(north_m), float(east_m), float(down_m))
        if self.mode is FlightMode.AUTO_RTL and isinstance(self._target, LoiterTarget):
            self._target = dataclasses.replace(
                self._target, center_north_m=self.home_ned_m[0], center_east_m=self.home_ned_m[1]
            )

    def set_airspeed_target(self, airspeed_m_s: float | None) -> bool:
        """Airspeed the auto modes hold (DO_CHANGE_SPEED); None returns to cruise.

        Returns False (and changes nothing) for a non-finite or non-positive value; the guidance
        clamps the target into the airframe's airspeed band.
        """
        if airspeed_m_s is not None and not (math.isfinite(airspeed_m_s) and airspeed_m_s > 0):
            return False
        self.airspeed_target_m_s = airspeed_m_s
        if self._target is not None:
            self._target = dataclasses.replace(self._target, airspeed_m_s=airspeed_m_s)
        return True

    # ----------------------------------------------------------------- mission
    def set_mission(self, waypoints: Sequence[MissionWaypoint], now_s: float) -> None:
        """Replace the mission (a new upload) and restart it from its first item."""
        _check_time(now_s)
        self.progress.waypoints = tuple(waypoints)
        self._restart_mission(0, now_s)
        if not self.mission and self.mode is FlightMode.AUTO_MISSION:
            self._set_mode(FlightMode.AUTO_LOITER, "mission", now_s)

    def set_mission_current(self, seq: int, now_s: float) -> bool:
        """Make the item with sequence number ``seq`` current (MISSION_SET_CURRENT / 224).

        Returns False when no waypoint has that ``seq``.
        """
        _check_time(now_s)
        for index, waypoint in enumerate(self.mission):
            if waypoint.seq == seq:
                self._restart_mission(index, now_s)
                return True
        return False

    def _restart_mission(self, index: int, now_s: float) -> None:
        seq = self.progress.restart(index)
        if seq is not None:
            self._pending.append(MissionCurrentChanged(seq, now_s))
        if self.mode is FlightMode.AUTO_MISSION:
            self._needs_latch = True

    # ----------------------------------------------------------------- commands
    def request_mode(self, mode: FlightMode, now_s: float) -> ModeResult:
        """Ask for a mode change (DO_SET_MODE / SET_MODE); see the module docstring."""
        _check_time(now_s)
        label = self.persona.spec(mode).label
        if mode is self.mode:
            return ModeResult(True, CommandResult.ACCEPTED)
        if mode in _UNSUPPORTED:
            return ModeResult(False, CommandResult.UNSUPPORTED, f"{label} mode is not emulated")
        refused = (mode is FlightMode.OFFBOARD and not self.offboard_available(now_s)) or (
            mode is FlightMode.AUTO_MISSION and not self.mission
        )
        if refused:
            return ModeResult(
                False,
                CommandResult.TEMPORARILY_REJECTED,
                f"Switching to {label} is currently not available",
            )
        self._set_mode(mode, "command", now_s)
        return ModeResult(True, CommandResult.ACCEPTED)

    def arm(self, arm: bool, force: bool, now_s: float) -> ArmResult:
        """Arm or disarm (COMPONENT_ARM_DISARM); ``force`` is param2 == 21196."""
        _check_time(now_s)
        if not arm and self.armed and self.in_air and not force:
            return ArmResult(
                False, CommandResult.TEMPORARILY_REJECTED, "Disarming denied: not landed"
            )
        if arm != self.armed:
            self.armed = arm
            self._pending.append(ArmedChanged(arm, force, now_s))
        return ArmResult(True, CommandResult.ACCEPTED)

    def on_attitude_setpoint(
        self, roll_rad: float, pitch_rad: float, thrust_frac: float, now_s: float
    ) -> bool:
        """Take a decoded attitude setpoint; see the module docstring. Returns its validity."""
        _check_time(now_s)
        reason = _setpoint_problem(roll_rad, pitch_rad, thrust_frac)
        if reason is not None:
            self.rejected_setpoints[reason] = self.rejected_setpoints.get(reason, 0) + 1
            return False
        self.last_setpoint = AttitudeCommand(float(roll_rad), float(pitch_rad), float(thrust_frac))
        self.last_setpoint_s = now_s
        self.setpoints_accepted += 1
        self._stream.add(now_s, self.config.link_time_scale)
        return True

    # ----------------------------------------------------------------- per step
    def tick(self, state: PlaneState, now_s: float) -> list[VehicleEvent]:
        """Advance timers and mission progress; return the events since the last tick."""
        _check_time(now_s)
        self.in_air = not state.crashed
        if (
            self.mode is FlightMode.OFFBOARD
            and self.last_setpoint_s is not None
            and now_s - self.last_setpoint_s
            > self.config.offboard_loss_timeout_s * self.config.link_time_scale
        ):
            rtl = self.config.offboard_loss_action == RTL_ACTION
            target = FlightMode.AUTO_RTL if rtl else FlightMode.AUTO_LOITER
            self._set_mode(target, "failsafe", now_s)
            self.in_failsafe = True
            self._pending.append(
                StatusText(
                    Severity.CRITICAL,
                    f"Offboard signal lost: switching to {self.persona.spec(target).label}",
                )
            )
        self._latch(state)
        if self.mode is FlightMode.AUTO_MISSION:
            events, rtl = self.progress.advance(state, self.config, now_s)
            self._pending.extend(events)
            if rtl:
                self._set_mode(FlightMode.AUTO_RTL, "mission", now_s)
        events, self._pending = self._pending, []
        return events

    def command(self, state: PlaneState, airframe: Airframe, now_s: float) -> AttitudeCommand:
        """The attitude command to fly this step (setpoint in OFFBOARD, else guidance)."""
        _check_time(now_s)
        if self.mode is FlightMode.OFFBOARD and self.last_setpoint is not None:
            cmd = self.last_setpoint
        else:
            self._latch(state)
            cmd = guide(state, airframe, self._guidance_target(state), self.config.gains)
        if not self.armed:
            return AttitudeCommand(cmd.roll_rad, cmd.pitch_rad, 0.0)
        return cmd

    # ----------------------------------------------------------------- internals
    def _set_mode(self, mode: FlightMode, reason: str, now_s: float) -> None:
        old = self.mode
        self.mode = mode
        self.in_failsafe = False
        self._needs_latch = True
        if mode is FlightMode.AUTO_MISSION:
            self.progress.leg_start_ne = None
        self._pending.append(ModeChanged(old, mode, reason, now_s))

    def _latch(self, state: PlaneState) -> None:
        """Fix the targets that depend on where the aircraft was when the mode started."""
        if not self._needs_latch:
            return
        self._needs_latch = False
        altitude = -state.down_m
        radius = self.config.loiter_radius_m
        speed = self.airspeed_target_m_s
        self._target = None
        if self.mode is FlightMode.AUTO_LOITER:
            north, east = loiter_entry_center(state, radius, clockwise=True)
            self._target = LoiterTarget(north, east, altitude, radius, True, speed)
        elif self.mode is FlightMode.AUTO_RTL:
            north, east, _ = self.home_ned_m
            self._target = LoiterTarget(north, east, altitude, radius, True, speed)
        elif self.mode in _MANUAL_LIKE:
            self._target = LevelTarget(speed)
        elif self.mode is FlightMode.AUTO_MISSION and self.progress.leg_start_ne is None:
            self.progress.leg_start_ne = (state.north_m, state.east_m)

    def _guidance_target(self, state: PlaneState) -> GuidanceTarget:
        if self.mode is FlightMode.AUTO_MISSION and self.mission:
            return self.progress.target(state, self.config, self.airspeed_target_m_s)
        if self._target is None:  # OFFBOARD without a setpoint cannot happen; hold level
            return LevelTarget(self.airspeed_target_m_s)
        return self._target


def _setpoint_problem(roll_rad: Any, pitch_rad: Any, thrust_frac: Any) -> str | None:
    """Why a setpoint is unusable, or None if it is fine."""
    values = (roll_rad, pitch_rad, thrust_frac)
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return "not a number"
    if not all(math.isfinite(v) for v in values):
        return "not finite"
    if abs(roll_rad) > math.pi or abs(pitch_rad) > 0.5 * math.pi:
        return "attitude out of range"
    if not 0.0 <= thrust_frac <= 1.0:
        return "thrust outside 0..1"
    return None
