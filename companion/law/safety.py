"""The per-aircraft safety layer: a run-time assurance filter on the law's attitude setpoints.

The formation law's obstacle term is reactive: among overlapping regions (walls, dead ends,
close pairs) it can lead a fixed wing, which cannot stop and turns no tighter than
V²/(g tan φ_max), into a place with no way out. This layer is independent of the law's terms
and knows only the envelope, the obstacles and the other aircraft. Per follower and per cycle
(a gatekeeper over backup manoeuvres):

1. Predict the nominal command for one commit time (the control period, at least
   ``SafetyParams.commit_s``) with a kinematic fixed wing: the inner loop's roll response
   (first-order lag with a rate limit), turn rate g tan φ / V, constant speed.
2. From the predicted state, check the escapes: hard left and hard right at the bank limit
   (as far as the lift allows), and, if allowed, the same turns climbing. Each escape is
   checked over its roll-in and one full circle: the circle closes, so an escape that is clear
   for one circle is clear for ever among ground-standing obstacles (in still air: in a wind
   the circle is flown through the air, V_air²/(g tan φ), and drifts with the wind over the
   ground, which the prediction follows). Other aircraft are predicted at their last
   commanded bank over ``pair_horizon_s``, their turns drifting with their own wind.
3. If some escape keeps every clearance above its distance plus ``margin_m``, the nominal
   command is flown unchanged. Otherwise the escape with the largest predicted minimum
   clearance, measured from the current state, replaces it, and is flown for at least
   ``latch_s`` (no chatter between the law and the escape).

Whatever it decides, the output is clamped into the envelope (bank, pitch ≤ γ_max + the stall
angle of attack, thrust fraction in [0, 1]); a nominal command inside the envelope with nothing
near comes out bit for bit.

Clearances are checked along the predicted paths by steps as long as the slack allows: a
distance cannot shrink faster than the speeds, so a path whose every step keeps the slack
positive stays clear between the steps too (the roll-in is integrated in short steps and
evaluated where the last slack does not reach). Obstacles enter as vertical prisms
(:data:`PRISM_COLUMNS`: a footprint's signed distance and the prism's bottom and top); only
circular footprints exist, and :func:`companion.law.kernel.footprint_distance` is where a
polygon would be added.

The maths runs compiled, on all followers in one call (:func:`companion.law.kernel.safety_filter`);
:func:`filter_setpoints` is the pure entry point, and :func:`companion.law.control_cycle` calls
the same kernel after the law's setpoints when ``LawParams.safety.enabled``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.law import kernel
from companion.law.inversion import AttitudeSetpoints
from companion.law.kernel import PRISM_COLUMNS
from companion.law.layout import record
from companion.law.obstacles import Obstacle
from companion.law.params import Envelope, SafetyParams

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int8]

__all__ = [
    "PRISM_COLUMNS",
    "SafetyAction",
    "SafetyMemory",
    "SafetyResult",
    "filter_setpoints",
    "obstacle_rows",
    "run",
]


class SafetyAction(IntEnum):
    """What a follower flies (integer codes are stable: they go into logs)."""

    NOMINAL = kernel.NOMINAL
    LEFT = kernel.LEFT
    RIGHT = kernel.RIGHT
    CLIMB_LEFT = kernel.CLIMB_LEFT
    CLIMB_RIGHT = kernel.CLIMB_RIGHT


@dataclass(frozen=True, slots=True)
class SafetyMemory:
    """What the layer carries from one cycle to the next, per follower.

    Attributes
    ----------
    state : ndarray, [N, 3]
        Estimated bank (ENU, rad), the bank commanded last cycle (ENU, rad), time left on a
        latched escape (s).
    actions : ndarray of int8, [N, 2]
        The :class:`SafetyAction` flown last cycle, and the escape found safe last (checked
        first).
    """

    state: FloatArray
    actions: IntArray

    @classmethod
    def initial(cls, n_followers: int) -> SafetyMemory:
        """Memory for the first cycle: wings level, nothing latched."""
        return cls(np.zeros((n_followers, 3)), np.zeros((n_followers, 2), dtype=np.int8))


@dataclass(frozen=True, slots=True)
class SafetyResult:
    """Result of :func:`filter_setpoints`.

    Attributes
    ----------
    setpoints : AttitudeSetpoints
        What to fly, inside the envelope.
    overridden : ndarray of bool, [N]
        The nominal command was replaced by an escape.
    action : ndarray of int8, [N]
        :class:`SafetyAction` flown.
    clearance_m : ndarray, [N]
        Predicted minimum clearance (m beyond the safety distance or separation) of the path
        the decision rests on: the nominal step and its escape, or the escape flown; ``inf``
        when nothing is near enough to matter.
    memory : SafetyMemory
        Pass it to the next cycle.
    """

    setpoints: AttitudeSetpoints
    overridden: BoolArray
    action: IntArray
    clearance_m: FloatArray
    memory: SafetyMemory


def obstacle_rows(obstacles: Sequence[Obstacle]) -> FloatArray:
    """The obstacles as the layer's prism rows [M, 6] (:data:`PRISM_COLUMNS`), read-only."""
    rows = np.array(
        [
            (
                kernel.FOOTPRINT_CIRCLE,
                o.center_m[0],
                o.center_m[1],
                o.radius_m,
                o.center_m[2] - o.half_height_m,
                o.center_m[2] + o.half_height_m,
            )
            for o in obstacles
        ],
        dtype=np.float64,
    ).reshape(-1, len(PRISM_COLUMNS))
    rows.setflags(write=False)
    return rows


