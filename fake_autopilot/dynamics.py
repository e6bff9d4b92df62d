"""Point-mass fixed-wing dynamics with an inner attitude loop, in local NED (pure).

The model is the corrected paper Eq. 1 (γ̇ carries the 1/V the printed equation lacks; see
docs/paper_reproduction.md), written in NED (x north, y east, z down; heading from north
clockwise; roll positive right wing down)::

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
(and the force model, `fake_autopilot.airframe.force_model`) are written once against a tiny math
namespace whose functions are bound as closure locals (:class:`_Model`), used with `math` on plain
floats for one aircraft (:func:`step`) and with `numpy` for N aircraft held as struct-of-arrays
(:func:`step_batch`). The scalar path carries no per-stage tuples or dataclasses, and the states
it creates skip ``PlaneState``'s validation (a valid state and a finite result need none); states
built from outside are validated as before. Below roughly 20–30 aircraft the scalar path is
faster (see docs/benchmarks.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fake_autopilot.airframe import (
    AeroConstants,
    Airframe,
    ArrayMath,
    ScalarMath,
    aero_constants,
    aerodynamic_forces_n,
    force_model,
    math_for,
)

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
#: What the integrator reads of an airframe, as one flat tuple (see :func:`_constants`).
_Constants = tuple[AeroConstants, float, float, float, float, float, float, float, float, float]


def _constants(af: Airframe) -> _Constants:
    """(aero constants, m, g, m g, φ_max, T_max, τ_φ, φ̇_max, τ_θ, θ̇_max) of ``af``."""
    return (
        aero_constants(af),
        af.mass_kg,
        af.g_m_s2,
        af.mass_kg * af.g_m_s2,
        af.bank_max_rad,
        af.thrust_max_n,
        af.roll_tau_s,
        af.roll_rate_max_rad_s,
        af.pitch_tau_s,
        af.pitch_rate_max_rad_s,
    )


class _Model:
    """The model's maths (Eq. 1, the inner loop, RK4 and the post-step rules), written once.

    ``_Model(xp)`` binds the namespace's functions (and the force model built on them) as
    closure locals, so the same source runs on plain floats with :mod:`math` at the cost of a few
    float operations per term, and element-wise on NumPy arrays. The attitude enters as the five
    variables the right-hand side depends on (V, γ, ψ, φ, θ): the position feeds nothing back.
    """

    __slots__ = ("advance", "rates", "wrap")

    def __init__(self, xp: type[ScalarMath] | type[ArrayMath]) -> None:
        sin, cos, floor = xp.sin, xp.cos, xp.floor
        clip, maximum, where, any_ = xp.clip, xp.maximum, xp.where, xp.any
        forces = force_model(xp)
        pi, two_pi = math.pi, _TWO_PI
        half_pi = 0.5 * math.pi

        def wrap(angle: Any) -> Any:
            """Angle wrapped to [−π, π)."""
            return angle - two_pi * floor((angle + pi) / two_pi)

        def prepare(
            c: _Constants, roll: Any, pitch: Any, cmd_roll: Any, cmd_pitch: Any, cmd_thrust: Any
        ) -> tuple[Any, Any, Any, Any, Any]:
            """Clamp the command; an ideal axis (τ = 0) takes its command now.

            Returns (φ, θ, φ_cmd, θ_cmd, T) with T in newtons.
            """
            bank_max, thrust_max, roll_tau, pitch_tau = c[4], c[5], c[6], c[8]
            roll_cmd = clip(cmd_roll, -bank_max, bank_max)
            pitch_cmd = clip(cmd_pitch, -half_pi, half_pi)
            thrust = clip(cmd_thrust, 0.0, 1.0) * thrust_max
            if roll_tau == 0.0:
                roll = roll_cmd + 0.0 * roll
            if pitch_tau == 0.0:
                pitch = pitch_cmd + 0.0 * pitch
            return roll, pitch, roll_cmd, pitch_cmd, thrust

        def rates(
            c: _Constants,
            v: Any,
            gamma: Any,
            heading: Any,
            roll: Any,
            pitch: Any,
            roll_cmd: Any,
            pitch_cmd: Any,
            thrust: Any,
        ) -> tuple[Any, ...]:
            """Right-hand side of Eq. 1 plus the inner loop: (ṅ, ė, ḋ, V̇, γ̇, ψ̇, φ̇, θ̇).

            Roll and pitch follow first-order lags with rate limits; an ideal axis has rate 0.
            """
            aero, m, g, mg, _, _, roll_tau, roll_rate_max, pitch_tau, pitch_rate_max = c
            sin_g = sin(gamma)
            cos_g = cos(gamma)
            lift, drag = forces(aero, v, pitch - gamma)
            v_den = maximum(v, AIRSPEED_GUARD_M_S)
            horizontal = v * cos_g
            roll_error = roll_cmd - roll
            pitch_error = pitch_cmd - pitch
            return (
                horizontal * cos(heading),
                horizontal * sin(heading),
                -v * sin_g,
                (thrust - drag) / m - g * sin_g,
                (lift * cos(roll) - mg * cos_g) / (m * v_den),
                lift * sin(roll) / (m * v_den * maximum(cos_g, COS_GAMMA_GUARD)),
                clip(roll_error / roll_tau, -roll_rate_max, roll_rate_max)
                if roll_tau != 0.0
                else 0.0 * roll_error,
                clip(pitch_error / pitch_tau, -pitch_rate_max, pitch_rate_max)
                if pitch_tau != 0.0
                else 0.0 * pitch_error,
            )

        def advance(
            c: _Constants,
            n: Any,
            e: Any,
            d: Any,
            v: Any,
            gamma: Any,
            heading: Any,
            roll: Any,
            pitch: Any,
            cmd_roll: Any,
            cmd_pitch: Any,
            cmd_thrust: Any,
            crashed: Any,
            dt: float,
        ) -> tuple[Any, ...]:
            """One RK4 step plus the post-step rules; returns (n, e, d, V, γ, ψ, φ, θ, crashed)."""
            roll0, pitch0, roll_cmd, pitch_cmd, thrust = prepare(
                c, roll, pitch, cmd_roll, cmd_pitch, cmd_thrust
            )
            half = 0.5 * dt
            n1, e1, d1, v1, g1, h1, r1, p1 = rates(
                c, v, gamma, heading, roll0, pitch0, roll_cmd, pitch_cmd, thrust
            )
            n2, e2, d2, v2, g2, h2, r2, p2 = rates(
                c, v + half * v1, gamma + half * g1, heading + half * h1, roll0 + half * r1,
                pitch0 + half * p1, roll_cmd, pitch_cmd, thrust,
            )  # fmt: skip
            n3, e3, d3, v3, g3, h3, r3, p3 = rates(
                c, v + half * v2, gamma + half * g2, heading + half * h2, roll0 + half * r2,
                pitch0 + half * p2, roll_cmd, pitch_cmd, thrust,
            )  # fmt: skip
            n4, e4, d4, v4, g4, h4, r4, p4 = rates(
                c, v + dt * v3, gamma + dt * g3, heading + dt * h3, roll0 + dt * r3,
                pitch0 + dt * p3, roll_cmd, pitch_cmd, thrust,
            )  # fmt: skip
            sixth = dt / 6.0
            new_n = n + sixth * (n1 + 2.0 * n2 + 2.0 * n3 + n4)
            new_e = e + sixth * (e1 + 2.0 * e2 + 2.0 * e3 + e4)
            new_d = d + sixth * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
            new_v = maximum(v + sixth * (v1 + 2.0 * v2 + 2.0 * v3 + v4), 0.0)
            new_gamma = clip(
                gamma + sixth * (g1 + 2.0 * g2 + 2.0 * g3 + g4), -GAMMA_GUARD_RAD, GAMMA_GUARD_RAD
            )
            new_heading = wrap(heading + sixth * (h1 + 2.0 * h2 + 2.0 * h3 + h4))
            new_roll = roll0 + sixth * (r1 + 2.0 * r2 + 2.0 * r3 + r4)
            new_pitch = pitch0 + sixth * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
            hit = new_d >= 0.0
            if any_(hit):
                # On contact the aircraft is put on the ground and stops; the rest stays as hit.
                new_d = where(hit, 0.0 * new_d, new_d)
                new_v = where(hit, 0.0 * new_v, new_v)
            if any_(crashed):
                # A state that was already crashed does not move at all.
                return (
                    where(crashed, n, new_n), where(crashed, e, new_e), where(crashed, d, new_d),
                    where(crashed, v, new_v), where(crashed, gamma, new_gamma),
                    where(crashed, heading, new_heading), where(crashed, roll, new_roll),
                    where(crashed, pitch, new_pitch), where(crashed, crashed, hit),
                )  # fmt: skip
            return new_n, new_e, new_d, new_v, new_gamma, new_heading, new_roll, new_pitch, hit

        def state_rates(
            c: _Constants,
            v: Any,
            gamma: Any,
            heading: Any,
            roll: Any,
            pitch: Any,
            cmd_roll: Any,
            cmd_pitch: Any,
            cmd_thrust: Any,
        ) -> tuple[Any, ...]:
            """The right-hand side at a state, the command prepared as a step prepares it."""
            roll0, pitch0, roll_cmd, pitch_cmd, thrust = prepare(
                c, roll, pitch, cmd_roll, cmd_pitch, cmd_thrust
            )
            return rates(c, v, gamma, heading, roll0, pitch0, roll_cmd, pitch_cmd, thrust)

        self.wrap = wrap
        self.advance = advance
        self.rates = state_rates


_SCALAR = _Model(ScalarMath)
_ARRAY = _Model(ArrayMath)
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


def wrap_angle_rad(angle_rad: Any) -> Any:
    """Wrap an angle (float or array) to [−π, π)."""
    return (_ARRAY if isinstance(angle_rad, np.ndarray) else _SCALAR).wrap(angle_rad)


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
    dt = _check_dt(dt_s)
    if state.crashed:
        return state
    try:
        new = _integrated_state(
            *_SCALAR.advance(
                _constants(airframe),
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
    dt = _check_dt(dt_s)
    if cmds.roll_rad.shape != states.north_m.shape:
        raise ValueError(
            f"{cmds.roll_rad.shape[0]} commands for {states.north_m.shape[0]} aircraft"
        )
    return PlaneStates(
        *_ARRAY.advance(
            _constants(airframe),
            states.north_m,
            states.east_m,
            states.down_m,
            states.airspeed_m_s,
            states.gamma_rad,
            states.heading_rad,
            states.roll_rad,
            states.pitch_rad,
            cmds.roll_rad,
            cmds.pitch_rad,
            cmds.thrust_frac,
            states.crashed,
            dt,
        )
    )


def derivatives(state: PlaneState, cmd: AttitudeCommand, airframe: Airframe) -> StateRates:
    """Right-hand side of Eq. 1 (plus the inner loop) at the start of a step.

    Ideal axes (tau = 0) take their clamped command first, exactly as :func:`step` does, so with
    ``Airframe.ideal()`` a command encoding a desired (T, L, φ) yields Eq. 1's accelerations
    for that (T, L, φ).
    """
    return StateRates(
        *_SCALAR.rates(
            _constants(airframe),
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
