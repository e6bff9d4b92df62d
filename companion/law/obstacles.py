"""Obstacle avoidance with rotational fields around vertical cylinders (paper §V, corrected).

Geometry. An obstacle is a vertical cylinder (centre c, radius r, half-height h). Its influence
region is an ellipsoid of revolution with the axis **up** (Eq. 21 puts it on y, a
typo), semi-axes A (horizontal) and B (vertical):

    ρ_E(p) = √(Δx²/A² + Δy²/A² + Δz²/B²),  Δ = p − c,    ρ_E = 1 on the boundary (Eq. 27).

Eq. 21 gives A = √3 r, B = √3 h (the Löwner ellipsoid of the bounding box). The law scales it
by ``eq21_scale``, optionally enlarges A to the reaction distance a fixed wing needs,
D = √(r_s (r_s + 2R)) + V τ with r_s = r + d_s, and always enlarges both so
that the rim of the safety cylinder (r + d_s, h + d_s) lies at ρ_E ≤ 0.8, leaving room for the
normal modulation to act.

Fields. With the outward normal g ∝ ∇ρ_E, the four rotational fields are tangents of the level
sets of ρ_E (so they cannot lead inward in the kinematic limit):

    t_cw  = unit(−ẑ × g) ∝ (Δy, −Δx, 0)                  Eq. 31 (and the corrected Eq. 23)
    t_ccw = −t_cw                                         Eq. 32 / corrected Eq. 24
    t_up  = unit(ê⊥ × g), ê⊥ = ẑ × ê_h                    corrected Eq. 34, with a = A/B
          ∝ (a Δz cos ψ, a Δz sin ψ, −s/a),  s = Δ·ê_h
    t_down = −t_up                                        Eq. 35 / 26

(the printed Eq. 23/24 are saddles and the printed Eq. 25/34 have a sign error on the
(y − y0) sin φ term). Eq. 39 is a vector normalisation t̂ = F/‖F‖; the
printed per-component form is sign(F).

Several regions. Where influence regions overlap, the law uses the combined weight
Φ = Σ_j (1/ρ_j − 1)₊ and its outward normal g = Σ_j ∇ρ_j/ρ_j² (over the regions the aircraft is
in), so a close pair behaves as one obstacle: the rotation does not cancel in the gap between
two cylinders, which is what lets P3b escape the baseline's trap. For one obstacle this is
exactly w = k_w (1/ρ_E − 1) and g ∥ ∇ρ_E.

Blend (direction form of Eq. 29/30, whose printed units do not close):
v = |v_d0|·unit(v̂_d0 + k_w Φ t̂).
Then, per obstacle, the normal modulation removes the inward component, in full once the
aircraft is inside the level of the safety rim: λ = clip((1 − ρ)/(1 − ρ_safe), 0, 1),
v ← v − λ min(v·n̂, 0) n̂.

Second-order aircraft track the commanded velocity with a lag, so :func:`kernel.braking` also
bounds the inward acceleration so that an inward motion stops on the safety shell (an addition
to the paper, whose Fig. 8 UAV is first-order).

Beside a tall cylinder the rim level ρ_safe lies far off the wall (for the fixed-wing tower,
76 m from the axis at mid-height against a 40 m safety radius), so a full modulation from
ρ_safe keeps an aircraft out of a slot that passes close to, but outside, the safety shell.
With ``directional_safety`` the full level is instead the level of the safety cylinder on the
ray through the aircraft (:func:`kernel.safety_level`), which is ρ_safe only towards the rim.

Mode choice at entry, latched until the aircraft is outside every region by
``exit_hysteresis``: least steering (max v̂·t̂_k, minus a penalty on the vertical modes), ties
within ``tie_tolerance`` broken in the order cw, ccw, up, down; or the literal paper rule
(Eq. 33: cw if wrap(φ_n − ρ_n) ≥ 0; Eq. 36: up if γ_n ≥ ϑ_n; Eq. 37/38: the x–y field if
|γ_n − ζ_n| < |φ_n − χ_n|, else the vertical one). As printed the plane rule picks the field
that is *worse* aligned with the velocity (Eq. 37–38); it is kept behind
``ModeRule.PAPER`` for comparison. A latched mode chosen from the velocity at entry can turn
out to lead the wrong way round once v_d0 turns (a formation slot that moves past the
obstacle); with a finite ``mode_switch_margin`` the least-steering rule is re-applied to v̂_d0
while latched (the same scores and the same tie order as at entry), and the mode switches when
the tangent it picks fits v̂_d0 better than the latched one by that margin.

The terms are defined once, on one aircraft, in :mod:`companion.law.kernel`; this module sizes
the influence regions and runs the terms over [N, 3] rows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.law import kernel
from companion.law.kernel import RHO_SAFE_MAX
from companion.law.layout import record
from companion.law.params import AvoidanceParams

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int8]
BoolArray = NDArray[np.bool_]

__all__ = [
    "AvoidanceResult",
    "Obstacle",
    "ObstacleField",
    "avoid",
    "influence_field",
    "influence_semi_axes",
    "reaction_distance_m",
]


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A vertical cylinder, ENU (``center_m`` is the centre of its volume).

    Raises
    ------
    ValueError
        If the centre is not three finite numbers or a size is not finite and positive.
    """

    center_m: FloatArray
    radius_m: float
    half_height_m: float

    def __post_init__(self) -> None:
        c = np.array(self.center_m, dtype=np.float64).reshape(-1)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"Obstacle.center_m must be 3 finite numbers, got {self.center_m!r}")
        c.setflags(write=False)
        object.__setattr__(self, "center_m", c)
        for name in ("radius_m", "half_height_m"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"Obstacle.{name} must be finite and > 0, got {value!r}")
            object.__setattr__(self, name, value)


