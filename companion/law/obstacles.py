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

Second-order aircraft track the commanded velocity with a lag, so :func:`normal_braking` also
bounds the inward acceleration so that an inward motion stops on the safety shell (an addition
to the paper, whose Fig. 8 UAV is first-order).

Beside a tall cylinder the rim level ρ_safe lies far off the wall (for the fixed-wing tower,
76 m from the axis at mid-height against a 40 m safety radius), so a full modulation from
ρ_safe keeps an aircraft out of a slot that passes close to, but outside, the safety shell.
With ``directional_safety`` the full level is instead the level of the safety cylinder on the
ray through the aircraft (:func:`safety_level`), which is ρ_safe only towards the rim.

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

Every term is written once, on vector components, against the math namespaces of
:mod:`companion.law.elementwise`: :func:`avoid_components` and :func:`braking_components` run on
plain floats for one aircraft (the cycle's path for a few followers, and the virtual leader) and
on [N] columns, one obstacle at a time, for a whole formation (:func:`avoid`,
:func:`normal_braking` and the cycle's batched path).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.law.elementwise import ArrayMath, Vec
from companion.law.params import AvoidanceMode, AvoidanceParams

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int8]
BoolArray = NDArray[np.bool_]

__all__ = [
    "AvoidanceResult",
    "Avoided",
    "Obstacle",
    "ObstacleField",
    "ObstacleTerms",
    "Region",
    "avoid",
    "avoid_components",
    "braking_components",
    "cylinder_clearance_m",
    "ellipsoid_level",
    "influence_field",
    "influence_semi_axes",
    "level_components",
    "normal_braking",
    "reaction_distance_m",
    "rotational_tangents",
    "safety_level",
    "tangent_components",
]

RHO_SAFE_MAX = 0.8
"""Largest ellipsoid level allowed for the rim of the safety cylinder."""
_BRAKE_ROOM_MIN_M = 0.05
_NONE = int(AvoidanceMode.NONE)
_CW, _CCW, _UP, _DOWN = (
    int(AvoidanceMode.CW),
    int(AvoidanceMode.CCW),
    int(AvoidanceMode.UP),
    int(AvoidanceMode.DOWN),
)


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


class Region(NamedTuple):
    """One obstacle of an :class:`ObstacleField` as floats: what the component functions read."""

    cx: float
    cy: float
    cz: float
    inv_a2: float
    """1/A²."""
    inv_b2: float
    """1/B²."""
    inv_a: float
    """1/A: the gradient of ρ_E (along +x) at the exact centre, where it is undefined."""
    radius_m: float
    half_height_m: float
    rho_safe: float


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
    inv_axes2 : ndarray, [M, 3]
        Diagonal of the ellipsoid matrix, (1/A², 1/A², 1/B²).
    regions : tuple of Region
        The same numbers per obstacle as floats.
    """

    center_m: FloatArray
    radius_m: FloatArray
    half_height_m: FloatArray
    semi_axis_h_m: FloatArray
    semi_axis_v_m: FloatArray
    rho_safe: FloatArray
    inv_axes2: FloatArray
    regions: tuple[Region, ...]

    @property
    def count(self) -> int:
        """Number of obstacles M."""
        return len(self.regions)


def reaction_distance_m(
    clear_radius_m: float, turn_radius_m: float, speed_m_s: float, lag_s: float
) -> float:
    """Head-on reaction distance D = √(r_s (r_s + 2R)) + V τ (fixed-wing sizing rule).

    Parameters
    ----------
    clear_radius_m : float
        r_s: the radius to clear (cylinder radius plus safety distance).
    turn_radius_m : float
        R: the turn radius flown during the avoidance.
    speed_m_s, lag_s : float
        Speed and the lag before the turn is established.

    Returns
    -------
    float
        Distance from the centre at which a maximum-rate turn must start.
    """
    return math.sqrt(clear_radius_m * (clear_radius_m + 2.0 * turn_radius_m)) + speed_m_s * lag_s


def influence_semi_axes(
    radius_m: float, half_height_m: float, params: AvoidanceParams
) -> tuple[float, float]:
    """Semi-axes (A, B) of the influence ellipsoid of one cylinder (see the module docstring).

    Parameters
    ----------
    radius_m, half_height_m : float
    params : AvoidanceParams

    Returns
    -------
    (float, float)
    """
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


class _LastField:
    """The field of the previous :func:`influence_field` call, found again by identity.

    The law asks for the same field every cycle with the very same (frozen) obstacles and
    parameters; comparing identities is cheaper than hashing them for the cache. The entry
    holds references to its keys, so their identities cannot be reused while it lives.
    """

    __slots__ = ("field", "inflate_m", "obstacles", "params")

    def __init__(self) -> None:
        self.obstacles: tuple[Obstacle, ...] = ()
        self.params: AvoidanceParams | None = None
        self.inflate_m = 0.0
        self.field: ObstacleField | None = None


_LAST_FIELD = _LastField()


def influence_field(
    obstacles: Sequence[Obstacle], params: AvoidanceParams, inflate_m: float = 0.0
) -> ObstacleField:
    """Pack obstacles (optionally inflated by ``inflate_m`` in radius and half-height).

    Parameters
    ----------
    obstacles : sequence of Obstacle
    params : AvoidanceParams
    inflate_m : float
        Formation-level avoidance inflates each cylinder by R* (the safety d_s is added by the
        modulation as for any aircraft).

    Returns
    -------
    ObstacleField
        Built once per distinct (obstacles, params, inflation) and then reused: the law calls
        this every cycle with an obstacle list that rarely changes.
    """
    last = _LAST_FIELD
    if (
        params is last.params
        and inflate_m == last.inflate_m
        and len(obstacles) == len(last.obstacles)
    ):
        for a, b in zip(obstacles, last.obstacles, strict=True):
            if a is not b:
                break
        else:
            return last.field  # type: ignore[return-value]
    key = tuple((tuple(o.center_m.tolist()), o.radius_m, o.half_height_m) for o in obstacles)
    field = _packed_field(key, params, float(inflate_m))
    last.obstacles, last.params, last.inflate_m, last.field = (
        tuple(obstacles),
        params,
        float(inflate_m),
        field,
    )
    return field


@lru_cache(maxsize=64)
def _packed_field(
    key: tuple[tuple[tuple[float, ...], float, float], ...],
    params: AvoidanceParams,
    inflate_m: float,
) -> ObstacleField:
    m = len(key)
    centers = np.array([c for c, _, _ in key], dtype=np.float64).reshape(m, 3)
    radius = np.array([r + inflate_m for _, r, _ in key], dtype=np.float64)
    half = np.array([h + inflate_m for _, _, h in key], dtype=np.float64)
    axes = [influence_semi_axes(r, h, params) for r, h in zip(radius, half, strict=True)]
    a = np.array([ab[0] for ab in axes], dtype=np.float64)
    b = np.array([ab[1] for ab in axes], dtype=np.float64)
    rho_safe = np.sqrt(((radius + params.safety_m) / a) ** 2 + ((half + params.safety_m) / b) ** 2)
    inv2 = np.stack((a**-2, a**-2, b**-2), axis=1).reshape(m, 3)
    for arr in (centers, radius, half, a, b, rho_safe, inv2):
        arr.setflags(write=False)
    regions = tuple(
        Region(*c, i2[0], i2[2], 1.0 / ah, r, h, rs)
        for c, i2, ah, r, h, rs in zip(
            centers.tolist(),
            inv2.tolist(),
            a.tolist(),
            radius.tolist(),
            half.tolist(),
            rho_safe.tolist(),
            strict=True,
        )
    )
    return ObstacleField(centers, radius, half, a, b, rho_safe, inv2, regions)


def level_components(xp: Any, dx: Any, dy: Any, dz: Any, inv_a2: Any, inv_b2: Any) -> Any:
    """ρ_E of offsets Δ = p − c on components: √((Δx² + Δy²)/A² + Δz²/B²) (Eq. 27, §A.6)."""
    return xp.sqrt((dx * dx + dy * dy) * inv_a2 + dz * dz * inv_b2)


def _gradient(xp: Any, dx: Any, dy: Any, dz: Any, rho: Any, region: Region) -> Vec:
    """∇ρ_E = M Δ / ρ_E (outward); (1/A, 0, 0) at the exact centre, where it is undefined."""
    r = xp.maximum(rho, 1e-12)
    gx, gy, gz = dx * region.inv_a2 / r, dy * region.inv_a2 / r, dz * region.inv_b2 / r
    at_centre = rho < 1e-12
    if xp.any(at_centre):
        gx = xp.where(at_centre, region.inv_a, gx)
        gy = xp.where(at_centre, 0.0, gy)
        gz = xp.where(at_centre, 0.0, gz)
    return gx, gy, gz


def _clearance(xp: Any, horiz: Any, vert: Any, region: Region) -> Any:
    """Signed distance from the solid cylinder of offsets with |Δ_h| = ``horiz``, |Δz| = ``vert``
    (negative inside)."""
    radial = horiz - region.radius_m
    axial = vert - region.half_height_m
    outside = xp.hypot(xp.maximum(radial, 0.0), xp.maximum(axial, 0.0))
    return outside + xp.minimum(xp.maximum(radial, axial), 0.0)


def _safety_level(xp: Any, horiz: Any, vert: Any, rho: Any, region: Region, safety_m: float) -> Any:
    """:func:`safety_level` of offsets with |Δ_h| = ``horiz``, |Δz| = ``vert`` and level ρ_E."""
    scale_h = (region.radius_m + safety_m) / xp.maximum(horiz, 1e-12)
    scale_v = (region.half_height_m + safety_m) / xp.maximum(vert, 1e-12)
    return xp.minimum(xp.minimum(scale_h, scale_v) * rho, region.rho_safe)


_X = (1.0, 0.0, 0.0)
_Z = (0.0, 0.0, 1.0)


def _unit(xp: Any, x: Any, y: Any, z: Any, fallback: Vec) -> Vec:
    """(x, y, z) normalised; where shorter than 1e-12, the fallback vector."""
    norm = xp.sqrt(x * x + y * y + z * z)
    long_enough = norm > 1e-12
    if xp.all(long_enough):
        return x / norm, y / norm, z / norm
    fx, fy, fz = fallback
    safe = xp.maximum(norm, 1e-300)
    return (
        xp.where(long_enough, x / safe, fx),
        xp.where(long_enough, y / safe, fy),
        xp.where(long_enough, z / safe, fz),
    )


def _columns(rows: FloatArray) -> Vec:
    return rows[..., 0], rows[..., 1], rows[..., 2]


def ellipsoid_level(pos_m: FloatArray, field: ObstacleField) -> tuple[FloatArray, FloatArray]:
    """Ellipsoidal distance ρ_E and its gradient for N points and M obstacles.

    Parameters
    ----------
    pos_m : ndarray, [N, 3]
    field : ObstacleField

    Returns
    -------
    rho : ndarray, [N, M]
        ρ_E (1 on the influence boundary).
    grad : ndarray, [N, M, 3]
        ∇ρ_E = M Δ / ρ_E (outward). At the exact centre, where it is undefined, (1/A, 0, 0).
    """
    px, py, pz = _columns(pos_m)
    n = pos_m.shape[0]
    rho = np.empty((n, field.count))
    grad = np.empty((n, field.count, 3))
    for j, reg in enumerate(field.regions):
        dx, dy, dz = px - reg.cx, py - reg.cy, pz - reg.cz
        rho[:, j] = level_components(ArrayMath, dx, dy, dz, reg.inv_a2, reg.inv_b2)
        grad[:, j] = np.stack(_gradient(ArrayMath, dx, dy, dz, rho[:, j], reg), axis=-1)
    return rho, grad


def cylinder_clearance_m(pos_m: FloatArray, field: ObstacleField) -> FloatArray:
    """Signed distance from each point to each solid cylinder (negative inside).

    Parameters
    ----------
    pos_m : ndarray, [N, 3]
    field : ObstacleField

    Returns
    -------
    ndarray, [N, M]
    """
    px, py, pz = _columns(pos_m)
    return np.stack(
        [
            _clearance(ArrayMath, np.hypot(px - r.cx, py - r.cy), np.abs(pz - r.cz), r)
            for r in field.regions
        ],
        axis=-1,
    ).reshape(pos_m.shape[0], field.count)


def safety_level(
    pos_m: FloatArray, rho: FloatArray, field: ObstacleField, safety_m: float
) -> FloatArray:
    """Level ρ_E of the safety cylinder (r + d_s, h + d_s) on the ray from its centre to each point.

    ρ_E is homogeneous in Δ, so the shell point λΔ with λ = min((r + d_s)/|Δ_h|, (h + d_s)/|Δz|)
    has the level λ ρ_E. It equals the rim level ``rho_safe`` only in the rim's direction and is
    much lower beside the middle of a tall cylinder, where the rim level would hold an aircraft
    far off the wall.

    Parameters
    ----------
    pos_m : ndarray, [N, 3]
    rho : ndarray, [N, M]
        ρ_E of the points (:func:`ellipsoid_level`).
    field : ObstacleField
    safety_m : float

    Returns
    -------
    ndarray, [N, M]
        At most ``field.rho_safe``.
    """
    px, py, pz = _columns(pos_m)
    return np.stack(
        [
            _safety_level(
                ArrayMath, np.hypot(px - r.cx, py - r.cy), np.abs(pz - r.cz), rho[:, j], r, safety_m
            )
            for j, r in enumerate(field.regions)
        ],
        axis=-1,
    ).reshape(rho.shape)


def tangent_components(xp: Any, outward: Vec, heading: Vec) -> tuple[Vec, Vec]:
    """t_cw and t_up of unit outward normals g and horizontal unit courses ê_h.

    t_cw = unit(−ẑ × g) (Eq. 31, the corrected Eq. 23) and t_up = unit(ê⊥ × g) with
    ê⊥ = ẑ × ê_h (the corrected Eq. 34); t_ccw = −t_cw and t_down = −t_up (Eq. 32, 35).
    """
    g_x, g_y, g_z = outward
    # −ẑ × g = (g_y, −g_x, 0). On the ellipsoid's axis g is vertical and the horizontal
    # rotation has no direction: take +x there (any fixed choice ⊥ g).
    t_cw = _unit(xp, g_y, -g_x, 0.0, _X)
    # ê⊥ = ẑ × ê_h = (−h_y, h_x, 0);  t_up = ê⊥ × g.
    p_x, p_y = -heading[1], heading[0]
    t_up = _unit(xp, p_y * g_z, -p_x * g_z, p_x * g_y - p_y * g_x, _Z)
    return t_cw, t_up


def rotational_tangents(outward: FloatArray, heading_dir: FloatArray) -> FloatArray:
    """The four rotational-field directions (cw, ccw, up, down) as unit tangents.

    Parameters
    ----------
    outward : ndarray, [N, 3]
        Outward normal g of the level set the aircraft is on (any positive length).
    heading_dir : ndarray, [N, 3]
        Horizontal unit course ê_h that fixes the vertical plane of the up/down fields.

    Returns
    -------
    ndarray, [N, 4, 3]
        Unit tangents in the order of :class:`AvoidanceMode` CW, CCW, UP, DOWN; all are ⊥ g.
    """
    t_cw, t_up = tangent_components(ArrayMath, _columns(outward), _columns(heading_dir))
    cw = np.stack(np.broadcast_arrays(*t_cw), axis=-1)
    up = np.stack(np.broadcast_arrays(*t_up), axis=-1)
    return np.stack((cw, -cw, up, -up), axis=1)


def _scores(xp: Any, direction: Vec, t_cw: Vec, t_up: Vec, params: AvoidanceParams) -> Vec:
    """Least-steering scores v̂·t̂_k of (cw, ccw, up, down), the vertical ones penalised."""
    ux, uy, uz = direction
    s_cw = t_cw[0] * ux + t_cw[1] * uy + t_cw[2] * uz
    s_up = t_up[0] * ux + t_up[1] * uy + t_up[2] * uz
    if params.horizontal_only:
        return s_cw, -s_cw, -math.inf, -math.inf
    penalty = params.vertical_penalty
    return s_cw, -s_cw, s_up - penalty, -s_up - penalty


def _least_steering(xp: Any, scores: Vec, tolerance: float) -> Any:
    """Index (0 cw … 3 down) of the best score; ties within ``tolerance`` go to the first."""
    s0, s1, s2, s3 = scores
    cut = xp.maximum(xp.maximum(s0, s1), xp.maximum(s2, s3)) - tolerance
    return xp.where(s0 >= cut, 0, xp.where(s1 >= cut, 1, xp.where(s2 >= cut, 2, 3)))


def _paper_rule(
    xp: Any, vel_dir: Vec, t_cw: Vec, t_up: Vec, to_centre: Vec, params: AvoidanceParams
) -> Any:
    """Literal Eq. 33/36 side choice and Eq. 37/38 plane choice (angles wrapped): a mode code."""
    ux, uy, uz = vel_dir
    phi = xp.arctan2(uy, ux)
    gamma = xp.arctan2(uz, xp.hypot(ux, uy))
    cx, cy, cz = to_centre
    rho_n = xp.arctan2(cy, cx)
    theta_n = xp.arctan2(cz, xp.hypot(cx, cy))
    # The printed "≥" sends an exact alignment to cw / up; the tolerance makes that hold
    # under round-off too.
    tol = params.tie_tolerance
    cw = xp.wrap_pi(phi - rho_n) >= -tol
    up = gamma - theta_n >= -tol
    side = xp.where(cw, 1.0, -1.0)
    above = xp.where(up, 1.0, -1.0)
    chi = xp.arctan2(side * t_cw[1], side * t_cw[0])
    vx, vy, vz = above * t_up[0], above * t_up[1], above * t_up[2]
    zeta = xp.arctan2(vz, vx * xp.cos(phi) + vy * xp.sin(phi))
    # Strict "<" as printed: a tie takes the "else" branch (Eq. 38, the vertical field).
    use_xy = xp.abs(xp.wrap_pi(gamma - zeta)) < xp.abs(xp.wrap_pi(phi - chi)) - tol
    mode_xy = xp.where(cw, _CW, _CCW)
    if params.horizontal_only:
        return mode_xy
    mode_v = xp.where(up, _UP, _DOWN)
    return xp.where(use_xy, mode_xy, mode_v)


class ObstacleTerms(NamedTuple):
    """What one obstacle contributes for the aircraft inside its region (floats or [N])."""

    rho: Any
    """ρ_E."""
    normal: Vec
    """Outward unit normal n̂ of the level set through the aircraft."""
    clearance_m: Any
    """Signed distance to the solid cylinder."""
    safe_level: Any
    """Level from which the modulation and the braking act in full."""


class Avoided(NamedTuple):
    """Result of :func:`avoid_components` (floats for one aircraft, or [N] columns)."""

    vel_cmd: Vec
    """Commanded velocity after the blend and the modulation."""
    mode: Any
    """Latched mode (AvoidanceMode code)."""
    rho_min: Any
    """Smallest ellipsoid level over the obstacles."""
    in_region: Any
    """Inside at least one influence region."""
    inside_obstacle: Any
    """Inside a solid cylinder (False when nobody is in a region)."""
    offsets: list[tuple[Any, Any, Any, Any]]
    """Per obstacle (Δx, Δy, Δz, ρ_E)."""
    terms: list[ObstacleTerms]
    """Per obstacle; empty when nobody is in a region (nothing to blend, modulate or brake)."""


def _terms(
    xp: Any, offset: tuple[Any, Any, Any, Any], region: Region, params: AvoidanceParams
) -> tuple[Vec, ObstacleTerms]:
    """Gradient and :class:`ObstacleTerms` of one obstacle at offsets Δ with level ρ_E."""
    dx, dy, dz, rho = offset
    grad = _gradient(xp, dx, dy, dz, rho, region)
    # Never zero for a finite field; the floor keeps a degenerate one from dividing by it.
    g_norm = xp.maximum(xp.sqrt(grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2]), 1e-300)
    normal = (grad[0] / g_norm, grad[1] / g_norm, grad[2] / g_norm)
    horiz, vert = xp.hypot(dx, dy), xp.abs(dz)
    if params.directional_safety:
        safe = _safety_level(xp, horiz, vert, rho, region, params.safety_m)
    else:
        safe = region.rho_safe
    return grad, ObstacleTerms(rho, normal, _clearance(xp, horiz, vert, region), safe)


def avoid_components(
    xp: Any,
    v_nominal: Vec,
    pos: Vec,
    vel: Vec,
    mode: Any,
    regions: Sequence[Region],
    params: AvoidanceParams,
) -> Avoided:
    """Rotational-field avoidance of every obstacle on components (module docstring).

    Parameters
    ----------
    xp : ScalarMath or ArrayMath
        Namespace of the components (:mod:`companion.law.elementwise`).
    v_nominal : (x, y, z)
        v_d0, the velocity the aircraft would fly without obstacles.
    pos, vel : (x, y, z)
        Current position and velocity (the velocity picks the mode and the vertical plane;
        where it is zero, v_d0 is used).
    mode : int or ndarray of int
        Latched mode from the previous cycle.
    regions : sequence of Region
        At least one (``ObstacleField.regions``).
    params : AvoidanceParams or AvoidanceConstants
        Either serves (:mod:`companion.law.flat`: the same names; compiled code takes the
        constants).

    Returns
    -------
    Avoided
    """
    px, py, pz = pos
    offsets = []
    terms = []
    rho_min = math.inf
    for reg in regions:
        dx, dy, dz = px - reg.cx, py - reg.cy, pz - reg.cz
        rho = level_components(xp, dx, dy, dz, reg.inv_a2, reg.inv_b2)
        offsets.append((dx, dy, dz, rho))
        rho_min = xp.minimum(rho_min, rho)
    in_region = rho_min < 1.0
    mode = xp.where(rho_min > 1.0 + params.exit_hysteresis, _NONE, mode)
    if not xp.any(in_region):
        # Far from every obstacle: nothing to blend; the cylinders lie inside the regions.
        return Avoided(v_nominal, mode, rho_min, in_region, in_region, offsets, terms)

    phi = 0.0
    ox = oy = oz = 0.0
    inside_obstacle = False
    for j in range(len(regions)):
        reg = regions[j]
        grad, term = _terms(xp, offsets[j], reg, params)
        terms.append(term)
        rho = term.rho
        inside_obstacle = inside_obstacle | (term.clearance_m < 0.0)
        # Combined weight Φ = Σ (1/ρ_j − 1)₊ and outward normal Σ ∇ρ_j/ρ_j² over the regions
        # the aircraft is in; the nearest obstacle's gradient is the fallback direction.
        active = rho < 1.0
        r = xp.maximum(rho, 1e-12)
        phi = phi + xp.where(active, 1.0 / r - 1.0, 0.0)
        w2 = xp.where(active, 1.0 / (r * r), 0.0)
        ox, oy, oz = ox + w2 * grad[0], oy + w2 * grad[1], oz + w2 * grad[2]
        if j == 0:
            near_rho, near_grad, near_c = rho, grad, (reg.cx, reg.cy, reg.cz)
        else:
            closer = rho < near_rho
            near_rho = xp.where(closer, rho, near_rho)
            near_grad = (
                xp.where(closer, grad[0], near_grad[0]),
                xp.where(closer, grad[1], near_grad[1]),
                xp.where(closer, grad[2], near_grad[2]),
            )
            near_c = (
                xp.where(closer, reg.cx, near_c[0]),
                xp.where(closer, reg.cy, near_c[1]),
                xp.where(closer, reg.cz, near_c[2]),
            )

    # The fallbacks are evaluated eagerly (they are cheap and pure): the nearest gradient's
    # direction for the outward normal, v̂_d0 then −g for the velocity's direction, and the
    # horizontal part of −g then +x for the course.
    vnx, vny, vnz = v_nominal
    outward = _unit(xp, ox, oy, oz, _unit(xp, near_grad[0], near_grad[1], near_grad[2], _Z))
    inward = (-outward[0], -outward[1], -outward[2])
    vel_dir = _unit(xp, vel[0], vel[1], vel[2], _unit(xp, vnx, vny, vnz, inward))
    heading = _unit(xp, vel_dir[0], vel_dir[1], 0.0, _unit(xp, inward[0], inward[1], 0.0, _X))
    t_cw, t_up = tangent_components(xp, outward, heading)

    # Mode at entry, latched while inside (released above by the hysteresis).
    latched = in_region & (mode != _NONE)
    entering = in_region & (mode == _NONE)
    if xp.any(entering):
        if params.forced_mode != _NONE:
            chosen = int(params.forced_mode)
        elif params.paper_mode_rule:
            to_centre = (near_c[0] - px, near_c[1] - py, near_c[2] - pz)
            chosen = _paper_rule(xp, vel_dir, t_cw, t_up, to_centre, params)
        else:
            scores = _scores(xp, vel_dir, t_cw, t_up, params)
            chosen = _least_steering(xp, scores, params.tie_tolerance) + 1
        mode = xp.where(entering, chosen, mode)
    idx = xp.maximum(mode - 1, 0)
    if (
        math.isfinite(params.mode_switch_margin)
        and not params.paper_mode_rule
        and params.forced_mode == _NONE
        and xp.any(latched)
    ):
        wish = _unit(xp, vnx, vny, vnz, vel_dir)
        scores = _scores(xp, wish, t_cw, t_up, params)
        best = _least_steering(xp, scores, params.tie_tolerance)
        gain = xp.choose(best, scores) - xp.choose(idx, scores)
        switch = latched & (gain > params.mode_switch_margin)
        idx = xp.where(switch, best, idx)
        mode = xp.where(switch, idx + 1, mode)

    # Direction-form blend of Eq. 29/30, |v_d0|·unit(v̂_d0 + w t̂) with w = k_w Φ, and t̂ the
    # latched tangent (Eq. 39 as a vector normalisation).
    t_ccw = (-t_cw[0], -t_cw[1], -t_cw[2])
    t_hat = xp.choose_vec(idx, (t_cw, t_ccw, t_up, (-t_up[0], -t_up[1], -t_up[2])))
    weight = xp.where(in_region & (mode != _NONE), params.k_w * phi, 0.0)
    speed = xp.sqrt(vnx * vnx + vny * vny + vnz * vnz)
    safe_speed = xp.maximum(speed, 1e-300)
    mx, my, mz = _unit(
        xp,
        vnx / safe_speed + weight * t_hat[0],
        vny / safe_speed + weight * t_hat[1],
        vnz / safe_speed + weight * t_hat[2],
        t_hat,
    )
    vx, vy, vz = speed * mx, speed * my, speed * mz
    # Normal modulation, per obstacle: v ← v − λ min(v·n̂, 0) n̂, λ = clip((1 − ρ)/(1 − ρ_s)).
    for term in terms:
        nx, ny, nz = term.normal
        lam = xp.clip((1.0 - term.rho) / (1.0 - term.safe_level), 0.0, 1.0)
        push = lam * xp.minimum(vx * nx + vy * ny + vz * nz, 0.0)
        vx, vy, vz = vx - push * nx, vy - push * ny, vz - push * nz
    return Avoided((vx, vy, vz), mode, rho_min, in_region, inside_obstacle, offsets, terms)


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
    in_region : ndarray of bool, [N]
        Inside at least one influence region.
    inside_obstacle : ndarray of bool, [N]
        Inside a solid cylinder (should never happen; reported, and the modulation pushes out).
    rho : ndarray, [N, M]
        Ellipsoid level of every aircraft for every obstacle.
    normal : ndarray, [N, M, 3]
        Outward unit normal n̂ of the level set through each aircraft.
    clearance_m : ndarray, [N, M]
        Signed distance to each solid cylinder.
    rho_safe : ndarray, [M]
        Ellipsoid level of each safety rim (from the field).
    safe_level : ndarray, [N, M]
        Level at which the modulation and the braking act in full: ``rho_safe``, or with
        ``directional_safety`` the level of the safety cylinder in the aircraft's direction
        (whether or not the aircraft is in a region).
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


def avoid(
    v_nominal: FloatArray,
    pos_m: FloatArray,
    vel_m_s: FloatArray,
    modes: ArrayLike,
    field: ObstacleField,
    params: AvoidanceParams,
) -> AvoidanceResult:
    """:func:`avoid_components` for N aircraft held as [N, 3] rows.

    Parameters
    ----------
    v_nominal : ndarray, [N, 3]
        v_d0, the velocity the aircraft would fly without obstacles.
    pos_m, vel_m_s : ndarray, [N, 3]
        Current positions and velocities.
    modes : array_like of int, [N]
        Latched modes from the previous cycle.
    field : ObstacleField
    params : AvoidanceParams

    Returns
    -------
    AvoidanceResult
    """
    n, m = pos_m.shape[0], field.count
    modes = np.asarray(modes, dtype=np.int8)
    v_nominal = np.asarray(v_nominal, dtype=np.float64)
    if m == 0:
        none = np.zeros(n, dtype=bool)
        return AvoidanceResult(
            v_nominal,
            np.zeros(n, np.int8),
            np.full(n, np.inf),
            none,
            none.copy(),
            np.zeros((n, 0)),
            np.zeros((n, 0, 3)),
            np.zeros((n, 0)),
            np.zeros(0),
            np.zeros((n, 0)),
        )
    res = avoid_components(
        ArrayMath,
        _columns(v_nominal),
        _columns(pos_m),
        _columns(vel_m_s),
        modes,
        field.regions,
        params,
    )
    terms = res.terms
    if not terms:
        terms = [
            _terms(ArrayMath, o, r, params)[1]
            for o, r in zip(res.offsets, field.regions, strict=True)
        ]
        vel_cmd = v_nominal
    else:
        vel_cmd = np.stack(res.vel_cmd, axis=-1)
    return AvoidanceResult(
        vel_cmd,
        np.asarray(res.mode, dtype=np.int8),
        res.rho_min,
        res.in_region,
        np.asarray(res.inside_obstacle, dtype=bool),
        np.stack([t.rho for t in terms], axis=-1),
        np.stack([np.stack(t.normal, axis=-1) for t in terms], axis=1),
        np.stack([t.clearance_m for t in terms], axis=-1),
        field.rho_safe,
        np.stack([np.broadcast_to(t.safe_level, (n,)) for t in terms], axis=-1),
    )


def braking_components(
    xp: Any,
    accel: Vec,
    vel: Vec,
    terms: Sequence[ObstacleTerms],
    safety_m: float,
    accel_max_m_s2: float,
) -> tuple[Any, Any, Any, Any]:
    """:func:`normal_braking` on components: (μ_x, μ_y, μ_z, braked)."""
    mux, muy, muz = accel
    vx, vy, vz = vel
    braked = False
    for term in terms:
        rho = term.rho
        inside = rho < 1.0
        if not xp.any(inside):
            continue  # the bound is −∞ outside the region
        nx, ny, nz = term.normal
        v_n = vx * nx + vy * ny + vz * nz
        room = xp.maximum(term.clearance_m - safety_m, _BRAKE_ROOM_MIN_M)
        relax = (
            accel_max_m_s2
            * xp.maximum(rho - term.safe_level, 0.0)
            / xp.where(inside, 1.0 - rho, 1.0)
        )
        need = xp.where(inside, -v_n * xp.abs(v_n) / (2.0 * room) - relax, -math.inf)
        a_n = mux * nx + muy * ny + muz * nz
        lift = need > a_n
        step = xp.where(lift, need - a_n, 0.0)
        mux, muy, muz = mux + step * nx, muy + step * ny, muz + step * nz
        braked = braked | lift
    if not xp.any(braked):
        return mux, muy, muz, braked
    # |μ| ≤ a_max, the normal of the closest obstacle first.
    near = terms[0]
    nx, ny, nz = near.normal
    closest = near.clearance_m
    for term in terms[1:]:
        closer = term.clearance_m < closest
        closest = xp.where(closer, term.clearance_m, closest)
        nx = xp.where(closer, term.normal[0], nx)
        ny = xp.where(closer, term.normal[1], ny)
        nz = xp.where(closer, term.normal[2], nz)
    a_n = xp.clip(mux * nx + muy * ny + muz * nz, -accel_max_m_s2, accel_max_m_s2)
    tx, ty, tz = mux - a_n * nx, muy - a_n * ny, muz - a_n * nz
    room = xp.sqrt(xp.maximum(accel_max_m_s2**2 - a_n * a_n, 0.0))
    scale = xp.minimum(1.0, room / xp.maximum(xp.sqrt(tx * tx + ty * ty + tz * tz), 1e-300))
    return (
        xp.where(braked, a_n * nx + tx * scale, mux),
        xp.where(braked, a_n * ny + ty * scale, muy),
        xp.where(braked, a_n * nz + tz * scale, muz),
        braked,
    )


def normal_braking(
    accel_m_s2: FloatArray,
    vel_m_s: FloatArray,
    avoidance: AvoidanceResult,
    params: AvoidanceParams,
    accel_max_m_s2: float,
) -> tuple[FloatArray, BoolArray]:
    """Brake the inward velocity in time to stop at the safety distance.

    The modulation of :func:`avoid` removes the inward part of the *commanded* velocity; an
    aircraft that tracks velocity with a lag (a double integrator with K_v, a fixed wing)
    still carries its inward speed v_n < 0 into the region. Inside a region the normal
    acceleration is therefore kept at or above

        a_n,min = −v_n |v_n| / (2 s) − a_max (ρ − ρ_safe)₊ / (1 − ρ),   s = clearance − d_s,

    (ρ_safe being ``avoidance.safe_level``, the rim level unless ``directional_safety``)
    i.e. (inside the safety level) the constant deceleration v_n²/(2 s) that stops an inward
    motion on the safety shell, and the inward acceleration an outward motion may still take.
    The bound is continuous in the state: it tends to −∞ at the region's boundary and at
    v_n = 0 it only forbids accelerating inward. This is an addition to the paper, which
    models first-order kinematics. |μ| stays within ``accel_max_m_s2``; the normal component
    of the closest obstacle keeps priority over the rest of μ.

    Parameters
    ----------
    accel_m_s2 : ndarray, [N, 3]
        μ after the velocity-tracking law.
    vel_m_s : ndarray, [N, 3]
    avoidance : AvoidanceResult
        Normals and clearances of this cycle.
    params : AvoidanceParams
    accel_max_m_s2 : float

    Returns
    -------
    accel : ndarray, [N, 3]
    braked : ndarray of bool, [N]
        Where the braking raised the normal acceleration.
    """
    n = accel_m_s2.shape[0]
    terms = [
        ObstacleTerms(
            avoidance.rho[:, j],
            _columns(avoidance.normal[:, j]),
            avoidance.clearance_m[:, j],
            avoidance.safe_level[:, j],
        )
        for j in range(avoidance.rho.shape[1])
    ]
    mux, muy, muz, braked = braking_components(
        ArrayMath,
        _columns(accel_m_s2),
        _columns(vel_m_s),
        terms,
        params.safety_m,
        accel_max_m_s2,
    )
    mu = np.stack(np.broadcast_arrays(mux, muy, muz), axis=-1).reshape(n, 3)
    return mu, np.broadcast_to(np.asarray(braked, dtype=bool), (n,)).copy()
