"""The "general APF" the paper compares against: radial Khatib repulsion only.

Khatib's repulsion from an obstacle simplified as a sphere about its centre (the paper's
Eq. 27 reading), with influence distance ρ0 (here the horizontal semi-axis A of the obstacle's
influence ellipsoid, so both methods react from the same distance):

    F_rep = η (1/d − 1/ρ0) / d² · (p − c)/d   for d < ρ0, else 0,   d = |p − c|.

Added to a goal attraction, it has an equilibrium wherever the two balance on the line through
the obstacle centre (the Fig. 8 "local minimum", a saddle in 3-D), and true minima in front of
a close pair of obstacles (tests P3/P3b).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from companion.law.obstacles import ObstacleField

FloatArray = NDArray[np.float64]

__all__ = ["khatib_repulsion"]


def khatib_repulsion(pos_m: FloatArray, field: ObstacleField, eta: float) -> FloatArray:
    """Sum of the radial Khatib repulsions of every obstacle on N points.

    Parameters
    ----------
    pos_m : ndarray, [N, 3]
    field : ObstacleField
        Centres and influence distances ρ0 = ``semi_axis_h_m``.
    eta : float
        Repulsion gain η.

    Returns
    -------
    ndarray, [N, 3]
        Finite everywhere (the centre itself, where the direction is undefined, gets the
        magnitude of d = 1e-6 m along +x).
    """
    if field.count == 0:
        return np.zeros_like(pos_m)
    delta = pos_m[:, None, :] - field.center_m[None, :, :]
    dist = np.linalg.norm(delta, axis=2)
    at_centre = dist < 1e-6
    delta = np.where(at_centre[:, :, None], np.array([1e-6, 0.0, 0.0]), delta)
    dist = np.maximum(dist, 1e-6)
    rho0 = field.semi_axis_h_m[None, :]
    mag = np.where(dist < rho0, eta * (1.0 / dist - 1.0 / rho0) / dist**2, 0.0)
    return ((mag / dist)[:, :, None] * delta).sum(axis=1)
