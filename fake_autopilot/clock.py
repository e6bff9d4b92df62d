"""Simulated-time drivers around one fixed physics step (pure; the caller supplies wall time).

Two drivers decide *when* the fixed step ``physics_dt_s`` runs; neither reads a clock, sleeps
or touches a socket, so both are tested with made-up times.

:class:`RealtimeClock`
    ``t_sim`` follows wall time × ``speedup``. Physics catches up in whole fixed steps against
    absolute deadlines (``start + k·dt/K``), never by sleeping a period, so wake-up jitter does
    not accumulate. When the machine falls more than ``max_lag_s`` of simulated time behind, the
    schedule is rebased (the lost time is counted in ``slips``) instead of spiralling.

:class:`LockstepGate`
    Time advances one control period at a time (docs/architecture.md, "Clocks and the telemetry
    frame"). After each period the shell sends a telemetry frame on every API link stamped with
    the period's ``time_boot_ms``; the gate opens once every aircraft has answered that frame
    with a valid SET_ATTITUDE_TARGET whose ``time_boot_ms`` is at least the frame's, or after
    ``timeout_s`` of wall time (counted). ``t_sim`` stays at 0 until every aircraft has a
    controller attached (it has received at least one setpoint), so start-up chatter is never
    raced by the clock and two lockstep runs are identical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum


@dataclass(frozen=True, slots=True)
class ClockParams:
    """Rates shared by both drivers.

    Attributes
    ----------
    physics_rate_hz : float
        Fixed physics step rate (RK4); 250 Hz by default.
    control_rate_hz : float
        Control period rate (lockstep frames; the API link's position and attitude stream).
        Must divide the physics rate so that a period is a whole number of steps.
    speedup : float
        Real-time factor K of the realtime driver (``t_sim`` = K × wall time).
    lockstep_timeout_s : float
        Wall time the lockstep gate waits for every answer before advancing anyway.
    """

    physics_rate_hz: float = 250.0
    control_rate_hz: float = 50.0
    speedup: float = 1.0
    lockstep_timeout_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("physics_rate_hz", "control_rate_hz", "speedup", "lockstep_timeout_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise TypeError(f"{name} must be a number, got {value!r}")
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if self.control_rate_hz > self.physics_rate_hz:
            raise ValueError(
                f"control rate ({self.control_rate_hz} Hz) exceeds the physics rate "
                f"({self.physics_rate_hz} Hz)"
            )
        ratio = self.physics_rate_hz / self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"physics rate {self.physics_rate_hz} Hz is not a whole multiple of the control "
                f"rate {self.control_rate_hz} Hz"
            )

    @property
    def physics_dt_s(self) -> float:
        """Length of one physics step."""
        return 1.0 / self.physics_rate_hz

    @property
    def steps_per_period(self) -> int:
        """Physics steps in one control period."""
        return round(self.physics_rate_hz / self.control_rate_hz)

    @property
    def control_period_s(self) -> float:
        """Length of one control period."""
        return self.steps_per_period * self.physics_dt_s


class RealtimeClock:
    """Realtime (× speedup) schedule of fixed physics steps.

    Parameters
    ----------
    params : ClockParams
        Step rate and speedup.
    start_wall_s : float
        Monotonic wall time at which ``t_sim`` is 0.
    max_lag_s : float
        Largest simulated-time backlog caught up in one go; beyond it the schedule is rebased.
    """

    def __init__(self, params: ClockParams, start_wall_s: float, max_lag_s: float = 0.5) -> None:
        if not (math.isfinite(start_wall_s) and max_lag_s > 0.0):
            raise ValueError("start_wall_s must be finite and max_lag_s > 0")
        self.params = params
        self._origin_wall_s = start_wall_s
        self._origin_step = 0
        self._max_lag_steps = max(1, math.ceil(max_lag_s / params.physics_dt_s))
        self.steps_done = 0
        self.slips = 0

    @property
    def t_sim_s(self) -> float:
        """Simulated time after the steps done so far."""
        return self.steps_done * self.params.physics_dt_s

    def steps_due(self, now_wall_s: float) -> int:
        """Number of physics steps to run now so that ``t_sim`` catches up with ``now_wall_s``.

        The caller runs them and reports them with :meth:`advance`.
        """
        p = self.params
        target = self._origin_step + math.floor(
            (now_wall_s - self._origin_wall_s) * p.speedup * p.physics_rate_hz + 1e-9
        )
        due = target - self.steps_done
        if due > self._max_lag_steps:
            # Too far behind: run one lag's worth and move the origin so the rest is forgotten.
            self.slips += 1
            self._origin_wall_s = now_wall_s
            self._origin_step = self.steps_done + self._max_lag_steps
            return self._max_lag_steps
        return max(0, due)

    def advance(self, steps: int) -> None:
        """Record that ``steps`` physics steps were run."""
        if steps < 0:
            raise ValueError(f"steps must be >= 0, got {steps}")
        self.steps_done += steps

    def next_step_wall_s(self) -> float:
        """Wall time at which the next physics step falls due."""
        p = self.params
        ahead = self.steps_done + 1 - self._origin_step
        return self._origin_wall_s + ahead / (p.physics_rate_hz * p.speedup)


class GateDecision(Enum):
    """What the lockstep shell should do now."""

    WAIT = "wait"
    """Keep waiting for answers (or for every controller to attach)."""
    ADVANCE = "advance"
    """Every aircraft answered the frame: run the next control period."""
    TIMEOUT = "timeout"
    """The wall timeout expired: run the next period anyway (counted in ``timeouts``)."""


class LockstepGate:
    """Lockstep bookkeeping: which aircraft are attached and have answered the current frame.

    Parameters
    ----------
    n_aircraft : int
        Number of aircraft (indices 0..n-1).
    timeout_s : float
        Wall-time wait for answers before the period advances anyway.
    """

    def __init__(self, n_aircraft: int, timeout_s: float) -> None:
        if n_aircraft < 1:
            raise ValueError(f"need at least one aircraft, got {n_aircraft}")
        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise ValueError(f"lockstep timeout must be > 0 s, got {timeout_s!r}")
        self.n_aircraft = n_aircraft
        self.timeout_s = timeout_s
        self.frame_time_ms = 0
        self.timeouts = 0
        self.periods = 0
        self._attached: set[int] = set()
        self._answered: set[int] = set()
        self._frame_wall_s: float | None = None
        self.last_missing: tuple[int, ...] = ()

    @property
    def all_attached(self) -> bool:
        """True once every aircraft has received at least one setpoint."""
        return len(self._attached) == self.n_aircraft

    @property
    def complete(self) -> bool:
        """True when every aircraft is attached and has answered the current frame."""
        return len(self._answered) == self.n_aircraft and self.all_attached

    def on_setpoint(self, aircraft: int, time_boot_ms: int) -> None:
        """Record a valid SET_ATTITUDE_TARGET of ``aircraft`` stamped ``time_boot_ms``."""
        if not 0 <= aircraft < self.n_aircraft:
            raise ValueError(f"aircraft index {aircraft} outside 0..{self.n_aircraft - 1}")
        self._attached.add(aircraft)
        if time_boot_ms >= self.frame_time_ms:
            self._answered.add(aircraft)

    def frame_sent(self, frame_time_ms: int, now_wall_s: float) -> None:
        """Record that the frame stamped ``frame_time_ms`` went out at ``now_wall_s``.

        Re-sending the same frame (while waiting for controllers to attach) keeps the answers
        already received; a new frame clears them.
        """
        if frame_time_ms != self.frame_time_ms:
            self._answered.clear()
            self.frame_time_ms = frame_time_ms
        self._frame_wall_s = now_wall_s

    def decide(self, now_wall_s: float) -> GateDecision:
        """Whether the next period may run at ``now_wall_s``."""
        if not self.all_attached or self._frame_wall_s is None:
            return GateDecision.WAIT
        if self.complete:
            self.periods += 1
            return GateDecision.ADVANCE
        if now_wall_s - self._frame_wall_s >= self.timeout_s:
            self.timeouts += 1
            self.periods += 1
            self.last_missing = tuple(i for i in range(self.n_aircraft) if i not in self._answered)
            return GateDecision.TIMEOUT
        return GateDecision.WAIT

    def deadline_wall_s(self) -> float | None:
        """Wall time at which the current wait times out (None before all are attached)."""
        if not self.all_attached or self._frame_wall_s is None:
            return None
        return self._frame_wall_s + self.timeout_s
