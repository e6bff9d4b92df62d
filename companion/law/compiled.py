"""Steps 2–4 of the cycle for a small formation (leader step and followers) in one compiled call.

:func:`cycle_compiled` moves the virtual leader
(:func:`companion.law.leader.advance_leader_floats`) and runs
:func:`companion.law.followers.follower_rows` for its followers — the same definitions the
interpreted float path runs — compiled for plain floats, with the law's compiled namespace
(:mod:`companion.law.compiled_math`) as ``xp`` and the parameter groups flattened into named
tuples (:mod:`companion.law.flat`). Its inputs and outputs are flat float64 arrays; the cycle
builds its output objects from them.

The entry point is compiled once for an explicit signature (``numba.njit(signature,
cache=True)``) and its machine code cached on disk next to this file, so a new process loads
it instead of compiling again. The component functions it calls are registered functions
(``numba.extending.register_jitable``) compiled into it. numba invalidates an entry's cache only
when the entry's own source changes, so the entry closes over a digest of the source of every
law module it compiles: an edit of any of them compiles afresh in the next process.

With ``NUMBA_DISABLE_JIT=1`` the same code runs interpreted (the namespace module then behaves
like :class:`~companion.law.elementwise.ScalarMath`), slowly and with the same results.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba import types
from numba.extending import register_jitable
from numba.np.unsafe.ndarray import to_fixed_tuple
from numpy.typing import NDArray

from companion.law import (
    compiled_math,
    elementwise,
    flat,
    followers,
    formation,
    inversion,
    leader,
    obstacles,
    params,
)
from companion.law.flat import (
    PACKED_GROUPS,
    AvoidanceConstants,
    EnvelopeConstants,
    FormationConstants,
    LeaderConstants,
    by_identity,
)
from companion.law.obstacles import Region

__all__ = ["cycle_compiled", "region_array"]

# Every function the follower rows call, registered so that compiled code may call it.
for _function in (
    formation.saturate_components,
    formation.attraction_components,
    formation.pair_components,
    formation.formation_force_rows,
    formation.nominal_components,
    formation.velocity_tracking,
    obstacles.level_components,
    obstacles._gradient,
    obstacles._clearance,
    obstacles._safety_level,
    obstacles._unit,
    obstacles.tangent_components,
    obstacles._scores,
    obstacles._least_steering,
    obstacles._paper_rule,
    obstacles._terms,
    obstacles.avoid_components,
    obstacles.braking_components,
    inversion.basis_components,
    inversion._projections,
    inversion._drag,
    inversion.envelope_components,
    inversion.setpoint_components,
    leader.conic_components,
    leader.leader_force_floats,
    leader.double_integrator_floats,
    leader.fixed_wing_floats,
    leader.advance_leader_floats,
    leader.unit_direction_floats,
    followers.follower_rows,
):
    register_jitable(_function)


def _sources_digest() -> int:
    """A 56-bit digest of the source of every module the entry point compiles."""
    digest = hashlib.sha256()
    modules = (elementwise, compiled_math, flat, params, followers, formation, inversion, leader)
    for module in (*modules, obstacles):
        digest.update(Path(str(module.__file__)).read_bytes())
    return int.from_bytes(digest.digest()[:7], "little")


_IN_VECTOR = types.Array(types.float64, 1, "A", readonly=True)
_IN_ROWS = types.Array(types.float64, 2, "A", readonly=True)
_SIGNATURE = types.int64(
    _IN_VECTOR,
    _IN_VECTOR,
    _IN_VECTOR,
    types.UniTuple(types.float64, 3),
    types.UniTuple(types.float64, 3),
    types.float64,
    types.int64,
    _IN_VECTOR,
    _IN_ROWS,
    _IN_ROWS,
    types.Array(types.int8, 1, "A", readonly=True),
    _IN_ROWS,
    types.float64[:, :],
    types.float64[:, :],
    types.boolean[:, :],
    types.int8[:],
)


def _group_spans() -> tuple[tuple[int, int], ...]:
    """(start, stop) of each group of :data:`companion.law.flat.PACKED_GROUPS` in the array."""
    spans, start = [], 0
    for group in PACKED_GROUPS:
        spans.append((start, start + len(group._fields)))
        start += len(group._fields)
    return tuple(spans)


_GROUP_SPANS = _group_spans()

if numba.config.DISABLE_JIT:

    def _fixed_tuple(values: Any, size: int) -> tuple[float, ...]:
        """The first ``size`` values as a tuple (what ``to_fixed_tuple`` does compiled)."""
        return tuple(values[:size].tolist())

else:
    _fixed_tuple = to_fixed_tuple


def _build(source_digest: int) -> Callable[..., int]:
    """The compiled entry point, its cache keyed on ``source_digest``.

    The closure's cells are part of numba's cache key, pickled: they hold only plain numbers
    and functions that pickle by name (``_fixed_tuple``, an intrinsic, is reached as a global:
    it would pickle differently in every process and defeat the cache).
    """
    xp = compiled_math
    (l0, l1), (f0, f1), (a0, a1), (e0, e1) = _GROUP_SPANS
    nl, nf, na, ne = l1 - l0, f1 - f0, a1 - a0, e1 - e0
    advance = leader.advance_leader_floats
    direction = leader.unit_direction_floats
    rows = followers.follower_rows

    def entry(
        leader_pos: Any,
        leader_vel: Any,
        leader_accel: Any,
        target: Any,
        target_vel: Any,
        dt: float,
        leader_step: int,
        constants: Any,
        pos: Any,
        vel: Any,
        modes: Any,
        region_rows: Any,
        leader_out: Any,
        values: Any,
        flags: Any,
        new_modes: Any,
    ) -> int:
        if source_digest < 0:  # never: the digest only keys the cache
            return -1
        lc = LeaderConstants(*_fixed_tuple(constants[l0:l1], nl))
        fp = FormationConstants(*_fixed_tuple(constants[f0:f1], nf))
        ap = AvoidanceConstants(*_fixed_tuple(constants[a0:a1], na))
        env = EnvelopeConstants(*_fixed_tuple(constants[e0:e1], ne))
        lp, lv, la = advance(
            xp,
            (leader_pos[0], leader_pos[1], leader_pos[2]),
            (leader_vel[0], leader_vel[1], leader_vel[2]),
            (leader_accel[0], leader_accel[1], leader_accel[2]),
            target,
            target_vel,
            lc,
            leader_step,
            dt,
        )
        lead_dir = direction(xp, lv)
        for k in range(3):
            leader_out[0, k] = lp[k]
            leader_out[1, k] = lv[k]
            leader_out[2, k] = la[k]
            leader_out[3, k] = lead_dir[k]
        n = pos.shape[0]
        pos_rows = [(pos[i, 0], pos[i, 1], pos[i, 2]) for i in range(n)]
        vel_rows = [(vel[i, 0], vel[i, 1], vel[i, 2]) for i in range(n)]
        regions = [
            Region(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]) for r in region_rows
        ]
        return rows(  # type: ignore[no-any-return]
            xp,
            pos_rows,
            vel_rows,
            modes,
            lp,
            lv,
            la,
            lead_dir,
            regions,
            fp,
            ap,
            env,
            values,
            flags,
            new_modes,
        )

    return numba.njit(_SIGNATURE, cache=True)(entry)  # type: ignore[no-any-return]


cycle_compiled = _build(_sources_digest())
"""``cycle_compiled(leader_pos, leader_vel, leader_accel, target, target_vel, dt, leader_step,
constants, pos, vel, modes, region_rows, leader_out, values, flags, new_modes) -> int``.

The leader moved by :func:`companion.law.leader.advance_leader_floats` (``leader_step`` one of
its kinds), then :func:`companion.law.followers.follower_rows` for its followers. The leader
state comes as three [3] arrays, ``target`` and ``target_vel`` as tuples of three floats,
the parameters as :func:`companion.law.flat.packed_constants`;
``pos``, ``vel`` are [N, 3], ``modes`` int8 [N] and ``region_rows`` [M, 9]
(:func:`region_array`). Filled: ``leader_out`` [4, 3] (position, velocity, acceleration and
unit direction of the leader), ``values`` [N, 18], ``flags`` bool [N, 8], ``new_modes`` int8
[N]. Returns what :func:`~companion.law.followers.follower_rows` returns (−1: refused; the
leader is written in any case).
"""


def _region_array(regions: tuple[Region, ...]) -> NDArray[np.float64]:
    """The regions of an obstacle field as [M, 9] rows of floats (Region's field order)."""
    rows = np.array(regions, dtype=np.float64).reshape(len(regions), len(Region._fields))
    rows.setflags(write=False)
    return rows


region_array = by_identity(_region_array)
"""The [M, 9] rows of a tuple of regions (cached by the tuple's identity)."""
