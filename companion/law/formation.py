"""Follower formation terms: sphere attraction, like-charge repulsion, and their realisation.

Paper §III.A, corrected as in PAPER_NOTES A.2/A.5/A.6:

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

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from companion.law.params import FormationParams

FloatArray = NDArray[np.float64]

__all__ = [
    "THOMSON_ENERGY",
    "coulomb_repulsion",
    "equilibrium_radius_m",
    "formation_force",
    "neighbour_cutoff_m",
    "nominal_velocity",
    "planarity_force",
    "saturate_norm",
    "sphere_attraction",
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
    norm = np.sqrt((vec * vec).sum(axis=-1))[..., None]
    return vec * np.minimum(1.0, max_norm / np.maximum(norm, 1e-300))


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
    d2 = (rel_m * rel_m).sum(axis=1)
    return saturate_norm(-k_s * rel_m * (d2 - r_a_m**2)[:, None], max_norm)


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
    dist = np.sqrt((diff * diff).sum(axis=1))
    close = dist < floor_m
    n_close = int(np.count_nonzero(close))
    if n_close:
        identical = dist == 0.0
        diff[identical] = (1.0, 0.0, 0.0)
        dist = np.where(identical, 1.0, dist)
        # Direction of the pair kept, magnitude that of the floor distance.
        unit = diff / dist[:, None]
        dist = np.maximum(dist, floor_m)
        diff = np.where(close[:, None], unit * dist[:, None], diff)
    mag = k_r_q2 / dist**2
    if cutoff_m is not None:
        mag = np.maximum(mag - k_r_q2 / cutoff_m**2, 0.0)
    f_pair = diff * (mag / dist)[:, None]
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
    """v_d0 = v_l + sat(K_f F_n), |v_d0| clipped to [speed_min, speed_max] (PAPER_NOTES A.6).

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
    rel_vel = saturate_norm(params.k_f_s * force, params.rel_speed_max_m_s)
    v = leader_vel_m_s + rel_vel
    if params.speed_min_m_s <= 0.0 and math.isinf(params.speed_max_m_s):
        return v
    speed = np.sqrt((v * v).sum(axis=1))
    clipped = np.minimum(np.maximum(speed, params.speed_min_m_s), params.speed_max_m_s)
    moving = speed > 0.0
    if moving.all():
        return v * (clipped / speed)[:, None]
    fallback = leader_vel_m_s if leader_vel_m_s.any() else np.array([1.0, 0.0, 0.0])
    fallback = fallback / math.sqrt(float(fallback @ fallback))
    direction = np.where(moving[:, None], v / np.where(moving, speed, 1.0)[:, None], fallback)
    return direction * clipped[:, None]


def equilibrium_radius_m(params: FormationParams, n: int) -> float:
    """Radius R* of the Eq. 6 + Eq. 8 equilibrium: k_s R³ (R² − r_a²) = e_N k_r q² / N.

    Exact for vertex-transitive Thomson configurations (N = 1, 2, 3, 4, 6; PAPER_NOTES A.5);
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
