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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.law.elementwise import ArrayMath, ScalarMath, Vec
from companion.law.flat import LeaderConstants, leader_constants
from companion.law.params import LeaderParams

FloatArray = NDArray[np.float64]

__all__ = [
    "LEADER_DOUBLE_INTEGRATOR",
    "LEADER_FIXED_WING",
    "LEADER_KEEP",
    "LeaderState",
    "advance_leader_floats",
    "conic_attraction",
    "conic_components",
    "damping_force",
    "double_integrator_floats",
    "fixed_wing_floats",
    "leader_force",
    "leader_force_components",
    "leader_force_floats",
    "section_vi_attraction",
    "step_double_integrator",
    "step_fixed_wing",
    "unit_direction_floats",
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


def conic_attraction(
    pos_m: FloatArray, target_m: FloatArray, k_t: float, r_t_m: float
) -> FloatArray:
    """Conic-quadratic attraction toward the target (corrected Eq. 12–13).

    Parameters
    ----------
    pos_m : ndarray, [..., 3]
        Attracted point(s) (the leader, or a single UAV in the Fig. 8 scenarios).
    target_m : ndarray, [3] or [..., 3]
    k_t : float
        Gain (force per metre inside the target sphere).
    r_t_m : float
        Target-sphere radius: beyond it the magnitude stays k_t r_t.

    Returns
    -------
    ndarray, [..., 3]
    """
    delta = np.asarray(pos_m, dtype=np.float64) - np.asarray(target_m, dtype=np.float64)
    return np.stack(
        conic_components(ArrayMath, delta[..., 0], delta[..., 1], delta[..., 2], k_t, r_t_m),
        axis=-1,
    )


def conic_components(
    xp: Any, dx: Any, dy: Any, dz: Any, k_t: float, r_t_m: float
) -> tuple[Any, Any, Any]:
    """:func:`conic_attraction` of the offsets p − p_t on components (floats or arrays)."""
    dist = xp.sqrt(dx * dx + dy * dy + dz * dz)
    gain = -k_t * xp.where(dist <= r_t_m, 1.0, r_t_m / xp.maximum(dist, 1e-300))
    return gain * dx, gain * dy, gain * dz


def damping_force(vel_m_s: FloatArray, target_vel_m_s: FloatArray, k_m: float) -> FloatArray:
    """Damping on the velocity relative to the target (corrected Eq. 14): −k_m (v_l − v_t)."""
    return -k_m * (
        np.asarray(vel_m_s, dtype=np.float64) - np.asarray(target_vel_m_s, dtype=np.float64)
    )


def section_vi_attraction(pos_m: FloatArray, params: LeaderParams) -> FloatArray:
    """The paper's Sec. VI leader forcing F_a = (8, 10 cos(x_l/8), 2) (Figs. 9 and 12).

    Parameters
    ----------
    pos_m : ndarray, [..., 3]
        Leader position; only x enters.
    params : LeaderParams
        ``sec6_fx``, ``sec6_fy_amp``, ``sec6_wavenumber_per_m``, ``sec6_fz``.

    Returns
    -------
    ndarray, [..., 3]
    """
    x = np.asarray(pos_m, dtype=np.float64)[..., 0]
    return np.stack(
        (
            np.full_like(x, params.sec6_fx),
            params.sec6_fy_amp * np.cos(params.sec6_wavenumber_per_m * x),
            np.full_like(x, params.sec6_fz),
        ),
        axis=-1,
    )


def leader_force(
    state: LeaderState, target_m: ArrayLike, target_vel_m_s: ArrayLike, params: LeaderParams
) -> FloatArray:
    """Resultant leader force F_l = F_a + F_dam (Eq. 15).

    Parameters
    ----------
    state : LeaderState
    target_m, target_vel_m_s : array_like, [3]
        Target position and velocity (unused by the Sec. VI forcing, where v_t = 0).
    params : LeaderParams

    Returns
    -------
    ndarray, [3]
    """
    return np.array(leader_force_components(state, target_m, target_vel_m_s, params))


def leader_force_components(
    state: LeaderState, target_m: ArrayLike, target_vel_m_s: ArrayLike, params: LeaderParams
) -> tuple[float, float, float]:
    """:func:`leader_force` as three floats."""
    return leader_force_floats(
        ScalarMath,
        tuple(state.pos_m.tolist()),
        tuple(state.vel_m_s.tolist()),
        _floats(target_m),
        _floats(target_vel_m_s),
        leader_constants(params),
    )


def leader_force_floats(
    xp: Any, pos: Vec, vel: Vec, target: Vec, target_vel: Vec, lc: LeaderConstants
) -> Vec:
    """F_l = F_a + F_dam (Eq. 15) on floats: the conic attraction toward the target, or the
    Sec. VI forcing (where v_t = 0), plus −k_m (v_l − v_t)."""
    px, py, pz = pos
    vx, vy, vz = vel
    k_m = lc.k_m
    if lc.section_vi:
        return (
            lc.sec6_fx - k_m * vx,
            lc.sec6_fy_amp * xp.cos(lc.sec6_wavenumber_per_m * px) - k_m * vy,
            lc.sec6_fz - k_m * vz,
        )
    tx, ty, tz = target
    wx, wy, wz = target_vel
    ax, ay, az = conic_components(xp, px - tx, py - ty, pz - tz, lc.k_t, lc.r_t_m)
    return ax - k_m * (vx - wx), ay - k_m * (vy - wy), az - k_m * (vz - wz)


def _floats(vec: ArrayLike) -> Sequence[float]:
    """The three components of a vector as Python floats (a tuple of three is taken as is)."""
    if isinstance(vec, tuple) and len(vec) == 3:
        return vec
    return np.asarray(vec, dtype=np.float64).reshape(3).tolist()  # type: ignore[no-any-return]


def step_double_integrator(
    state: LeaderState, force: FloatArray, mass_kg: float, dt_s: float
) -> LeaderState:
    """Paper-scale leader m_l v̇_l = F_l, one semi-implicit Euler step.

    Parameters
    ----------
    state : LeaderState
    force : ndarray, [3]
        F_l of Eq. 15.
    mass_kg, dt_s : float

    Returns
    -------
    LeaderState
    """
    accel = np.asarray(force, dtype=np.float64) / mass_kg
    vel = state.vel_m_s + accel * dt_s
    return LeaderState(pos_m=state.pos_m + vel * dt_s, vel_m_s=vel, accel_m_s2=accel)


def double_integrator_floats(
    pos: Vec, vel: Vec, force: Vec, mass_kg: float, dt_s: float
) -> tuple[Vec, Vec, Vec]:
    """:func:`step_double_integrator` on floats: (position, velocity, acceleration)."""
    ax, ay, az = force[0] / mass_kg, force[1] / mass_kg, force[2] / mass_kg
    vx, vy, vz = vel[0] + ax * dt_s, vel[1] + ay * dt_s, vel[2] + az * dt_s
    return (pos[0] + vx * dt_s, pos[1] + vy * dt_s, pos[2] + vz * dt_s), (vx, vy, vz), (ax, ay, az)


def step_fixed_wing(
    state: LeaderState, desired_dir: ArrayLike, params: LeaderParams, dt_s: float
) -> LeaderState:
    """Fixed-wing leader: cruise speed, course turned toward ``desired_dir`` at a bounded rate.

    The course changes by at most (V_c / R_l,min)·dt and the flight-path angle moves toward the
    desired one (clipped to ±γ_max) at the same angular rate, so the leader path never needs
    more than the turn a wingman can fly (the orientation-free formation translates without
    rotating). A zero desired direction keeps the current one.

    Parameters
    ----------
    state : LeaderState
    desired_dir : array_like, [3]
        Direction to fly (any length; typically F_l or an avoidance velocity).
    params : LeaderParams
    dt_s : float

    Returns
    -------
    LeaderState
    """
    pos, vel, accel = fixed_wing_floats(
        ScalarMath,
        tuple(state.pos_m.tolist()),
        tuple(state.vel_m_s.tolist()),
        _floats(desired_dir),
        leader_constants(params),
        dt_s,
    )
    # One array for the three vectors, viewed as its rows.
    pos_m, vel_m_s, accel_m_s2 = np.array((pos, vel, accel))
    return LeaderState(pos_m=pos_m, vel_m_s=vel_m_s, accel_m_s2=accel_m_s2)


def fixed_wing_floats(
    xp: Any, pos: Vec, vel: Vec, desired: Vec, lc: LeaderConstants, dt_s: float
) -> tuple[Vec, Vec, Vec]:
    """:func:`step_fixed_wing` on floats: (position, velocity, acceleration)."""
    speed = lc.speed_m_s
    vx, vy, vz = vel
    psi = xp.arctan2(vy, vx)
    gamma = xp.arctan2(vz, xp.hypot(vx, vy))
    dx, dy, dz = desired
    g_max = lc.gamma_max_rad
    if xp.hypot(dx, dy) > 0.0:
        psi_d = xp.arctan2(dy, dx)
        gamma_d = xp.clip(xp.arctan2(dz, xp.hypot(dx, dy)), -g_max, g_max)
    else:
        psi_d, gamma_d = psi, xp.clip(gamma, -g_max, g_max)
    max_turn = speed / lc.turn_radius_min_m * dt_s
    turn = math.remainder(psi_d - psi, 2.0 * math.pi)
    psi_new = psi + xp.clip(turn, -max_turn, max_turn)
    gamma_new = gamma + xp.clip(gamma_d - gamma, -max_turn, max_turn)
    cg = xp.cos(gamma_new)
    nx = speed * cg * xp.cos(psi_new)
    ny = speed * cg * xp.sin(psi_new)
    nz = speed * xp.sin(gamma_new)
    if dt_s > 0.0:
        accel = ((nx - vx) / dt_s, (ny - vy) / dt_s, (nz - vz) / dt_s)
    else:
        accel = (0.0, 0.0, 0.0)
    px, py, pz = pos
    new_pos = (
        px + 0.5 * (vx + nx) * dt_s,
        py + 0.5 * (vy + ny) * dt_s,
        pz + 0.5 * (vz + nz) * dt_s,
    )
    return new_pos, (nx, ny, nz), accel


def unit_direction_floats(xp: Any, vel: Vec) -> Vec:
    """Unit direction of a velocity, +x at rest (the followers' zero-speed fallback)."""
    x, y, z = vel
    speed = xp.sqrt(x * x + y * y + z * z)
    return (x / speed, y / speed, z / speed) if speed > 0.0 else (1.0, 0.0, 0.0)


#: Leader steps of :func:`advance_leader_floats`.
LEADER_KEEP, LEADER_DOUBLE_INTEGRATOR, LEADER_FIXED_WING = 0, 1, 2


def advance_leader_floats(
    xp: Any,
    pos: Vec,
    vel: Vec,
    accel: Vec,
    target: Vec,
    target_vel: Vec,
    lc: LeaderConstants,
    kind: int,
    dt_s: float,
) -> tuple[Vec, Vec, Vec]:
    """The leader moved under F_l (Eq. 15) by ``dt_s``: (position, velocity, acceleration).

    ``kind`` is :data:`LEADER_KEEP` (the state as it is), :data:`LEADER_DOUBLE_INTEGRATOR` or
    :data:`LEADER_FIXED_WING` (flying along F_l, without formation-level avoidance).
    """
    if kind == LEADER_KEEP:
        return pos, vel, accel
    force = leader_force_floats(xp, pos, vel, target, target_vel, lc)
    if kind == LEADER_DOUBLE_INTEGRATOR:
        return double_integrator_floats(pos, vel, force, lc.mass_kg, dt_s)
    return fixed_wing_floats(xp, pos, vel, force, lc, dt_s)
