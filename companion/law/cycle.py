"""One control cycle of the formation law: the single entry point of the companion.

Per cycle, all in ENU:

1. Sanitise the inputs: a follower whose state is NaN/inf or implausible is flown wings-level
   at the leader's velocity and left out of the repulsion; a bad target keeps the last one; a
   bad or negative ``dt_s`` is taken as 0 and a long one is capped at ``LawParams.dt_max_s``.
2. Advance the virtual leader by ``dt_s`` to the time of the follower states (Eq. 12–15;
   double integrator or fixed-wing kinematics; optional formation-level avoidance of the
   obstacles inflated by R*).
3. Followers: F_n = F_na + F_rep,n (+ F_plane) (Eq. 4–11), v_d0 = v_l + sat(K_f F_n), the
   obstacle term (rotational fields, or the general APF for comparisons), then
   μ = sat(K_v (v_d − v_n) + v̇_l) (Eq. 2), with the inward braking of the rotational method.
4. μ → (T, L, φ) by Eq. 3 within the envelope, then the ``SET_ATTITUDE_TARGET`` fields.
   Steps 2–3 work on the ground-relative states (the formation lives over the ground); Eq. 3
   and the envelope's airspeed and flight-path barriers on the air-relative velocity
   v_air = v_n − w_n, w_n the follower's wind (``FollowerStates.wind_m_s``). In a constant wind
   p̈ = v̇_air (Eq. 1 moves the air-relative state; the wind only adds a drift), so the μ asked
   over the ground is the μ to ask of the airframe, unchanged.
5. With ``LawParams.safety.enabled``, the safety layer (:mod:`companion.law.safety`) keeps each
   follower's setpoint only if an escape turn remains from where it leads, and otherwise flies
   the best escape; the output is clamped into the envelope.

Steps 2–4 run in one compiled call for any number of followers
(:func:`companion.law.kernel.cycle`). What the law derives once per flight — the parameter
records and the obstacle fields — is a :class:`LawContext`, built on the first cycle and carried
in the memory (or passed in by the caller).

Nothing here raises on bad *values*: every output is finite and the :class:`Diagnostics`
record says what was sanitised or clamped. Wrong *shapes* (a programming error) raise
``ValueError``.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.frames import vec_enu_from_ned
from companion.law import kernel
from companion.law.formation import equilibrium_radius_m
from companion.law.inversion import AttitudeSetpoints
from companion.law.kernel import POSITION_ABS_MAX_M, VELOCITY_ABS_MAX_M_S
from companion.law.layout import record
from companion.law.leader import LeaderState
from companion.law.obstacles import Obstacle, influence_field
from companion.law.params import (
    AvoidanceMethod,
    AvoidanceMode,
    LawParams,
    LeaderModel,
    SafetyParams,
    paper_scale,
)
from companion.law.safety import SafetyMemory, obstacle_rows
from companion.law.safety import run as run_safety

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int8]

__all__ = [
    "POSITION_ABS_MAX_M",
    "VELOCITY_ABS_MAX_M_S",
    "CycleOutput",
    "Diagnostics",
    "FollowerStates",
    "LawContext",
    "LawMemory",
    "control_cycle",
    "initial_memory",
]


@dataclass(frozen=True, slots=True)
class FollowerStates:
    """Follower states in ENU, relative to the ground, and the wind each one flies in.

    Attributes
    ----------
    pos_m : ndarray, [N, 3]
        Ground positions (LOCAL_POSITION_NED).
    vel_m_s : ndarray, [N, 3]
        Ground velocities (LOCAL_POSITION_NED).
    wind_m_s : ndarray, [N, 3] or None
        Each follower's wind estimate w, where the air moves (WIND_COV); None: zero, still
        air. The law flies the formation on the ground states and inverts Eq. 3 on the
        air-relative velocity ``vel_m_s − wind_m_s``.
    """

    pos_m: FloatArray
    vel_m_s: FloatArray
    wind_m_s: FloatArray | None = None

    @classmethod
    def from_ned(
        cls,
        pos_ned_m: ArrayLike,
        vel_ned_m_s: ArrayLike,
        wind_ned_m_s: ArrayLike | None = None,
    ) -> FollowerStates:
        """Build from MAVLink local NED arrays (LOCAL_POSITION_NED x, y, z / vx, vy, vz, and
        WIND_COV wind_x, wind_y, wind_z)."""
        wind = None if wind_ned_m_s is None else vec_enu_from_ned(wind_ned_m_s)
        return cls(vec_enu_from_ned(pos_ned_m), vec_enu_from_ned(vel_ned_m_s), wind)


@dataclass(frozen=True, slots=True)
class LawMemory:
    """What the law carries from one cycle to the next.

    Attributes
    ----------
    leader : LeaderState
        Virtual leader at the time of the last follower states.
    leader_mode : int
        Latched avoidance mode of the leader (formation-level avoidance).
    follower_modes : ndarray of int8, [N]
        Latched avoidance mode of each follower (AvoidanceMode codes).
    target_m : ndarray, [3] or None
        Target of the last cycle (None before the first), for the target-velocity estimate.
    n_obstacles : int
        Obstacles the memory was made for (informational; the list may change).
    context : LawContext or None
        What the law derived for these parameters and obstacles (None before the first cycle).
    safety : SafetyMemory or None
        The safety layer's memory (None: start from :meth:`SafetyMemory.initial`).
    """

    leader: LeaderState
    leader_mode: int
    follower_modes: IntArray
    target_m: FloatArray | None
    n_obstacles: int
    context: LawContext | None = None
    safety: SafetyMemory | None = None


@dataclass(frozen=True, slots=True)
class Diagnostics:
    """What the cycle sanitised or clamped (all arrays [N] unless noted).

    Attributes
    ----------
    invalid_state : ndarray of bool
        Follower state was NaN/inf/implausible: flown wings-level at the leader's velocity.
    target_replaced : bool
        ``target_m`` was not three finite numbers within ``POSITION_ABS_MAX_M``: the previous
        target (or, on the first cycle, the leader's position) was used.
    dt_used_s : float
        The step actually used.
    dt_replaced : bool
        ``dt_s`` was not finite, negative, or longer than ``LawParams.dt_max_s``.
    coincident_pairs : int
        Follower pairs closer than the separation floor.
    in_region : ndarray of bool
        Inside an obstacle's influence region.
    inside_obstacle : ndarray of bool
        Inside a solid cylinder.
    accel_saturated : ndarray of bool
        |μ| hit ``FormationParams.accel_max_m_s2``.
    accel_lost_m_s2 : ndarray, [N, 3]
        μ requested minus μ realised by the envelope-limited Eq. 3.
    speed_limited, gamma_limited, lift_limited, bank_limited, thrust_limited : ndarray of bool
        Which envelope clamp acted.
    nonfinite_output : bool
        A non-finite intermediate was caught at the end and replaced (should never happen).
    notes : tuple of str
        Human-readable summary of everything above that is not nominal.
    """

    invalid_state: BoolArray
    target_replaced: bool
    dt_used_s: float
    dt_replaced: bool
    coincident_pairs: int
    in_region: BoolArray
    inside_obstacle: BoolArray
    accel_saturated: BoolArray
    accel_lost_m_s2: FloatArray
    speed_limited: BoolArray
    gamma_limited: BoolArray
    lift_limited: BoolArray
    bank_limited: BoolArray
    thrust_limited: BoolArray
    nonfinite_output: bool
    notes: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class CycleOutput:
    """Result of :func:`control_cycle` (docs/architecture.md "Law API").

    Attributes
    ----------
    memory : LawMemory
        Pass it to the next cycle.
    setpoints : AttitudeSetpoints
        roll_ned_rad, pitch_rad, thrust_frac, each [N]: what to fly (after the safety layer).
    accel_cmd_m_s2 : ndarray, [N, 3]
        Virtual acceleration μ of Eq. 2 as the guidance asks for it (before the envelope).
    accel_achieved_m_s2 : ndarray, [N, 3]
        The μ the envelope-limited (T, L, φ) realise (added field).
    vel_cmd_m_s : ndarray, [N, 3]
        Desired velocity v_d after the obstacle term (added field).
    thrust_n, lift_n, bank_rad : ndarray, [N]
        Eq. 3 outputs of the law after the envelope clamps (bank in ENU: positive turns left),
        before the safety layer.
    modes : ndarray of int8, [N]
        Avoidance mode per follower (AvoidanceMode: 0 none, 1 cw, 2 ccw, 3 up, 4 down).
    leader_pos_m, leader_vel_m_s : ndarray, [3]
        Virtual leader after this cycle (added fields).
    diagnostics : Diagnostics
    overridden : ndarray of bool, [N]
        The safety layer replaced the law's setpoint by an escape (all False when it is off).
    safety_action : ndarray of int8, [N]
        What the safety layer flies (``safety.SafetyAction``: 0 the law's setpoint).
    safety_clearance_m : ndarray, [N]
        The safety layer's predicted minimum clearance beyond the safety distance or
        separation (``inf``: nothing near, or the layer is off).
    """

    memory: LawMemory
    setpoints: AttitudeSetpoints
    accel_cmd_m_s2: FloatArray
    accel_achieved_m_s2: FloatArray
    vel_cmd_m_s: FloatArray
    thrust_n: FloatArray
    lift_n: FloatArray
    bank_rad: FloatArray
    modes: IntArray
    leader_pos_m: FloatArray
    leader_vel_m_s: FloatArray
    diagnostics: Diagnostics
    overridden: BoolArray
    safety_action: IntArray
    safety_clearance_m: FloatArray


@dataclass(frozen=True, slots=True)
class LawContext:
    """What the law derives once per flight from its parameters and obstacles.

    Attributes
    ----------
    params : LawParams
    obstacles : tuple of Obstacle
    n_followers : int
    records : tuple
        Leader, formation, avoidance and envelope parameters as records
        (:func:`companion.law.layout.record`).
    regions : ndarray, [M, 10]
        The followers' obstacle field (empty with ``AvoidanceMethod.NONE``).
    leader_regions : ndarray, [M, 10]
        The obstacles inflated by R* and sized by the leader's own speed and turns, which a
        fixed-wing leader with ``avoid_obstacles`` avoids (empty otherwise).
    safety_records : tuple
        The safety layer's parameters and the envelope as records.
    prisms : ndarray, [M, 6]
        The obstacles as the safety layer's prism rows (``safety.PRISM_COLUMNS``).
    still_air : ndarray, [N, 3]
        Zero wind rows, what the kernel reads when the followers' wind is unknown (never
        written: built once so that a still-air cycle allocates nothing for them).
    no_override : tuple of ndarray
        The safety outputs of a cycle without the layer (nobody overridden, the nominal
        action, infinite clearance), read-only.
    """

    params: LawParams
    obstacles: tuple[Obstacle, ...]
    n_followers: int
    records: tuple[Any, Any, Any, Any]
    regions: FloatArray
    leader_regions: FloatArray
    safety_records: tuple[Any, Any]
    prisms: FloatArray
    still_air: FloatArray
    no_override: tuple[BoolArray, IntArray, FloatArray]

    @classmethod
    def build(
        cls, params: LawParams, obstacles: Sequence[Obstacle], n_followers: int
    ) -> LawContext:
        """The context of a flight with these parameters, obstacles and number of followers."""
        lp, ap = params.leader, params.avoidance
        none = np.empty((0, len(kernel.REGION_COLUMNS)))
        none.setflags(write=False)  # read-only like every field: one compiled cycle serves all
        regions = none
        if ap.method is not AvoidanceMethod.NONE and obstacles:
            regions = influence_field(obstacles, ap).regions
        leader_regions = none
        if lp.avoid_obstacles and lp.model is LeaderModel.FIXED_WING and obstacles:
            # The inflated tower is avoided by the leader's own turns: size its region with them.
            own = replace(
                ap, reaction_speed_m_s=lp.speed_m_s, reaction_turn_radius_m=lp.turn_radius_min_m
            )
            r_star = equilibrium_radius_m(params.formation, max(n_followers, 1))
            leader_regions = influence_field(obstacles, own, inflate_m=r_star).regions
        groups = (lp, params.formation, ap, params.envelope)
        records = tuple(record(group) for group in groups)
        return cls(
            params,
            tuple(obstacles),
            n_followers,
            records,  # type: ignore[arg-type]
            regions,
            leader_regions,
            (record(params.safety), records[3]),
            obstacle_rows(obstacles),
            np.zeros((n_followers, 3)),
            _read_only(
                np.zeros(n_followers, dtype=np.bool_),
                np.zeros(n_followers, dtype=np.int8),
                np.full(n_followers, np.inf),
            ),
        )

    def serves(self, params: LawParams, obstacles: Sequence[Obstacle], n_followers: int) -> bool:
        """Built for these very (identical) parameters and obstacles and this many followers."""
        if params is not self.params or n_followers != self.n_followers:
            return False
        return len(obstacles) == len(self.obstacles) and all(
            map(operator.is_, obstacles, self.obstacles)
        )


def _read_only(*arrays: NDArray[Any]) -> Any:
    for a in arrays:
        a.setflags(write=False)
    return arrays


def _vec3(value: ArrayLike, name: str) -> FloatArray:
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have 3 components, got shape {np.shape(value)}")
    return arr


def initial_memory(
    leader_pos_m: ArrayLike,
    leader_vel_m_s: ArrayLike,
    n_followers: int,
    n_obstacles: int,
    params: LawParams,
) -> LawMemory:
    """Memory for the first cycle.

    Parameters
    ----------
    leader_pos_m, leader_vel_m_s : array_like, [3]
        Initial virtual leader state, ENU (finite). A fixed-wing leader is put at its cruise
        speed along ``leader_vel_m_s`` (+x if that is zero).
    n_followers, n_obstacles : int
    params : LawParams

    Returns
    -------
    LawMemory

    Raises
    ------
    ValueError
        Non-finite leader state or a negative count.
    """
    pos = _vec3(leader_pos_m, "leader_pos_m")
    vel = _vec3(leader_vel_m_s, "leader_vel_m_s")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
        raise ValueError("initial leader state must be finite")
    if n_followers < 0 or n_obstacles < 0:
        raise ValueError("counts must be ≥ 0")
    if params.leader.model is LeaderModel.FIXED_WING:
        speed = float(np.linalg.norm(vel))
        direction = vel / speed if speed > 0.0 else np.array([1.0, 0.0, 0.0])
        vel = params.leader.speed_m_s * direction
    leader = LeaderState(pos_m=pos, vel_m_s=vel, accel_m_s2=np.zeros(3))
    return LawMemory(
        leader=leader,
        leader_mode=int(AvoidanceMode.NONE),
        follower_modes=np.zeros(n_followers, dtype=np.int8),
        target_m=None,
        n_obstacles=n_obstacles,
    )


def _rows(value: ArrayLike) -> FloatArray:
    """Float64 rows, contiguous and writable like those the cycle is loaded for at import."""
    arr = np.asarray(value, dtype=np.float64)
    flags = arr.flags
    return arr if flags.c_contiguous and flags.writeable else arr.copy()


def _wind_rows(wind_m_s: ArrayLike, n: int) -> tuple[FloatArray, BoolArray]:
    """The wind rows [N, 3] the kernel reads, and which followers' rows were replaced by zero
    (a component not finite or beyond ``VELOCITY_ABS_MAX_M_S``).

    Raises
    ------
    ValueError
        Not [N, 3].
    """
    wind = np.array(wind_m_s, dtype=np.float64)  # a copy: the bad rows are zeroed in place
    if wind.shape != (n, 3):
        raise ValueError(f"wind_m_s must be ({n}, 3), got {wind.shape}")
    # NaN compares False, so one bound check also catches NaN and ±inf.
    bad = ~np.all(np.abs(wind) <= VELOCITY_ABS_MAX_M_S, axis=1)
    wind[bad] = 0.0
    return wind, bad


def _sanitise_dt(dt_s: float, dt_max_s: float) -> tuple[float, bool]:
    try:
        dt = float(dt_s)
    except (TypeError, ValueError):
        return 0.0, True
    if not math.isfinite(dt) or dt < 0.0:
        return 0.0, True
    if dt > dt_max_s:
        return dt_max_s, True
    return dt, False


def control_cycle(
    memory: LawMemory,
    followers: FollowerStates,
    target_m: ArrayLike,
    obstacles: Sequence[Obstacle],
    params: LawParams,
    dt_s: float,
    context: LawContext | None = None,
) -> CycleOutput:
    """Run one cycle of the law (module docstring).

    Parameters
    ----------
    memory : LawMemory
        From :func:`initial_memory` or the previous cycle.
    followers : FollowerStates
        States at the time ``dt_s`` after the previous cycle's states, ENU.
    target_m : array_like, [3]
        Target of the virtual leader (may move every cycle).
    obstacles : sequence of Obstacle
    params : LawParams
    dt_s : float
        Time since the previous cycle's states (the autopilot's clock, not the companion's).
    context : LawContext, optional
        Built for ``params`` and ``obstacles``; by default the memory's, rebuilt whenever the
        parameters or obstacles are other objects than it was built for.

    Returns
    -------
    CycleOutput

    Raises
    ------
    ValueError
        Only for wrong shapes: follower arrays not [N, 3] with N = len(memory.follower_modes),
        or a target that does not have three components.
    """
    pos, vel = _rows(followers.pos_m), _rows(followers.vel_m_s)
    n = memory.follower_modes.shape[0]
    if pos.shape != (n, 3) or vel.shape != (n, 3):
        raise ValueError(f"follower arrays must be ({n}, 3), got {pos.shape} and {vel.shape}")
    if context is None:
        context = memory.context
        if context is None or not context.serves(params, obstacles, n):
            context = LawContext.build(params, obstacles, n)
    notes: list[str] = []
    wind, windy = context.still_air, False
    if followers.wind_m_s is not None:
        wind, bad_wind = _wind_rows(followers.wind_m_s, n)
        if bad_wind.any():
            notes.append(f"followers {np.flatnonzero(bad_wind).tolist()}: bad wind taken as zero")
        windy = bool(wind.any())

    dt, dt_replaced = _sanitise_dt(dt_s, params.dt_max_s)
    if dt_replaced:
        notes.append(f"dt_s={dt_s!r} replaced by {dt}")
    target = _vec3(target_m, "target_m")
    tx, ty, tz = target.tolist()
    p_max = POSITION_ABS_MAX_M
    # NaN compares False, so one bound check also catches NaN and ±inf.
    target_replaced = not (abs(tx) <= p_max and abs(ty) <= p_max and abs(tz) <= p_max)
    if target_replaced:
        target = memory.leader.pos_m.copy() if memory.target_m is None else memory.target_m
        notes.append("non-finite or implausible target replaced by the previous one")

    leader = memory.leader
    leader_out = np.empty((3, 3))
    values = np.empty((n, kernel.VALUE_COLUMNS))
    flags = np.empty((n, len(kernel.FLAG_COLUMNS)), dtype=np.bool_)
    modes = np.empty(n, dtype=np.int8)
    n_close, leader_mode, any_inside, any_invalid, any_nonfinite = kernel.cycle(
        leader.pos_m,
        leader.vel_m_s,
        leader.accel_m_s2,
        memory.leader_mode,
        target,
        target if memory.target_m is None else memory.target_m,
        dt,
        *context.records,
        context.regions,
        context.leader_regions,
        pos,
        vel,
        wind,
        windy,
        memory.follower_modes,
        leader_out,
        values,
        flags,
        modes,
    )
    leader = LeaderState(pos_m=leader_out[0], vel_m_s=leader_out[1], accel_m_s2=leader_out[2])
    table = values.T
    # The columns of kernel.FLAG_COLUMNS, in order.
    saturated, speed, gamma, lift, bank, thrust, in_region, inside, invalid, nonfinite = flags.T
    if any_invalid:
        notes.append(f"followers {np.flatnonzero(invalid).tolist()}: invalid state, flown level")
    if n_close:
        notes.append(f"{n_close} coincident follower pair(s)")
    if any_inside:
        notes.append(f"followers {np.flatnonzero(inside).tolist()}: inside an obstacle")
    if any_nonfinite:
        notes.append(f"followers {np.flatnonzero(nonfinite).tolist()}: non-finite output replaced")

    setpoints = AttitudeSetpoints(table[12], table[13], table[14])
    safety_memory = memory.safety
    if params.safety.enabled:
        if safety_memory is None or safety_memory.state.shape[0] != n:
            safety_memory = SafetyMemory.initial(n)
        filtered, overridden, action, safety_memory = run_safety(
            safety_memory,
            pos,
            vel,
            wind,
            ~invalid,
            np.ascontiguousarray(values[:, 12:15]),
            context.prisms,
            dt,
            *context.safety_records,
        )
        setpoints = AttitudeSetpoints(filtered[:, 0], filtered[:, 1], filtered[:, 2])
        clearance = filtered[:, 3]
        if overridden.any():
            notes.append(
                f"followers {np.flatnonzero(overridden).tolist()}: escape flown by the safety layer"
            )
    else:
        overridden, action, clearance = context.no_override

    diagnostics = Diagnostics(
        invalid_state=invalid,
        target_replaced=bool(target_replaced),
        dt_used_s=dt,
        dt_replaced=dt_replaced,
        coincident_pairs=int(n_close),
        in_region=in_region,
        inside_obstacle=inside,
        accel_saturated=saturated,
        accel_lost_m_s2=values[:, 15:18],
        speed_limited=speed,
        gamma_limited=gamma,
        lift_limited=lift,
        bank_limited=bank,
        thrust_limited=thrust,
        nonfinite_output=bool(any_nonfinite),
        notes=tuple(notes),
    )
    new_memory = LawMemory(
        leader, int(leader_mode), modes, target, len(obstacles), context, safety_memory
    )
    return CycleOutput(
        memory=new_memory,
        setpoints=setpoints,
        accel_cmd_m_s2=values[:, 0:3],
        accel_achieved_m_s2=values[:, 3:6],
        vel_cmd_m_s=values[:, 6:9],
        thrust_n=table[9],
        lift_n=table[10],
        bank_rad=table[11],
        modes=modes,
        leader_pos_m=leader.pos_m,
        leader_vel_m_s=leader.vel_m_s,
        diagnostics=diagnostics,
        overridden=overridden,
        safety_action=action,
        safety_clearance_m=clearance,
    )


def _load_compiled_cycle() -> None:
    """Load the compiled cycle (numba's disk cache, else a compilation) at import, for the
    argument types :func:`control_cycle` passes: the first cycle of a flight then runs at
    flight speed (a lockstep autopilot repeats its first frame every 0.1 s until answered)."""
    params = paper_scale()
    memory = initial_memory(np.zeros(3), np.zeros(3), 1, 0, params)
    states = FollowerStates(np.zeros((1, 3)), np.zeros((1, 3)))
    control_cycle(memory, states, np.zeros(3), (), params, 0.0)
    guarded = replace(params, safety=SafetyParams(enabled=True))
    control_cycle(memory, states, np.zeros(3), (), guarded, 0.0)


_load_compiled_cycle()
