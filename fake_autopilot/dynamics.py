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

The model is written once: the right-hand side, RK4 and the post-step rules (and the force model,
`fake_autopilot.airframe.force_model`) are defined against a tiny math namespace whose functions
are bound as closure locals (:class:`_Model`). Bound to :class:`fake_autopilot.jit.CompiledMath`
they are compiled with numba for plain floats: :func:`step` and :func:`derivatives` for one
aircraft, and :func:`advance_fleet`, one compiled loop that advances N aircraft held in an (N, 9)
array through several steps per call (a whole control period of a formation costs a few
microseconds). Bound to NumPy they run element-wise on struct-of-arrays (:func:`step_batch`).
The compiled code gives the same floats as the model interpreted on Python floats (numba keeps
IEEE semantics: no fast-math, no contraction into fused multiply-adds; the transcendental
functions are the C library's, as Python's), the NumPy path agrees to round-off; with
``NUMBA_DISABLE_JIT=1`` the same code runs interpreted. The states :func:`step` creates skip
``PlaneState``'s validation (a valid state and a finite result need none); states and arrays
built from outside are validated.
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
    aero_constants,
    aerodynamic_forces_n,
    force_model,
    math_for,
)
from fake_autopilot.jit import CompiledMath

__all__ = [
    "COMMAND_COLUMNS",
    "STATE_COLUMNS",
    "AttitudeCommand",
    "AttitudeCommands",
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


_CONSTANTS_TYPE = (
    "Tuple((UniTuple(float64, 7), float64, float64, float64, float64, float64, float64, float64,"
    " float64, float64))"
)
#: Compiled signatures of the entry points (the compiled namespace converts arguments to them).
_ADVANCE_SIGNATURE = (
    f"Tuple((float64, float64, float64, float64, float64, float64, float64, float64, boolean))"
    f"({_CONSTANTS_TYPE}, {', '.join(['float64'] * 11)}, boolean, float64)"
)
_RATES_SIGNATURE = f"UniTuple(float64, 8)({_CONSTANTS_TYPE}, {', '.join(['float64'] * 8)})"
_WRAP_SIGNATURE = "float64(float64)"
_FLEET_SIGNATURE = (
    f"int64({_CONSTANTS_TYPE}, float64[:, :], float64[:, :], float64, int64, float64[:, :],"
    " float64[:, :, :], float64[:, :])"
)


class _Model:
    """The model's maths (Eq. 1, the inner loop, RK4 and the post-step rules), written once.

    ``_Model(xp)`` binds the namespace's functions (and the force model built on them) as
    closure locals and wraps every definition in the namespace's decorators: ``xp.inline`` for
    the helpers, ``xp.entry(signature)`` for what Python calls (``advance``, ``rates``, ``wrap``
    and the fleet loop ``fleet``). With :class:`~fake_autopilot.jit.CompiledMath` the entry
    points are numba-compiled functions on floats; with :class:`ArrayMath` the decorators are
    the identity and the same source runs element-wise on NumPy arrays. The attitude enters as
    the five variables the right-hand side depends on (V, γ, ψ, φ, θ): the position feeds nothing
    back.
    """

    __slots__ = ("advance", "fleet", "rates", "wrap")

    def __init__(self, xp: type[CompiledMath] | type[ArrayMath]) -> None:
        sin, cos, floor = xp.sin, xp.cos, xp.floor
        clip, maximum, where, any_ = xp.clip, xp.maximum, xp.where, xp.any
        inline = xp.inline
        forces = force_model(xp)
        pi, two_pi = math.pi, _TWO_PI
        half_pi = 0.5 * math.pi

        @inline
        def wrap(angle: Any) -> Any:
            """Angle wrapped to [−π, π)."""
            return angle - two_pi * floor((angle + pi) / two_pi)

        @inline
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

        @inline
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

        @inline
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

        @inline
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

        def fleet(
            c: _Constants,
            states: FloatArray,
            cmds: FloatArray,
            dt: float,
            substeps: int,
            out: FloatArray,
            track: FloatArray,
            velocity: FloatArray,
        ) -> int:
            """Advance each row of ``states`` (N, 9) by ``substeps`` steps into ``out``.

            The rows of ``cmds`` (N, 3) are held over the steps; the position after each step
            goes to ``track[step, aircraft]`` unless ``track`` is empty, the inertial velocity
            after the last (the kinematic rows of the right-hand side) to ``velocity[aircraft]``
            unless ``velocity`` is empty. A row is read whole before its output is written, so
            ``out`` may be ``states``. Returns 0, or i + 1 when row i of the input is invalid
            (not finite, V < 0, crashed flag other than 0 or 1), or −(i + 1) when its result
            left the finite range; the rows before i are done then. ``x − x`` is 0 for a finite
            float and NaN otherwise, so one sum tests them all.
            """
            record = track.shape[0] != 0
            kinematics = velocity.shape[0] != 0
            for i in range(states.shape[0]):
                n, e, d, v = states[i, 0], states[i, 1], states[i, 2], states[i, 3]
                gamma, heading, roll, pitch = states[i, 4], states[i, 5], states[i, 6], states[i, 7]
                flag = states[i, 8]
                cmd_roll, cmd_pitch, cmd_thrust = cmds[i, 0], cmds[i, 1], cmds[i, 2]
                if not (
                    (n - n) + (e - e) + (d - d) + (v - v) + (gamma - gamma) + (heading - heading)
                    + (roll - roll) + (pitch - pitch) + (cmd_roll - cmd_roll)
                    + (cmd_pitch - cmd_pitch) + (cmd_thrust - cmd_thrust) == 0.0
                    and v >= 0.0
                    and (flag == 0.0 or flag == 1.0)
                ):  # fmt: skip
                    return i + 1
                crashed = flag == 1.0
                for k in range(substeps):
                    n, e, d, v, gamma, heading, roll, pitch, crashed = advance(
                        c, n, e, d, v, gamma, heading, roll, pitch, cmd_roll, cmd_pitch,
                        cmd_thrust, crashed, dt,
                    )  # fmt: skip
                    if record:
                        track[k, i, 0] = n
                        track[k, i, 1] = e
                        track[k, i, 2] = d
                if (n - n) + (e - e) + (d - d) + (v - v) + (gamma - gamma) + (heading - heading) + (
                    roll - roll
                ) + (pitch - pitch) != 0.0:
                    return -(i + 1)
                out[i, 0], out[i, 1], out[i, 2], out[i, 3] = n, e, d, v
                out[i, 4], out[i, 5], out[i, 6], out[i, 7] = gamma, heading, roll, pitch
                out[i, 8] = 1.0 if crashed else 0.0
                if kinematics:
                    velocity[i, 0], velocity[i, 1], velocity[i, 2] = state_rates(
                        c, v, gamma, heading, roll, pitch, cmd_roll, cmd_pitch, cmd_thrust
                    )[:3]
            return 0

        entry = xp.entry
        self.wrap = entry(_WRAP_SIGNATURE)(wrap)
        self.advance = entry(_ADVANCE_SIGNATURE)(advance)
        self.rates = entry(_RATES_SIGNATURE)(state_rates)
        self.fleet = entry(_FLEET_SIGNATURE)(fleet)


_COMPILED = _Model(CompiledMath)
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
    return (_ARRAY if isinstance(angle_rad, np.ndarray) else _COMPILED).wrap(angle_rad)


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
            *_COMPILED.advance(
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


#: Columns of a fleet state array (:func:`advance_fleet`): the :class:`PlaneState` fields in
#: order, ``crashed`` as 0.0 or 1.0.
STATE_COLUMNS: tuple[str, ...] = (*_FLOAT_STATE_FIELDS, "crashed")
#: Columns of a fleet command array: the :class:`AttitudeCommand` fields in order.
COMMAND_COLUMNS = ("roll_rad", "pitch_rad", "thrust_frac")
_NO_TRACK = np.empty((0, 0, 3))
_NO_VELOCITY = np.empty((0, 3))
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
    states: Any, cmds: Any, substeps: Any, out: Any, track: Any, velocity: Any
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
        Filled with every aircraft's inertial NED velocity after the last step, the same
        floats as :func:`velocity_ned_m_s` of the new state.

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
            and type(substeps) is int
            and substeps >= 1
        )
    except (AttributeError, IndexError, TypeError):
        shapes_ok = False
    if not shapes_ok:
        _check_fleet_arguments(states, cmds, substeps, out, track, velocity)
    try:
        status = _COMPILED.fleet(
            _constants(airframe), states, cmds, dt, substeps, out, track, velocity
        )
    except TypeError:  # no compiled signature matches: an argument of the wrong type
        _check_fleet_arguments(states, cmds, substeps, out, track, velocity)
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
        *_COMPILED.rates(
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
