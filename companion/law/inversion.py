"""From a virtual acceleration μ to thrust, lift and bank (paper Eq. 3), inside the envelope.

The corrected point-mass model (paper Eq. 1 with the 1/V on γ̇) reads, with
the orthonormal flight-path basis

    ê_V = (cγ cψ, cγ sψ, sγ),  ê_γ = (−sγ cψ, −sγ sψ, cγ),  ê_ψ = (−sψ, cψ, 0),

    p̈ + g ẑ = ((T − D)/m) ê_V + (L/m)(cos φ ê_γ + sin φ ê_ψ).

Projecting a = μ + g ẑ on the three unit vectors gives the three lines of Eq. 3:

    T   = m (a·ê_V) + D                 (= m[(μ_z+g) sγ + (μ_x cψ + μ_y sψ) cγ] + D)
    den = a·ê_γ = (μ_z+g) cγ − (μ_x cψ + μ_y sψ) sγ
    num = a·ê_ψ = μ_y cψ − μ_x sψ
    φ   = atan2(num, den),   L = m·hypot(num, den)

The printed ``δ = tan⁻¹(num/den)``, ``L = m·den/cos δ`` gives L < 0 whenever den < 0 and is
singular at cos δ = 0; atan2/hypot is the same inverse with L ≥ 0 always.

The flight envelope is enforced on the three components of a, not on T, L, φ after
the fact, so that whatever is clipped is reported as lost acceleration (anti-windup input):

* flight-path barrier: V γ̇ = den − g cγ is bounded so that |γ| returns inside γ_max;
* lift: den ≥ n_min g (never ask for negative lift or an inverted bank), L ≤ min(n_max m g,
  q̄ S C_Lmax) (load factor and stall), |φ| ≤ φ_max; den has priority over num (height first);
* speed barrier: V̇ = a·ê_V − g sγ ∈ [−k (V − V_floor), k (V_max − V)] with V_floor above the
  banked stall speed;
* thrust: T ∈ [0, T_max] wins over the speed barrier (it is the physical limit).

The commanded (T, L, φ) becomes a ``SET_ATTITUDE_TARGET`` through the lift curve: C_L = L/(q̄ S),
α = (C_L − C_L0)/C_Lα, pitch = γ + α, roll_ned = −φ, thrust = T/T_max (docs/architecture.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion.law.elementwise import ArrayMath
from companion.law.flat import EnvelopeConstants, envelope_constants
from companion.law.params import Envelope

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "AttitudeSetpoints",
    "EnvelopeResult",
    "FlightPathBasis",
    "attitude_setpoints",
    "basis_components",
    "drag_n",
    "envelope_components",
    "eq3_controls",
    "flight_path_basis",
    "invert_within_envelope",
    "setpoint_components",
]

_SPEED_EPS_M_S = 1e-6


@dataclass(frozen=True, slots=True)
class FlightPathBasis:
    """Speed, flight-path angle and the orthonormal basis (ê_V, ê_γ, ê_ψ) of N velocities (ENU).

    Attributes
    ----------
    speed_m_s : ndarray, [N]
    gamma_rad : ndarray, [N]
        Flight-path angle (the paper's α_n).
    frame : ndarray, [N, 3, 3]
        Rows ê_V, ê_γ, ê_ψ of each aircraft; ``frame @ a`` gives the three projections of
        Eq. 3 in one product.
    degenerate : ndarray of bool, [N]
        Speed below 1e-6 m/s: the basis was taken from the fallback direction.
    """

    speed_m_s: FloatArray
    gamma_rad: FloatArray
    frame: FloatArray
    degenerate: BoolArray

    @property
    def e_v(self) -> FloatArray:
        """ê_V, [N, 3]."""
        return self.frame[:, 0]

    @property
    def e_gamma(self) -> FloatArray:
        """ê_γ, [N, 3]."""
        return self.frame[:, 1]

    @property
    def e_psi(self) -> FloatArray:
        """ê_ψ, [N, 3]."""
        return self.frame[:, 2]


def flight_path_basis(
    vel_m_s: FloatArray, fallback_dir: FloatArray | None = None
) -> FlightPathBasis:
    """Flight-path basis of ENU velocities.

    cos γ = v_h/V, sin γ = v_z/V, cos ψ = v_x/v_h, sin ψ = v_y/v_h (v_h the horizontal speed);
    a vertical velocity takes ψ = 0.

    Parameters
    ----------
    vel_m_s : ndarray, [N, 3]
        Velocities, ENU (air-relative; the law assumes no wind).
    fallback_dir : ndarray, [N, 3] or [3], optional
        Direction used where the speed is (almost) zero; +x when omitted.

    Returns
    -------
    FlightPathBasis
    """
    vel = np.asarray(vel_m_s, dtype=np.float64)
    fb = _unit_fallback(fallback_dir)
    parts = basis_components(ArrayMath, vel[:, 0], vel[:, 1], vel[:, 2], *fb)
    return _basis(parts)


def _unit_fallback(fallback_dir: FloatArray | None) -> tuple[Any, Any, Any]:
    """Components of the unit fallback direction (floats for one [3] vector, else columns)."""
    if fallback_dir is None:
        return 1.0, 0.0, 0.0
    fb = np.asarray(fallback_dir, dtype=np.float64)
    fb = fb / np.linalg.norm(fb, axis=-1, keepdims=True)
    if fb.ndim == 1:
        return float(fb[0]), float(fb[1]), float(fb[2])
    return fb[..., 0], fb[..., 1], fb[..., 2]


BasisParts = tuple[Any, Any, Any, Any, Any, Any, Any]
"""(V, γ, cos γ, sin γ, cos ψ, sin ψ, degenerate) of :func:`basis_components`."""


def basis_components(
    xp: Any, vx: Any, vy: Any, vz: Any, fbx: Any, fby: Any, fbz: Any
) -> BasisParts:
    """Speed, flight-path angle and the angles' cosines and sines of velocity components.

    ``xp`` is :class:`~companion.law.elementwise.ScalarMath` (floats) or
    :class:`~companion.law.elementwise.ArrayMath` ([N] columns); (fbx, fby, fbz) is the unit
    direction used where the speed is below 1e-6 m/s (see :func:`flight_path_basis`).
    """
    speed = xp.sqrt(vx * vx + vy * vy + vz * vz)
    degenerate = speed < _SPEED_EPS_M_S
    dx, dy, dz, norm = vx, vy, vz, speed
    if xp.any(degenerate):
        dx = xp.where(degenerate, fbx, vx)
        dy = xp.where(degenerate, fby, vy)
        dz = xp.where(degenerate, fbz, vz)
        norm = xp.where(degenerate, 1.0, speed)
    horiz = xp.hypot(dx, dy)
    flat = horiz > 0.0
    safe_h = xp.where(flat, horiz, 1.0)
    cp = xp.where(flat, dx / safe_h, 1.0)
    sp = xp.where(flat, dy / safe_h, 0.0)
    return speed, xp.arctan2(dz, horiz), horiz / norm, dz / norm, cp, sp, degenerate


def _basis(parts: BasisParts) -> FlightPathBasis:
    """The :class:`FlightPathBasis` of :func:`basis_components` on [N] columns."""
    speed, gamma, cg, sg, cp, sp, degenerate = parts
    frame = np.empty((speed.shape[0], 3, 3))
    frame[:, 0, 0] = cg * cp
    frame[:, 0, 1] = cg * sp
    frame[:, 0, 2] = sg
    frame[:, 1, 0] = -sg * cp
    frame[:, 1, 1] = -sg * sp
    frame[:, 1, 2] = cg
    frame[:, 2, 0] = -sp
    frame[:, 2, 1] = cp
    frame[:, 2, 2] = 0.0
    return FlightPathBasis(speed, gamma, frame, np.asarray(degenerate))


def eq3_controls(
    accel_m_s2: FloatArray,
    vel_m_s: FloatArray,
    drag_force_n: FloatArray,
    mass_kg: float | FloatArray,
    g_m_s2: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Paper Eq. 3 with atan2/hypot: the exact inverse of the corrected Eq. 1 (no limits).

    Parameters
    ----------
    accel_m_s2 : ndarray, [N, 3]
        Virtual acceleration μ (Eq. 2), ENU.
    vel_m_s : ndarray, [N, 3]
        Current velocities, ENU; γ and ψ are taken from them (sin γ = ż/V, tan ψ = ẏ/ẋ).
    drag_force_n : ndarray, [N]
        Drag D (paper: "damping coefficient"; a force).
    mass_kg : float or ndarray, [N]
    g_m_s2 : float

    Returns
    -------
    thrust_n, lift_n, bank_rad : ndarray, [N]
        T, L ≥ 0 and φ ∈ (−π, π].
    """
    mu = np.asarray(accel_m_s2, dtype=np.float64)
    vel = np.asarray(vel_m_s, dtype=np.float64)
    _, _, cg, sg, cp, sp, _ = basis_components(
        ArrayMath, vel[:, 0], vel[:, 1], vel[:, 2], 1.0, 0.0, 0.0
    )
    along, den, num = _projections(mu[:, 0], mu[:, 1], mu[:, 2], cg, sg, cp, sp, g_m_s2)
    thrust = mass_kg * along + drag_force_n
    return thrust, mass_kg * np.hypot(num, den), np.arctan2(num, den)


def _projections(
    mux: Any, muy: Any, muz: Any, cg: Any, sg: Any, cp: Any, sp: Any, g_m_s2: float
) -> tuple[Any, Any, Any]:
    """(a·ê_V, a·ê_γ, a·ê_ψ) with a = μ + g ẑ: the three lines of Eq. 3 before m and D."""
    az = muz + g_m_s2
    horiz = mux * cp + muy * sp
    return horiz * cg + az * sg, az * cg - horiz * sg, muy * cp - mux * sp


def drag_n(speed_m_s: FloatArray, lift_n: FloatArray, env: Envelope) -> FloatArray:
    """Drag of the parabolic polar D = q̄ S (C_D0 + k C_L²), C_L = L/(q̄ S).

    Parameters
    ----------
    speed_m_s, lift_n : ndarray, [N]
    env : Envelope

    Returns
    -------
    ndarray, [N]
        Drag in newtons (finite also at zero speed, where it is 0).
    """
    speed = np.asarray(speed_m_s)
    qs = 0.5 * env.air_density_kg_m3 * env.wing_area_m2 * speed**2
    return _drag(ArrayMath, qs, np.asarray(lift_n), env.cd0, env.cd_k)


def _drag(xp: Any, qs: Any, lift: Any, cd0: float, cd_k: float) -> Any:
    """D = q̄S C_D0 + k L²/(q̄S) of the dynamic pressure times wing area q̄S."""
    return qs * cd0 + cd_k * (lift * lift) / xp.maximum(qs, 1e-12)


@dataclass(frozen=True, slots=True)
class EnvelopeResult:
    """Eq. 3 outputs after the envelope clamps, and what the clamps took away.

    Attributes
    ----------
    thrust_n, lift_n, bank_rad : ndarray, [N]
        Commanded T ∈ [0, T_max], L ≥ 0, φ (ENU bank, |φ| ≤ φ_max).
    accel_achieved_m_s2 : ndarray, [N, 3]
        The μ that (T, L, φ) realise on the corrected Eq. 1.
    accel_lost_m_s2 : ndarray, [N, 3]
        Requested minus achieved μ (zero when nothing was clamped): feed it back for
        anti-windup or log it.
    speed_limited, gamma_limited, lift_limited, bank_limited, thrust_limited : ndarray of bool
        Which clamp acted, per aircraft.
    basis : FlightPathBasis
        The basis the inversion used (speed, γ, ψ of each aircraft).
    """

    thrust_n: FloatArray
    lift_n: FloatArray
    bank_rad: FloatArray
    accel_achieved_m_s2: FloatArray
    accel_lost_m_s2: FloatArray
    speed_limited: BoolArray
    gamma_limited: BoolArray
    lift_limited: BoolArray
    bank_limited: BoolArray
    thrust_limited: BoolArray
    basis: FlightPathBasis


def invert_within_envelope(
    accel_m_s2: FloatArray,
    vel_m_s: FloatArray,
    env: Envelope,
    fallback_dir: FloatArray | None = None,
) -> EnvelopeResult:
    """Eq. 3 with the flight-envelope limits (see the module docstring).

    Parameters
    ----------
    accel_m_s2 : ndarray, [N, 3]
        Requested virtual acceleration μ, ENU, finite.
    vel_m_s : ndarray, [N, 3]
        Current velocities, ENU, finite.
    env : Envelope
    fallback_dir : ndarray, [N, 3] or [3], optional
        Direction for the flight-path basis where the speed is zero.

    Returns
    -------
    EnvelopeResult
    """
    mu = np.asarray(accel_m_s2, dtype=np.float64)
    vel = np.asarray(vel_m_s, dtype=np.float64)
    parts = basis_components(
        ArrayMath, vel[:, 0], vel[:, 1], vel[:, 2], *_unit_fallback(fallback_dir)
    )
    thrust, lift, bank, ax, ay, az, *limited = envelope_components(
        ArrayMath, mu[:, 0], mu[:, 1], mu[:, 2], parts, envelope_constants(env)
    )
    achieved = np.stack((ax, ay, az), axis=1)
    return EnvelopeResult(thrust, lift, bank, achieved, mu - achieved, *limited, _basis(parts))


def envelope_components(
    xp: Any, mux: Any, muy: Any, muz: Any, basis: BasisParts, consts: EnvelopeConstants
) -> tuple[Any, ...]:
    """Eq. 3 within the envelope on components (floats or [N] columns; module docstring).

    Parameters
    ----------
    xp : ScalarMath or ArrayMath
    mux, muy, muz : float or ndarray, [N]
        Requested μ.
    basis : tuple
        From :func:`basis_components` of the current velocity.
    consts : EnvelopeConstants
        ``envelope_constants(env)`` (:mod:`companion.law.flat`).

    Returns
    -------
    tuple
        (T, L, φ, achieved μ_x, μ_y, μ_z, speed_limited, gamma_limited, lift_limited,
        bank_limited, thrust_limited).
    """
    speed, gamma, cg, sg, cp, sp, _ = basis
    (
        g,
        m,
        kg,
        gamma_max,
        half_rho_area,
        load_max_g,
        cl_max,
        load_min_g,
        tan_bank_max,
        kv,
        speed_floor,
        speed_max,
        thrust_max,
        cd0,
        cd_k,
        _,
        _,
    ) = consts

    # (T − D)/m, L cos φ / m, L sin φ / m as requested.
    along_req, den_req, num_req = _projections(mux, muy, muz, cg, sg, cp, sp, g)

    # Flight-path barrier on V γ̇ = den − g cos γ.
    den_lo = g * cg - kg * (gamma_max + gamma) * speed
    den_hi = g * cg + kg * (gamma_max - gamma) * speed
    den = xp.clip(den_req, den_lo, den_hi)
    gamma_limited = den != den_req

    # Lift: n_min g ≤ den ≤ ℓ_max, then |num| within the bank cone and the lift disc.
    qs = half_rho_area * (speed * speed)
    lift_max_per_kg = xp.minimum(load_max_g, qs * cl_max / m)
    den_clamped = xp.clip(den, load_min_g, lift_max_per_kg)
    lift_limited = den_clamped != den
    den = den_clamped
    num_cap_bank = den * tan_bank_max
    num_cap_lift = xp.sqrt(xp.maximum(lift_max_per_kg * lift_max_per_kg - den * den, 0.0))
    num = xp.clip(num_req, -num_cap_bank, num_cap_bank)
    bank_limited = num != num_req
    num_lift = xp.clip(num, -num_cap_lift, num_cap_lift)
    lift_limited = lift_limited | (num_lift != num)
    num = num_lift

    lift = m * xp.hypot(num, den)
    drag = _drag(xp, qs, lift, cd0, cd_k)

    # Speed barrier on V̇ = along − g sin γ, then the thrust range (physical, so it wins).
    vdot_req = along_req - g * sg
    vdot = xp.clip(vdot_req, -kv * (speed - speed_floor), kv * (speed_max - speed))
    speed_limited = vdot != vdot_req
    thrust_req = m * (vdot + g * sg) + drag
    thrust = xp.clip(thrust_req, 0.0, thrust_max)
    thrust_limited = thrust != thrust_req
    along = (thrust - drag) / m

    # achieved = along ê_V + den ê_γ + num ê_ψ − g ẑ
    horiz = along * cg - den * sg
    return (
        thrust,
        lift,
        xp.arctan2(num, den),
        horiz * cp - num * sp,
        horiz * sp + num * cp,
        along * sg + den * cg - g,
        speed_limited,
        gamma_limited,
        lift_limited,
        bank_limited,
        thrust_limited,
    )


@dataclass(frozen=True, slots=True)
class AttitudeSetpoints:
    """``SET_ATTITUDE_TARGET`` fields per follower (docs/architecture.md "The setpoint").

    Attributes
    ----------
    roll_ned_rad : ndarray, [N]
        MAVLink roll φ_ned = −φ_enu.
    pitch_rad : ndarray, [N]
        θ = γ + α_cmd (nose up positive, same in both frames).
    thrust_frac : ndarray, [N]
        T / T_max in [0, 1].
    """

    roll_ned_rad: FloatArray
    pitch_rad: FloatArray
    thrust_frac: FloatArray


def attitude_setpoints(
    thrust_n: FloatArray,
    lift_n: FloatArray,
    bank_rad: FloatArray,
    speed_m_s: FloatArray,
    gamma_rad: FloatArray,
    env: Envelope,
) -> AttitudeSetpoints:
    """Map (T, L, φ) to the attitude setpoint through the lift curve.

    C_L = L/(q̄ S) (capped at C_Lmax), α = (C_L − C_L0)/C_Lα, pitch = γ + α; with an ideal
    inner loop the emulator then produces exactly lift L (docs/architecture.md).

    Parameters
    ----------
    thrust_n, lift_n, bank_rad : ndarray, [N]
        Outputs of :func:`invert_within_envelope`.
    speed_m_s, gamma_rad : ndarray, [N]
        Current airspeed and flight-path angle.
    env : Envelope

    Returns
    -------
    AttitudeSetpoints
    """
    roll, pitch, frac = setpoint_components(
        ArrayMath,
        np.asarray(thrust_n),
        np.asarray(lift_n),
        np.asarray(bank_rad),
        np.asarray(speed_m_s),
        np.asarray(gamma_rad),
        envelope_constants(env),
    )
    return AttitudeSetpoints(roll_ned_rad=roll, pitch_rad=pitch, thrust_frac=frac)


def setpoint_components(
    xp: Any,
    thrust: Any,
    lift: Any,
    bank: Any,
    speed: Any,
    gamma: Any,
    consts: EnvelopeConstants,
) -> tuple[Any, Any, Any]:
    """(roll_ned, pitch, thrust_frac) of :func:`attitude_setpoints` on floats or [N] columns.

    ``consts`` is ``envelope_constants(env)``; the roll is −φ
    (:func:`companion.frames.roll_ned_from_bank_enu`, written out for compiled code).
    """
    qs = consts.half_rho_area * speed**2
    cl = xp.minimum(lift / xp.maximum(qs, 1e-12), consts.cl_max)
    alpha = (cl - consts.cl0) / consts.cl_alpha
    thrust_frac = xp.clip(thrust / consts.thrust_max, 0.0, 1.0)
    return -bank, gamma + alpha, thrust_frac
