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
while latched, and the mode switches when another tangent fits v̂_d0 better by that margin.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.frames import wrap_pi
from companion.law.elementwise import ArrayMath
from companion.law.params import AvoidanceMode, AvoidanceParams, ModeRule

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int8]
BoolArray = NDArray[np.bool_]

__all__ = [
    "AvoidanceResult",
    "Obstacle",
    "ObstacleField",
    "avoid",
    "blend_direction",
    "choose_modes",
    "cylinder_clearance_m",
    "ellipsoid_level",
    "influence_field",
    "influence_semi_axes",
    "level_components",
    "modulate_normal",
    "normal_braking",
    "reaction_distance_m",
    "rotational_tangents",
    "safety_level",
]

RHO_SAFE_MAX = 0.8
"""Largest ellipsoid level allowed for the rim of the safety cylinder."""
_BRAKE_ROOM_MIN_M = 0.05

_MODE_ORDER = (AvoidanceMode.CW, AvoidanceMode.CCW, AvoidanceMode.UP, AvoidanceMode.DOWN)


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
    inv_axes2 : ndarray, [M, 3]
        Diagonal of the ellipsoid matrix, (1/A², 1/A², 1/B²).
    """

    center_m: FloatArray
    radius_m: FloatArray
    half_height_m: FloatArray
    semi_axis_h_m: FloatArray
    semi_axis_v_m: FloatArray
    rho_safe: FloatArray
    inv_axes2: FloatArray

    @property
    def count(self) -> int:
        """Number of obstacles M."""
        return int(self.radius_m.shape[0])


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
    key = tuple((tuple(o.center_m.tolist()), o.radius_m, o.half_height_m) for o in obstacles)
    return _packed_field(key, params, float(inflate_m))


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
    return ObstacleField(centers, radius, half, a, b, rho_safe, inv2)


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
    delta = pos_m[:, None, :] - field.center_m[None, :, :]
    scaled = delta * field.inv_axes2[None, :, :]
    inv_a2 = field.inv_axes2[None, :, 0]
    inv_b2 = field.inv_axes2[None, :, 2]
    rho = level_components(ArrayMath, delta[..., 0], delta[..., 1], delta[..., 2], inv_a2, inv_b2)
    at_centre = rho < 1e-12
    grad = scaled / np.maximum(rho, 1e-12)[:, :, None]
    if at_centre.any():
        fallback = np.zeros((field.count, 3))
        fallback[:, 0] = 1.0 / field.semi_axis_h_m
        grad = np.where(at_centre[:, :, None], fallback[None, :, :], grad)
    return rho, grad


def level_components(xp: Any, dx: Any, dy: Any, dz: Any, inv_a2: Any, inv_b2: Any) -> Any:
    """ρ_E of offsets Δ = p − c on components: √((Δx² + Δy²)/A² + Δz²/B²) (Eq. 27, §A.6)."""
    return xp.sqrt((dx * dx + dy * dy) * inv_a2 + dz * dz * inv_b2)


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
    delta = pos_m[:, None, :] - field.center_m[None, :, :]
    radial = np.hypot(delta[..., 0], delta[..., 1]) - field.radius_m[None, :]
    axial = np.abs(delta[..., 2]) - field.half_height_m[None, :]
    outside = np.hypot(np.maximum(radial, 0.0), np.maximum(axial, 0.0))
    inside = np.minimum(np.maximum(radial, axial), 0.0)
    return outside + inside


def _unit(vec: FloatArray, fallback: Callable[[], FloatArray]) -> FloatArray:
    """Rows of ``vec`` normalised; rows shorter than 1e-12 take ``fallback()`` (made lazily)."""
    norm = np.sqrt((vec * vec).sum(axis=-1))[..., None]
    long_enough = norm > 1e-12
    if long_enough.all():
        return vec / norm
    return np.where(long_enough, vec / np.maximum(norm, 1e-300), fallback())


def _constant_rows(row: tuple[float, float, float], like: FloatArray) -> Callable[[], FloatArray]:
    return lambda: np.broadcast_to(np.array(row), like.shape)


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
    g_x, g_y, g_z = outward[:, 0], outward[:, 1], outward[:, 2]
    # −ẑ × g = (g_y, −g_x, 0). On the ellipsoid's axis g is vertical and the horizontal
    # rotation has no direction: take +x there (any fixed choice ⊥ g).
    t_cw = np.zeros_like(outward)
    t_cw[:, 0] = g_y
    t_cw[:, 1] = -g_x
    t_cw = _unit(t_cw, _constant_rows((1.0, 0.0, 0.0), outward))
    # ê⊥ = ẑ × ê_h = (−h_y, h_x, 0);  t_up = ê⊥ × g.
    p_x, p_y = -heading_dir[:, 1], heading_dir[:, 0]
    t_up = np.empty_like(outward)
    t_up[:, 0] = p_y * g_z
    t_up[:, 1] = -p_x * g_z
    t_up[:, 2] = p_x * g_y - p_y * g_x
    t_up = _unit(t_up, _constant_rows((0.0, 0.0, 1.0), outward))
    tangents = np.empty((outward.shape[0], 4, 3))
    tangents[:, 0] = t_cw
    tangents[:, 1] = -t_cw
    tangents[:, 2] = t_up
    tangents[:, 3] = -t_up
    return tangents


def choose_modes(
    vel_dir: FloatArray,
    tangents: FloatArray,
    pos_m: FloatArray,
    nearest_center_m: FloatArray,
    params: AvoidanceParams,
) -> IntArray:
    """Mode for aircraft entering a region (see the module docstring for both rules).

    Parameters
    ----------
    vel_dir : ndarray, [N, 3]
        Unit velocity of each aircraft.
    tangents : ndarray, [N, 4, 3]
        From :func:`rotational_tangents`.
    pos_m : ndarray, [N, 3]
    nearest_center_m : ndarray, [N, 3]
        Centre of the obstacle of smallest ρ_E (used by the paper rule's angles ρ_n, ϑ_n).
    params : AvoidanceParams

    Returns
    -------
    ndarray of int8, [N]
        AvoidanceMode codes (never NONE).
    """
    n = vel_dir.shape[0]
    if params.forced_mode is not AvoidanceMode.NONE:
        return np.full(n, int(params.forced_mode), dtype=np.int8)
    codes = np.array([int(m) for m in _MODE_ORDER], dtype=np.int8)
    if params.mode_rule is ModeRule.PAPER:
        return _paper_rule(vel_dir, tangents, pos_m, nearest_center_m, params)
    score = _steering_scores(vel_dir, tangents, params)
    best = score.max(axis=1, keepdims=True)
    first = np.argmax(score >= best - params.tie_tolerance, axis=1)
    return codes[first]


def _steering_scores(
    vel_dir: FloatArray, tangents: FloatArray, params: AvoidanceParams
) -> FloatArray:
    """Least-steering scores v̂·t̂_k [N, 4], the vertical modes penalised (or excluded)."""
    score = (tangents * vel_dir[:, None, :]).sum(axis=2)
    score[:, 2:] -= params.vertical_penalty
    if params.horizontal_only:
        score[:, 2:] = -np.inf
    return score


def _paper_rule(
    vel_dir: FloatArray,
    tangents: FloatArray,
    pos_m: FloatArray,
    center_m: FloatArray,
    params: AvoidanceParams,
) -> IntArray:
    """Literal Eq. 33/36 side choice and Eq. 37/38 plane choice (angles wrapped)."""
    phi = np.arctan2(vel_dir[:, 1], vel_dir[:, 0])
    gamma = np.arctan2(vel_dir[:, 2], np.hypot(vel_dir[:, 0], vel_dir[:, 1]))
    to_c = center_m - pos_m
    rho_n = np.arctan2(to_c[:, 1], to_c[:, 0])
    theta_n = np.arctan2(to_c[:, 2], np.hypot(to_c[:, 0], to_c[:, 1]))
    # The printed "≥" sends an exact alignment to cw / up; the tolerance makes that hold
    # under round-off too.
    tol = params.tie_tolerance
    cw = wrap_pi(phi - rho_n) >= -tol
    up = gamma - theta_n >= -tol
    horiz = np.where(cw[:, None], tangents[:, 0], tangents[:, 1])
    vert = np.where(up[:, None], tangents[:, 2], tangents[:, 3])
    chi = np.arctan2(horiz[:, 1], horiz[:, 0])
    e_h = np.stack((np.cos(phi), np.sin(phi)), axis=1)
    zeta = np.arctan2(vert[:, 2], (vert[:, :2] * e_h).sum(axis=1))
    # Strict "<" as printed: a tie takes the "else" branch (Eq. 38, the vertical field).
    use_xy = np.abs(wrap_pi(gamma - zeta)) < np.abs(wrap_pi(phi - chi)) - tol
    if params.horizontal_only:
        use_xy[:] = True
    mode_xy = np.where(cw, int(AvoidanceMode.CW), int(AvoidanceMode.CCW))
    mode_v = np.where(up, int(AvoidanceMode.UP), int(AvoidanceMode.DOWN))
    return np.where(use_xy, mode_xy, mode_v).astype(np.int8)


def blend_direction(v_nominal: FloatArray, tangent: FloatArray, weight: FloatArray) -> FloatArray:
    """Direction-form blend of Eq. 29/30: |v_d0|·unit(v̂_d0 + w t̂).

    Parameters
    ----------
    v_nominal : ndarray, [N, 3]
        v_d0 (the formation or goal command).
    tangent : ndarray, [N, 3]
        Unit rotational tangent t̂ (Eq. 39 as a vector normalisation).
    weight : ndarray, [N]
        w = k_w Φ ≥ 0 (0 outside every region: Eq. 30).

    Returns
    -------
    ndarray, [N, 3]
        Same speed as v_d0, direction turned toward t̂.
    """
    speed = np.sqrt((v_nominal * v_nominal).sum(axis=1))
    v_hat = v_nominal / np.maximum(speed, 1e-300)[:, None]
    mixed = _unit(v_hat + weight[:, None] * tangent, lambda: tangent)
    return speed[:, None] * mixed


def modulate_normal(vel: FloatArray, normal: FloatArray, strength: FloatArray) -> FloatArray:
    """Remove the fraction ``strength`` of the inward component: v − λ min(v·n̂, 0) n̂.

    Parameters
    ----------
    vel : ndarray, [N, 3]
    normal : ndarray, [N, 3]
        Outward unit normal n̂.
    strength : ndarray, [N]
        λ ∈ [0, 1].

    Returns
    -------
    ndarray, [N, 3]
    """
    inward = np.minimum((vel * normal).sum(axis=1), 0.0)
    return vel - (strength * inward)[:, None] * normal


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
        ``directional_safety`` the level of the safety cylinder in the aircraft's direction.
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
    delta = pos_m[:, None, :] - field.center_m[None, :, :]
    horiz = np.hypot(delta[..., 0], delta[..., 1])
    vert = np.abs(delta[..., 2])
    scale_h = (field.radius_m + safety_m)[None, :] / np.maximum(horiz, 1e-12)
    scale_v = (field.half_height_m + safety_m)[None, :] / np.maximum(vert, 1e-12)
    return np.minimum(np.minimum(scale_h, scale_v) * rho, field.rho_safe[None, :])


def avoid(
    v_nominal: FloatArray,
    pos_m: FloatArray,
    vel_m_s: FloatArray,
    modes: ArrayLike,
    field: ObstacleField,
    params: AvoidanceParams,
) -> AvoidanceResult:
    """Rotational-field avoidance of every obstacle for N aircraft (module docstring).

    Parameters
    ----------
    v_nominal : ndarray, [N, 3]
        v_d0, the velocity the aircraft would fly without obstacles.
    pos_m, vel_m_s : ndarray, [N, 3]
        Current positions and velocities (the velocity picks the mode and the vertical plane;
        where it is zero, v_d0 is used).
    modes : array_like of int, [N]
        Latched modes from the previous cycle.
    field : ObstacleField
    params : AvoidanceParams

    Returns
    -------
    AvoidanceResult
    """
    n = pos_m.shape[0]
    modes = np.asarray(modes, dtype=np.int8).copy()
    if field.count == 0:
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
    rho, grad = ellipsoid_level(pos_m, field)
    rho_min = rho.min(axis=1)
    in_region = rho_min < 1.0
    released = rho_min > 1.0 + params.exit_hysteresis
    modes[released] = int(AvoidanceMode.NONE)
    n_hat = grad / np.sqrt((grad * grad).sum(axis=2))[:, :, None]
    if not in_region.any():
        # Far from every obstacle: nothing to blend; the cylinders lie inside the regions.
        return AvoidanceResult(
            v_nominal,
            modes,
            rho_min,
            in_region,
            in_region.copy(),
            rho,
            n_hat,
            np.full(rho.shape, np.inf),
            field.rho_safe,
            np.broadcast_to(field.rho_safe[None, :], rho.shape),
        )
    clearance = cylinder_clearance_m(pos_m, field)
    inside_obstacle = (clearance < 0.0).any(axis=1)
    active = rho < 1.0
    if params.directional_safety:
        safe_level = safety_level(pos_m, rho, field, params.safety_m)
    else:
        safe_level = np.broadcast_to(field.rho_safe[None, :], rho.shape)
    rho_safe = np.maximum(rho, 1e-12)
    phi = np.where(active, 1.0 / rho_safe - 1.0, 0.0).sum(axis=1)
    outward = (np.where(active, 1.0 / rho_safe**2, 0.0)[:, :, None] * grad).sum(axis=1)
    nearest = np.argmin(rho, axis=1)
    fallback_out = grad[np.arange(n), nearest]
    outward = _unit(
        outward, lambda: _unit(fallback_out, _constant_rows((0.0, 0.0, 1.0), fallback_out))
    )
    vel_dir = _unit(vel_m_s, lambda: _unit(v_nominal, lambda: -outward))
    heading = vel_dir.copy()
    heading[:, 2] = 0.0
    toward = -outward.copy()
    toward[:, 2] = 0.0
    heading = _unit(heading, lambda: _unit(toward, _constant_rows((1.0, 0.0, 0.0), toward)))
    tangents = rotational_tangents(outward, heading)
    entering = in_region & (modes == int(AvoidanceMode.NONE))
    if entering.any():
        chosen = choose_modes(vel_dir, tangents, pos_m, field.center_m[nearest], params)
        modes = np.where(entering, chosen, modes).astype(np.int8)
    idx = np.maximum(modes.astype(np.intp) - 1, 0)
    if (
        math.isfinite(params.mode_switch_margin)
        and params.mode_rule is ModeRule.LEAST_STEERING
        and params.forced_mode is AvoidanceMode.NONE
    ):
        latched = in_region & ~entering & (modes != int(AvoidanceMode.NONE))
        if latched.any():
            wish = _unit(v_nominal, lambda: vel_dir)
            score = _steering_scores(wish, tangents, params)
            best = np.argmax(score, axis=1)
            rows = np.arange(n)
            switch = latched & (score[rows, best] - score[rows, idx] > params.mode_switch_margin)
            idx = np.where(switch, best, idx)
            modes = np.where(switch, idx + 1, modes).astype(np.int8)
    use = in_region & (modes != int(AvoidanceMode.NONE))
    t_hat = tangents[np.arange(n), idx]
    weight = np.where(use, params.k_w * phi, 0.0)
    vel_cmd = blend_direction(v_nominal, t_hat, weight)
    lam = np.minimum(np.maximum((1.0 - rho) / (1.0 - safe_level), 0.0), 1.0)
    for j in range(field.count):
        vel_cmd = modulate_normal(vel_cmd, n_hat[:, j], lam[:, j])
    return AvoidanceResult(
        vel_cmd,
        modes,
        rho_min,
        in_region,
        inside_obstacle,
        rho,
        n_hat,
        clearance,
        field.rho_safe,
        safe_level,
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
    mu = accel_m_s2.copy()
    n = mu.shape[0]
    braked = np.zeros(n, dtype=bool)
    m = avoidance.rho.shape[1]
    if m == 0 or not avoidance.in_region.any():
        return mu, braked
    for j in range(m):
        normal = avoidance.normal[:, j]
        v_n = (vel_m_s * normal).sum(axis=1)
        room = np.maximum(avoidance.clearance_m[:, j] - params.safety_m, _BRAKE_ROOM_MIN_M)
        rho = avoidance.rho[:, j]
        inside = rho < 1.0
        relax = (
            accel_max_m_s2
            * np.maximum(rho - avoidance.safe_level[:, j], 0.0)
            / np.where(inside, 1.0 - rho, 1.0)
        )
        need = np.where(inside, -v_n * np.abs(v_n) / (2.0 * room) - relax, -np.inf)
        a_n = (mu * normal).sum(axis=1)
        lift = need > a_n
        mu = mu + np.where(lift, need - a_n, 0.0)[:, None] * normal
        braked |= lift
    if braked.any():
        closest = np.argmin(avoidance.clearance_m, axis=1)
        normal = avoidance.normal[np.arange(n), closest]
        a_n = np.minimum(np.maximum((mu * normal).sum(axis=1), -accel_max_m_s2), accel_max_m_s2)
        tangential = mu - a_n[:, None] * normal
        room = np.sqrt(np.maximum(accel_max_m_s2**2 - a_n**2, 0.0))
        t_norm = np.sqrt((tangential * tangential).sum(axis=1))
        scale = np.minimum(1.0, room / np.maximum(t_norm, 1e-300))
        capped = a_n[:, None] * normal + tangential * scale[:, None]
        mu = np.where(braked[:, None], capped, mu)
    return mu, braked
