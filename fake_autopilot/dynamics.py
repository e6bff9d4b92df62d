"""Point-mass fixed-wing dynamics with an inner attitude loop, in local NED (pure).

The model is the corrected paper Eq. 1 (PAPER_NOTES A.2 row 1: γ̇ carries the 1/V), written in
NED (x north, y east, z down; heading from north clockwise; roll positive right wing down)::

    V̇ = (T − D)/m − g sin γ
    γ̇ = (L cos φ − m g cos γ)/(m V)
    ψ̇ = L sin φ/(m V cos γ)
    ṅ = V cos γ cos ψ,   ė = V cos γ sin ψ,   ḋ = −V sin γ

Lift is produced through the angle of attack α = θ − γ (no wind): C_L = C_L0 + C_Lα α, clipped to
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
This is a model for debugging guidance and control logic, not an aerodynamic simulation: no wind,
no sideslip, no altitude-dependent air.

Scalar and batch paths share one implementation: the right-hand side, RK4 and the post-step rules
(and the force model, `fake_autopilot.airframe.aerodynamic_forces_n`) are written once against a
tiny math namespace, used with `math` for one aircraft (:func:`step`) and with `numpy` for N
aircraft held as struct-of-arrays (:func:`step_batch`).
Below roughly ten aircraft the scalar path is faster (see docs/benchmarks.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fake_autopilot.airframe import Airframe, ArrayMath, ScalarMath, aerodynamic_forces_n, math_for

__all__ = [
    "AttitudeCommand",
    "AttitudeCommands",
    "PlaneState",
    "PlaneStates",
    "StateRates",
    "angle_of_attack_rad",
    "derivatives",
    "load_factor",
    "specific_energy_j_kg",
    "step",
    "step_batch",
    "velocity_ned_m_s",
    "wrap_angle_rad",
]

#: Floor of V in the 1/V denominators (m/s); far below any flyable airspeed.
AIRSPEED_GUARD_M_S = 1.0
#: Floor of cos γ in the 1/cos γ denominator of ψ̇.
COS_GAMMA_GUARD = 0.05
#: |γ| is kept below this after each step (rad) so the point-mass model stays defined.
GAMMA_GUARD_RAD = 1.5

_TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------------- value types
@dataclass(frozen=True, slots=True)
class PlaneState:
    """State of one aircraft (NED, SI units, radians).

    Attributes
    ----------
    north_m, east_m, down_m : float
        Position in local NED about home (down_m < 0 above home).
    airspeed_m_s : float
        True airspeed V (no wind: equals ground speed).
    gamma_rad : float
        Flight-path angle γ, positive climbing.
    heading_rad : float
        Course ψ from north, clockwise, in [−π, π).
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
    def from_states(cls, states: Sequence[PlaneState]) -> PlaneStates:
        """Pack scalar states into arrays (copies)."""
        columns = {
            name: np.array([getattr(s, name) for s in states], dtype=np.float64)
            for name in _FLOAT_STATE_FIELDS
        }
        return cls(**columns, crashed=np.array([s.crashed for s in states], dtype=np.bool_))

    def to_states(self) -> list[PlaneState]:
        """Unpack into one :class:`PlaneState` per aircraft."""
        columns = [getattr(self, name).tolist() for name in _FLOAT_STATE_FIELDS]
        crashed = self.crashed.tolist()
        return [PlaneState(*row, crashed=c) for *row, c in zip(*columns, crashed, strict=True)]

    def positions_ned_m(self) -> FloatArray:
        """Positions as an (N, 3) array (north, east, down)."""
        return np.stack([self.north_m, self.east_m, self.down_m], axis=1)


