"""Every term of the law, written once on scalars, and the compiled cycle over all followers.

The functions below take one aircraft's vector components (tuples of three floats) and the
parameter groups as records (:mod:`companion.law.layout`: ``fp["k_s"]``); the loops over
followers, pairs and obstacles are written out. :func:`cycle` runs one control cycle for any
number of followers in one call; :func:`avoid_rows` and :func:`khatib_rows` run the obstacle
terms over [N, 3] rows for :mod:`companion.law.obstacles` and :mod:`companion.law.baseline`.

Everything is compiled with numba (``cache=True``, machine code cached next to this file).
numba invalidates a cache only when the file of the cached function changes, so every
function the compiled code calls lives in this module, and the layouts it reads (the region
columns :data:`REGION_COLUMNS`, the output columns) are defined here too; the parameter
records carry their field names in their type, so a changed parameter group compiles afresh.
With ``NUMBA_DISABLE_JIT=1`` the same code runs interpreted.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

_jit = numba.njit(cache=True, error_model="numpy")

# Avoidance mode codes (the stable codes of ``params.AvoidanceMode``).
NONE, CW, CCW, UP, DOWN = 0, 1, 2, 3, 4
POSITION_ABS_MAX_M = 1.0e7
"""A coordinate beyond this is treated like NaN (no aircraft is 10 000 km from home)."""
VELOCITY_ABS_MAX_M_S = 1.0e3
"""A velocity component beyond this is treated like NaN."""
RHO_SAFE_MAX = 0.8
"""Largest ellipsoid level allowed for the rim of the safety cylinder."""
_BRAKE_ROOM_MIN_M = 0.05
_SPEED_EPS_M_S = 1e-6
_X = (1.0, 0.0, 0.0)
_Z = (0.0, 0.0, 1.0)

REGION_COLUMNS = (
    "cx",
    "cy",
    "cz",
    "inv_a2",
    "inv_b2",
    "inv_a",
    "semi_a",
    "radius",
    "half",
    "rho_safe",
)
"""Columns of one obstacle's row: centre, 1/A², 1/B², 1/A, A, cylinder radius and half-height,
the level of the safety rim."""
_CX, _CY, _CZ, _IA2, _IB2, _IA, _A, _R, _H, _RS = range(10)
TERM_COLUMNS = ("rho", "nx", "ny", "nz", "clearance_m", "safe_level")
"""Per obstacle for one aircraft: ρ_E, outward unit normal n̂, signed clearance, full level."""
VALUE_COLUMNS = 18
"""Floats per follower: μ (3), achieved μ (3), v_d (3), T, L, φ, roll, pitch, thrust, lost μ (3)."""
FLAG_COLUMNS = (
    "saturated",
    "speed",
    "gamma",
    "lift",
    "bank",
    "thrust",
    "in_region",
    "inside",
    "invalid",
    "nonfinite",
)
"""Flags per follower: |μ| saturated, the five envelope clamps, in a region, inside an obstacle,
invalid state, non-finite output replaced."""


# ----------------------------------------------------------------------------- scalar helpers
@_jit
def _min(a: float, b: float) -> float:
    return b if b < a else a


@_jit
def _max(a: float, b: float) -> float:
    return b if b > a else a


@_jit
def _clip(a: float, lo: float, hi: float) -> float:
    """``min(max(a, lo), hi)`` (``hi`` wins if ``lo > hi``)."""
    a = lo if lo > a else a
    return hi if hi < a else a


@_jit
def _norm(x: float, y: float, z: float) -> float:
    return math.sqrt(x * x + y * y + z * z)


@_jit
def _unit(x: float, y: float, z: float, fallback: Any) -> Any:
    """(x, y, z) normalised; where shorter than 1e-12, the fallback vector."""
    norm = _norm(x, y, z)
    if norm > 1e-12:
        return x / norm, y / norm, z / norm
    return fallback


@_jit
def wrap_pi(angle: float) -> float:
    """The angle wrapped to (−π, π]."""
    return math.pi - (math.pi - angle) % (2.0 * math.pi)


@_jit
def _remainder(x: float, y: float) -> float:
    """IEEE-style remainder of x by y in [−y/2, y/2] (fmod moved into the half band)."""
    r = np.fmod(x, y)
    half = 0.5 * abs(y)
    if r > half:
        return r - abs(y)
    if r < -half:
        return r + abs(y)
    return r


@_jit
def saturate(x: float, y: float, z: float, max_norm: float) -> Any:
    """(x, y, z) scaled down to norm ``max_norm`` where longer (``inf``: unchanged)."""
    if math.isinf(max_norm):
        return x, y, z
    scale = _min(1.0, max_norm / _max(_norm(x, y, z), 1e-300))
    return x * scale, y * scale, z * scale


# ------------------------------------------------------------------ formation (Eq. 2, 6–11, 16)
@_jit
def attraction(rx: float, ry: float, rz: float, k_s: float, r_a_m: float, max_norm: float) -> Any:
    """Eq. 6 on Δ = p_n − p_l: −k_s Δ (|Δ|² − r_a²), saturated to ``max_norm``."""
    gain = -k_s * (rx * rx + ry * ry + rz * rz - r_a_m * r_a_m)
    return saturate(gain * rx, gain * ry, gain * rz, max_norm)


@_jit
def pair_force(
    dx: float, dy: float, dz: float, k_r_q2: float, floor_m: float, cutoff_m: float
) -> Any:
    """Force on i from j (Eq. 7 as a vector) of the offset p_i − p_j, and whether it is close.

    Below ``floor_m`` the pair keeps its direction with the floor's magnitude (identical
    positions: +x on i); with a finite cutoff d_c the force is shifted, k_r q² (1/d² − 1/d_c²).
    """
    dist = _norm(dx, dy, dz)
    close = dist < floor_m
    if close:
        if dist == 0.0:
            dx, dy, dz, dist = 1.0, 0.0, 0.0, 1.0
        floored = _max(dist, floor_m)
        stretch = floored / dist
        dx, dy, dz, dist = dx * stretch, dy * stretch, dz * stretch, floored
    mag = _max(k_r_q2 / (dist * dist) - k_r_q2 / (cutoff_m * cutoff_m), 0.0)
    scale = mag / dist
    return dx * scale, dy * scale, dz * scale, close


@_jit
def neighbour_cutoff_m(fp: Any, n: int) -> float:
    """Repulsion cutoff: ``cutoff_spacings`` mean spacings r_a √(4π/N) of N points on the sphere."""
    return fp["cutoff_spacings"] * fp["r_a_m"] * math.sqrt(4.0 * math.pi / max(n, 1))


@_jit
def repulsion(
    pos: Any, valid: Any, k_r_q2: float, floor_m: float, cutoff_m: float, force: Any
) -> int:
    """Like-charge repulsion (vector Eq. 7–10) among the valid rows, added to ``force``.

    With a finite cutoff only pairs within it count, found by a sweep along x over the rows
    sorted by x (cost ~N); ``inf``: every pair. Returns the pairs closer than ``floor_m``.
    """
    idx = np.flatnonzero(valid)
    m = idx.shape[0]
    if math.isfinite(cutoff_m):
        idx = idx[np.argsort(pos[idx, 0])]
    n_close = 0
    for a in range(m):
        for b in range(a + 1, m):
            i, j = idx[a], idx[b]
            if pos[j, 0] - pos[i, 0] > cutoff_m:
                break
            if j < i:
                i, j = j, i
            fx, fy, fz, close = pair_force(
                pos[i, 0] - pos[j, 0],
                pos[i, 1] - pos[j, 1],
                pos[i, 2] - pos[j, 2],
                k_r_q2,
                floor_m,
                cutoff_m,
            )
            force[i, 0] += fx
            force[i, 1] += fy
            force[i, 2] += fz
            force[j, 0] -= fx
            force[j, 1] -= fy
            force[j, 2] -= fz
            n_close += close
    return n_close


@_jit
def formation_forces(pos: Any, valid: Any, leader_pos: Any, fp: Any, force: Any) -> int:
    """F_n = F_na + F_rep,n (+ F_plane) of the valid rows (Eq. 4–11) into ``force`` (zero for the
    others); the number of coincident pairs. From ``neighbour_min_n`` valid followers on, the
    repulsion only counts neighbours within :func:`neighbour_cutoff_m`."""
    n = pos.shape[0]
    n_valid = np.count_nonzero(valid)
    cutoff = math.inf
    if n_valid >= fp["neighbour_min_n"]:
        cutoff = neighbour_cutoff_m(fp, n_valid)
    force[:] = 0.0
    n_close = repulsion(pos, valid, fp["k_r_q2"], fp["separation_floor_m"], cutoff, force)
    for i in range(n):
        if not valid[i]:
            continue
        rz = pos[i, 2] - leader_pos[2]
        fx, fy, fz = attraction(
            pos[i, 0] - leader_pos[0],
            pos[i, 1] - leader_pos[1],
            rz,
            fp["k_s"],
            fp["r_a_m"],
            fp["attraction_max"],
        )
        force[i, 0] += fx
        force[i, 1] += fy
        force[i, 2] += fz
        if fp["k_plane"]:
            force[i, 2] += -fp["k_plane"] * rz
    return n_close


@_jit
def nominal(lv: Any, f: Any, fp: Any, fallback: Any) -> Any:
    """v_d0 = v_l + sat(K_f F_n), |v_d0| clipped to [speed_min, speed_max] (Eq. 16 in the
    leader's frame); a zero v_d0 takes the ``fallback`` direction."""
    k_f = fp["k_f_s"]
    ux, uy, uz = saturate(k_f * f[0], k_f * f[1], k_f * f[2], fp["rel_speed_max_m_s"])
    vx, vy, vz = lv[0] + ux, lv[1] + uy, lv[2] + uz
    lo, hi = fp["speed_min_m_s"], fp["speed_max_m_s"]
    if lo <= 0.0 and math.isinf(hi):
        return vx, vy, vz
    speed = _norm(vx, vy, vz)
    clipped = _clip(speed, lo, hi)
    if speed > 0.0:
        scale = clipped / speed
        return vx * scale, vy * scale, vz * scale
    return fallback[0] * clipped, fallback[1] * clipped, fallback[2] * clipped


@_jit
def tracking(vc: Any, v: Any, la: Any, fp: Any) -> Any:
    """μ = sat(K_v (v_d − v_n) + v̇_l) (Eq. 2), and whether |μ| was saturated."""
    k_v = fp["k_v_per_s"]
    rx = k_v * (vc[0] - v[0]) + la[0]
    ry = k_v * (vc[1] - v[1]) + la[1]
    rz = k_v * (vc[2] - v[2]) + la[2]
    mx, my, mz = saturate(rx, ry, rz, fp["accel_max_m_s2"])
    return (mx, my, mz), (mx != rx) | (my != ry) | (mz != rz)


# -------------------------------------------------------------- obstacles (Eq. 21–39, corrected)
@_jit
def level(dx: float, dy: float, dz: float, inv_a2: float, inv_b2: float) -> float:
    """ρ_E of the offset Δ = p − c: √((Δx² + Δy²)/A² + Δz²/B²) (Eq. 27)."""
    return math.sqrt((dx * dx + dy * dy) * inv_a2 + dz * dz * inv_b2)


@_jit
def clearance(horiz: float, vert: float, reg: Any) -> float:
    """Signed distance to the solid cylinder of an offset with |Δ_h|, |Δz| (negative inside)."""
    radial = horiz - reg[_R]
    axial = vert - reg[_H]
    outside = math.hypot(_max(radial, 0.0), _max(axial, 0.0))
    return outside + _min(_max(radial, axial), 0.0)


@_jit
def safety_level(horiz: float, vert: float, rho: float, reg: Any, safety_m: float) -> float:
    """Level of the safety cylinder (r + d_s, h + d_s) on the ray through the aircraft.

    ρ_E is homogeneous in Δ, so the shell point λΔ, λ = min((r + d_s)/|Δ_h|, (h + d_s)/|Δz|),
    has the level λ ρ_E; at most the rim level ``rho_safe``.
    """
    scale_h = (reg[_R] + safety_m) / _max(horiz, 1e-12)
    scale_v = (reg[_H] + safety_m) / _max(vert, 1e-12)
    return _min(_min(scale_h, scale_v) * rho, reg[_RS])


@_jit
def level_gradient(p: Any, reg: Any) -> Any:
    """ρ_E and ∇ρ_E = M Δ / ρ_E (outward) of one obstacle at the point p, and Δ = p − c.

    The gradient at the exact centre, where it is undefined, is (1/A, 0, 0).
    """
    dx, dy, dz = p[0] - reg[_CX], p[1] - reg[_CY], p[2] - reg[_CZ]
    rho = level(dx, dy, dz, reg[_IA2], reg[_IB2])
    if rho < 1e-12:
        return rho, (reg[_IA], 0.0, 0.0), (dx, dy, dz)
    return rho, (dx * reg[_IA2] / rho, dy * reg[_IA2] / rho, dz * reg[_IB2] / rho), (dx, dy, dz)


@_jit
def obstacle_terms(p: Any, reg: Any, ap: Any) -> Any:
    """ρ_E, ∇ρ_E, n̂, clearance and the level of full modulation of one obstacle at p."""
    rho, grad, (dx, dy, dz) = level_gradient(p, reg)
    g_norm = _max(_norm(grad[0], grad[1], grad[2]), 1e-300)
    normal = (grad[0] / g_norm, grad[1] / g_norm, grad[2] / g_norm)
    horiz, vert = math.hypot(dx, dy), abs(dz)
    safe = reg[_RS]
    if ap["directional_safety"]:
        safe = safety_level(horiz, vert, rho, reg, ap["safety_m"])
    return rho, grad, normal, clearance(horiz, vert, reg), safe


@_jit
def tangents(g: Any, heading: Any) -> Any:
    """t_cw = unit(−ẑ × g) (Eq. 31, corrected Eq. 23) and t_up = unit(ê⊥ × g), ê⊥ = ẑ × ê_h
    (corrected Eq. 34); t_ccw = −t_cw, t_down = −t_up (Eq. 32, 35). On the axis t_cw is +x."""
    t_cw = _unit(g[1], -g[0], 0.0, _X)
    p_x, p_y = -heading[1], heading[0]
    t_up = _unit(p_y * g[2], -p_x * g[2], p_x * g[1] - p_y * g[0], _Z)
    return t_cw, t_up


@_jit
def _dot(a: Any, b: Any) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@_jit
def _scores(u: Any, t_cw: Any, t_up: Any, ap: Any) -> Any:
    """Least-steering scores v̂·t̂ of (cw, ccw, up, down), the vertical ones penalised."""
    s_cw = t_cw[0] * u[0] + t_cw[1] * u[1] + t_cw[2] * u[2]
    s_up = t_up[0] * u[0] + t_up[1] * u[1] + t_up[2] * u[2]
    if ap["horizontal_only"]:
        return s_cw, -s_cw, -math.inf, -math.inf
    pen = ap["vertical_penalty"]
    return s_cw, -s_cw, s_up - pen, -s_up - pen


@_jit
def _least_steering(s: Any, tolerance: float) -> int:
    """Index (0 cw … 3 down) of the best score; ties within ``tolerance`` go to the first."""
    cut = _max(_max(s[0], s[1]), _max(s[2], s[3])) - tolerance
    return 0 if s[0] >= cut else (1 if s[1] >= cut else (2 if s[2] >= cut else 3))


@_jit
def _paper_rule(u: Any, t_cw: Any, t_up: Any, to_c: Any, ap: Any) -> int:
    """Literal Eq. 33/36 side choice and Eq. 37/38 plane choice (angles wrapped): a mode code."""
    phi = math.atan2(u[1], u[0])
    gamma = math.atan2(u[2], math.hypot(u[0], u[1]))
    rho_n = math.atan2(to_c[1], to_c[0])
    theta_n = math.atan2(to_c[2], math.hypot(to_c[0], to_c[1]))
    # The printed "≥" sends an exact alignment to cw / up, also under round-off.
    tol = ap["tie_tolerance"]
    cw = wrap_pi(phi - rho_n) >= -tol
    up = gamma - theta_n >= -tol
    side = 1.0 if cw else -1.0
    above = 1.0 if up else -1.0
    chi = math.atan2(side * t_cw[1], side * t_cw[0])
    zeta = math.atan2(
        above * t_up[2], above * t_up[0] * math.cos(phi) + above * t_up[1] * math.sin(phi)
    )
    # Strict "<" as printed: a tie takes the vertical field (Eq. 38).
    use_xy = abs(wrap_pi(gamma - zeta)) < abs(wrap_pi(phi - chi)) - tol
    mode_xy = CW if cw else CCW
    if ap["horizontal_only"] or use_xy:
        return mode_xy
    return UP if up else DOWN


@_jit
def avoid(vn: Any, p: Any, v: Any, mode: int, regions: Any, ap: Any, terms: Any) -> Any:
    """Rotational-field avoidance of every obstacle for one aircraft (``obstacles`` docstring).

    ``vn`` is v_d0, ``p``, ``v`` the position and velocity, ``mode`` the latched mode;
    ``terms`` [M, 6] is filled with :data:`TERM_COLUMNS` of every obstacle. Returns (v_d,
    mode, ρ_min, in a region, inside an obstacle); v_d = v_d0 outside every region.
    """
    phi = ox = oy = oz = 0.0
    rho_min = math.inf
    inside = False
    near_rho, near_grad, near_c = math.inf, _Z, (0.0, 0.0, 0.0)
    for j in range(regions.shape[0]):
        reg = regions[j]
        rho, grad, normal, clear, safe = obstacle_terms(p, reg, ap)
        terms[j, 0], terms[j, 1], terms[j, 2], terms[j, 3] = rho, normal[0], normal[1], normal[2]
        terms[j, 4], terms[j, 5] = clear, safe
        rho_min = _min(rho_min, rho)
        inside = inside | (clear < 0.0)
        # Combined weight Φ = Σ (1/ρ_j − 1)₊ and outward normal Σ ∇ρ_j/ρ_j² over the regions
        # the aircraft is in; the nearest obstacle's gradient is the fallback direction.
        if rho < 1.0:
            r = _max(rho, 1e-12)
            phi += 1.0 / r - 1.0
            w2 = 1.0 / (r * r)
            ox, oy, oz = ox + w2 * grad[0], oy + w2 * grad[1], oz + w2 * grad[2]
        if j == 0 or rho < near_rho:
            near_rho, near_grad, near_c = rho, grad, (reg[_CX], reg[_CY], reg[_CZ])
    if rho_min > 1.0 + ap["exit_hysteresis"]:
        mode = NONE
    if not rho_min < 1.0:
        # Far from every obstacle: nothing to blend; the cylinders lie inside the regions.
        return vn, mode, rho_min, False, False

    outward = _unit(ox, oy, oz, _unit(near_grad[0], near_grad[1], near_grad[2], _Z))
    inward = (-outward[0], -outward[1], -outward[2])
    vel_dir = _unit(v[0], v[1], v[2], _unit(vn[0], vn[1], vn[2], inward))
    heading = _unit(vel_dir[0], vel_dir[1], 0.0, _unit(inward[0], inward[1], 0.0, _X))
    t_cw, t_up = tangents(outward, heading)

    # Mode at entry, latched while inside (released above by the hysteresis).
    latched = mode != NONE
    if not latched:
        if ap["forced_mode"] != NONE:
            mode = ap["forced_mode"]
        elif ap["paper_mode_rule"]:
            to_c = (near_c[0] - p[0], near_c[1] - p[1], near_c[2] - p[2])
            mode = _paper_rule(vel_dir, t_cw, t_up, to_c, ap)
        else:
            mode = _least_steering(_scores(vel_dir, t_cw, t_up, ap), ap["tie_tolerance"]) + 1
    idx = max(mode - 1, 0)
    margin = ap["mode_switch_margin"]
    if (
        latched
        and math.isfinite(margin)
        and not ap["paper_mode_rule"]
        and ap["forced_mode"] == NONE
    ):
        # A latched mode switches to the tangent v̂_d0 fits best once it fits by ``margin`` more.
        scores = _scores(_unit(vn[0], vn[1], vn[2], vel_dir), t_cw, t_up, ap)
        best = _least_steering(scores, ap["tie_tolerance"])
        if scores[best] - scores[idx] > margin:
            idx, mode = best, best + 1

    # Direction-form blend of Eq. 29/30, |v_d0|·unit(v̂_d0 + k_w Φ t̂), t̂ the latched tangent
    # (Eq. 39 as a vector normalisation).
    sign = 1.0 if idx % 2 == 0 else -1.0
    t = t_cw if idx < 2 else t_up
    t_hat = (sign * t[0], sign * t[1], sign * t[2])
    weight = ap["k_w"] * phi
    speed = _norm(vn[0], vn[1], vn[2])
    safe_speed = _max(speed, 1e-300)
    mx, my, mz = _unit(
        vn[0] / safe_speed + weight * t_hat[0],
        vn[1] / safe_speed + weight * t_hat[1],
        vn[2] / safe_speed + weight * t_hat[2],
        t_hat,
    )
    vx, vy, vz = speed * mx, speed * my, speed * mz
    # Normal modulation, per obstacle: v ← v − λ min(v·n̂, 0) n̂, λ = clip((1 − ρ)/(1 − ρ_s)).
    for j in range(regions.shape[0]):
        nx, ny, nz = terms[j, 1], terms[j, 2], terms[j, 3]
        lam = _clip((1.0 - terms[j, 0]) / (1.0 - terms[j, 5]), 0.0, 1.0)
        push = lam * _min(vx * nx + vy * ny + vz * nz, 0.0)
        vx, vy, vz = vx - push * nx, vy - push * ny, vz - push * nz
    return (vx, vy, vz), mode, rho_min, True, inside


@_jit
def braking(mu: Any, v: Any, terms: Any, safety_m: float, accel_max: float) -> Any:
    """Inward braking inside the regions (an addition to the paper), and whether it acted.

    a_n ≥ −v_n |v_n| / (2 s) − a_max (ρ − ρ_safe)₊ / (1 − ρ), s = clearance − d_s: an inward
    motion stops on the safety shell. |μ| stays within a_max, the normal of the closest
    obstacle first.
    """
    mux, muy, muz = mu
    braked = False
    for j in range(terms.shape[0]):
        rho = terms[j, 0]
        if not rho < 1.0:
            continue  # the bound is −∞ outside the region
        nx, ny, nz = terms[j, 1], terms[j, 2], terms[j, 3]
        v_n = v[0] * nx + v[1] * ny + v[2] * nz
        room = _max(terms[j, 4] - safety_m, _BRAKE_ROOM_MIN_M)
        relax = accel_max * _max(rho - terms[j, 5], 0.0) / (1.0 - rho)
        need = -v_n * abs(v_n) / (2.0 * room) - relax
        a_n = mux * nx + muy * ny + muz * nz
        if need > a_n:
            step = need - a_n
            mux, muy, muz = mux + step * nx, muy + step * ny, muz + step * nz
            braked = True
    if not braked:
        return (mux, muy, muz), False
    near = 0
    for j in range(1, terms.shape[0]):
        if terms[j, 4] < terms[near, 4]:
            near = j
    nx, ny, nz = terms[near, 1], terms[near, 2], terms[near, 3]
    a_n = _clip(mux * nx + muy * ny + muz * nz, -accel_max, accel_max)
    tx, ty, tz = mux - a_n * nx, muy - a_n * ny, muz - a_n * nz
    room = math.sqrt(_max(accel_max * accel_max - a_n * a_n, 0.0))
    scale = _min(1.0, room / _max(_norm(tx, ty, tz), 1e-300))
    return (a_n * nx + tx * scale, a_n * ny + ty * scale, a_n * nz + tz * scale), True


@_jit
def khatib(p: Any, regions: Any, eta: float) -> Any:
    """General-APF repulsion Σ η (1/d − 1/ρ0)/d² (p − c)/d, d < ρ0 = A (``baseline``)."""
    fx = fy = fz = 0.0
    for j in range(regions.shape[0]):
        reg = regions[j]
        dx, dy, dz = p[0] - reg[_CX], p[1] - reg[_CY], p[2] - reg[_CZ]
        dist = _norm(dx, dy, dz)
        if dist < 1e-6:
            dx, dy, dz = 1e-6, 0.0, 0.0
        dist = _max(dist, 1e-6)
        rho0 = reg[_A]
        mag = eta * (1.0 / dist - 1.0 / rho0) / (dist * dist) if dist < rho0 else 0.0
        fx, fy, fz = fx + mag / dist * dx, fy + mag / dist * dy, fz + mag / dist * dz
    return fx, fy, fz


# -------------------------------------------------------------------- inversion (Eq. 1 and 3)
@_jit
def basis(v: Any, fb: Any) -> Any:
    """(V, γ, cos γ, sin γ, cos ψ, sin ψ) of a velocity; below 1e-6 m/s from the unit ``fb``;
    a vertical direction takes ψ = 0."""
    speed = _norm(v[0], v[1], v[2])
    d, norm = (fb, 1.0) if speed < _SPEED_EPS_M_S else (v, speed)
    horiz = math.hypot(d[0], d[1])
    cp, sp = (d[0] / horiz, d[1] / horiz) if horiz > 0.0 else (1.0, 0.0)
    return speed, math.atan2(d[2], horiz), horiz / norm, d[2] / norm, cp, sp


@_jit
def projections(mu: Any, b: Any, g: float) -> Any:
    """(a·ê_V, a·ê_γ, a·ê_ψ) with a = μ + g ẑ: the three lines of Eq. 3 before m and D."""
    _, _, cg, sg, cp, sp = b
    az = mu[2] + g
    horiz = mu[0] * cp + mu[1] * sp
    return horiz * cg + az * sg, az * cg - horiz * sg, mu[1] * cp - mu[0] * sp


@_jit
def drag(qs: float, lift: float, cd0: float, cd_k: float) -> float:
    """D = q̄S C_D0 + k L²/(q̄S) of the dynamic pressure times wing area q̄S."""
    return qs * cd0 + cd_k * (lift * lift) / _max(qs, 1e-12)


@_jit
def envelope(mu: Any, b: Any, env: Any) -> Any:
    """Eq. 3 within the envelope (``inversion`` docstring): (T, L, φ), the achieved μ and the
    flags (speed, gamma, lift, bank, thrust limited)."""
    speed, gamma, cg, sg, cp, sp = b
    g, m = env["g_m_s2"], env["mass_kg"]
    along_req, den_req, num_req = projections(mu, b, g)

    # Flight-path barrier on V γ̇ = den − g cos γ.
    kg, gamma_max = env["gamma_gain_per_s"], env["gamma_max_rad"]
    den = _clip(
        den_req,
        g * cg - kg * (gamma_max + gamma) * speed,
        g * cg + kg * (gamma_max - gamma) * speed,
    )
    gamma_limited = den != den_req

    # Lift: n_min g ≤ den ≤ ℓ_max, then |num| within the bank cone and the lift disc.
    qs = 0.5 * env["air_density_kg_m3"] * env["wing_area_m2"] * (speed * speed)
    lift_max = _min(env["load_factor_max"] * g, qs * env["cl_max"] / m)
    den_clamped = _clip(den, env["load_factor_min"] * g, lift_max)
    lift_limited = den_clamped != den
    den = den_clamped
    cap_bank = den * math.tan(env["bank_max_rad"])
    cap_lift = math.sqrt(_max(lift_max * lift_max - den * den, 0.0))
    num = _clip(num_req, -cap_bank, cap_bank)
    bank_limited = num != num_req
    num_lift = _clip(num, -cap_lift, cap_lift)
    lift_limited = lift_limited | (num_lift != num)
    num = num_lift
    lift = m * math.hypot(num, den)
    d = drag(qs, lift, env["cd0"], env["cd_k"])

    # Speed barrier on V̇ = along − g sin γ, then the thrust range (physical, so it wins).
    kv = env["speed_gain_per_s"]
    vdot_req = along_req - g * sg
    vdot = _clip(
        vdot_req, -kv * (speed - env["speed_floor_m_s"]), kv * (env["airspeed_max_m_s"] - speed)
    )
    speed_limited = vdot != vdot_req
    thrust_req = m * (vdot + g * sg) + d
    thrust = _clip(thrust_req, 0.0, env["thrust_max_n"])
    thrust_limited = thrust != thrust_req
    along = (thrust - d) / m

    # achieved = along ê_V + den ê_γ + num ê_ψ − g ẑ
    horiz = along * cg - den * sg
    achieved = (horiz * cp - num * sp, horiz * sp + num * cp, along * sg + den * cg - g)
    flags = (speed_limited, gamma_limited, lift_limited, bank_limited, thrust_limited)
    return thrust, lift, math.atan2(num, den), achieved, flags


@_jit
def setpoint(thrust: float, lift: float, bank: float, speed: float, gamma: float, env: Any) -> Any:
    """(roll_ned, pitch, thrust_frac): C_L = L/(q̄S) ≤ C_Lmax, α = (C_L − C_L0)/C_Lα,
    pitch = γ + α, roll_ned = −φ, thrust = T/T_max."""
    qs = 0.5 * env["air_density_kg_m3"] * env["wing_area_m2"] * speed**2
    cl = _min(lift / _max(qs, 1e-12), env["cl_max"])
    alpha = (cl - env["cl0"]) / env["cl_alpha_per_rad"]
    return -bank, gamma + alpha, _clip(thrust / env["thrust_max_n"], 0.0, 1.0)


@_jit
def level_flight(env: Any) -> Any:
    """Wings-level cruise (T, L, φ, roll, pitch, thrust) used if anything came out non-finite."""
    speed = env["airspeed_cruise_m_s"]
    lift = env["mass_kg"] * env["g_m_s2"]
    qs = 0.5 * env["air_density_kg_m3"] * env["wing_area_m2"] * speed**2
    cl = _min(lift / qs, env["cl_max"])
    thrust = _min(qs * (env["cd0"] + env["cd_k"] * cl**2), env["thrust_max_n"])
    alpha = (cl - env["cl0"]) / env["cl_alpha_per_rad"]
    return thrust, lift, 0.0, 0.0, alpha, thrust / env["thrust_max_n"]


# ----------------------------------------------------------------------- leader (Eq. 12–15)
@_jit
def conic(dx: float, dy: float, dz: float, k_t: float, r_t_m: float) -> Any:
    """Corrected Eq. 12–13 on p − p_t: −k_t Δ inside the target sphere, −k_t r_t Δ/|Δ| outside."""
    dist = _norm(dx, dy, dz)
    gain = -k_t * (1.0 if dist <= r_t_m else r_t_m / _max(dist, 1e-300))
    return gain * dx, gain * dy, gain * dz


@_jit
def leader_force(p: Any, v: Any, target: Any, target_vel: Any, lp: Any) -> Any:
    """F_l = F_a + F_dam (Eq. 15): the conic attraction (or the Sec. VI forcing
    (8, 10 cos(x/8), 2), where v_t = 0) plus the damping −k_m (v_l − v_t) (Eq. 14)."""
    k_m = lp["k_m"]
    if lp["force_section_vi"]:
        return (
            lp["sec6_fx"] - k_m * v[0],
            lp["sec6_fy_amp"] * math.cos(lp["sec6_wavenumber_per_m"] * p[0]) - k_m * v[1],
            lp["sec6_fz"] - k_m * v[2],
        )
    ax, ay, az = conic(p[0] - target[0], p[1] - target[1], p[2] - target[2], lp["k_t"], lp["r_t_m"])
    return (
        ax - k_m * (v[0] - target_vel[0]),
        ay - k_m * (v[1] - target_vel[1]),
        az - k_m * (v[2] - target_vel[2]),
    )


@_jit
def double_integrator(p: Any, v: Any, force: Any, mass_kg: float, dt: float) -> Any:
    """m_l v̇_l = F_l, one semi-implicit Euler step: (position, velocity, acceleration)."""
    ax, ay, az = force[0] / mass_kg, force[1] / mass_kg, force[2] / mass_kg
    vx, vy, vz = v[0] + ax * dt, v[1] + ay * dt, v[2] + az * dt
    return (p[0] + vx * dt, p[1] + vy * dt, p[2] + vz * dt), (vx, vy, vz), (ax, ay, az)


@_jit
def fixed_wing(p: Any, v: Any, desired: Any, lp: Any, dt: float) -> Any:
    """Cruise speed, course and flight-path angle turned toward ``desired`` at most
    (V_c / R_l,min)·dt per step, |γ| ≤ γ_max; a zero direction keeps the current one."""
    speed = lp["speed_m_s"]
    psi = math.atan2(v[1], v[0])
    gamma = math.atan2(v[2], math.hypot(v[0], v[1]))
    g_max = lp["gamma_max_rad"]
    if math.hypot(desired[0], desired[1]) > 0.0:
        psi_d = math.atan2(desired[1], desired[0])
        gamma_d = _clip(math.atan2(desired[2], math.hypot(desired[0], desired[1])), -g_max, g_max)
    else:
        psi_d, gamma_d = psi, _clip(gamma, -g_max, g_max)
    max_turn = speed / lp["turn_radius_min_m"] * dt
    psi_new = psi + _clip(_remainder(psi_d - psi, 2.0 * math.pi), -max_turn, max_turn)
    gamma_new = gamma + _clip(gamma_d - gamma, -max_turn, max_turn)
    cg = math.cos(gamma_new)
    nx, ny, nz = (
        speed * cg * math.cos(psi_new),
        speed * cg * math.sin(psi_new),
        speed * math.sin(gamma_new),
    )
    accel = ((nx - v[0]) / dt, (ny - v[1]) / dt, (nz - v[2]) / dt) if dt > 0.0 else (0.0, 0.0, 0.0)
    pos = (
        p[0] + 0.5 * (v[0] + nx) * dt,
        p[1] + 0.5 * (v[1] + ny) * dt,
        p[2] + 0.5 * (v[2] + nz) * dt,
    )
    return pos, (nx, ny, nz), accel


@_jit
def unit_direction(v: Any) -> Any:
    """Unit direction of a velocity, +x at rest (the followers' zero-speed fallback)."""
    speed = _norm(v[0], v[1], v[2])
    return (v[0] / speed, v[1] / speed, v[2] / speed) if speed > 0.0 else _X


@_jit
def advance_leader(
    p: Any,
    v: Any,
    a: Any,
    target: Any,
    target_vel: Any,
    mode: int,
    dt: float,
    lp: Any,
    ap: Any,
    regions: Any,
) -> Any:
    """The leader moved under F_l by ``dt`` (double integrator or fixed wing), the fixed wing
    avoiding the ``regions`` of the inflated obstacles (formation-level avoidance): ((p, v, a),
    leader mode)."""
    if dt == 0.0:
        return (p, v, a), mode
    force = leader_force(p, v, target, target_vel, lp)
    if lp["model_double_integrator"]:
        return double_integrator(p, v, force, lp["mass_kg"], dt), mode
    direction = force
    if lp["avoid_obstacles"] and regions.shape[0] > 0:
        f_norm = _norm(force[0], force[1], force[2])
        gain = lp["speed_m_s"] / f_norm if f_norm > 0.0 else 0.0
        wish = (gain * force[0], gain * force[1], gain * force[2]) if f_norm > 0.0 else v
        terms = np.empty((regions.shape[0], len(TERM_COLUMNS)))
        direction, mode, _, _, _ = avoid(wish, p, v, mode, regions, ap, terms)
    return fixed_wing(p, v, direction, lp, dt), mode


# ------------------------------------------------------------------------------- the cycle
@_jit
def cycle(
    leader_pos: Any,
    leader_vel: Any,
    leader_accel: Any,
    leader_mode: int,
    target: Any,
    target_prev: Any,
    dt: float,
    lrec: Any,
    frec: Any,
    arec: Any,
    erec: Any,
    regions: Any,
    leader_regions: Any,
    pos: Any,
    vel: Any,
    wind: Any,
    windy: bool,
    modes: Any,
    leader_out: Any,
    values: Any,
    flags: Any,
    new_modes: Any,
) -> Any:
    """Steps 2–4 of one control cycle (``cycle`` docstring) for N followers.

    The leader comes as its position, velocity and last acceleration ([3] each),
    ``target_prev`` is the previous target (the target itself on the first cycle).
    ``regions`` [M, 10] are the followers' obstacle rows (:data:`REGION_COLUMNS`),
    ``leader_regions`` those of the inflated obstacles (empty without formation-level
    avoidance). ``pos`` and ``vel`` [N, 3] are ground-relative, ``wind`` [N, 3] each
    follower's wind estimate; with ``windy`` the Eq. 3 inversion and the envelope's barriers
    act on the air-relative velocity ``vel − wind`` (without it the wind is not read, so still
    air gives the floats of the ground-relative law). Fills ``leader_out`` [3, 3], ``values``
    [N, 18], ``flags`` [N, 10] (:data:`FLAG_COLUMNS`) and ``new_modes`` [N]; returns
    (coincident pairs, leader mode, anyone inside an obstacle, any invalid state, any
    non-finite output).
    """
    lp, fp, ap, env = lrec[0], frec[0], arec[0], erec[0]
    tv = (0.0, 0.0, 0.0)
    if dt != 0.0:
        tv = saturate(
            (target[0] - target_prev[0]) / dt,
            (target[1] - target_prev[1]) / dt,
            (target[2] - target_prev[2]) / dt,
            lp["target_speed_max_m_s"],
        )
    (lpos, lv, la), leader_mode = advance_leader(
        (leader_pos[0], leader_pos[1], leader_pos[2]),
        (leader_vel[0], leader_vel[1], leader_vel[2]),
        (leader_accel[0], leader_accel[1], leader_accel[2]),
        (target[0], target[1], target[2]),
        tv,
        leader_mode,
        dt,
        lp,
        ap,
        leader_regions,
    )
    for k in range(3):
        leader_out[0, k], leader_out[1, k], leader_out[2, k] = lpos[k], lv[k], la[k]
    lead_dir = unit_direction(lv)

    n = pos.shape[0]
    valid = np.empty(n, dtype=np.bool_)
    for i in range(n):
        ok = True
        for k in range(3):
            # NaN compares False, so one bound check also catches NaN and ±inf.
            ok = (
                ok
                and abs(pos[i, k]) <= POSITION_ABS_MAX_M
                and abs(vel[i, k]) <= VELOCITY_ABS_MAX_M_S
            )
        valid[i] = ok
    force = np.empty((n, 3))
    n_close = formation_forces(pos, valid, lpos, fp, force)
    rotational = ap["method_rotational"] and regions.shape[0] > 0
    terms = np.empty((regions.shape[0], len(TERM_COLUMNS)))
    for i in range(n):
        # An invalid follower is flown at the leader's state, left out of the repulsion.
        p = (pos[i, 0], pos[i, 1], pos[i, 2]) if valid[i] else lpos
        v = (vel[i, 0], vel[i, 1], vel[i, 2]) if valid[i] else lv
        f = (force[i, 0], force[i, 1], force[i, 2])
        if ap["method_general_apf"]:
            kx, ky, kz = khatib(p, regions, ap["khatib_eta"])
            f = (f[0] + kx, f[1] + ky, f[2] + kz)
        vc = nominal(lv, f, fp, lead_dir)
        mode, entered, hit = NONE, False, False
        if rotational:
            vc, mode, _, entered, hit = avoid(vc, p, v, modes[i], regions, ap, terms)
        mu, saturated = tracking(vc, v, la, fp)
        if entered:
            mu, braked = braking(mu, v, terms, ap["safety_m"], fp["accel_max_m_s2"])
            saturated = saturated and not braked
        if not valid[i]:
            mu, vc, mode = (0.0, 0.0, 0.0), v, NONE
        # The formation, tracking and avoidance terms live over the ground; lift, thrust and
        # the airspeed and flight-path barriers act on the velocity through the air. In a
        # constant wind the ground and air accelerations are equal, so μ is the same (Eq. 1–3).
        if windy:
            v = (v[0] - wind[i, 0], v[1] - wind[i, 1], v[2] - wind[i, 2])
        b = basis(v, lead_dir)
        thrust, lift, bank, ach, limited = envelope(mu, b, env)
        roll, pitch, frac = setpoint(thrust, lift, bank, b[0], b[1], env)
        total = mu[0] + mu[1] + mu[2] + vc[0] + vc[1] + vc[2] + thrust + lift + bank + pitch
        bad = not math.isfinite(total)
        if bad:
            mu, vc, ach = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
            thrust, lift, bank, roll, pitch, frac = level_flight(env)
        row = (
            mu[0],
            mu[1],
            mu[2],
            ach[0],
            ach[1],
            ach[2],
            vc[0],
            vc[1],
            vc[2],
            thrust,
            lift,
            bank,
            roll,
            pitch,
            frac,
            mu[0] - ach[0],
            mu[1] - ach[1],
            mu[2] - ach[2],
        )
        for k in range(VALUE_COLUMNS):
            values[i, k] = row[k]
        flag_row = (
            saturated,
            limited[0],
            limited[1],
            limited[2],
            limited[3],
            limited[4],
            entered,
            hit,
            not valid[i],
            bad,
        )
        for k in range(len(FLAG_COLUMNS)):
            flags[i, k] = flag_row[k]
        new_modes[i] = mode
    any_inside, any_invalid, any_bad = False, False, False
    for i in range(n):
        any_inside, any_invalid, any_bad = (
            any_inside or flags[i, 7],
            any_invalid or flags[i, 8],
            any_bad or flags[i, 9],
        )
    return n_close, leader_mode, any_inside, any_invalid, any_bad


# ---------------------------------------------------------------- single terms over [N, 3] rows
@_jit
def avoid_rows(
    vn: Any,
    pos: Any,
    vel: Any,
    modes: Any,
    regions: Any,
    ap: Any,
    vel_out: Any,
    modes_out: Any,
    rho_min: Any,
    flags: Any,
    terms: Any,
) -> None:
    """:func:`avoid` for N aircraft: fills v_d [N, 3], modes, ρ_min, flags [N, 2] (in region,
    inside) and terms [N, M, 6]."""
    for i in range(pos.shape[0]):
        vc, mode, rmin, entered, hit = avoid(
            (vn[i, 0], vn[i, 1], vn[i, 2]),
            (pos[i, 0], pos[i, 1], pos[i, 2]),
            (vel[i, 0], vel[i, 1], vel[i, 2]),
            modes[i],
            regions,
            ap,
            terms[i],
        )
        vel_out[i, 0], vel_out[i, 1], vel_out[i, 2] = vc
        modes_out[i], rho_min[i], flags[i, 0], flags[i, 1] = mode, rmin, entered, hit


@_jit
def khatib_rows(pos: Any, regions: Any, eta: float, out: Any) -> None:
    """:func:`khatib` for N points."""
    for i in range(pos.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = khatib((pos[i, 0], pos[i, 1], pos[i, 2]), regions, eta)


# ------------------------------------------------------------ safety layer (docs/safety.md)
PRISM_COLUMNS = ("kind", "cx", "cy", "radius", "z_bottom", "z_top")
"""Columns of one obstacle's row for the safety layer: the footprint's kind and parameters
(kind 0: the circle of centre (cx, cy) and ``radius``), and the prism's bottom and top."""
_PX, _PY, _PR, _PB, _PT = range(1, 6)
FOOTPRINT_CIRCLE = 0
# Escape manoeuvres (the stable codes of ``safety.SafetyAction``).
NOMINAL, LEFT, RIGHT, CLIMB_LEFT, CLIMB_RIGHT = 0, 1, 2, 3, 4
_ESCAPES = 4


@_jit
def footprint_distance(row: Any, x: float, y: float) -> float:
    """Signed horizontal distance from (x, y) to an obstacle's footprint (negative inside).

    The one place that knows footprint shapes: a circle today (``FOOTPRINT_CIRCLE``); a polygon
    kind would add its signed distance here and nothing else changes.
    """
    return math.hypot(x - row[_PX], y - row[_PY]) - row[_PR]


@_jit
def prism_distance(row: Any, x: float, y: float, z: float) -> float:
    """Signed distance from a point to the vertical prism footprint × [z_bottom, z_top]."""
    out_h = footprint_distance(row, x, y)
    out_v = _max(row[_PB] - z, z - row[_PT])
    if out_h <= 0.0 and out_v <= 0.0:
        return _max(out_h, out_v)
    return math.hypot(_max(out_h, 0.0), _max(out_v, 0.0))


@_jit
def roll_response(bank: float, bank_cmd: float, h: float, sp: Any) -> float:
    """Bank after ``h`` seconds of the inner loop φ̇ = clip((φ_cmd − φ)/τ, ±φ̇_max) (one step)."""
    rate_max = sp["roll_rate_max_rad_s"]
    rate = _clip((bank_cmd - bank) / sp["roll_tau_s"], -rate_max, rate_max)
    new = bank + rate * h
    # The step never carries the bank past its command.
    return bank_cmd if (bank_cmd - bank) * (bank_cmd - new) < 0.0 else new


@_jit
def bank_estimate(bank: float, bank_cmd: float, dt: float, sp: Any) -> float:
    """The inner loop's bank ``dt`` seconds after ``bank`` under a held command."""
    n = max(1, math.ceil(dt / sp["roll_step_s"]))
    for _ in range(n):
        bank = roll_response(bank, bank_cmd, dt / n, sp)
    return bank


@_jit
def clamp_setpoint(roll: float, pitch: float, frac: float, env: Any) -> Any:
    """(roll_ned, pitch, thrust_frac) inside the envelope: |roll| ≤ φ_max, |pitch| ≤ θ_max,
    thrust in [0, 1]; wings-level cruise if anything is not finite."""
    if not math.isfinite(roll + pitch + frac):
        level = level_flight(env)
        roll, pitch, frac = level[3], level[4], level[5]
    bank_max, pitch_max = env["bank_max_rad"], env["pitch_max_rad"]
    return (
        _clip(roll, -bank_max, bank_max),
        _clip(pitch, -pitch_max, pitch_max),
        _clip(frac, 0.0, 1.0),
    )


@_jit
def escape_command(v: Any, climb: bool, env: Any, sp: Any) -> Any:
    """Setpoint of the left escape turn from velocity ``v``: the bank limit (as far as lift
    allows), the speed held (V̇ = 0) and the flight path led to 0 or the climb angle with the
    safety layer's time constant, through Eq. 3 within the envelope.

    Returns (bank_enu, roll_ned, pitch, thrust_frac, climb rate it leads to); the right turn
    is the mirror image (the envelope is symmetric in the sign of a·ê_ψ).
    """
    g = env["g_m_s2"]
    b = basis(v, _X)
    speed, gamma, cg, sg, cp, spsi = b
    speed = _max(speed, env["speed_floor_m_s"])
    gamma_to = sp["climb_gamma_rad"] if climb else 0.0
    along = g * sg
    den = g * cg + speed * (gamma_to - gamma) / sp["path_time_constant_s"]
    num = 1.0e3 * g  # far beyond the bank cone: the envelope sets the bank at its limit
    horiz = along * cg - den * sg
    mu = (horiz * cp - num * spsi, horiz * spsi + num * cp, along * sg + den * cg - g)
    thrust, lift, bank, _, _ = envelope(mu, b, env)
    roll, pitch, frac = setpoint(thrust, lift, bank, b[0], gamma, env)
    return bank, roll, pitch, frac, speed * math.sin(gamma_to)


@_jit
def hazard_clearance(x: float, y: float, z: float, t: float, hz: Any, sp: Any) -> Any:
    """Clearance (m) of a point at time ``t`` from now to the nearby hazards, and the time
    for which the motion keeps it above the margin.

    ``hz`` = (prism rows, indices of the nearby rows, their count, other aircraft positions,
    ground velocities, ground speed bounds, paths (:func:`other_path`) and winds, indices of the
    nearby ones, their count, own path speed bound, the largest rate at which any clearance can
    shrink). Another aircraft's turn is a circle through the air that drifts with its wind.
    Obstacles count their safety distance, other aircraft (predicted on their paths, and only
    within the pair horizon) the separation; the time is the smallest slack over the rate at
    which it can shrink (own speed bound, plus the other's speed for a pair).
    """
    rows, near_rows, n_rows, opos, ovel, ospeed, paths, owind, near, n_near, rate, _ = hz
    margin = sp["margin_m"]
    clear, step = math.inf, math.inf
    for k in range(n_rows):
        c = prism_distance(rows[near_rows[k]], x, y, z) - sp["safety_distance_m"]
        clear = _min(clear, c)
        step = _min(step, (c - margin) / rate)
    if t <= sp["pair_horizon_s"]:
        for k in range(n_near):
            j = near[k]
            psi, omega, radius = paths[j, 0], paths[j, 1], paths[j, 2]
            if omega == 0.0:
                ox, oy = opos[j, 0] + ovel[j, 0] * t, opos[j, 1] + ovel[j, 1] * t
            else:
                ox = opos[j, 0] + radius * (math.sin(psi + omega * t) - math.sin(psi))
                oy = opos[j, 1] - radius * (math.cos(psi + omega * t) - math.cos(psi))
                ox, oy = ox + owind[j, 0] * t, oy + owind[j, 1] * t
            c = _norm(x - ox, y - oy, z - (opos[j, 2] + ovel[j, 2] * t)) - sp["separation_m"]
            clear = _min(clear, c)
            step = _min(step, (c - margin) / (rate + ospeed[j]))
    return clear, step


@_jit
def other_path(v: Any, bank: float, g: float) -> Any:
    """(ψ, turn rate, turn radius) of another aircraft predicted at a held bank: a circle of
    radius V_h V/(g tan φ), or a straight line (turn rate 0) below 0.1° of bank."""
    v_h = math.hypot(v[0], v[1])
    speed = _norm(v[0], v[1], v[2])
    if abs(bank) < math.radians(0.1) or speed <= 0.0:
        return math.atan2(v[1], v[0]), 0.0, 0.0
    omega = g * math.tan(bank) / speed
    return math.atan2(v[1], v[0]), omega, v_h / omega


@_jit
def _height(z0: float, vz0: float, vz_to: float, tau: float, sp: Any) -> float:
    """Height after ``tau`` s of a climb rate relaxing from vz0 to vz_to (first order)."""
    tc = sp["path_time_constant_s"]
    return z0 + vz_to * tau + (vz0 - vz_to) * tc * (1.0 - math.exp(-tau / tc))


@_jit
def roll_phase(
    state: Any,
    bank_cmd: float,
    vz_to: float,
    duration: float,
    t0: float,
    hz: Any,
    sp: Any,
    g: float,
) -> Any:
    """Fly a held bank command for ``duration`` s from ``state`` = (x, y, z0, vz0, ψ, φ, V_h,
    V, w_x, w_y, w_z) at ``t0`` s from now, in steps of at most ``roll_step_s`` (inner-loop roll
    response, turn rate g tan φ / V, height by :func:`_height`). ψ, V_h, V and vz0 are relative
    to the air, which moves with the wind w: the ground position drifts by w per second.

    Returns (state at the end with its height and climb rate as the new z0, vz0; minimum
    clearance; whether the slack stayed positive). The clearance is evaluated at the steps the
    last evaluation's slack does not already cover (it cannot shrink faster than the speeds),
    and at the end.
    """
    x, y, z0, vz0, psi, bank, v_h, speed, wx, wy, wz = state
    margin, tol = sp["margin_m"], sp["tolerance_m"]
    clear, covered = hazard_clearance(x, y, z0, t0, hz, sp)
    safe = clear - margin >= tol
    n = max(1, math.ceil(duration / sp["roll_step_s"]))
    h = duration / n
    for k in range(n):
        new = roll_response(bank, bank_cmd, h, sp)
        dpsi = g * math.tan(0.5 * (bank + new)) / speed * h
        mid = psi + 0.5 * dpsi
        x, y = x + v_h * h * math.cos(mid) + wx * h, y + v_h * h * math.sin(mid) + wy * h
        psi, bank = psi + dpsi, new
        tau = (k + 1) * h
        if k == n - 1 or tau + h > covered:
            z = _height(z0, vz0, vz_to, tau, sp) + wz * tau
            c, step = hazard_clearance(x, y, z, t0 + tau, hz, sp)
            clear = _min(clear, c)
            safe = safe and c - margin >= tol
            covered = tau + _max(step, 0.0)
    tc = sp["path_time_constant_s"]
    z1 = _height(z0, vz0, vz_to, duration, sp) + wz * duration
    vz1 = vz_to + (vz0 - vz_to) * math.exp(-duration / tc)
    return (x, y, z1, vz1, psi, bank, v_h, speed, wx, wy, wz), clear, safe


@_jit
def escape_clearance(
    state: Any, bank_cmd: float, vz_to: float, t0: float, measure: bool, hz: Any, sp: Any, g: float
) -> Any:
    """(minimum clearance, safe) of an escape turn from ``state`` (see :func:`roll_phase`).

    The roll-in lasts |Δφ|/φ̇_max + 3τ; then the turn at the commanded bank is a circle of
    radius V_h V/(g tan φ) through the air, drifting with the wind over the ground, flown for
    ``turns`` full circles (and at least to the pair horizon), checked by steps as long as the
    slack allows (the clearance cannot shrink faster than the speeds). Without ``measure`` it
    stops at the first loss of slack; with it, it measures the minimum on, with steps of at
    least ``ranking_step_m``.
    """
    margin, tol = sp["margin_m"], sp["tolerance_m"]
    t_roll = abs(bank_cmd - state[5]) / sp["roll_rate_max_rad_s"] + 3.0 * sp["roll_tau_s"]
    end, clear, safe = roll_phase(state, bank_cmd, vz_to, t_roll, t0, hz, sp, g)
    if not (safe or measure):
        return clear, False
    x, y, z0, vz0, psi, _, v_h, speed, wx, wy, wz = end
    t0 = t0 + t_roll
    omega = g * math.tan(bank_cmd) / speed
    omega = math.copysign(_max(abs(omega), 1e-3), omega)
    radius = v_h / omega
    duration = _max(sp["turns"] * 2.0 * math.pi / abs(omega), sp["pair_horizon_s"] - t0)
    rate = hz[11]
    s, steps = 0.0, 0
    while True:
        px = x + radius * (math.sin(psi + omega * s) - math.sin(psi)) + wx * s
        py = y - radius * (math.cos(psi + omega * s) - math.cos(psi)) + wy * s
        pz = _height(z0, vz0, vz_to, s, sp) + wz * s
        c, step = hazard_clearance(px, py, pz, t0 + s, hz, sp)
        clear = _min(clear, c)
        if c - margin < tol:
            safe = False
            if not measure:
                return clear, False
            step = sp["ranking_step_m"] / rate
        if s >= duration:
            return clear, safe
        steps += 1
        if steps > sp["max_steps"]:
            return clear, False
        s = _min(s + _max(step, tol / rate), duration)


@_jit
def safety_filter(
    pos: Any,
    vel: Any,
    wind: Any,
    valid: Any,
    nominal: Any,
    rows: Any,
    dt: float,
    srec: Any,
    erec: Any,
    memory: Any,
    actions: Any,
    out: Any,
    new_memory: Any,
    new_actions: Any,
) -> None:
    """The safety layer over N followers (``safety`` docstring, docs/safety.md).

    ``pos`` and ``vel`` [N, 3] are ground-relative and ``wind`` [N, 3] each follower's wind:
    the escapes are set and turned through the air (v_air = vel − wind, whose turn radius at
    the bank limit is V_air²/(g tan φ)) and drift with the wind over the ground (all-zero wind:
    the floats of still air, as x − 0.0 = x and a drift of 0.0 adds nothing).
    ``nominal`` [N, 3] are the law's (roll_ned, pitch, thrust_frac); ``rows`` [M, 6] the
    obstacles (:data:`PRISM_COLUMNS`); ``memory`` [N, 3] holds per follower the bank estimate,
    the bank commanded last cycle (ENU) and the time left on a latched escape, ``actions`` [N, 2]
    the escape flown and the escape found safe last (codes ``NOMINAL`` … ``CLIMB_RIGHT``).
    Fills ``out`` [N, 4] (roll_ned, pitch, thrust_frac, predicted minimum clearance: inf when
    nothing is near), ``new_memory`` and ``new_actions``.
    """
    sp, env = srec[0], erec[0]
    g = env["g_m_s2"]
    n, m = pos.shape[0], rows.shape[0]
    near_rows = np.empty(m, dtype=np.int64)
    near = np.empty(max(n, 1), dtype=np.int64)
    ospeed = np.zeros(max(n, 1))
    # Every other aircraft is predicted at the bank it was commanded last cycle (an escape
    # stays latched, a law's command changes slowly).
    paths = np.zeros((max(n, 1), 3))
    for j in range(n):
        if valid[j]:
            vj = (vel[j, 0] - wind[j, 0], vel[j, 1] - wind[j, 1], vel[j, 2] - wind[j, 2])
            # A ground speed bound: through the air plus the wind.
            ospeed[j] = _norm(vj[0], vj[1], vj[2]) + _norm(wind[j, 0], wind[j, 1], wind[j, 2])
            paths[j, 0], paths[j, 1], paths[j, 2] = other_path(vj, memory[j, 1], g)
    speed_max = ospeed.max()
    order = np.argsort(pos[:, 0])
    rank = np.empty(n, dtype=np.int64)
    for r in range(n):
        rank[order[r]] = r
    commit = _max(dt, sp["commit_s"])
    n_escapes = _ESCAPES if sp["climb"] else 2
    escape_bank = np.empty(_ESCAPES + 1)
    escape_sp = np.empty((_ESCAPES + 1, 3))
    escape_vz = np.empty(_ESCAPES + 1)
    for i in range(n):
        roll, pitch, frac = clamp_setpoint(nominal[i, 0], nominal[i, 1], nominal[i, 2], env)
        bank_now = bank_estimate(memory[i, 0], memory[i, 1], dt, sp)
        action, preferred = NOMINAL, actions[i, 1]
        latch = _max(memory[i, 2] - dt, 0.0)
        clear = math.inf
        if valid[i]:
            wx, wy, wz = wind[i, 0], wind[i, 1], wind[i, 2]
            v = (vel[i, 0] - wx, vel[i, 1] - wy, vel[i, 2] - wz)  # through the air
            speed = _max(_norm(v[0], v[1], v[2]), env["speed_floor_m_s"])
            v_h = math.hypot(v[0], v[1])
            for climb in range(2):
                bank_e, roll_e, pitch_e, frac_e, vz_e = escape_command(v, climb == 1, env, sp)
                for side in range(2):
                    e = 1 + 2 * climb + side
                    sign = 1.0 if side == 0 else -1.0
                    escape_bank[e], escape_vz[e] = sign * bank_e, vz_e
                    escape_sp[e, 0], escape_sp[e, 1], escape_sp[e, 2] = (
                        sign * roll_e,
                        pitch_e,
                        frac_e,
                    )
            drift_h = math.hypot(wx, wy)
            vz_max = _max(abs(v[2]), abs(escape_vz[CLIMB_LEFT])) + abs(wz)
            rate = v_h + drift_h + vz_max
            tan_bank = math.tan(_max(abs(escape_bank[LEFT]), 1e-3))
            radius = v_h * speed / (g * tan_bank)
            t_turn = 2.0 * math.pi * sp["turns"] * speed / (g * tan_bank)
            t_roll = 2.0 * env["bank_max_rad"] / sp["roll_rate_max_rad_s"] + 3.0 * sp["roll_tau_s"]
            reach_h = v_h * (commit + t_roll) + 2.0 * radius + drift_h * (commit + t_roll + t_turn)
            reach = reach_h + vz_max * (commit + t_roll + t_turn)
            need = sp["margin_m"]
            p = (pos[i, 0], pos[i, 1], pos[i, 2])
            n_rows = 0
            for k in range(m):
                c = prism_distance(rows[k], p[0], p[1], p[2]) - sp["safety_distance_m"]
                if c - need <= reach:
                    near_rows[n_rows] = k
                    n_rows += 1
            # The other aircraft that can come within the separation during the pair horizon,
            # found by a sweep outward from this one along x.
            n_near = 0
            reach_pair = (rate + speed_max) * sp["pair_horizon_s"] + sp["separation_m"] + need
            for direction in (-1, 1):
                r = rank[i] + direction
                while 0 <= r < n:
                    j = order[r]
                    if not abs(pos[j, 0] - p[0]) <= reach_pair:
                        break  # sorted along x (NaN last): nobody further on is near
                    r += direction
                    if not valid[j]:
                        continue
                    d = _norm(p[0] - pos[j, 0], p[1] - pos[j, 1], p[2] - pos[j, 2])
                    if d - sp["separation_m"] - need <= (rate + ospeed[j]) * sp["pair_horizon_s"]:
                        near[n_near] = j
                        n_near += 1
            if n_rows > 0 or n_near > 0 or latch > 0.0:
                rate_max = rate
                for k in range(n_near):
                    rate_max = _max(rate_max, rate + ospeed[near[k]])
                hz = (
                    rows,
                    near_rows,
                    n_rows,
                    pos,
                    vel,
                    ospeed,
                    paths,
                    wind,
                    near,
                    n_near,
                    rate,
                    rate_max,
                )
                psi = math.atan2(v[1], v[0])
                state = (p[0], p[1], p[2], v[2], psi, bank_now, v_h, speed, wx, wy, wz)
                latched = actions[i, 0]
                if latch > 0.0 and latched != NOMINAL:
                    action = latched
                    clear, _ = escape_clearance(
                        state, escape_bank[action], escape_vz[action], 0.0, True, hz, sp, g
                    )
                else:
                    bank_nominal = -roll
                    ahead, clear_commit, kept = roll_phase(
                        state, bank_nominal, v[2], commit, 0.0, hz, sp, g
                    )
                    if kept:
                        kept = False
                        for k in range(n_escapes):
                            e = 1 + (preferred - 1 + k) % n_escapes if preferred > 0 else 1 + k
                            c, safe = escape_clearance(
                                ahead, escape_bank[e], escape_vz[e], commit, False, hz, sp, g
                            )
                            if safe:
                                kept, preferred, clear = True, e, _min(clear_commit, c)
                                break
                    if not kept:
                        # The largest predicted minimum clearance; the escape flown last is
                        # measured first and kept unless another beats it (no chatter).
                        first = latched if latched != NOMINAL else LEFT
                        for k in range(n_escapes):
                            e = 1 + (first - 1 + k) % n_escapes
                            c, _ = escape_clearance(
                                state, escape_bank[e], escape_vz[e], 0.0, True, hz, sp, g
                            )
                            if k == 0 or c > clear + sp["tolerance_m"]:
                                clear, action = c, e
                        latch = sp["latch_s"]
            if action != NOMINAL:
                roll, pitch, frac = clamp_setpoint(
                    escape_sp[action, 0], escape_sp[action, 1], escape_sp[action, 2], env
                )
            else:
                latch = 0.0
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = roll, pitch, frac, clear
        new_memory[i, 0], new_memory[i, 1], new_memory[i, 2] = bank_now, -roll, latch
        new_actions[i, 0], new_actions[i, 1] = action, preferred
