"""Point-mass fixed-wing dynamics with an inner attitude loop, in local NED (pure).

The model is the corrected paper Eq. 1 (γ̇ carries the 1/V the printed equation lacks; see
docs/paper_reproduction.md), written in NED (x north, y east, z down; heading from north
clockwise; roll positive right wing down)::

    V̇ = (T − D)/m − g sin γ
    γ̇ = (L cos φ − m g cos γ)/(m V)
    ψ̇ = L sin φ/(m V cos γ)
    ṅ = V cos γ cos ψ,   ė = V cos γ sin ψ,   ḋ = −V sin γ

V, γ and ψ are relative to the air mass. In wind w (NED, m/s, held over each step) the ground
position moves by the air-relative velocity plus the wind, ṅ = V cos γ cos ψ + w_n and so on;
the air-relative equations are those of still air (the wind's own acceleration, which a gust
would add, is not modelled: a gust carries the aircraft with the air it flies in). A zero wind
adds nothing to the floats.

Lift is produced through the angle of attack α = θ − γ: C_L = C_L0 + C_Lα α, clipped to
±C_Lmax (stall), L = q̄ S C_L with q̄ = ½ ρ V², then clamped to |L| ≤ n_max m g (the load-factor
limit acts like an α limiter, so drag uses the C_L the wing actually flies). Drag follows the polar
D = q̄ S (C_D0 + k C_L²); thrust T = thrust_frac · T_max with thrust_frac clipped to [0, 1].

The inner loop: the commanded roll is clamped to ±bank_max, the commanded pitch to ±π/2; roll and
pitch follow their commands through first-order lags whose rates are limited
(φ̇ = clip((φ_cmd − φ)/τ, ±φ̇_max)). A zero time constant means ideal tracking: the attitude equals
the command over the whole step, and the model is exactly Eq. 1.

Integration is a fixed-step classical RK4. After each step the heading is wrapped to [−π, π);
ground contact (down_m ≥ 0) marks the aircraft crashed, puts it on the ground and stops it; a
crashed state never changes again. Outside the flight envelope the model is singular (1/V and
1/cos γ); two numeric guards keep the numbers finite there without touching normal flight: the
1/V and 1/cos γ denominators are floored (at 1 m/s and 0.05), γ is kept within ±1.5 rad and V ≥ 0.
This is a model for debugging guidance and control logic, not an aerodynamic simulation: no
sideslip, no wind gradient, no altitude-dependent air.

The compiled model lives in :mod:`fake_autopilot.point_mass` (plain numba functions of a
named-constants record); this module holds the value types and the Python entry points:
:func:`step` and :func:`derivatives` for one aircraft and :func:`advance_fleet`, one compiled loop
that advances N aircraft held in an (N, 9) array through several steps per call (a whole control
period of a formation costs a few microseconds). The compiled code gives the same floats as the
same functions interpreted on Python floats (``NUMBA_DISABLE_JIT=1``). The states :func:`step`
creates skip ``PlaneState``'s validation (a valid state and a finite result need none); states and
arrays built from outside are validated.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fake_autopilot.airframe import Airframe
from fake_autopilot.point_mass import (
    AIRSPEED_GUARD_M_S,
    COS_GAMMA_GUARD,
    GAMMA_GUARD_RAD,
    advance_rows,
    advance_state,
    constants_of,
    lift_array_n,
    state_rates,
    wrap_angle,
)

__all__ = [
    "AIRSPEED_GUARD_M_S",
    "COMMAND_COLUMNS",
    "COS_GAMMA_GUARD",
    "GAMMA_GUARD_RAD",
    "STATE_COLUMNS",
    "AttitudeCommand",
    "PlaneState",
    "PlaneStates",
    "StateRates",
    "advance_fleet",
    "angle_of_attack_rad",
    "command_array",
    "derivatives",
    "load_factor",
    "specific_energy_j_kg",
    "state_array",
    "states_from_array",
    "step",
    "velocity_ned_m_s",
    "wrap_angle_rad",
]


# --------------------------------------------------------------------------- value types
@dataclass(frozen=True, slots=True)
class PlaneState:
    """State of one aircraft (NED, SI units, radians).

    Attributes
    ----------
    north_m, east_m, down_m : float
        Position in local NED about home (down_m < 0 above home).
    airspeed_m_s : float
        True airspeed V (in still air also the ground speed).
    gamma_rad : float
        Flight-path angle γ relative to the air mass, positive climbing.
    heading_rad : float
        Course ψ relative to the air mass (where the nose points: no sideslip), from north,
        clockwise, in [−π, π).
    roll_rad : float
        Bank φ, positive right wing down.
    pitch_rad : float
        Pitch θ; the angle of attack is θ − γ.
    crashed : bool
        True once the aircraft touched the ground; the state is then frozen.
    """

    north_m: float
    east_m: float
    down_m: float
    airspeed_m_s: float
    gamma_rad: float
    heading_rad: float
    roll_rad: float
    pitch_rad: float
    crashed: bool = False

    def __post_init__(self) -> None:
        for name in _FLOAT_STATE_FIELDS:
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"PlaneState.{name} must be finite, got {getattr(self, name)!r}")
        if self.airspeed_m_s < 0.0:
            raise ValueError(f"PlaneState.airspeed_m_s must be >= 0, got {self.airspeed_m_s!r}")


_FLOAT_STATE_FIELDS = tuple(f.name for f in fields(PlaneState) if f.name != "crashed")


@dataclass(frozen=True, slots=True)
class AttitudeCommand:
    """What the inner loop is asked to fly.

    Attributes
    ----------
    roll_rad : float
        Commanded bank φ (NED sign: positive right wing down); clamped to ±bank_max_rad.
    pitch_rad : float
        Commanded pitch θ = γ + α_cmd; clamped to ±π/2.
    thrust_frac : float
        Thrust as a fraction of thrust_max_n; clipped to [0, 1].
    """

    roll_rad: float
    pitch_rad: float
    thrust_frac: float

    def __post_init__(self) -> None:
        for name in ("roll_rad", "pitch_rad", "thrust_frac"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(
                    f"AttitudeCommand.{name} must be finite, got {getattr(self, name)!r}"
                )


@dataclass(frozen=True, slots=True)
class StateRates:
    """Time derivative of a :class:`PlaneState` (the right-hand side of Eq. 1 plus the loop)."""

    north_m_s: float
    east_m_s: float
    down_m_s: float
    airspeed_m_s2: float
    gamma_rad_s: float
    heading_rad_s: float
    roll_rad_s: float
    pitch_rad_s: float


FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PlaneStates:
    """States of N aircraft as struct-of-arrays (each field shape (N,)); see :class:`PlaneState`."""

    north_m: FloatArray
    east_m: FloatArray
    down_m: FloatArray
    airspeed_m_s: FloatArray
    gamma_rad: FloatArray
    heading_rad: FloatArray
    roll_rad: FloatArray
    pitch_rad: FloatArray
    crashed: NDArray[np.bool_]

    def __post_init__(self) -> None:
        n = np.shape(self.north_m)
        for name in (*_FLOAT_STATE_FIELDS, "crashed"):
            value = getattr(self, name)
            if not isinstance(value, np.ndarray) or value.ndim != 1 or value.shape != n:
                raise ValueError(f"PlaneStates.{name} must be a 1-D array of shape {n}")
            if name != "crashed" and not np.all(np.isfinite(value)):
                raise ValueError(f"PlaneStates.{name} must be finite")

    def __len__(self) -> int:
        return int(self.north_m.shape[0])

    @classmethod
    def from_array(cls, states: FloatArray) -> PlaneStates:
        """The columns of a fleet state array (N, 9) (see :func:`advance_fleet`), copied."""
        if not (isinstance(states, np.ndarray) and states.ndim == 2 and states.shape[1] == 9):
            raise ValueError(f"states must be an (N, 9) array, got {np.shape(states)}")
        columns = np.array(states.T, dtype=np.float64, order="C")
        flags = columns[8]
        if not np.all((flags == 0.0) | (flags == 1.0)):
            raise ValueError("the crashed column must hold 0.0 or 1.0")
        return cls(*columns[:8], crashed=flags == 1.0)

    def to_states(self) -> list[PlaneState]:
        """Unpack into one :class:`PlaneState` per aircraft."""
        columns = [getattr(self, name).tolist() for name in _FLOAT_STATE_FIELDS]
        crashed = self.crashed.tolist()
        return [PlaneState(*row, crashed=c) for *row, c in zip(*columns, crashed, strict=True)]


_INF = math.inf


def _check_dt(dt_s: float) -> float:
    if type(dt_s) is float and 0.0 < dt_s < _INF:  # the common case, without the generic checks
        return dt_s
    if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
    return float(dt_s)


class _StateLayout:
    """Same slots as :class:`PlaneState`, but writable: the integrator's fast constructor."""

    __slots__ = PlaneState.__slots__


