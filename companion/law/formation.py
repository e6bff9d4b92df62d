"""Follower formation terms: sphere attraction, like-charge repulsion, and their realisation.

Paper §III.A, with the corrections listed in docs/paper_reproduction.md:

* Eq. 6: F_na = −k_s Δ (d² − r_a²), Δ = p_n − p_l. It is −∇U of U = (k_s/4)(d² − r_a²)²; it
  grows like d³, so its magnitude is saturated.
* Eq. 7–10 as a vector: F_rep,n = k_r q² Σ_{i≠n} (p_n − p_i)/|p_n − p_i|³ with **equal,
  like** charges (unlike charges attract and would collide). Eq. 6 + Eq. 8 settle on the
  Thomson configuration of radius R* > r_a: k_s R³ (R² − r_a²) = e_N k_r q²/N.
* Optional planarity term F_plane = −k_plane (z_n − z_l) ẑ (not in the paper; a fixed-wing
  formation is kinder flown level).
* Realisation in the leader's translating frame (the Lemma's Eq. 16 in relative coordinates):
  u_n = sat(K_f F_n), v_d0 = v_l + u_n with |v_d0| clipped to the speed band.

Exact pairwise repulsion is used below ``FormationParams.neighbour_min_n`` followers; from there
a ``scipy.spatial.cKDTree`` neighbour cutoff keeps the cost ~N. With the cutoff the force is
shifted, k_r q² (1/d² − 1/d_c²), so it goes to zero continuously at the cutoff d_c.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from companion.law.elementwise import ArrayMath, Vec
from companion.law.params import FormationParams

FloatArray = NDArray[np.float64]

__all__ = [
    "THOMSON_ENERGY",
    "attraction_components",
    "coulomb_repulsion",
    "equilibrium_radius_m",
    "formation_force",
    "formation_force_rows",
    "neighbour_cutoff_m",
    "nominal_components",
    "nominal_velocity",
    "pair_components",
    "planarity_force",
    "saturate_components",
    "saturate_norm",
    "sphere_attraction",
    "velocity_tracking",
]

THOMSON_ENERGY = {1: 0.0, 2: 0.5, 3: math.sqrt(3.0), 4: 3.674234614, 5: 6.474691495, 6: 9.985281374}
"""Thomson energy e_N (Σ 1/d over pairs) of N unit charges on the unit sphere."""


def saturate_norm(vec: FloatArray, max_norm: float) -> FloatArray:
    """Scale each row of ``vec`` down to norm ``max_norm`` where it is longer (direction kept).

    Parameters
    ----------
    vec : ndarray, [..., 3]
    max_norm : float
        ``inf`` disables the saturation.

    Returns
    -------
    ndarray, [..., 3]
    """
    if math.isinf(max_norm):
        return vec
    return np.stack(
        saturate_components(ArrayMath, vec[..., 0], vec[..., 1], vec[..., 2], max_norm), axis=-1
    )


def saturate_components(xp: Any, x: Any, y: Any, z: Any, max_norm: float) -> Vec:
    """:func:`saturate_norm` on components (floats or [N] columns, ``xp`` their namespace)."""
    if math.isinf(max_norm):
        return x, y, z
    scale = xp.minimum(1.0, max_norm / xp.maximum(xp.sqrt(x * x + y * y + z * z), 1e-300))
    return x * scale, y * scale, z * scale


def sphere_attraction(rel_m: FloatArray, k_s: float, r_a_m: float, max_norm: float) -> FloatArray:
    """Attraction to the sphere of radius r_a about the leader (Eq. 6), saturated.

    Parameters
    ----------
    rel_m : ndarray, [N, 3]
        Δ = p_n − p_l.
    k_s, r_a_m : float
    max_norm : float
        Saturation of |F_na|.

    Returns
    -------
    ndarray, [N, 3]
        −k_s Δ (|Δ|² − r_a²), attracting from outside and repelling from inside.
    """
    return np.stack(
        attraction_components(
            ArrayMath, rel_m[:, 0], rel_m[:, 1], rel_m[:, 2], k_s, r_a_m, max_norm
        ),
        axis=1,
    )


def attraction_components(
    xp: Any, rx: Any, ry: Any, rz: Any, k_s: float, r_a_m: float, max_norm: float
) -> Vec:
    """:func:`sphere_attraction` (Eq. 6) on components of Δ = p_n − p_l."""
    gain = -k_s * (rx * rx + ry * ry + rz * rz - r_a_m**2)
    return saturate_components(xp, gain * rx, gain * ry, gain * rz, max_norm)


def neighbour_cutoff_m(params: FormationParams, n: int) -> float:
    """Repulsion cutoff: ``cutoff_spacings`` mean spacings r_a √(4π/N) of N points on the sphere."""
    return params.cutoff_spacings * params.r_a_m * math.sqrt(4.0 * math.pi / max(n, 1))


def coulomb_repulsion(
    pos_m: FloatArray, k_r_q2: float, floor_m: float, cutoff_m: float | None = None
) -> tuple[FloatArray, int]:
    """Like-charge repulsion between followers (vector Eq. 7–10).

    Parameters
    ----------
    pos_m : ndarray, [N, 3]
        Follower positions (finite).
    k_r_q2 : float
        k_r q², equal charges.
    floor_m : float
        Pairs closer than this count as coincident: the force takes the magnitude it has at
        ``floor_m`` and, if the positions are identical, a fixed direction (+x for the
        lower-index follower), so the pair separates deterministically.
    cutoff_m : float, optional
        None: exact pairwise sum. Otherwise a cKDTree neighbour search within ``cutoff_m`` and
        the shifted force k_r q² (1/d² − 1/d_c²).

    Returns
    -------
    force : ndarray, [N, 3]
    n_coincident : int
        Number of pairs closer than ``floor_m``.
    """
    n = pos_m.shape[0]
    if n < 2:
        return np.zeros_like(pos_m), 0
    incidence = None
    if cutoff_m is None:
        i, j, incidence = _all_pairs(n)
    else:
        pairs = cKDTree(pos_m).query_pairs(cutoff_m, output_type="ndarray")
        if pairs.shape[0] == 0:
            return np.zeros_like(pos_m), 0
        i, j = pairs[:, 0], pairs[:, 1]
    diff = pos_m[i] - pos_m[j]
    fx, fy, fz, close = pair_components(
        ArrayMath, diff[:, 0], diff[:, 1], diff[:, 2], k_r_q2, floor_m, cutoff_m
    )
    n_close = int(np.count_nonzero(close))
    f_pair = np.stack((fx, fy, fz), axis=1)
    if incidence is not None:
        return incidence @ f_pair, n_close
    force = np.empty_like(pos_m)
    for axis in range(3):
        force[:, axis] = np.bincount(i, f_pair[:, axis], minlength=n) - np.bincount(
            j, f_pair[:, axis], minlength=n
        )
    return force, n_close


@lru_cache(maxsize=16)
def _all_pairs(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp], FloatArray]:
    """Pairs i < j of n followers and the [n, P] incidence (+1 at i, −1 at j) that sums them."""
    i, j = np.triu_indices(n, 1)
    incidence = np.zeros((n, i.size))
    cols = np.arange(i.size)
    incidence[i, cols] = 1.0
    incidence[j, cols] = -1.0
    for arr in (i, j, incidence):
        arr.setflags(write=False)
    return i, j, incidence


def pair_components(
    xp: Any,
    dx: Any,
    dy: Any,
    dz: Any,
    k_r_q2: float,
    floor_m: float,
    cutoff_m: float | None,
) -> tuple[Any, Any, Any, Any]:
    """Force on i from j (Eq. 7 as a vector) of pair offsets p_i − p_j, and which are close.

    Floats or [P] columns (``xp`` their namespace); see :func:`coulomb_repulsion` for the
    separation floor and the cutoff.
    """
    dist = xp.sqrt(dx * dx + dy * dy + dz * dz)
    close = dist < floor_m
    if xp.any(close):
        identical = dist == 0.0
        dx = xp.where(identical, 1.0, dx)
        dy = xp.where(identical, 0.0, dy)
        dz = xp.where(identical, 0.0, dz)
        dist = xp.where(identical, 1.0, dist)
        # Direction of the pair kept, magnitude that of the floor distance.
        floored = xp.maximum(dist, floor_m)
        stretch = xp.where(close, floored / dist, 1.0)
        dx, dy, dz, dist = dx * stretch, dy * stretch, dz * stretch, floored
    mag = k_r_q2 / (dist * dist)
    if cutoff_m is not None:
        mag = xp.maximum(mag - k_r_q2 / cutoff_m**2, 0.0)
    scale = mag / dist
    return dx * scale, dy * scale, dz * scale, close


def formation_force_rows(
    xp: Any, pos_m: Any, leader_pos_m: Vec, params: FormationParams
) -> tuple[list[Vec], int]:
    """:func:`formation_force` for a few followers held as rows of floats (exact pairs).

    Parameters
    ----------
    xp : ScalarMath or the compiled namespace
    pos_m : sequence of (x, y, z)
        Follower positions (finite), fewer than ``params.neighbour_min_n``; the pair loop
        grows like N², so this is for a handful of followers.
    leader_pos_m : (x, y, z)
    params : FormationParams or FormationConstants

    Returns
    -------
    force : list of (F_x, F_y, F_z)
    n_coincident : int
    """
    lx, ly, lz = leader_pos_m
    n = len(pos_m)
    force_x, force_y, force_z = [], [], []
    for i in range(n):
        x, y, z = pos_m[i]
        rx, ry, rz = x - lx, y - ly, z - lz
        fx, fy, fz = attraction_components(
            xp, rx, ry, rz, params.k_s, params.r_a_m, params.attraction_max
        )
        if params.k_plane:
            fz = fz - params.k_plane * rz
        force_x.append(fx)
        force_y.append(fy)
        force_z.append(fz)
    n_close = 0
    for i in range(n):
        xi, yi, zi = pos_m[i]
        for j in range(i + 1, n):
            xj, yj, zj = pos_m[j]
            px, py, pz, close = pair_components(
                xp, xi - xj, yi - yj, zi - zj, params.k_r_q2, params.separation_floor_m, None
            )
            force_x[i] += px
            force_y[i] += py
            force_z[i] += pz
            force_x[j] -= px
            force_y[j] -= py
            force_z[j] -= pz
            n_close += close
    return [(force_x[i], force_y[i], force_z[i]) for i in range(n)], n_close


def planarity_force(rel_m: FloatArray, k_plane: float) -> FloatArray:
    """Optional level-formation term −k_plane (z_n − z_l) ẑ (not in the paper)."""
    force = np.zeros_like(rel_m)
    force[:, 2] = -k_plane * rel_m[:, 2]
    return force


def formation_force(
    pos_m: FloatArray, leader_pos_m: FloatArray, params: FormationParams
) -> tuple[FloatArray, int]:
    """F_n = F_na + F_rep,n (+ F_plane,n) for every follower (Eq. 4–11).

    Parameters
    ----------
    pos_m : ndarray, [N, 3]
        Follower positions (finite).
    leader_pos_m : ndarray, [3]
    params : FormationParams

    Returns
    -------
    force : ndarray, [N, 3]
    n_coincident : int
        Coincident follower pairs found by the repulsion.
    """
    rel = pos_m - leader_pos_m
    force = sphere_attraction(rel, params.k_s, params.r_a_m, params.attraction_max)
    n = pos_m.shape[0]
    cutoff = neighbour_cutoff_m(params, n) if n >= params.neighbour_min_n else None
    rep, n_close = coulomb_repulsion(pos_m, params.k_r_q2, params.separation_floor_m, cutoff)
    force += rep
    if params.k_plane:
        force += planarity_force(rel, params.k_plane)
    return force, n_close


def nominal_velocity(
    leader_vel_m_s: FloatArray, force: FloatArray, params: FormationParams
) -> FloatArray:
    """v_d0 = v_l + sat(K_f F_n), |v_d0| clipped to [speed_min, speed_max] (leader's frame).

    This is the Lemma's first-order flow (Eq. 16, l_r ≡ K_f k_s) written in the leader's
    translating frame, so the Lyapunov argument of Eq. 18–20 holds for the relative motion.

    Parameters
    ----------
    leader_vel_m_s : ndarray, [3]
    force : ndarray, [N, 3]
        F_n of :func:`formation_force`.
    params : FormationParams

    Returns
    -------
    ndarray, [N, 3]
    """
    lead = leader_vel_m_s if leader_vel_m_s.any() else np.array([1.0, 0.0, 0.0])
    fbx, fby, fbz = (lead / math.sqrt(float(lead @ lead))).tolist()
    lvx, lvy, lvz = leader_vel_m_s.tolist()
    return np.stack(
        nominal_components(
            ArrayMath,
            lvx,
            lvy,
            lvz,
            force[:, 0],
            force[:, 1],
            force[:, 2],
            params,
            (fbx, fby, fbz),
        ),
        axis=1,
    )


def nominal_components(
    xp: Any,
    lvx: float,
    lvy: float,
    lvz: float,
    fx: Any,
    fy: Any,
    fz: Any,
    params: FormationParams,
    fallback: Vec,
) -> Vec:
    """:func:`nominal_velocity` on components (floats or [N] columns, ``xp`` their namespace).

    ``fallback`` is the unit direction of a follower whose v_d0 is exactly zero (the leader's
    direction, +x if the leader is at rest); ``params`` a FormationParams or its
    FormationConstants (:mod:`companion.law.flat`).
    """
    ux, uy, uz = saturate_components(
        xp, params.k_f_s * fx, params.k_f_s * fy, params.k_f_s * fz, params.rel_speed_max_m_s
    )
    vx, vy, vz = lvx + ux, lvy + uy, lvz + uz
    if params.speed_min_m_s <= 0.0 and math.isinf(params.speed_max_m_s):
        return vx, vy, vz
    speed = xp.sqrt(vx * vx + vy * vy + vz * vz)
    clipped = xp.clip(speed, params.speed_min_m_s, params.speed_max_m_s)
    moving = speed > 0.0
    if xp.all(moving):
        scale = clipped / speed
        return vx * scale, vy * scale, vz * scale
    fbx, fby, fbz = fallback
    safe = xp.where(moving, speed, 1.0)
    return (
        xp.where(moving, vx / safe, fbx) * clipped,
        xp.where(moving, vy / safe, fby) * clipped,
        xp.where(moving, vz / safe, fbz) * clipped,
    )


def velocity_tracking(
    xp: Any,
    vel_cmd: Vec,
    vel: Vec,
    leader_accel: Vec,
    params: FormationParams,
) -> tuple[Any, Any, Any, Any]:
    """μ = sat(K_v (v_d − v_n) + v̇_l) (Eq. 2) on components, and whether |μ| was saturated.

    Parameters
    ----------
    xp : ScalarMath or ArrayMath
        Namespace of the components (:mod:`companion.law.elementwise`).
    vel_cmd, vel : (x, y, z)
        v_d and v_n: floats or [N] columns.
    leader_accel : (float, float, float)
        v̇_l.
    params : FormationParams or FormationConstants

    Returns
    -------
    (μ_x, μ_y, μ_z, saturated)
    """
    k_v = params.k_v_per_s
    rx = k_v * (vel_cmd[0] - vel[0]) + leader_accel[0]
    ry = k_v * (vel_cmd[1] - vel[1]) + leader_accel[1]
    rz = k_v * (vel_cmd[2] - vel[2]) + leader_accel[2]
    mx, my, mz = saturate_components(xp, rx, ry, rz, params.accel_max_m_s2)
    return mx, my, mz, (mx != rx) | (my != ry) | (mz != rz)


@lru_cache(maxsize=64)
def equilibrium_radius_m(params: FormationParams, n: int) -> float:
    """Radius R* of the Eq. 6 + Eq. 8 equilibrium: k_s R³ (R² − r_a²) = e_N k_r q² / N.

    Exact for vertex-transitive Thomson configurations (N = 1, 2, 3, 4, 6);
    for N = 5 it is the mean radius, and above 6 it uses the asymptotic Thomson energy
    e_N ≈ N²/2 − 0.5515 N^{3/2}, so it is an estimate there (and ignores the cutoff).

    Parameters
    ----------
    params : FormationParams
    n : int
        Number of followers.

    Returns
    -------
    float
        Cached per (params, n): the bisection costs tens of microseconds and the formation-level
        avoidance asks for it every cycle.
    """
    e_n = THOMSON_ENERGY.get(n, 0.5 * n * n - 0.5515 * n**1.5)
    rhs = e_n * params.k_r_q2 / max(n, 1)
    r_a = params.r_a_m
    lo, hi = r_a, r_a * 2.0 + 1.0
    while params.k_s * hi**3 * (hi**2 - r_a**2) < rhs:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if params.k_s * mid**3 * (mid**2 - r_a**2) < rhs:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
