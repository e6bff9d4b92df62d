"""Steps 3–4 of the cycle for a few followers, one follower at a time on plain floats.

:func:`follower_rows` strings the per-follower component functions together (formation force,
v_d0, the obstacle term, Eq. 2 with the braking, Eq. 3 within the envelope, the setpoint) and
writes one row of floats and one row of flags per follower. It is written once against a
float namespace: interpreted with :class:`~companion.law.elementwise.ScalarMath`, and compiled
by :mod:`companion.law.compiled` with the law's numba namespace, where one call does the whole
formation.
"""

from __future__ import annotations

import math
from typing import Any

from companion.law.elementwise import Vec
from companion.law.flat import EnvelopeConstants
from companion.law.formation import formation_force_rows, nominal_components, velocity_tracking
from companion.law.inversion import basis_components, envelope_components, setpoint_components
from companion.law.obstacles import avoid_components, braking_components
from companion.law.params import AvoidanceMode

__all__ = [
    "FLAG_COLUMNS",
    "POSITION_ABS_MAX_M",
    "VALUE_COLUMNS",
    "VELOCITY_ABS_MAX_M_S",
    "follower_rows",
]

POSITION_ABS_MAX_M = 1.0e7
"""A coordinate beyond this is treated like NaN (no aircraft is 10 000 km from home)."""
VELOCITY_ABS_MAX_M_S = 1.0e3
"""A velocity component beyond this is treated like NaN."""

VALUE_COLUMNS = 18
"""Floats per follower: μ (3), achieved μ (3), v_d (3), T, L, φ, roll, pitch, thrust, lost μ (3)."""
FLAG_COLUMNS = 8
"""Flags per follower: saturated, the five envelope clamps, in region, inside an obstacle."""

_NONE = int(AvoidanceMode.NONE)


def follower_rows(
    xp: Any,
    pos_rows: Any,
    vel_rows: Any,
    modes: Any,
    leader_pos: Vec,
    leader_vel: Vec,
    leader_accel: Vec,
    lead_dir: Vec,
    regions: Any,
    fp: Any,
    ap: Any,
    env: EnvelopeConstants,
    values: Any,
    flags: Any,
    new_modes: Any,
) -> int:
    """Steps 3–4 for N followers; the number of coincident pairs, or −1 to refuse.

    Parameters
    ----------
    xp : ScalarMath or the compiled namespace
    pos_rows, vel_rows : sequence of (x, y, z)
        Follower states, ENU.
    modes : sequence of int
        Latched avoidance modes.
    leader_pos, leader_vel, leader_accel : (x, y, z)
        Virtual leader after this cycle's step.
    lead_dir : (x, y, z)
        Unit direction of the leader's velocity (+x at rest): the zero-speed fallback.
    regions : sequence of Region
        The rotational field's regions (empty: no obstacle term).
    fp, ap : FormationParams / AvoidanceParams or their constants (:mod:`companion.law.flat`)
    env : EnvelopeConstants
    values : ndarray, [N, VALUE_COLUMNS]
    flags : ndarray of bool, [N, FLAG_COLUMNS]
    new_modes : ndarray of int, [N]
        Filled row by row (see :data:`VALUE_COLUMNS`, :data:`FLAG_COLUMNS`).

    Returns
    -------
    int
        Coincident follower pairs, or −1 where the batched path must run instead: a state
        that is not finite or implausible (left unread beyond the check), or a non-finite
        output (the rows are then incomplete).
    """
    n = len(pos_rows)
    p_max, v_max = POSITION_ABS_MAX_M, VELOCITY_ABS_MAX_M_S
    for i in range(n):
        x, y, z = pos_rows[i]
        vx, vy, vz = vel_rows[i]
        # NaN compares False, so one bound check also catches NaN and ±inf.
        if not (
            abs(x) <= p_max
            and abs(y) <= p_max
            and abs(z) <= p_max
            and abs(vx) <= v_max
            and abs(vy) <= v_max
            and abs(vz) <= v_max
        ):
            return -1
    force, n_close = formation_force_rows(xp, pos_rows, leader_pos, fp)
    lvx, lvy, lvz = leader_vel
    avoiding = len(regions) > 0
    for i in range(n):
        p = pos_rows[i]
        v = vel_rows[i]
        fx, fy, fz = force[i]
        vc = nominal_components(xp, lvx, lvy, lvz, fx, fy, fz, fp, lead_dir)
        mode, entered, hit = _NONE, False, False
        if avoiding:
            res = avoid_components(xp, vc, p, v, modes[i], regions, ap)
            vc, mode, entered, hit = res.vel_cmd, res.mode, res.in_region, res.inside_obstacle
        mux, muy, muz, saturated = velocity_tracking(xp, vc, v, leader_accel, fp)
        if avoiding and len(res.terms) > 0:
            mux, muy, muz, braked = braking_components(
                xp, (mux, muy, muz), v, res.terms, ap.safety_m, fp.accel_max_m_s2
            )
            saturated = saturated and not braked
        vx, vy, vz = v
        basis = basis_components(xp, vx, vy, vz, lead_dir[0], lead_dir[1], lead_dir[2])
        (
            thrust,
            lift,
            bank,
            ax,
            ay,
            az,
            speed_limited,
            gamma_limited,
            lift_limited,
            bank_limited,
            thrust_limited,
        ) = envelope_components(xp, mux, muy, muz, basis, env)
        roll, pitch, frac = setpoint_components(xp, thrust, lift, bank, basis[0], basis[1], env)
        vcx, vcy, vcz = vc
        row = (
            mux,
            muy,
            muz,
            ax,
            ay,
            az,
            vcx,
            vcy,
            vcz,
            thrust,
            lift,
            bank,
            roll,
            pitch,
            frac,
            mux - ax,
            muy - ay,
            muz - az,
        )
        total = 0.0
        for k in range(VALUE_COLUMNS):
            total += row[k]
            values[i, k] = row[k]
        # The sum is non-finite iff an output is (or, harmlessly, overflows: the batched path
        # then runs and finds them finite).
        if not math.isfinite(total):
            return -1
        flag_row = (
            saturated,
            speed_limited,
            gamma_limited,
            lift_limited,
            bank_limited,
            thrust_limited,
            entered,
            hit,
        )
        for k in range(FLAG_COLUMNS):
            flags[i, k] = flag_row[k]
        new_modes[i] = mode
    return n_close
