"""Steps 3–4 of the cycle for a few followers in one numba-compiled call.

:func:`followers` runs :func:`companion.law.followers.follower_rows` — the same definitions
the interpreted float path runs — compiled for plain floats, with the law's compiled namespace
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
from numpy.typing import NDArray

from companion.law import (
    compiled_math,
    elementwise,
    flat,
    followers,
    formation,
    inversion,
    obstacles,
)
from companion.law.flat import (
    AvoidanceConstants,
    EnvelopeConstants,
    FormationConstants,
    by_identity,
)
from companion.law.obstacles import Region

__all__ = ["followers_compiled", "region_array"]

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
    followers.follower_rows,
):
    register_jitable(_function)


def _sources_digest() -> int:
    """A 56-bit digest of the source of every module the entry point compiles."""
    digest = hashlib.sha256()
    for module in (compiled_math, elementwise, flat, followers, formation, inversion, obstacles):
        digest.update(Path(str(module.__file__)).read_bytes())
    return int.from_bytes(digest.digest()[:7], "little")


_FORMATION_TYPE = numba.typeof(FormationConstants(*[0.0] * len(FormationConstants._fields)))
_AVOIDANCE_TYPE = numba.typeof(
    AvoidanceConstants(0.0, 0.0, False, 0.0, 0.0, False, 0, 0.0, False, 0.0)
)
_ENVELOPE_TYPE = numba.typeof(EnvelopeConstants(*[0.0] * len(EnvelopeConstants._fields)))
_IN_ROWS = types.Array(types.float64, 2, "A", readonly=True)
_SIGNATURE = types.int64(
    _IN_ROWS,
    _IN_ROWS,
    types.Array(types.int8, 1, "A", readonly=True),
    types.Array(types.float64, 1, "A", readonly=True),
    _IN_ROWS,
    _FORMATION_TYPE,
    _AVOIDANCE_TYPE,
    _ENVELOPE_TYPE,
    types.float64[:, :],
    types.boolean[:, :],
    types.int8[:],
)


def _build(source_digest: int) -> Callable[..., int]:
    """The compiled entry point, its cache keyed on ``source_digest``."""
    xp = compiled_math
    rows = followers.follower_rows

    def entry(
        pos: Any,
        vel: Any,
        modes: Any,
        leader: Any,
        region_rows: Any,
        fp: Any,
        ap: Any,
        env: Any,
        values: Any,
        flags: Any,
        new_modes: Any,
    ) -> int:
        if source_digest < 0:  # never: the digest only keys the cache
            return -1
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
            (leader[0], leader[1], leader[2]),
            (leader[3], leader[4], leader[5]),
            (leader[6], leader[7], leader[8]),
            (leader[9], leader[10], leader[11]),
            regions,
            fp,
            ap,
            env,
            values,
            flags,
            new_modes,
        )

    return numba.njit(_SIGNATURE, cache=True)(entry)  # type: ignore[no-any-return]


followers_compiled = _build(_sources_digest())
"""``followers_compiled(pos, vel, modes, leader, region_rows, fp, ap, env, values, flags,
new_modes) -> int``: :func:`companion.law.followers.follower_rows` on arrays.

``pos``, ``vel`` are [N, 3]; ``modes`` int8 [N]; ``leader`` the 12 floats of the leader's
position, velocity, acceleration and unit direction; ``region_rows`` [M, 9] (:func:`region_array`);
``values`` [N, 18], ``flags`` bool [N, 8] and ``new_modes`` int8 [N] are filled.
"""


def _region_array(regions: tuple[Region, ...]) -> NDArray[np.float64]:
    """The regions of an obstacle field as [M, 9] rows of floats (Region's field order)."""
    rows = np.array(regions, dtype=np.float64).reshape(len(regions), len(Region._fields))
    rows.setflags(write=False)
    return rows


region_array = by_identity(_region_array)
"""The [M, 9] rows of a tuple of regions (cached by the tuple's identity)."""
