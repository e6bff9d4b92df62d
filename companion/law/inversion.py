"""From a virtual acceleration μ to thrust, lift and bank (paper Eq. 3), inside the envelope.

The corrected point-mass model (paper Eq. 1 with the 1/V on γ̇, PAPER_NOTES A.2) reads, with
the orthonormal flight-path basis

    ê_V = (cγ cψ, cγ sψ, sγ),  ê_γ = (−sγ cψ, −sγ sψ, cγ),  ê_ψ = (−sψ, cψ, 0),

    p̈ + g ẑ = ((T − D)/m) ê_V + (L/m)(cos φ ê_γ + sin φ ê_ψ).

Projecting a = μ + g ẑ on the three unit vectors gives the three lines of Eq. 3:

    T   = m (a·ê_V) + D                 (= m[(μ_z+g) sγ + (μ_x cψ + μ_y sψ) cγ] + D)
    den = a·ê_γ = (μ_z+g) cγ − (μ_x cψ + μ_y sψ) sγ
    num = a·ê_ψ = μ_y cψ − μ_x sψ
    φ   = atan2(num, den),   L = m·hypot(num, den)

The printed ``δ = tan⁻¹(num/den)``, ``L = m·den/cos δ`` gives L < 0 whenever den < 0 and is
singular at cos δ = 0; atan2/hypot is the same inverse with L ≥ 0 always (PAPER_NOTES A.3).

The envelope (PAPER_NOTES A.4) is enforced on the three components of a, not on T, L, φ after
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

import numpy as np
from numpy.typing import NDArray

from companion.frames import roll_ned_from_bank_enu
from companion.law.params import Envelope

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "AttitudeSetpoints",
    "EnvelopeResult",
    "FlightPathBasis",
    "attitude_setpoints",
    "drag_n",
    "eq3_controls",
    "flight_path_basis",
    "invert_within_envelope",
]

_SPEED_EPS_M_S = 1e-6


@dataclass(frozen=True, slots=True)
class FlightPathBasis:
    """Speed, flight-path angle and the orthonormal basis (ê_V, ê_γ, ê_ψ) of N velocities (ENU).

    Attributes
    ----------
    speed_m_s : ndarray, [N]
    gamma_rad : ndarray, [N]
        Flight-path angle (the paper's α_n; PAPER_NOTES A.1).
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
    speed = np.sqrt((vel * vel).sum(axis=1))
    degenerate = speed < _SPEED_EPS_M_S
    direction = vel
    norm = speed
    if degenerate.any():
        fb = np.array([1.0, 0.0, 0.0]) if fallback_dir is None else np.asarray(fallback_dir, float)
        fb = np.broadcast_to(fb / np.linalg.norm(fb, axis=-1, keepdims=True), vel.shape)
        direction = np.where(degenerate[:, None], fb, vel)
        norm = np.where(degenerate, 1.0, speed)
    horiz = np.hypot(direction[:, 0], direction[:, 1])
    flat = horiz > 0.0
    safe_h = np.where(flat, horiz, 1.0)
    cp = np.where(flat, direction[:, 0] / safe_h, 1.0)
    sp = np.where(flat, direction[:, 1] / safe_h, 0.0)
    cg = horiz / norm
    sg = direction[:, 2] / norm
    frame = np.empty((vel.shape[0], 3, 3))
    frame[:, 0, 0] = cg * cp
    frame[:, 0, 1] = cg * sp
    frame[:, 0, 2] = sg
    frame[:, 1, 0] = -sg * cp
    frame[:, 1, 1] = -sg * sp
    frame[:, 1, 2] = cg
    frame[:, 2, 0] = -sp
    frame[:, 2, 1] = cp
    frame[:, 2, 2] = 0.0
    return FlightPathBasis(speed, np.arctan2(direction[:, 2], horiz), frame, degenerate)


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
    along, den, num = _projections(accel_m_s2, flight_path_basis(vel_m_s), g_m_s2)
    thrust = mass_kg * along + drag_force_n
    return thrust, mass_kg * np.hypot(num, den), np.arctan2(num, den)


def _projections(
    accel_m_s2: FloatArray, basis: FlightPathBasis, g_m_s2: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(a·ê_V, a·ê_γ, a·ê_ψ) with a = μ + g ẑ: the three lines of Eq. 3 before m and D."""
    a = np.array(accel_m_s2, dtype=np.float64)
    a[:, 2] += g_m_s2
    proj = np.matmul(basis.frame, a[:, :, None])
    return proj[:, 0, 0], proj[:, 1, 0], proj[:, 2, 0]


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
    qs = 0.5 * env.air_density_kg_m3 * env.wing_area_m2 * np.asarray(speed_m_s) ** 2
    qs_safe = np.maximum(qs, 1e-12)
    return qs * env.cd0 + env.cd_k * np.asarray(lift_n) ** 2 / qs_safe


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
    """Eq. 3 with the flight-envelope limits of PAPER_NOTES A.4 (see the module docstring).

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
    b = flight_path_basis(vel_m_s, fallback_dir)
    g, m = env.g_m_s2, env.mass_kg
    speed = b.speed_m_s
    cg, sg = b.frame[:, 1, 2], b.frame[:, 0, 2]

    # (T − D)/m, L cos φ / m, L sin φ / m as requested.
    along_req, den_req, num_req = _projections(mu, b, g)

    # Flight-path barrier on V γ̇ = den − g cos γ.
    kg = env.gamma_gain_per_s
    den_lo = g * cg - kg * (env.gamma_max_rad + b.gamma_rad) * speed
    den_hi = g * cg + kg * (env.gamma_max_rad - b.gamma_rad) * speed
    den = np.minimum(np.maximum(den_req, den_lo), den_hi)
    gamma_limited = den != den_req

    # Lift: n_min g ≤ den ≤ ℓ_max, then |num| within the bank cone and the lift disc.
    qs = 0.5 * env.air_density_kg_m3 * env.wing_area_m2 * speed**2
    lift_max_per_kg = np.minimum(env.load_factor_max * g, qs * env.cl_max / m)
    den_clamped = np.minimum(np.maximum(den, env.load_factor_min * g), lift_max_per_kg)
    lift_limited = den_clamped != den
    den = den_clamped
    num_cap_bank = den * np.tan(env.bank_max_rad)
    num_cap_lift = np.sqrt(np.maximum(lift_max_per_kg**2 - den**2, 0.0))
    num = np.minimum(np.maximum(num_req, -num_cap_bank), num_cap_bank)
    bank_limited = num != num_req
    num_lift = np.minimum(np.maximum(num, -num_cap_lift), num_cap_lift)
    lift_limited |= num_lift != num
    num = num_lift

    lift = m * np.hypot(num, den)
    drag = drag_n(speed, lift, env)

    # Speed barrier on V̇ = along − g sin γ, then the thrust range (physical, so it wins).
    kv = env.speed_gain_per_s
    vdot_req = along_req - g * sg
    vdot = np.minimum(
        np.maximum(vdot_req, -kv * (speed - env.speed_floor_m_s)),
        kv * (env.airspeed_max_m_s - speed),
    )
    speed_limited = vdot != vdot_req
    thrust_req = m * (vdot + g * sg) + drag
    thrust = np.minimum(np.maximum(thrust_req, 0.0), env.thrust_max_n)
    thrust_limited = thrust != thrust_req
    along = (thrust - drag) / m

    achieved = along[:, None] * b.e_v + den[:, None] * b.e_gamma + num[:, None] * b.e_psi
    achieved[:, 2] -= g
    return EnvelopeResult(
        thrust_n=thrust,
        lift_n=lift,
        bank_rad=np.arctan2(num, den),
        accel_achieved_m_s2=achieved,
        accel_lost_m_s2=mu - achieved,
        speed_limited=speed_limited,
        gamma_limited=gamma_limited,
        lift_limited=lift_limited,
        bank_limited=bank_limited,
        thrust_limited=thrust_limited,
        basis=b,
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
    qs = 0.5 * env.air_density_kg_m3 * env.wing_area_m2 * np.asarray(speed_m_s) ** 2
    cl = np.minimum(np.asarray(lift_n) / np.maximum(qs, 1e-12), env.cl_max)
    alpha = (cl - env.cl0) / env.cl_alpha_per_rad
    return AttitudeSetpoints(
        roll_ned_rad=roll_ned_from_bank_enu(bank_rad),
        pitch_rad=np.asarray(gamma_rad) + alpha,
        thrust_frac=np.minimum(np.maximum(np.asarray(thrust_n) / env.thrust_max_n, 0.0), 1.0),
    )
