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
``double_integrator``, ``fixed_wing``); the functions here run them on NumPy vectors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.law import kernel
from companion.law.layout import record
from companion.law.params import LeaderParams

FloatArray = NDArray[np.float64]

__all__ = [
    "LeaderState",
    "conic_attraction",
    "leader_force",
    "step_double_integrator",
    "step_fixed_wing",
]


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


def _vec(value: ArrayLike) -> tuple[float, float, float]:
    x, y, z = np.asarray(value, dtype=np.float64).reshape(3).tolist()
    return x, y, z


def conic_attraction(
    pos_m: FloatArray, target_m: FloatArray, k_t: float, r_t_m: float
) -> FloatArray:
    """Conic-quadratic attraction [..., 3] of point(s) ``pos_m`` toward the target (corrected
    Eq. 12–13): −k_t Δ inside the target sphere of radius r_t, constant magnitude k_t r_t
    beyond it."""
    delta = np.asarray(pos_m, dtype=np.float64) - np.asarray(target_m, dtype=np.float64)
    rows = [kernel.conic(x, y, z, k_t, r_t_m) for x, y, z in delta.reshape(-1, 3).tolist()]
    return np.array(rows, dtype=np.float64).reshape(delta.shape)


def leader_force(
    state: LeaderState, target_m: ArrayLike, target_vel_m_s: ArrayLike, params: LeaderParams
) -> FloatArray:
    """Resultant leader force F_l = F_a + F_dam (Eq. 15), [3].

    ``target_vel_m_s`` is unused by the Sec. VI forcing, where v_t = 0.
    """
    force = kernel.leader_force(
        _vec(state.pos_m),
        _vec(state.vel_m_s),
        _vec(target_m),
        _vec(target_vel_m_s),
        record(params)[0],
    )
    return np.array(force, dtype=np.float64)


def _state(step: tuple[tuple[float, ...], ...]) -> LeaderState:
    pos, vel, accel = np.array(step, dtype=np.float64)
    return LeaderState(pos_m=pos, vel_m_s=vel, accel_m_s2=accel)


def step_double_integrator(
    state: LeaderState, force: FloatArray, mass_kg: float, dt_s: float
) -> LeaderState:
    """Paper-scale leader m_l v̇_l = F_l, one semi-implicit Euler step."""
    return _state(
        kernel.double_integrator(_vec(state.pos_m), _vec(state.vel_m_s), _vec(force), mass_kg, dt_s)
    )


def step_fixed_wing(
    state: LeaderState, desired_dir: ArrayLike, params: LeaderParams, dt_s: float
) -> LeaderState:
    """Fixed-wing leader: cruise speed, course turned toward ``desired_dir`` at a bounded rate.

    The course changes by at most (V_c / R_l,min)·dt and the flight-path angle moves toward the
    desired one (clipped to ±γ_max) at the same angular rate, so the leader path never needs
    more than the turn a wingman can fly. A zero desired direction keeps the current one.
    """
    return _state(
        kernel.fixed_wing(
            _vec(state.pos_m), _vec(state.vel_m_s), _vec(desired_dir), record(params)[0], dt_s
        )
    )
