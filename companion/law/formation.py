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
only neighbours within a cutoff d_c count (found by a sweep over the followers sorted along x),
with the shifted force k_r q² (1/d² − 1/d_c²), zero continuously at the cutoff.

The terms are defined once, per follower, in :mod:`companion.law.kernel`; this module holds
the equilibrium radius and the saturation over NumPy rows.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from companion.law import kernel
from companion.law.params import FormationParams

FloatArray = NDArray[np.float64]

__all__ = ["THOMSON_ENERGY", "equilibrium_radius_m", "saturate_norm"]

THOMSON_ENERGY = {1: 0.0, 2: 0.5, 3: math.sqrt(3.0), 4: 3.674234614, 5: 6.474691495, 6: 9.985281374}
"""Thomson energy e_N (Σ 1/d over pairs) of N unit charges on the unit sphere."""


def saturate_norm(vec: FloatArray, max_norm: float) -> FloatArray:
    """Scale each row of ``vec`` [..., 3] down to norm ``max_norm`` where it is longer (``inf``
    disables the saturation)."""
    vec = np.asarray(vec, dtype=np.float64)
    rows = [kernel.saturate(x, y, z, max_norm) for x, y, z in vec.reshape(-1, 3).tolist()]
    return np.array(rows, dtype=np.float64).reshape(vec.shape)


def equilibrium_radius_m(params: FormationParams, n: int) -> float:
    """Radius R* of the Eq. 6 + Eq. 8 equilibrium: k_s R³ (R² − r_a²) = e_N k_r q² / N.

    Exact for vertex-transitive Thomson configurations (N = 1, 2, 3, 4, 6); for N = 5 it is
    the mean radius, and above 6 it uses the asymptotic Thomson energy
    e_N ≈ N²/2 − 0.5515 N^{3/2}, so it is an estimate there (and ignores the cutoff).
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
