"""The law's single terms over [N, 3] rows, for the tests.

Each function runs the one definition of its term (:mod:`companion.law.kernel`, one aircraft
at a time) row by row, so a test can state a property of one term on many aircraft at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.law import kernel
from companion.law.inversion import AttitudeSetpoints
from companion.law.layout import record
from companion.law.leader import LeaderState
from companion.law.obstacles import AvoidanceResult, ObstacleField
from companion.law.params import AvoidanceParams, Envelope, FormationParams, LeaderParams

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def _rows(arr: ArrayLike) -> list[tuple[float, ...]]:
    return [tuple(row) for row in np.asarray(arr, dtype=np.float64).reshape(-1, 3).tolist()]


# ------------------------------------------------------------------------------- formation
def sphere_attraction(rel_m: FloatArray, k_s: float, r_a_m: float, max_norm: float) -> FloatArray:
    """Eq. 6 of Δ = p_n − p_l [N, 3], saturated to ``max_norm``."""
    rows = [kernel.attraction(*r, k_s, r_a_m, max_norm) for r in _rows(rel_m)]
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def neighbour_cutoff_m(params: FormationParams, n: int) -> float:
    """The repulsion cutoff of N followers."""
    return float(kernel.neighbour_cutoff_m(record(params)[0], n))


def coulomb_repulsion(
    pos_m: FloatArray, k_r_q2: float, floor_m: float, cutoff_m: float | None = None
) -> tuple[FloatArray, int]:
    """Like-charge repulsion (vector Eq. 7–10) among all rows, and the coincident pairs."""
    pos = np.ascontiguousarray(pos_m, dtype=np.float64)
    force = np.zeros_like(pos)
    cutoff = math.inf if cutoff_m is None else cutoff_m
    valid = np.ones(pos.shape[0], dtype=bool)
    n_close = kernel.repulsion(pos, valid, k_r_q2, floor_m, cutoff, force)
    return force, int(n_close)


def formation_force(
    pos_m: FloatArray, leader_pos_m: FloatArray, params: FormationParams
) -> tuple[FloatArray, int]:
    """F_n (Eq. 4–11) of every row, and the coincident pairs."""
    pos = np.ascontiguousarray(pos_m, dtype=np.float64)
    force = np.empty_like(pos)
    valid = np.ones(pos.shape[0], dtype=bool)
    lead = np.asarray(leader_pos_m, dtype=np.float64)
    n_close = kernel.formation_forces(pos, valid, lead, record(params)[0], force)
    return force, int(n_close)


def nominal_velocity(
    leader_vel_m_s: FloatArray, force: FloatArray, params: FormationParams
) -> FloatArray:
    """v_d0 = v_l + sat(K_f F_n) within the speed band (Eq. 16 in the leader's frame)."""
    (lv,) = _rows(leader_vel_m_s)
    fp, fb = record(params)[0], kernel.unit_direction(lv)
    rows = [kernel.nominal(lv, f, fp, fb) for f in _rows(force)]
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


# ---------------------------------------------------------------------------------- leader
def leader_force(
    state: LeaderState, target_m: ArrayLike, target_vel_m_s: ArrayLike, params: LeaderParams
) -> FloatArray:
    """F_l = F_a + F_dam (Eq. 15), [3]."""
    (p,), (v,), (t,), (tv,) = map(_rows, (state.pos_m, state.vel_m_s, target_m, target_vel_m_s))
    return np.array(kernel.leader_force(p, v, t, tv, record(params)[0]), dtype=np.float64)


def step_double_integrator(
    state: LeaderState, force: FloatArray, mass_kg: float, dt_s: float
) -> LeaderState:
    """m_l v̇_l = F_l, one semi-implicit Euler step."""
    (p,), (v,), (f,) = map(_rows, (state.pos_m, state.vel_m_s, force))
    pos, vel, accel = np.array(kernel.double_integrator(p, v, f, mass_kg, dt_s))
    return LeaderState(pos_m=pos, vel_m_s=vel, accel_m_s2=accel)


# ------------------------------------------------------------------------------- obstacles
def ellipsoid_level(pos_m: FloatArray, field: ObstacleField) -> tuple[FloatArray, FloatArray]:
    """ρ_E [N, M] and ∇ρ_E [N, M, 3] of N points (Eq. 27)."""
    n = np.shape(pos_m)[0]
    rho, grad = np.empty((n, field.count)), np.empty((n, field.count, 3))
    for i, p in enumerate(_rows(pos_m)):
        for j, reg in enumerate(field.regions):
            rho[i, j], grad[i, j], _ = kernel.level_gradient(p, reg)
    return rho, grad


def _horizontal_vertical(pos_m: FloatArray, field: ObstacleField) -> tuple[FloatArray, FloatArray]:
    delta = np.asarray(pos_m, dtype=np.float64)[:, None, :] - field.center_m[None, :, :]
    return np.hypot(delta[..., 0], delta[..., 1]), np.abs(delta[..., 2])


def cylinder_clearance_m(pos_m: FloatArray, field: ObstacleField) -> FloatArray:
    """Signed distance [N, M] from each point to each solid cylinder (negative inside)."""
    horiz, vert = _horizontal_vertical(pos_m, field)
    out = np.empty(horiz.shape)
    for (i, j), h in np.ndenumerate(horiz):
        out[i, j] = kernel.clearance(h, vert[i, j], field.regions[j])
    return out


def safety_level(
    pos_m: FloatArray, rho: FloatArray, field: ObstacleField, safety_m: float
) -> FloatArray:
    """Level [N, M] of the safety cylinder on the ray through each point."""
    horiz, vert = _horizontal_vertical(pos_m, field)
    out = np.empty(horiz.shape)
    for (i, j), h in np.ndenumerate(horiz):
        out[i, j] = kernel.safety_level(h, vert[i, j], rho[i, j], field.regions[j], safety_m)
    return out


def rotational_tangents(outward: FloatArray, heading_dir: FloatArray) -> FloatArray:
    """The tangents [N, 4, 3] (cw, ccw, up, down) of normals g and courses ê_h (Eq. 31–35)."""
    out = np.empty((np.shape(outward)[0], 4, 3))
    for i, (g, h) in enumerate(zip(_rows(outward), _rows(heading_dir), strict=True)):
        t_cw, t_up = kernel.tangents(g, h)
        out[i] = (t_cw, np.negative(t_cw), t_up, np.negative(t_up))
    return out


def normal_braking(
    accel_m_s2: FloatArray,
    vel_m_s: FloatArray,
    avoidance: AvoidanceResult,
    params: AvoidanceParams,
    accel_max_m_s2: float,
) -> tuple[FloatArray, BoolArray]:
    """The inward braking of every row: μ [N, 3] and where it acted."""
    rows = [
        kernel.braking(mu, v, terms, params.safety_m, accel_max_m_s2)
        for mu, v, terms in zip(_rows(accel_m_s2), _rows(vel_m_s), avoidance.terms, strict=True)
    ]
    mu_out = np.array([r[0] for r in rows], dtype=np.float64).reshape(-1, 3)
    return mu_out, np.array([r[1] for r in rows], dtype=bool)


# ------------------------------------------------------------------------------- inversion
@dataclass(frozen=True, slots=True)
class FlightPathBasis:
    """Speed, flight-path angle and the rows ê_V, ê_γ, ê_ψ [N, 3, 3] of N velocities."""

    speed_m_s: FloatArray
    gamma_rad: FloatArray
    frame: FloatArray
    degenerate: BoolArray

    @property
    def e_v(self) -> FloatArray:
        return self.frame[:, 0]

    @property
    def e_gamma(self) -> FloatArray:
        return self.frame[:, 1]

    @property
    def e_psi(self) -> FloatArray:
        return self.frame[:, 2]


def _fallback_rows(fallback_dir: FloatArray | None, n: int) -> list[tuple[float, ...]]:
    fb = np.array([1.0, 0.0, 0.0]) if fallback_dir is None else np.asarray(fallback_dir, float)
    fb = fb / np.linalg.norm(fb, axis=-1, keepdims=True)
    return _rows(np.broadcast_to(fb, (n, 3)))


def _basis(parts: FloatArray) -> FlightPathBasis:
    """The basis of [N, 6] rows (V, γ, cos γ, sin γ, cos ψ, sin ψ)."""
    speed, gamma, cg, sg, cp, sp = parts.T
    frame = np.empty((speed.shape[0], 3, 3))
    frame[:, 0] = np.stack((cg * cp, cg * sp, sg), axis=1)
    frame[:, 1] = np.stack((-sg * cp, -sg * sp, cg), axis=1)
    frame[:, 2] = np.stack((-sp, cp, np.zeros_like(sp)), axis=1)
    return FlightPathBasis(speed, gamma, frame, speed < 1e-6)


def flight_path_basis(
    vel_m_s: FloatArray, fallback_dir: FloatArray | None = None
) -> FlightPathBasis:
    """Flight-path basis of ENU velocities [N, 3] (``fallback_dir`` where the speed is zero)."""
    vel = _rows(vel_m_s)
    parts = [
        kernel.basis(v, f) for v, f in zip(vel, _fallback_rows(fallback_dir, len(vel)), strict=True)
    ]
    return _basis(np.array(parts, dtype=np.float64).reshape(-1, 6))


def eq3_controls(
    accel_m_s2: FloatArray,
    vel_m_s: FloatArray,
    drag_force_n: FloatArray,
    mass_kg: float | FloatArray,
    g_m_s2: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Paper Eq. 3 with atan2/hypot, no limits: (T, L, φ) [N]."""
    rows = [
        kernel.projections(mu, kernel.basis(v, (1.0, 0.0, 0.0)), g_m_s2)
        for mu, v in zip(_rows(accel_m_s2), _rows(vel_m_s), strict=True)
    ]
    along, den, num = np.array(rows, dtype=np.float64).reshape(-1, 3).T
    return mass_kg * along + drag_force_n, mass_kg * np.hypot(num, den), np.arctan2(num, den)


def drag_n(speed_m_s: FloatArray, lift_n: FloatArray, env: Envelope) -> FloatArray:
    """Drag of the parabolic polar D = q̄ S (C_D0 + k C_L²)."""
    speed, lift = np.broadcast_arrays(np.asarray(speed_m_s, float), np.asarray(lift_n, float))
    qs = 0.5 * env.air_density_kg_m3 * env.wing_area_m2 * speed**2
    rows = [
        kernel.drag(q, lf, env.cd0, env.cd_k)
        for q, lf in zip(qs.ravel(), lift.ravel(), strict=True)
    ]
    return np.array(rows, dtype=np.float64).reshape(speed.shape)


_CLAMPS = ("speed", "gamma", "lift", "bank", "thrust")


def invert_within_envelope(
    accel_m_s2: FloatArray,
    vel_m_s: FloatArray,
    env: Envelope,
    fallback_dir: FloatArray | None = None,
) -> SimpleNamespace:
    """Eq. 3 within the flight envelope for every row: (T, L, φ), the achieved and the lost μ,
    which clamp acted (``speed_limited``, …) and the basis."""
    mu, vel = _rows(accel_m_s2), _rows(vel_m_s)
    erec = record(env)[0]
    parts, tlb, achieved, flags = [], [], [], []
    for m, v, f in zip(mu, vel, _fallback_rows(fallback_dir, len(mu)), strict=True):
        b = kernel.basis(v, f)
        thrust, lift, bank, ach, limited = kernel.envelope(m, b, erec)
        parts.append(b)
        tlb.append((thrust, lift, bank))
        achieved.append(ach)
        flags.append(limited)
    t, lf, bk = np.array(tlb, dtype=np.float64).reshape(-1, 3).T
    ach_arr = np.array(achieved, dtype=np.float64).reshape(-1, 3)
    lost = np.array(mu, dtype=np.float64).reshape(-1, 3) - ach_arr
    flag_cols = np.array(flags, dtype=bool).reshape(-1, 5).T
    basis = _basis(np.array(parts, dtype=np.float64).reshape(-1, 6))
    limited = {f"{name}_limited": flag for name, flag in zip(_CLAMPS, flag_cols, strict=True)}
    return SimpleNamespace(
        thrust_n=t,
        lift_n=lf,
        bank_rad=bk,
        accel_achieved_m_s2=ach_arr,
        accel_lost_m_s2=lost,
        basis=basis,
        **limited,
    )


def attitude_setpoints(
    thrust_n: FloatArray,
    lift_n: FloatArray,
    bank_rad: FloatArray,
    speed_m_s: FloatArray,
    gamma_rad: FloatArray,
    env: Envelope,
) -> AttitudeSetpoints:
    """(T, L, φ) [N] to the attitude setpoint through the lift curve."""
    columns = np.broadcast_arrays(thrust_n, lift_n, bank_rad, speed_m_s, gamma_rad)
    erec = record(env)[0]
    rows = [
        kernel.setpoint(*map(float, r), erec)
        for r in zip(*(c.ravel() for c in columns), strict=True)
    ]
    roll, pitch, frac = np.array(rows, dtype=np.float64).reshape(-1, 3).T
    return AttitudeSetpoints(roll_ned_rad=roll, pitch_rad=pitch, thrust_frac=frac)
