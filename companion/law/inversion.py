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

The maths is defined once, per aircraft, in :mod:`companion.law.kernel` (``basis``,
``projections``, ``envelope``, ``setpoint``); the functions here run it over [N, 3] rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.law import kernel
from companion.law.layout import record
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


@dataclass(frozen=True, slots=True)
class FlightPathBasis:
    """Speed, flight-path angle and the orthonormal basis (ê_V, ê_γ, ê_ψ) of N velocities (ENU).

    Attributes
    ----------
    speed_m_s, gamma_rad : ndarray, [N]
        Speed and flight-path angle (the paper's α_n).
    frame : ndarray, [N, 3, 3]
        Rows ê_V, ê_γ, ê_ψ of each aircraft (``frame @ a``: the three projections of Eq. 3).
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


def _fallback_rows(fallback_dir: FloatArray | None, n: int) -> FloatArray:
    """Unit fallback directions [N, 3] (+x when omitted)."""
    fb = np.array([1.0, 0.0, 0.0]) if fallback_dir is None else np.asarray(fallback_dir, float)
    fb = fb / np.linalg.norm(fb, axis=-1, keepdims=True)
    return np.ascontiguousarray(np.broadcast_to(fb, (n, 3)))


def _basis(parts: FloatArray, speed_eps: float = 1e-6) -> FlightPathBasis:
    """The :class:`FlightPathBasis` of [N, 6] rows (V, γ, cos γ, sin γ, cos ψ, sin ψ)."""
    speed, gamma, cg, sg, cp, sp = parts.T
    frame = np.empty((speed.shape[0], 3, 3))
    frame[:, 0] = np.stack((cg * cp, cg * sp, sg), axis=1)
    frame[:, 1] = np.stack((-sg * cp, -sg * sp, cg), axis=1)
    frame[:, 2] = np.stack((-sp, cp, np.zeros_like(sp)), axis=1)
    return FlightPathBasis(speed, gamma, frame, speed < speed_eps)


def flight_path_basis(
    vel_m_s: FloatArray, fallback_dir: FloatArray | None = None
) -> FlightPathBasis:
    """Flight-path basis of ENU velocities [N, 3] (air-relative; the law assumes no wind).

    cos γ = v_h/V, sin γ = v_z/V, cos ψ = v_x/v_h, sin ψ = v_y/v_h (v_h the horizontal speed);
    a vertical velocity takes ψ = 0, and ``fallback_dir`` ([N, 3] or [3], +x when omitted)
    is used where the speed is (almost) zero.
    """
    vel = np.asarray(vel_m_s, dtype=np.float64)
    fb = _fallback_rows(fallback_dir, vel.shape[0])
    parts = [
        kernel.basis(tuple(v), tuple(f)) for v, f in zip(vel.tolist(), fb.tolist(), strict=True)
    ]
    return _basis(np.array(parts, dtype=np.float64).reshape(-1, 6))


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
    out = np.empty((mu.shape[0], 5))
    kernel.projection_rows(mu, np.asarray(vel_m_s, dtype=np.float64), g_m_s2, out)
    along, den, num = out[:, 0], out[:, 1], out[:, 2]
    return mass_kg * along + drag_force_n, mass_kg * np.hypot(num, den), np.arctan2(num, den)


def drag_n(speed_m_s: FloatArray, lift_n: FloatArray, env: Envelope) -> FloatArray:
    """Drag of the parabolic polar D = q̄ S (C_D0 + k C_L²), C_L = L/(q̄ S) (0 at zero speed)."""
    speed, lift = np.broadcast_arrays(np.asarray(speed_m_s, float), np.asarray(lift_n, float))
    qs = 0.5 * env.air_density_kg_m3 * env.wing_area_m2 * speed**2
    rows = [
        kernel.drag(q, lf, env.cd0, env.cd_k)
        for q, lf in zip(qs.ravel(), lift.ravel(), strict=True)
    ]
    return np.array(rows, dtype=np.float64).reshape(speed.shape)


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
    """Eq. 3 with the flight-envelope limits (module docstring) for finite μ and velocities
    [N, 3], ENU; ``fallback_dir`` ([N, 3] or [3]) orients the basis where the speed is zero."""
    mu = np.asarray(accel_m_s2, dtype=np.float64)
    n = mu.shape[0]
    values, flags = np.empty((n, 12)), np.empty((n, 5), dtype=bool)
    vel = np.asarray(vel_m_s, dtype=np.float64)
    kernel.envelope_rows(mu, vel, _fallback_rows(fallback_dir, n), record(env)[0], values, flags)
    achieved = values[:, 3:6]
    return EnvelopeResult(
        values[:, 0],
        values[:, 1],
        values[:, 2],
        achieved,
        mu - achieved,
        *flags.T,
        _basis(values[:, 6:12]),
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
    """Map (T, L, φ) [N] to the attitude setpoint through the lift curve.

    C_L = L/(q̄ S) (capped at C_Lmax), α = (C_L − C_L0)/C_Lα, pitch = γ + α; with an ideal
    inner loop the emulator then produces exactly lift L (docs/architecture.md).
    """
    tlb = np.stack(np.broadcast_arrays(thrust_n, lift_n, bank_rad), axis=1).astype(np.float64)
    out = np.empty((tlb.shape[0], 3))
    speed = np.broadcast_to(np.asarray(speed_m_s, float), tlb.shape[:1]).copy()
    gamma = np.broadcast_to(np.asarray(gamma_rad, float), tlb.shape[:1]).copy()
    kernel.setpoint_rows(tlb, speed, gamma, record(env)[0], out)
    return AttitudeSetpoints(roll_ned_rad=out[:, 0], pitch_rad=out[:, 1], thrust_frac=out[:, 2])
