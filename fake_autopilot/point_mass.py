"""The compiled point-mass model: Eq. 1 with the inner attitude loop, RK4, on plain floats.

Plain numba functions (``@njit``) of the model that :mod:`fake_autopilot.dynamics` describes
and wraps: the force model, the right-hand side, one RK4 step with the post-step rules and the
fleet loop that advances N aircraft held in an (N, 9) array through several steps per call.
The airframe enters as one :class:`ModelConstants` record with named fields, built in one place
(:func:`model_constants`) from the :class:`~fake_autopilot.airframe.Airframe` dataclass.

Every function a cached entry point calls lives in this module: numba invalidates an on-disk
cache when the source file of the cached function changes, so an edit anywhere in the model
recompiles it. Compiled code keeps IEEE semantics (no fast-math, no fused multiply-adds; the
transcendental functions are the C library's, as Python's), so it gives the floats the same
functions give interpreted on Python floats, which is what runs with ``NUMBA_DISABLE_JIT=1``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numba
import numpy as np
from numba import types

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from fake_autopilot.airframe import Airframe

__all__ = [
    "AIRSPEED_GUARD_M_S",
    "COS_GAMMA_GUARD",
    "GAMMA_GUARD_RAD",
    "ModelConstants",
    "advance_rows",
    "advance_state",
    "constants_of",
    "forces_n",
    "lift_array_n",
    "model_constants",
    "state_rates",
    "wrap_angle",
]

#: Floor of V in the 1/V denominators (m/s); far below any flyable airspeed.
AIRSPEED_GUARD_M_S = 1.0
#: Floor of cos γ in the 1/cos γ denominator of ψ̇.
COS_GAMMA_GUARD = 0.05
#: |γ| is kept below this after each step (rad) so the point-mass model stays defined.
GAMMA_GUARD_RAD = 1.5

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi


class ModelConstants(NamedTuple):
    """What the compiled model reads of an airframe (SI units, radians)."""

    half_rho_s_kg_m: float  # ½ ρ S: q̄ S = half_rho_s V²
    cl0: float
    cl_alpha_per_rad: float
    cl_max: float
    lift_max_n: float  # n_max m g, the load-factor limit on |L|
    cd0: float
    cd_k: float
    mass_kg: float
    g_m_s2: float
    weight_n: float
    bank_max_rad: float
    thrust_max_n: float
    roll_tau_s: float
    roll_rate_max_rad_s: float
    pitch_tau_s: float
    pitch_rate_max_rad_s: float


def model_constants(af: Airframe) -> ModelConstants:
    """The record of ``af``; products formed in the order the force model would form them."""
    return ModelConstants(
        half_rho_s_kg_m=0.5 * af.air_density_kg_m3 * af.wing_area_m2,
        cl0=af.cl0,
        cl_alpha_per_rad=af.cl_alpha_per_rad,
        cl_max=af.cl_max,
        lift_max_n=af.load_factor_max * af.mass_kg * af.g_m_s2,
        cd0=af.cd0,
        cd_k=af.cd_k,
        mass_kg=af.mass_kg,
        g_m_s2=af.g_m_s2,
        weight_n=af.mass_kg * af.g_m_s2,
        bank_max_rad=af.bank_max_rad,
        thrust_max_n=af.thrust_max_n,
        roll_tau_s=af.roll_tau_s,
        roll_rate_max_rad_s=af.roll_rate_max_rad_s,
        pitch_tau_s=af.pitch_tau_s,
        pitch_rate_max_rad_s=af.pitch_rate_max_rad_s,
    )


_BY_AIRFRAME: dict[int, tuple[Airframe, ModelConstants]] = {}
#: More distinct airframes than this and the memo of :func:`constants_of` starts afresh.
_MEMO_SIZE = 64


def constants_of(af: Airframe) -> ModelConstants:
    """:func:`model_constants` of ``af``, built once per airframe object (it is frozen)."""
    memo = _BY_AIRFRAME.get(id(af))
    if memo is not None and memo[0] is af:
        return memo[1]
    if len(_BY_AIRFRAME) >= _MEMO_SIZE:
        _BY_AIRFRAME.clear()
    constants = model_constants(af)
    _BY_AIRFRAME[id(af)] = (af, constants)
    return constants


# --------------------------------------------------------------------------- signatures
_F = types.float64
_C = numba.typeof(ModelConstants(*([0.0] * len(ModelConstants._fields))))
_ARRAY_2D = types.float64[:, :]


def _entry(*signature: object) -> numba.core.dispatcher.Dispatcher:
    """Compile for one explicit signature (arguments are converted to it), cached on disk."""
    return numba.njit(*signature, cache=True)  # type: ignore[no-any-return]


_helper = numba.njit(cache=True)


# --------------------------------------------------------------------------- the model
@_helper
def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@_helper
def _maximum(a: float, b: float) -> float:
    return a if a > b else b


@_entry(types.UniTuple(_F, 2)(_C, _F, _F))
def forces_n(c: ModelConstants, airspeed_m_s: float, alpha_rad: float) -> tuple[float, float]:
    """Lift and drag (N): C_L = C_L0 + C_Lα α clipped to ±C_Lmax, then to the C_L that keeps
    |L| ≤ n_max m g (an α limiter, so the drag is that of the C_L flown); L = q̄ S C_L,
    D = q̄ S (C_D0 + k C_L²)."""
    qs = c.half_rho_s_kg_m * airspeed_m_s * airspeed_m_s
    cl = _clip(c.cl0 + c.cl_alpha_per_rad * alpha_rad, -c.cl_max, c.cl_max)
    cl_load = c.lift_max_n / _maximum(qs, 1e-12)
    cl = _clip(cl, -cl_load, cl_load)
    return qs * cl, qs * (c.cd0 + c.cd_k * cl * cl)


@_entry(_F(_F))
def wrap_angle(angle_rad: float) -> float:
    """Angle wrapped to [−π, π)."""
    return angle_rad - _TWO_PI * math.floor((angle_rad + _PI) / _TWO_PI)


@_helper
def _prepare(
    c: ModelConstants,
    roll: float,
    pitch: float,
    cmd_roll: float,
    cmd_pitch: float,
    cmd_thrust: float,
) -> tuple[float, float, float, float, float]:
    """Clamp the command; an ideal axis (τ = 0) takes its command now.

    Returns (φ, θ, φ_cmd, θ_cmd, T) with T in newtons.
    """
    roll_cmd = _clip(cmd_roll, -c.bank_max_rad, c.bank_max_rad)
    pitch_cmd = _clip(cmd_pitch, -_HALF_PI, _HALF_PI)
    thrust = _clip(cmd_thrust, 0.0, 1.0) * c.thrust_max_n
    if c.roll_tau_s == 0.0:
        roll = roll_cmd + 0.0 * roll
    if c.pitch_tau_s == 0.0:
        pitch = pitch_cmd + 0.0 * pitch
    return roll, pitch, roll_cmd, pitch_cmd, thrust


@_helper
def _rates(
    c: ModelConstants,
    v: float,
    gamma: float,
    heading: float,
    roll: float,
    pitch: float,
    roll_cmd: float,
    pitch_cmd: float,
    thrust: float,
) -> tuple[float, float, float, float, float, float, float, float]:
    """Right-hand side of Eq. 1 plus the inner loop: (ṅ, ė, ḋ, V̇, γ̇, ψ̇, φ̇, θ̇).

    Roll and pitch follow first-order lags with rate limits; an ideal axis has rate 0.
    """
    m = c.mass_kg
    sin_g = math.sin(gamma)
    cos_g = math.cos(gamma)
    lift, drag = forces_n(c, v, pitch - gamma)
    v_den = _maximum(v, AIRSPEED_GUARD_M_S)
    horizontal = v * cos_g
    roll_error = roll_cmd - roll
    pitch_error = pitch_cmd - pitch
    return (
        horizontal * math.cos(heading),
        horizontal * math.sin(heading),
        -v * sin_g,
        (thrust - drag) / m - c.g_m_s2 * sin_g,
        (lift * math.cos(roll) - c.weight_n * cos_g) / (m * v_den),
        lift * math.sin(roll) / (m * v_den * _maximum(cos_g, COS_GAMMA_GUARD)),
        _clip(roll_error / c.roll_tau_s, -c.roll_rate_max_rad_s, c.roll_rate_max_rad_s)
        if c.roll_tau_s != 0.0
        else 0.0 * roll_error,
        _clip(pitch_error / c.pitch_tau_s, -c.pitch_rate_max_rad_s, c.pitch_rate_max_rad_s)
        if c.pitch_tau_s != 0.0
        else 0.0 * pitch_error,
    )


_STATE_TUPLE = types.Tuple((_F, _F, _F, _F, _F, _F, _F, _F, types.boolean))


@_entry(_STATE_TUPLE(_C, *([_F] * 11), types.boolean, _F, _F, _F, _F))
def advance_state(
    c: ModelConstants,
    n: float,
    e: float,
    d: float,
    v: float,
    gamma: float,
    heading: float,
    roll: float,
    pitch: float,
    cmd_roll: float,
    cmd_pitch: float,
    cmd_thrust: float,
    crashed: bool,
    dt: float,
    wind_n: float,
    wind_e: float,
    wind_d: float,
) -> tuple[float, float, float, float, float, float, float, float, bool]:
    """One RK4 step plus the post-step rules; returns (n, e, d, V, γ, ψ, φ, θ, crashed).

    V, γ and ψ are relative to the air mass, which moves at the wind (``wind_n``, ``wind_e``,
    ``wind_d``, NED, m/s) held over the step: the position moves by the air-relative velocity
    integrated by RK4 plus ``dt`` times the wind (exact for a wind constant over the step, since
    the position rates are linear in it). A zero wind adds nothing, so still air gives the
    floats of the air-relative model alone.
    """
    if crashed:  # a state that was already crashed does not move at all
        return n, e, d, v, gamma, heading, roll, pitch, crashed
    roll0, pitch0, roll_cmd, pitch_cmd, thrust = _prepare(
        c, roll, pitch, cmd_roll, cmd_pitch, cmd_thrust
    )
    half = 0.5 * dt
    n1, e1, d1, v1, g1, h1, r1, p1 = _rates(
        c, v, gamma, heading, roll0, pitch0, roll_cmd, pitch_cmd, thrust
    )
    n2, e2, d2, v2, g2, h2, r2, p2 = _rates(
        c, v + half * v1, gamma + half * g1, heading + half * h1, roll0 + half * r1,
        pitch0 + half * p1, roll_cmd, pitch_cmd, thrust,
    )  # fmt: skip
    n3, e3, d3, v3, g3, h3, r3, p3 = _rates(
        c, v + half * v2, gamma + half * g2, heading + half * h2, roll0 + half * r2,
        pitch0 + half * p2, roll_cmd, pitch_cmd, thrust,
    )  # fmt: skip
    n4, e4, d4, v4, g4, h4, r4, p4 = _rates(
        c, v + dt * v3, gamma + dt * g3, heading + dt * h3, roll0 + dt * r3,
        pitch0 + dt * p3, roll_cmd, pitch_cmd, thrust,
    )  # fmt: skip
    sixth = dt / 6.0
    new_n = n + sixth * (n1 + 2.0 * n2 + 2.0 * n3 + n4)
    new_e = e + sixth * (e1 + 2.0 * e2 + 2.0 * e3 + e4)
    new_d = d + sixth * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
    if wind_n != 0.0 or wind_e != 0.0 or wind_d != 0.0:
        new_n = new_n + dt * wind_n
        new_e = new_e + dt * wind_e
        new_d = new_d + dt * wind_d
    new_v = _maximum(v + sixth * (v1 + 2.0 * v2 + 2.0 * v3 + v4), 0.0)
    new_gamma = _clip(
        gamma + sixth * (g1 + 2.0 * g2 + 2.0 * g3 + g4), -GAMMA_GUARD_RAD, GAMMA_GUARD_RAD
    )
    new_heading = wrap_angle(heading + sixth * (h1 + 2.0 * h2 + 2.0 * h3 + h4))
    new_roll = roll0 + sixth * (r1 + 2.0 * r2 + 2.0 * r3 + r4)
    new_pitch = pitch0 + sixth * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
    hit = new_d >= 0.0
    if hit:  # on contact the aircraft is put on the ground and stops; the rest stays as hit
        new_d = 0.0 * new_d
        new_v = 0.0 * new_v
    return new_n, new_e, new_d, new_v, new_gamma, new_heading, new_roll, new_pitch, hit


@_entry(types.UniTuple(_F, 8)(_C, *([_F] * 8)))
def state_rates(
    c: ModelConstants,
    v: float,
    gamma: float,
    heading: float,
    roll: float,
    pitch: float,
    cmd_roll: float,
    cmd_pitch: float,
    cmd_thrust: float,
) -> tuple[float, float, float, float, float, float, float, float]:
    """The right-hand side at a state, the command prepared as a step prepares it."""
    roll0, pitch0, roll_cmd, pitch_cmd, thrust = _prepare(
        c, roll, pitch, cmd_roll, cmd_pitch, cmd_thrust
    )
    return _rates(c, v, gamma, heading, roll0, pitch0, roll_cmd, pitch_cmd, thrust)


_ARRAY_3D = types.float64[:, :, :]


@_entry(
    types.int64(
        _C, _ARRAY_2D, _ARRAY_2D, _F, types.int64, _ARRAY_2D, _ARRAY_3D, _ARRAY_2D, _ARRAY_3D
    )
)
def advance_rows(
    c: ModelConstants,
    states: NDArray[np.float64],
    cmds: NDArray[np.float64],
    dt: float,
    substeps: int,
    out: NDArray[np.float64],
    track: NDArray[np.float64],
    velocity: NDArray[np.float64],
    wind: NDArray[np.float64],
) -> int:
    """Advance each row of ``states`` (N, 9) by ``substeps`` steps into ``out``.

    The rows of ``cmds`` (N, 3) are held over the steps; ``wind[step, aircraft]`` (NED, m/s) is
    the wind of each step unless ``wind`` is empty (still air). The position after each step
    goes to ``track[step, aircraft]`` unless ``track`` is empty, the air-relative velocity after
    the last (the kinematic rows of the right-hand side) to ``velocity[aircraft]`` unless
    ``velocity`` is empty. A row is read whole before its output is written, so ``out`` may be
    ``states``.
    Returns 0, or i + 1 when row i of the input is invalid (not finite, V < 0, crashed flag
    other than 0 or 1), or −(i + 1) when its result left the finite range; the rows before i
    are done then. ``x − x`` is 0 for a finite float and NaN otherwise, so one sum tests them
    all.
    """
    record = track.shape[0] != 0
    kinematics = velocity.shape[0] != 0
    windy = wind.shape[0] != 0
    wind_n = wind_e = wind_d = 0.0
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
            if windy:
                wind_n, wind_e, wind_d = wind[k, i, 0], wind[k, i, 1], wind[k, i, 2]
            n, e, d, v, gamma, heading, roll, pitch, crashed = advance_state(
                c, n, e, d, v, gamma, heading, roll, pitch, cmd_roll, cmd_pitch,
                cmd_thrust, crashed, dt, wind_n, wind_e, wind_d,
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


@_entry(types.float64[:](_C, types.float64[:], types.float64[:]))
def lift_array_n(
    c: ModelConstants, airspeed_m_s: NDArray[np.float64], alpha_rad: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Lift (N) of :func:`forces_n` for each (V, α) pair of two equally long arrays."""
    lift = np.empty(airspeed_m_s.shape[0])
    for i in range(airspeed_m_s.shape[0]):
        lift[i] = forces_n(c, airspeed_m_s[i], alpha_rad[i])[0]
    return lift