def _integrated_state(
    n: float,
    e: float,
    d: float,
    v: float,
    gamma: float,
    heading: float,
    roll: float,
    pitch: float,
    crashed: bool,
) -> PlaneState | None:
    """A :class:`PlaneState` from values the integrator produced from a valid state, or None.

    The integrator keeps V ≥ 0, so only finiteness needs checking, and ``x - x`` is 0 for every
    finite float and NaN otherwise: a non-finite result (an overflow from an absurd but finite
    input) gives None. Valid values skip the per-field validation of ``__post_init__``: the slots
    are filled on an object of the same layout whose class is then set to :class:`PlaneState`
    (Python allows that between classes with identical slots).
    """
    if (n - n) + (e - e) + (d - d) + (v - v) + (gamma - gamma) + (heading - heading) + (
        roll - roll
    ) + (pitch - pitch) != 0.0:
        return None
    s = _StateLayout()
    s.north_m = n
    s.east_m = e
    s.down_m = d
    s.airspeed_m_s = v
    s.gamma_rad = gamma
    s.heading_rad = heading
    s.roll_rad = roll
    s.pitch_rad = pitch
    s.crashed = crashed
    s.__class__ = PlaneState  # type: ignore[assignment]
    return s  # type: ignore[return-value]


def wrap_angle_rad(angle_rad: float) -> float:
    """Wrap an angle to [−π, π) (the compiled model's wrap)."""
    return wrap_angle(angle_rad)