@dataclass(frozen=True, slots=True)
class AttitudeCommands:
    """Commands of N aircraft as struct-of-arrays (each field shape (N,))."""

    roll_rad: FloatArray
    pitch_rad: FloatArray
    thrust_frac: FloatArray

    def __post_init__(self) -> None:
        n = np.shape(self.roll_rad)
        for name in ("roll_rad", "pitch_rad", "thrust_frac"):
            value = getattr(self, name)
            if not isinstance(value, np.ndarray) or value.ndim != 1 or value.shape != n:
                raise ValueError(f"AttitudeCommands.{name} must be a 1-D array of shape {n}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"AttitudeCommands.{name} must be finite")

    @classmethod
    def from_commands(cls, commands: Sequence[AttitudeCommand]) -> AttitudeCommands:
        """Pack scalar commands into arrays."""
        return cls(
            roll_rad=np.array([c.roll_rad for c in commands], dtype=np.float64),
            pitch_rad=np.array([c.pitch_rad for c in commands], dtype=np.float64),
            thrust_frac=np.array([c.thrust_frac for c in commands], dtype=np.float64),
        )


# --------------------------------------------------------------------------- shared maths
def wrap_angle_rad(angle_rad: Any) -> Any:
    """Wrap an angle (float or array) to [−π, π)."""
    xp = math_for(angle_rad)
    return angle_rad - _TWO_PI * xp.floor((angle_rad + math.pi) / _TWO_PI)


def _lag_rate(xp: Any, error: Any, tau_s: float, rate_max: float) -> Any:
    """First-order lag with a rate limit; zero for an ideal (tau = 0) loop."""
    if tau_s == 0.0:
        return 0.0 * error
    return xp.clip(error / tau_s, -rate_max, rate_max)


def _rhs(xp: Any, af: Airframe, y: Sequence[Any], u: tuple[Any, ...]) -> tuple[Any, ...]:
    """Right-hand side of Eq. 1 plus the inner loop, for y = (n, e, d, V, γ, ψ, φ, θ).

    ``u`` = (φ_cmd, θ_cmd, T) with the commands already clamped and T in newtons.
    """
    _, _, _, v, gamma, heading, roll, pitch = y
    roll_cmd, pitch_cmd, thrust = u
    m, g = af.mass_kg, af.g_m_s2
    sin_g, cos_g = xp.sin(gamma), xp.cos(gamma)
    lift, drag = aerodynamic_forces_n(af, v, pitch - gamma, xp)
    v_den = xp.maximum(v, AIRSPEED_GUARD_M_S)
    horizontal = v * cos_g
    return (
        horizontal * xp.cos(heading),
        horizontal * xp.sin(heading),
        -v * sin_g,
        (thrust - drag) / m - g * sin_g,
        (lift * xp.cos(roll) - m * g * cos_g) / (m * v_den),
        lift * xp.sin(roll) / (m * v_den * xp.maximum(cos_g, COS_GAMMA_GUARD)),
        _lag_rate(xp, roll_cmd - roll, af.roll_tau_s, af.roll_rate_max_rad_s),
        _lag_rate(xp, pitch_cmd - pitch, af.pitch_tau_s, af.pitch_rate_max_rad_s),
    )


def _prepare(
    xp: Any, af: Airframe, y: tuple[Any, ...], cmd: tuple[Any, Any, Any]
) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """Clamp the command and apply ideal loops: an axis with tau = 0 takes its command now."""
    roll_cmd = xp.clip(cmd[0], -af.bank_max_rad, af.bank_max_rad)
    pitch_cmd = xp.clip(cmd[1], -0.5 * math.pi, 0.5 * math.pi)
    thrust = xp.clip(cmd[2], 0.0, 1.0) * af.thrust_max_n
    n, e, d, v, gamma, heading, roll, pitch = y
    if af.roll_tau_s == 0.0:
        roll = roll_cmd + 0.0 * roll
    if af.pitch_tau_s == 0.0:
        pitch = pitch_cmd + 0.0 * pitch
    return (n, e, d, v, gamma, heading, roll, pitch), (roll_cmd, pitch_cmd, thrust)


def _rk4_step(
    xp: Any, af: Airframe, y: tuple[Any, ...], cmd: tuple[Any, Any, Any], crashed: Any, dt: float
) -> tuple[tuple[Any, ...], Any]:
    """One RK4 step plus the post-step rules; returns (new y, new crashed)."""
    y0, u = _prepare(xp, af, y, cmd)
    half = 0.5 * dt
    k1 = _rhs(xp, af, y0, u)
    k2 = _rhs(xp, af, [a + half * b for a, b in zip(y0, k1, strict=True)], u)
    k3 = _rhs(xp, af, [a + half * b for a, b in zip(y0, k2, strict=True)], u)
    k4 = _rhs(xp, af, [a + dt * b for a, b in zip(y0, k3, strict=True)], u)
    sixth = dt / 6.0
    n, e, d, v, gamma, heading, roll, pitch = [
        a + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        for a, b1, b2, b3, b4 in zip(y0, k1, k2, k3, k4, strict=True)
    ]
    gamma = xp.clip(gamma, -GAMMA_GUARD_RAD, GAMMA_GUARD_RAD)
    v = xp.maximum(v, 0.0)
    heading = wrap_angle_rad(heading)
    hit = d >= 0.0
    new: Sequence[Any] = (n, e, d, v, gamma, heading, roll, pitch)
    if xp.any(hit):
        # On contact the aircraft is put on the ground and stops; the rest stays as it was hit.
        new = (n, e, xp.where(hit, 0.0 * d, d), xp.where(hit, 0.0 * v, v), *new[4:])
    if xp.any(crashed):
        # A state that was already crashed does not move at all.
        new = [xp.where(crashed, old, cur) for old, cur in zip(y, new, strict=True)]
    return tuple(new), xp.where(crashed, crashed, hit)


def _check_dt(dt_s: float) -> None:
    if not (isinstance(dt_s, int | float) and math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")


def _as_tuple(s: PlaneState | PlaneStates) -> tuple[Any, ...]:
    return (
        s.north_m, s.east_m, s.down_m, s.airspeed_m_s, s.gamma_rad, s.heading_rad, s.roll_rad,
        s.pitch_rad,
    )  # fmt: skip


# --------------------------------------------------------------------------- public API
def step(state: PlaneState, cmd: AttitudeCommand, airframe: Airframe, dt_s: float) -> PlaneState:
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

    Returns
    -------
    PlaneState
        The state after the step; heading wrapped; ``crashed`` set on ground contact.
    """
    _check_dt(dt_s)
    if state.crashed:
        return state
    y, crashed = _rk4_step(
        ScalarMath,
        airframe,
        _as_tuple(state),
        (cmd.roll_rad, cmd.pitch_rad, cmd.thrust_frac),
        False,
        float(dt_s),
    )
    return PlaneState(*y, crashed=crashed)


def step_batch(
    states: PlaneStates, cmds: AttitudeCommands, airframe: Airframe, dt_s: float
) -> PlaneStates:
    """Advance N aircraft by one RK4 step; the same maths as :func:`step`, element-wise.

    Parameters
    ----------
    states : PlaneStates
        N states as arrays of shape (N,).
    cmds : AttitudeCommands
        N commands as arrays of shape (N,).
    airframe : Airframe
        One airframe shared by every aircraft.
    dt_s : float
        Step length, > 0.

    Returns
    -------
    PlaneStates
        New arrays (the inputs are not modified).
    """
    _check_dt(dt_s)
    if cmds.roll_rad.shape != states.north_m.shape:
        raise ValueError(
            f"{cmds.roll_rad.shape[0]} commands for {states.north_m.shape[0]} aircraft"
        )
    y, crashed = _rk4_step(
        ArrayMath,
        airframe,
        _as_tuple(states),
        (cmds.roll_rad, cmds.pitch_rad, cmds.thrust_frac),
        states.crashed,
        float(dt_s),
    )
    return PlaneStates(*y, crashed=crashed)


def derivatives(state: PlaneState, cmd: AttitudeCommand, airframe: Airframe) -> StateRates:
    """Right-hand side of Eq. 1 (plus the inner loop) at the start of a step.

    Ideal axes (tau = 0) take their clamped command first, exactly as :func:`step` does, so with
    ``Airframe.ideal()`` a command encoding a desired (T, L, φ) yields Eq. 1's accelerations
    for that (T, L, φ).
    """
    y, u = _prepare(
        ScalarMath, airframe, _as_tuple(state), (cmd.roll_rad, cmd.pitch_rad, cmd.thrust_frac)
    )
    return StateRates(*_rhs(ScalarMath, airframe, y, u))


def velocity_ned_m_s(state: PlaneState | PlaneStates) -> tuple[Any, Any, Any]:
    """Inertial velocity (north, east, down) in m/s; floats or (N,) arrays."""
    xp = math_for(state.airspeed_m_s)
    horizontal = state.airspeed_m_s * xp.cos(state.gamma_rad)
    return (
        horizontal * xp.cos(state.heading_rad),
        horizontal * xp.sin(state.heading_rad),
        -state.airspeed_m_s * xp.sin(state.gamma_rad),
    )


def angle_of_attack_rad(state: PlaneState | PlaneStates) -> Any:
    """Angle of attack α = θ − γ (no wind)."""
    return state.pitch_rad - state.gamma_rad


def load_factor(state: PlaneState | PlaneStates, airframe: Airframe) -> Any:
    """Load factor n = |L|/(m g) at the state's airspeed and attitude, every clamp applied."""
    xp = math_for(state.airspeed_m_s)
    lift, _ = aerodynamic_forces_n(airframe, state.airspeed_m_s, angle_of_attack_rad(state), xp)
    return abs(lift) / (airframe.mass_kg * airframe.g_m_s2)


def specific_energy_j_kg(state: PlaneState | PlaneStates, airframe: Airframe) -> Any:
    """Specific total energy e = V²/2 + g h (h = −down) in J/kg; ė = (T − D) V/m by Eq. 1."""
    return 0.5 * state.airspeed_m_s * state.airspeed_m_s - airframe.g_m_s2 * state.down_m
