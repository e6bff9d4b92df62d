"""The parameter groups flattened into named tuples of plain numbers, built once per group.

The per-follower component functions read their parameters by attribute (``fp.k_s``,
``ap.safety_m``, ``c.mass``). A frozen dataclass serves the interpreted paths, but compiled
code (:mod:`companion.law.compiled`) can read only tuples of numbers, and the envelope's derived
constants (tan φ_max, the speed floor, ½ ρ S) cost a square root and a few trigonometric calls
each time they are derived. The named tuples below carry the same numbers under the names the
component functions read (enums as ints, the mode rule as one flag); each is derived once per
parameter object and then found again by the object's identity.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple, TypeVar

import numpy as np
from numpy.typing import NDArray

from companion.law.params import (
    AvoidanceParams,
    Envelope,
    FormationParams,
    LawParams,
    LeaderForce,
    LeaderParams,
    ModeRule,
)

__all__ = [
    "PACKED_GROUPS",
    "AvoidanceConstants",
    "EnvelopeConstants",
    "FormationConstants",
    "LeaderConstants",
    "avoidance_constants",
    "by_identity",
    "envelope_constants",
    "formation_constants",
    "leader_constants",
    "packed_constants",
]


class LeaderConstants(NamedTuple):
    """What the leader's force and motion read of :class:`LeaderParams` (same names)."""

    section_vi: bool
    """``force is LeaderForce.SECTION_VI``."""
    k_t: float
    r_t_m: float
    k_m: float
    sec6_fx: float
    sec6_fy_amp: float
    sec6_wavenumber_per_m: float
    sec6_fz: float
    mass_kg: float
    speed_m_s: float
    turn_radius_min_m: float
    gamma_max_rad: float


class FormationConstants(NamedTuple):
    """What the formation terms and Eq. 2 read of :class:`FormationParams` (same names)."""

    r_a_m: float
    k_s: float
    k_r_q2: float
    attraction_max: float
    k_plane: float
    k_f_s: float
    rel_speed_max_m_s: float
    k_v_per_s: float
    accel_max_m_s2: float
    speed_min_m_s: float
    speed_max_m_s: float
    separation_floor_m: float


class AvoidanceConstants(NamedTuple):
    """What the obstacle term reads of :class:`AvoidanceParams` (same names, enums as ints)."""

    safety_m: float
    k_w: float
    paper_mode_rule: bool
    """``mode_rule is ModeRule.PAPER``."""
    vertical_penalty: float
    tie_tolerance: float
    horizontal_only: bool
    forced_mode: int
    exit_hysteresis: float
    directional_safety: bool
    mode_switch_margin: float


class EnvelopeConstants(NamedTuple):
    """What Eq. 3 within the envelope and the setpoint mapping read of an :class:`Envelope`."""

    g: float
    mass: float
    gamma_gain: float
    gamma_max: float
    half_rho_area: float
    """½ ρ S: q̄ S = ½ ρ S V²."""
    load_max_g: float
    """n_max g."""
    cl_max: float
    load_min_g: float
    """n_min g."""
    tan_bank_max: float
    speed_gain: float
    speed_floor: float
    speed_max: float
    thrust_max: float
    cd0: float
    cd_k: float
    cl0: float
    cl_alpha: float


def _leader(lp: LeaderParams) -> LeaderConstants:
    return LeaderConstants(
        lp.force is LeaderForce.SECTION_VI,
        *(float(getattr(lp, name)) for name in LeaderConstants._fields[1:]),
    )


def _formation(fp: FormationParams) -> FormationConstants:
    return FormationConstants(*(float(getattr(fp, name)) for name in FormationConstants._fields))


def _avoidance(ap: AvoidanceParams) -> AvoidanceConstants:
    return AvoidanceConstants(
        float(ap.safety_m),
        float(ap.k_w),
        ap.mode_rule is ModeRule.PAPER,
        float(ap.vertical_penalty),
        float(ap.tie_tolerance),
        bool(ap.horizontal_only),
        int(ap.forced_mode),
        float(ap.exit_hysteresis),
        bool(ap.directional_safety),
        float(ap.mode_switch_margin),
    )


def _envelope(env: Envelope) -> EnvelopeConstants:
    return EnvelopeConstants(
        float(env.g_m_s2),
        float(env.mass_kg),
        float(env.gamma_gain_per_s),
        float(env.gamma_max_rad),
        0.5 * env.air_density_kg_m3 * env.wing_area_m2,
        env.load_factor_max * env.g_m_s2,
        float(env.cl_max),
        env.load_factor_min * env.g_m_s2,
        math.tan(env.bank_max_rad),
        float(env.speed_gain_per_s),
        float(env.speed_floor_m_s),
        float(env.airspeed_max_m_s),
        float(env.thrust_max_n),
        float(env.cd0),
        float(env.cd_k),
        float(env.cl0),
        float(env.cl_alpha_per_rad),
    )


_T = TypeVar("_T")
_CACHE_SIZE = 32


def by_identity(derive: Callable[[Any], _T]) -> Callable[[Any], _T]:
    """``derive`` cached on the identity of its argument (a frozen parameter object).

    Each entry holds a reference to its key object, so the identity cannot be reused while the
    entry lives; the cache is emptied when it grows past a few dozen objects.
    """
    cache: dict[int, tuple[Any, _T]] = {}

    def cached(obj: Any) -> _T:
        hit = cache.get(id(obj))
        if hit is not None and hit[0] is obj:
            return hit[1]
        if len(cache) >= _CACHE_SIZE:
            cache.clear()
        value = derive(obj)
        cache[id(obj)] = (obj, value)
        return value

    cached.__doc__ = derive.__doc__
    return cached


leader_constants = by_identity(_leader)
"""The :class:`LeaderConstants` of a :class:`LeaderParams` (cached by identity)."""
formation_constants = by_identity(_formation)
"""The :class:`FormationConstants` of a :class:`FormationParams` (cached by identity)."""
avoidance_constants = by_identity(_avoidance)
"""The :class:`AvoidanceConstants` of an :class:`AvoidanceParams` (cached by identity)."""
envelope_constants = by_identity(_envelope)
"""The :class:`EnvelopeConstants` of an :class:`Envelope` (cached by identity)."""


PACKED_GROUPS = (LeaderConstants, FormationConstants, AvoidanceConstants, EnvelopeConstants)
"""The groups of :func:`packed_constants`, in order."""


def _packed(params: LawParams) -> NDArray[np.float64]:
    groups = (
        leader_constants(params.leader),
        formation_constants(params.formation),
        avoidance_constants(params.avoidance),
        envelope_constants(params.envelope),
    )
    packed = np.array([float(value) for group in groups for value in group], dtype=np.float64)
    packed.setflags(write=False)
    return packed


packed_constants = by_identity(_packed)
"""Every group's constants of a :class:`LawParams` as one read-only float64 array, the groups
in the order of :data:`PACKED_GROUPS` (flags and the forced mode as 0.0/1.0 and codes); one
array crosses into compiled code far more cheaply than four named tuples (cached by
identity)."""