# --------------------------------------------------------------------------- public API
def step(
    state: PlaneState,
    cmd: AttitudeCommand,
    airframe: Airframe,
    dt_s: float,
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> PlaneState:
    """Advance one aircraft by one fixed RK4 step of ``dt_s`` seconds.

    Parameters
    ----------
    state : PlaneState
        State at the start of the step (a crashed state is returned unchanged).
    cmd : AttitudeCommand
        Attitude and thrust command, held over the step (clamped as the module docstring says).
    airframe : Airframe
        Airframe constants and inner-loop parameters.
    dt_s : float
        Step length, > 0 (the physics rate is 250 Hz by default: 0.004 s).
    wind_ned_m_s : (float, float, float)
        Wind held over the step (NED, m/s): the air mass the state is relative to moves at it.

    Returns
    -------
    PlaneState
        The state after the step; heading wrapped; ``crashed`` set on ground contact.
    """
    dt = _check_dt(dt_s)
    if state.crashed:
        return state
    wind_n, wind_e, wind_d = wind_ned_m_s
    try:
        new = _integrated_state(
            *advance_state(
                constants_of(airframe),
                state.north_m,
                state.east_m,
                state.down_m,
                state.airspeed_m_s,
                state.gamma_rad,
                state.heading_rad,
                state.roll_rad,
                state.pitch_rad,
                cmd.roll_rad,
                cmd.pitch_rad,
                cmd.thrust_frac,
                False,
                dt,
                wind_n,
                wind_e,
                wind_d,
            )
        )
    except (ValueError, OverflowError):  # math.sin/math.floor of an infinite or NaN value
        new = None
    if new is None:
        raise ValueError(
            "dynamics.step left the finite range (airspeed or position far outside the model's "
            f"domain): state {state}, command {cmd}, dt_s {dt_s}"
        )
    return new


#: Columns of a fleet state array (:func:`advance_fleet`): the :class:`PlaneState` fields in
#: order, ``crashed`` as 0.0 or 1.0.
STATE_COLUMNS: tuple[str, ...] = (*_FLOAT_STATE_FIELDS, "crashed")
#: Columns of a fleet command array: the :class:`AttitudeCommand` fields in order.
COMMAND_COLUMNS = ("roll_rad", "pitch_rad", "thrust_frac")
_NO_TRACK = np.empty((0, 0, 3))
_NO_VELOCITY = np.empty((0, 3))
_STILL_AIR = np.empty((0, 0, 3))
_LEFT_RANGE = (
    "advance_fleet left the finite range{where} (airspeed or position far outside the model's "
    "domain): {cmd}dt_s {dt_s}"
)


def state_array(states: Sequence[PlaneState] | PlaneStates) -> FloatArray:
    """A fleet state array (N, 9) (columns :data:`STATE_COLUMNS`) from states (a copy)."""
    if isinstance(states, PlaneStates):
        columns = [getattr(states, name) for name in _FLOAT_STATE_FIELDS]
        return np.column_stack([*columns, states.crashed.astype(np.float64)])
    rows = [(*(getattr(s, name) for name in _FLOAT_STATE_FIELDS), float(s.crashed)) for s in states]
    return np.array(rows, dtype=np.float64).reshape(len(rows), len(STATE_COLUMNS))


def command_array(cmds: Sequence[AttitudeCommand]) -> FloatArray:
    """A fleet command array (N, 3) (columns :data:`COMMAND_COLUMNS`) from commands."""
    rows = [(c.roll_rad, c.pitch_rad, c.thrust_frac) for c in cmds]
    return np.array(rows, dtype=np.float64).reshape(len(rows), len(COMMAND_COLUMNS))


def states_from_array(states: FloatArray) -> list[PlaneState]:
    """One :class:`PlaneState` per row of a fleet state array (validated like any state)."""
    _fleet_rows("states", states, len(STATE_COLUMNS))
    out = []
    for *values, flag in states.tolist():
        if flag != 0.0 and flag != 1.0:
            raise ValueError(f"the crashed column must be 0.0 or 1.0, got {flag!r}")
        state = _integrated_state(*values, flag == 1.0) if values[3] >= 0.0 else None
        out.append(state if state is not None else PlaneState(*values, crashed=flag == 1.0))
    return out


def _fleet_rows(name: str, array: Any, columns: int, rows: int | None = None) -> int:
    """Number of rows of ``array`` after checking it is a float64 (rows, columns) ndarray."""
    if not (
        type(array) is np.ndarray
        and array.dtype == np.float64
        and array.ndim == 2
        and array.shape[1] == columns
        and (rows is None or array.shape[0] == rows)
    ):
        shape = f"({'N' if rows is None else rows}, {columns})"
        got = f"{array.dtype} array {array.shape}" if isinstance(array, np.ndarray) else type(array)
        raise ValueError(f"{name} must be a float64 array of shape {shape}, got {got}")
    return int(array.shape[0])


def _check_fleet_arguments(
    states: Any, cmds: Any, substeps: Any, out: Any, track: Any, velocity: Any, wind: Any
) -> None:
    """Raise a ValueError saying which argument of :func:`advance_fleet` is wrong, if any."""
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
    n = _fleet_rows("states", states, len(STATE_COLUMNS))
    _fleet_rows("cmds", cmds, len(COMMAND_COLUMNS), n)
    _fleet_rows("out", out, len(STATE_COLUMNS), n)
    if not (
        type(track) is np.ndarray
        and track.dtype == np.float64
        and (track is _NO_TRACK or track.shape == (substeps, n, 3))
    ):
        raise ValueError(f"track must be a float64 array of shape ({substeps}, {n}, 3)")
    if velocity is not _NO_VELOCITY:
        _fleet_rows("velocity", velocity, 3, n)
    if not (
        type(wind) is np.ndarray
        and wind.dtype == np.float64
        and (wind is _STILL_AIR or wind.shape == (substeps, n, 3))
    ):
        raise ValueError(f"wind must be a float64 array of shape ({substeps}, {n}, 3)")


def advance_fleet(
    states: FloatArray,
    cmds: FloatArray,
    airframe: Airframe,
    dt_s: float,
    substeps: int = 1,
    *,
    out: FloatArray | None = None,
    track: FloatArray | None = None,
    velocity: FloatArray | None = None,
    wind: FloatArray | None = None,
) -> FloatArray:
    """Advance N aircraft by ``substeps`` RK4 steps of ``dt_s``, each holding its command.

    The same maths as :func:`step` (bit for bit: the one model definition, compiled), run by one
    compiled loop over aircraft and steps, so a whole control period of a fleet costs one call
    from Python.

    Parameters
    ----------
    states : ndarray, shape (N, 9)
        One row per aircraft, columns :data:`STATE_COLUMNS` (``state_array`` builds it); the
        ``crashed`` column is 0.0 or 1.0 and a crashed row does not change.
    cmds : ndarray, shape (N, 3)
        Commands (columns :data:`COMMAND_COLUMNS`), clamped as :func:`step` clamps them.
    airframe : Airframe
        One airframe shared by every aircraft.
    dt_s : float
        Step length, > 0.
    substeps : int
        Number of steps, ≥ 1.
    out : ndarray, shape (N, 9), optional
        Where the new states go (may be ``states`` itself); a new array when omitted.
    track : ndarray, shape (substeps, N, 3), optional
        Filled with the NED position of every aircraft after every step, e.g. for judging
        collisions at each physics step.
    velocity : ndarray, shape (N, 3), optional
        Filled with every aircraft's air-relative NED velocity after the last step, the same
        floats as :func:`velocity_ned_m_s` of the new state (the ground velocity is it plus the
        wind).
    wind : ndarray, shape (substeps, N, 3), optional
        The wind (NED, m/s) each aircraft flies in during each step; omitted: still air.

    Returns
    -------
    ndarray, shape (N, 9)
        ``out``: the states after the last step.

    Raises
    ------
    ValueError
        Arrays of the wrong type or shape, a row that is not a valid state or command (non-finite,
        negative airspeed, crashed flag other than 0/1), or a result that left the finite range.
        Rows before the offending one have then already been advanced into ``out``.
    """
    dt = _check_dt(dt_s)
    if track is None:
        track = _NO_TRACK
    if velocity is None:
        velocity = _NO_VELOCITY
    if wind is None:
        wind = _STILL_AIR
    try:  # the shapes, which the compiled loop trusts; the types are its own check
        n = states.shape[0]
        if out is None:
            out = np.empty((n, len(STATE_COLUMNS)))
        shapes_ok = (
            states.shape[1] == len(STATE_COLUMNS)
            and cmds.shape == (n, len(COMMAND_COLUMNS))
            and out.shape == states.shape
            and (track is _NO_TRACK or track.shape == (substeps, n, 3))
            and (velocity is _NO_VELOCITY or velocity.shape == (n, 3))
            and (wind is _STILL_AIR or wind.shape == (substeps, n, 3))
            and type(substeps) is int
            and substeps >= 1
        )
    except (AttributeError, IndexError, TypeError):
        shapes_ok = False
    if not shapes_ok:
        _check_fleet_arguments(states, cmds, substeps, out, track, velocity, wind)
    try:
        status = advance_rows(
            constants_of(airframe), states, cmds, dt, substeps, out, track, velocity, wind
        )
    except TypeError:  # no compiled signature matches: an argument of the wrong type
        _check_fleet_arguments(states, cmds, substeps, out, track, velocity, wind)
        raise
    except (ValueError, OverflowError):  # interpreted (NUMBA_DISABLE_JIT): math of inf or NaN
        raise ValueError(_LEFT_RANGE.format(where="", cmd="", dt_s=dt_s)) from None
    if status > 0:
        i = status - 1
        raise ValueError(
            f"advance_fleet: row {i} is not a valid state and command (finite, airspeed >= 0, "
            f"crashed 0 or 1): state {states[i].tolist()}, command {cmds[i].tolist()}"
        )
    if status < 0:
        i = -status - 1
        raise ValueError(
            _LEFT_RANGE.format(where=f" at row {i}", cmd=f"command {cmds[i].tolist()}, ", dt_s=dt_s)
        )
    return out


def derivatives(state: PlaneState, cmd: AttitudeCommand, airframe: Airframe) -> StateRates:
    """Right-hand side of Eq. 1 (plus the inner loop) at the start of a step.

    Ideal axes (tau = 0) take their clamped command first, exactly as :func:`step` does, so with
    ``Airframe.ideal()`` a command encoding a desired (T, L, φ) yields Eq. 1's accelerations
    for that (T, L, φ).
    """
    return StateRates(
        *state_rates(
            constants_of(airframe),
            state.airspeed_m_s,
            state.gamma_rad,
            state.heading_rad,
            state.roll_rad,
            state.pitch_rad,
            cmd.roll_rad,
            cmd.pitch_rad,
            cmd.thrust_frac,
        )
    )


def velocity_ned_m_s(state: PlaneState | PlaneStates) -> tuple[Any, Any, Any]:
    """Air-relative velocity (north, east, down) in m/s; floats or (N,) arrays.

    In still air it is the ground velocity; in wind the ground velocity is it plus the wind.
    """
    xp: Any = np if isinstance(state.airspeed_m_s, np.ndarray) else math
    horizontal = state.airspeed_m_s * xp.cos(state.gamma_rad)
    return (
        horizontal * xp.cos(state.heading_rad),
        horizontal * xp.sin(state.heading_rad),
        -state.airspeed_m_s * xp.sin(state.gamma_rad),
    )


def angle_of_attack_rad(state: PlaneState | PlaneStates) -> Any:
    """Angle of attack α = θ − γ (γ relative to the air mass, so it holds in wind too)."""
    return state.pitch_rad - state.gamma_rad


def load_factor(state: PlaneState | PlaneStates, airframe: Airframe) -> Any:
    """Load factor n = |L|/(m g) at the state's airspeed and attitude, every clamp applied."""
    alpha = angle_of_attack_rad(state)
    if isinstance(alpha, np.ndarray):
        lift = lift_array_n(constants_of(airframe), state.airspeed_m_s, alpha)
    else:
        lift = airframe.lift_n(state.airspeed_m_s, alpha)
    return abs(lift) / (airframe.mass_kg * airframe.g_m_s2)


def specific_energy_j_kg(state: PlaneState | PlaneStates, airframe: Airframe) -> Any:
    """Specific total energy e = V²/2 + g h (h = −down) in J/kg; ė = (T − D) V/m by Eq. 1."""
    return 0.5 * state.airspeed_m_s * state.airspeed_m_s - airframe.g_m_s2 * state.down_m
