"""The virtual leader: attraction to the target, damping, and how the leader moves.

Paper §III.B, with the corrections listed in docs/paper_reproduction.md:

* Eq. 12–13, conic-quadratic attraction: F_a = −k_t (p_l − p_t) inside the target sphere
  (d_lt ≤ r_t) and F_a = −k_t r_t (p_l − p_t)/d_lt outside (constant magnitude k_t r_t). The
  printed factor d_lt/r_t would make |F_a| grow like d²; both forms meet at d_lt = r_t.
* Eq. 14, damping on the velocity relative to the (possibly moving) target:
  F_dam = −k_m (v_l − v_t).
* Eq. 15, resultant F_l = F_a + F_dam.
* Sec. VI forcing of Figs. 9/12: F_a = (8, 10 cos(x_l/8), 2), x_l the leader's x.

Two ways to move under F_l: the paper-scale double integrator
m_l v̇_l = F_l, and a fixed-wing leader that flies at cruise speed along F_l with a heading rate
of at most V_c / R_l,min and a bounded flight-path angle.

The terms are defined once in :mod:`companion.law.kernel` (``leader_force``,
``double_integrator``, ``fixed_wing``, ``advance_leader``); this module holds the leader's
state and the attraction over NumPy rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.law import kernel

FloatArray = NDArray[np.float64]

__all__ = ["LeaderState", "conic_attraction"]


@dataclass(frozen=True, slots=True)
class LeaderState:
    """Virtual leader state, ENU.

    Attributes
    ----------
    pos_m, vel_m_s, accel_m_s2 : ndarray, [3]
        Position, velocity and the acceleration of the last step (the followers' feed-forward
        v̇_l of the follower law).
    """

    pos_m: FloatArray
    vel_m_s: FloatArray
    accel_m_s2: FloatArray


def conic_attraction(
    pos_m: FloatArray, target_m: FloatArray, k_t: float, r_t_m: float
) -> FloatArray:
    """Conic-quadratic attraction [..., 3] of point(s) ``pos_m`` toward the target (corrected
    Eq. 12–13): −k_t Δ inside the target sphere of radius r_t, constant magnitude k_t r_t
    beyond it."""
    delta = np.asarray(pos_m, dtype=np.float64) - np.asarray(target_m, dtype=np.float64)
    rows = [kernel.conic(x, y, z, k_t, r_t_m) for x, y, z in delta.reshape(-1, 3).tolist()]
    return np.array(rows, dtype=np.float64).reshape(delta.shape)
