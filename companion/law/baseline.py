"""The "general APF" the paper compares against: radial Khatib repulsion only.

Khatib's repulsion from an obstacle simplified as a sphere about its centre (the paper's
Eq. 27 reading), with influence distance ρ0 (here the horizontal semi-axis A of the obstacle's
influence ellipsoid, so both methods react from the same distance):

    F_rep = η (1/d − 1/ρ0) / d² · (p − c)/d   for d < ρ0, else 0,   d = |p − c|.

Added to a goal attraction, it has an equilibrium wherever the two balance on the line through
the obstacle centre (the Fig. 8 "local minimum", a saddle in 3-D), and true minima in front of
a close pair of obstacles (tests P3/P3b). The term is :func:`companion.law.kernel.khatib`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from companion.law import kernel
from companion.law.obstacles import ObstacleField

FloatArray = NDArray[np.float64]

__all__ = ["khatib_repulsion"]


def khatib_repulsion(pos_m: FloatArray, field: ObstacleField, eta: float) -> FloatArray:
    """Sum of the radial Khatib repulsions [N, 3] of every obstacle of ``field`` (centres,
    ρ0 = ``semi_axis_h_m``) on N points, gain η; finite everywhere (at a centre itself, the
    magnitude of d = 1e-6 m along +x)."""
    pos = np.asarray(pos_m, dtype=np.float64)
    out = np.empty_like(pos)
    kernel.khatib_rows(pos, field.regions, eta, out)
    return out