def run(
    memory: SafetyMemory,
    pos_m: FloatArray,
    vel_m_s: FloatArray,
    wind_m_s: FloatArray,
    valid: BoolArray,
    nominal: FloatArray,
    rows: FloatArray,
    dt_s: float,
    safety_record: Any,
    envelope_record: Any,
) -> tuple[FloatArray, BoolArray, IntArray, SafetyMemory]:
    """The compiled filter on prepared arrays (what :func:`filter_setpoints` and the control
    cycle share): returns ([N, 4] roll_ned, pitch, thrust_frac, clearance; overridden; action;
    memory)."""
    n = pos_m.shape[0]
    out = np.empty((n, 4))
    state = np.empty((n, 3))
    actions = np.empty((n, 2), dtype=np.int8)
    kernel.safety_filter(
        pos_m,
        vel_m_s,
        wind_m_s,
        valid,
        nominal,
        rows,
        dt_s,
        safety_record,
        envelope_record,
        memory.state,
        memory.actions,
        out,
        state,
        actions,
    )
    action = actions[:, 0]
    return out, action != kernel.NOMINAL, action, SafetyMemory(state, actions)


def filter_setpoints(
    memory: SafetyMemory,
    pos_m: ArrayLike,
    vel_m_s: ArrayLike,
    nominal: AttitudeSetpoints,
    obstacles: Sequence[Obstacle] | FloatArray,
    envelope: Envelope,
    safety: SafetyParams,
    dt_s: float,
    valid: ArrayLike | None = None,
    wind_m_s: ArrayLike | None = None,
) -> SafetyResult:
    """Filter the law's setpoints of N followers (module docstring).

    Parameters
    ----------
    memory : SafetyMemory
        From :meth:`SafetyMemory.initial` or the previous call.
    pos_m, vel_m_s : array_like, [N, 3]
        Follower states, ENU (each follower's other aircraft are the remaining followers).
    nominal : AttitudeSetpoints
        The law's commands, [N] each.
    obstacles : sequence of Obstacle, or prism rows [M, 6] from :func:`obstacle_rows`
    envelope : Envelope
    safety : SafetyParams
        Used whatever its ``enabled`` flag says (the flag is the control cycle's switch).
    dt_s : float
        Time since the previous call (≥ 0; the bank estimate and the latch advance by it).
    valid : array_like of bool, [N], optional
        Followers whose state can be trusted (default all): the others pass through clamped
        and are not anyone's other aircraft.
    wind_m_s : array_like, [N, 3], optional
        Each follower's wind, ENU (default zero: still air). The escapes turn through the air
        and drift with it over the ground.

    Returns
    -------
    SafetyResult

    Raises
    ------
    ValueError
        Arrays whose shapes do not match N or the memory, or a negative or non-finite ``dt_s``.
    """
    pos = np.ascontiguousarray(pos_m, dtype=np.float64)
    vel = np.ascontiguousarray(vel_m_s, dtype=np.float64)
    n = memory.state.shape[0]
    if pos.shape != (n, 3) or vel.shape != (n, 3):
        raise ValueError(f"follower arrays must be ({n}, 3), got {pos.shape} and {vel.shape}")
    table = np.ascontiguousarray(
        np.stack([nominal.roll_ned_rad, nominal.pitch_rad, nominal.thrust_frac], axis=1),
        dtype=np.float64,
    )
    if table.shape != (n, 3):
        raise ValueError(f"nominal setpoints must have {n} entries, got {table.shape[0]}")
    ok = np.ones(n, dtype=np.bool_) if valid is None else np.asarray(valid, dtype=np.bool_)
    if ok.shape != (n,):
        raise ValueError(f"valid must have {n} entries, got shape {ok.shape}")
    wind = np.zeros((n, 3)) if wind_m_s is None else np.array(wind_m_s, dtype=np.float64)
    if wind.shape != (n, 3) or not np.all(np.isfinite(wind)):
        raise ValueError(f"wind_m_s must be finite and ({n}, 3), got shape {wind.shape}")
    if not (np.isfinite(dt_s) and dt_s >= 0.0):
        raise ValueError(f"dt_s must be finite and >= 0, got {dt_s!r}")
    if isinstance(obstacles, np.ndarray):
        rows = np.ascontiguousarray(obstacles, dtype=np.float64)
        if rows.ndim != 2 or rows.shape[1] != len(PRISM_COLUMNS):
            raise ValueError(f"prism rows must be [M, {len(PRISM_COLUMNS)}], got {rows.shape}")
    else:
        rows = obstacle_rows(obstacles)
    out, overridden, action, new_memory = run(
        memory, pos, vel, wind, ok, table, rows, float(dt_s), record(safety), record(envelope)
    )
    return SafetyResult(
        setpoints=AttitudeSetpoints(out[:, 0], out[:, 1], out[:, 2]),
        overridden=overridden,
        action=action,
        clearance_m=out[:, 3],
        memory=new_memory,
    )