@dataclass(frozen=True, slots=True)
class ObstacleField:
    """M obstacles packed into arrays, with their influence ellipsoids.

    Attributes
    ----------
    center_m : ndarray, [M, 3]
    radius_m, half_height_m : ndarray, [M]
        Cylinder (after any inflation).
    semi_axis_h_m, semi_axis_v_m : ndarray, [M]
        A and B of the influence ellipsoid.
    rho_safe : ndarray, [M]
        Ellipsoid level of the rim of the cylinder inflated by d_s.
    regions : ndarray, [M, 10]
        The rows the compiled terms read (``kernel.REGION_COLUMNS``).
    """

    center_m: FloatArray
    radius_m: FloatArray
    half_height_m: FloatArray
    semi_axis_h_m: FloatArray
    semi_axis_v_m: FloatArray
    rho_safe: FloatArray
    regions: FloatArray

    @property
    def count(self) -> int:
        """Number of obstacles M."""
        return int(self.regions.shape[0])


def reaction_distance_m(
    clear_radius_m: float, turn_radius_m: float, speed_m_s: float, lag_s: float
) -> float:
    """Head-on reaction distance D = √(r_s (r_s + 2R)) + V τ (fixed-wing sizing rule).

    r_s is the radius to clear (cylinder radius plus safety distance), R the turn radius flown
    during the avoidance, V τ the distance flown before the turn is established.
    """
    return math.sqrt(clear_radius_m * (clear_radius_m + 2.0 * turn_radius_m)) + speed_m_s * lag_s


def influence_semi_axes(
    radius_m: float, half_height_m: float, params: AvoidanceParams
) -> tuple[float, float]:
    """Semi-axes (A, B) of the influence ellipsoid of one cylinder (see the module docstring)."""
    a = params.eq21_scale * math.sqrt(3.0) * radius_m
    b = params.eq21_scale * math.sqrt(3.0) * half_height_m
    if params.size_by_reaction:
        react = reaction_distance_m(
            radius_m + params.safety_m,
            params.reaction_turn_radius_m,
            params.reaction_speed_m_s,
            params.reaction_lag_s,
        )
        a = max(a, react + params.reaction_margin_m)
    rs, hs = radius_m + params.safety_m, half_height_m + params.safety_m
    rim = math.sqrt((rs / a) ** 2 + (hs / b) ** 2)
    if rim > RHO_SAFE_MAX:
        grow = rim / RHO_SAFE_MAX
        a, b = a * grow, b * grow
    return a, b


