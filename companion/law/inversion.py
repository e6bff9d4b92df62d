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
``projections``, ``envelope``, ``setpoint``); this module holds the setpoint record.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["AttitudeSetpoints"]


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