def influence_field(
    obstacles: Sequence[Obstacle], params: AvoidanceParams, inflate_m: float = 0.0
) -> ObstacleField:
    """Pack obstacles (optionally inflated by ``inflate_m`` in radius and half-height).

    Formation-level avoidance inflates each cylinder by R* (the safety d_s is added by the
    modulation as for any aircraft). The law builds its fields once per flight
    (:class:`companion.law.cycle.LawContext`).
    """
    m = len(obstacles)
    centers = np.array([o.center_m for o in obstacles], dtype=np.float64).reshape(m, 3)
    radius = np.array([o.radius_m + inflate_m for o in obstacles], dtype=np.float64)
    half = np.array([o.half_height_m + inflate_m for o in obstacles], dtype=np.float64)
    axes = [influence_semi_axes(r, h, params) for r, h in zip(radius, half, strict=True)]
    a = np.array([ab[0] for ab in axes], dtype=np.float64)
    b = np.array([ab[1] for ab in axes], dtype=np.float64)
    rho_safe = np.sqrt(((radius + params.safety_m) / a) ** 2 + ((half + params.safety_m) / b) ** 2)
    regions = np.empty((m, len(kernel.REGION_COLUMNS)))
    regions[:, :3] = centers
    regions[:, 3], regions[:, 4], regions[:, 5], regions[:, 6] = a**-2, b**-2, 1.0 / a, a
    regions[:, 7], regions[:, 8], regions[:, 9] = radius, half, rho_safe
    for arr in (centers, radius, half, a, b, rho_safe, regions):
        arr.setflags(write=False)
    return ObstacleField(centers, radius, half, a, b, rho_safe, regions)


@dataclass(frozen=True, slots=True)
class AvoidanceResult:
    """Output of :func:`avoid`.

    Attributes
    ----------
    vel_cmd_m_s : ndarray, [N, 3]
        Commanded velocity after the blend and the modulation.
    modes : ndarray of int8, [N]
        Latched modes (AvoidanceMode codes).
    rho_min : ndarray, [N]
        Smallest ellipsoid level over the obstacles (inf without obstacles).
    in_region, inside_obstacle : ndarray of bool, [N]
        Inside at least one influence region; inside a solid cylinder.
    rho, clearance_m, safe_level : ndarray, [N, M]
        Ellipsoid level, signed distance to the cylinder and the level at which the
        modulation and the braking act in full (``rho_safe``, or with ``directional_safety``
        the safety cylinder's level in the aircraft's direction) of every obstacle.
    normal : ndarray, [N, M, 3]
        Outward unit normal n̂ of the level set through each aircraft.
    rho_safe : ndarray, [M]
        Ellipsoid level of each safety rim (from the field).
    terms : ndarray, [N, M, 6]
        The same per-obstacle numbers as the braking reads them (``kernel.TERM_COLUMNS``).
    """

    vel_cmd_m_s: FloatArray
    modes: IntArray
    rho_min: FloatArray
    in_region: BoolArray
    inside_obstacle: BoolArray
    rho: FloatArray
    normal: FloatArray
    clearance_m: FloatArray
    rho_safe: FloatArray
    safe_level: FloatArray
    terms: FloatArray


def avoid(
    v_nominal: FloatArray,
    pos_m: FloatArray,
    vel_m_s: FloatArray,
    modes: ArrayLike,
    field: ObstacleField,
    params: AvoidanceParams,
) -> AvoidanceResult:
    """Rotational-field avoidance (module docstring) of N aircraft held as [N, 3] rows.

    ``v_nominal`` is v_d0, the velocity each would fly without obstacles; the velocities pick
    the mode and the vertical plane (where zero, v_d0 is used); ``modes`` are the latched modes
    of the previous cycle.
    """
    pos = np.asarray(pos_m, dtype=np.float64)
    n, m = pos.shape[0], field.count
    vel_cmd, new_modes = np.empty((n, 3)), np.empty(n, dtype=np.int8)
    rho_min, flags, terms = np.empty(n), np.empty((n, 2), dtype=bool), np.empty((n, m, 6))
    kernel.avoid_rows(
        np.asarray(v_nominal, dtype=np.float64),
        pos,
        np.asarray(vel_m_s, dtype=np.float64),
        np.asarray(modes, dtype=np.int8),
        field.regions,
        record(params)[0],
        vel_cmd,
        new_modes,
        rho_min,
        flags,
        terms,
    )
    return AvoidanceResult(
        vel_cmd,
        new_modes,
        rho_min,
        flags[:, 0],
        flags[:, 1],
        terms[..., 0],
        terms[..., 1:4],
        terms[..., 4],
        field.rho_safe,
        terms[..., 5],
        terms,
    )
