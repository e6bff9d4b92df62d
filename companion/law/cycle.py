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

Up to :data:`SCALAR_MAX_FOLLOWERS` followers run on plain floats, one follower at a time, and
larger formations on NumPy arrays: NumPy's fixed cost per call dominates a handful of followers.
Both paths call the same per-follower functions, written once on vector components against a
small math namespace (:mod:`companion.law.elementwise`), so they agree to round-off. The float
path runs compiled with numba, the leader's step included, in one call per cycle
(:mod:`companion.law.compiled`); scenes it does not take (an invalid follower state, the
general APF, a non-finite output) run on arrays.

Nothing here raises on bad *values*: every output is finite and the :class:`Diagnostics`
record says what was sanitised or clamped. Wrong *shapes* (a programming error) raise
``ValueError``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.frames import vec_enu_from_ned
from companion.law.baseline import khatib_repulsion
from companion.law.compiled import cycle_compiled, region_array
from companion.law.elementwise import ArrayMath, ScalarMath
from companion.law.flat import by_identity, envelope_constants, packed_constants
from companion.law.followers import (
    FLAG_COLUMNS,
    POSITION_ABS_MAX_M,
    VALUE_COLUMNS,
    VELOCITY_ABS_MAX_M_S,
    follower_rows,
)
from companion.law.formation import (
    equilibrium_radius_m,
    formation_force,
    nominal_velocity,
    saturate_components,
    velocity_tracking,
)
from companion.law.inversion import (
    AttitudeSetpoints,
    basis_components,
    envelope_components,
    setpoint_components,
)
from companion.law.leader import (
    LEADER_DOUBLE_INTEGRATOR,
    LEADER_FIXED_WING,
    LEADER_KEEP,
    LeaderState,
    leader_force_components,
    step_double_integrator,
    step_fixed_wing,
    unit_direction_floats,
)
from companion.law.obstacles import (
    Obstacle,
    Region,
    avoid_components,
    braking_components,
    influence_field,
)
from companion.law.params import (
    AvoidanceMethod,
    AvoidanceMode,
    AvoidanceParams,
    LawParams,
    LeaderModel,
    LeaderParams,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int8]

__all__ = [
    "POSITION_ABS_MAX_M",
    "SCALAR_MAX_FOLLOWERS",
    "VELOCITY_ABS_MAX_M_S",
    "CycleOutput",
    "Diagnostics",
    "FollowerStates",
    "LawMemory",
    "control_cycle",
    "initial_memory",
    "velocity_tracking",
]


@dataclass(frozen=True, slots=True)
class FollowerStates:
    """Follower states in ENU.

    Attributes
    ----------
    pos_m : ndarray, [N, 3]
    vel_m_s : ndarray, [N, 3]
    """

    pos_m: FloatArray
    vel_m_s: FloatArray

    @classmethod
    def from_ned(cls, pos_ned_m: ArrayLike, vel_ned_m_s: ArrayLike) -> FollowerStates:
        """Build from MAVLink local NED arrays (LOCAL_POSITION_NED x, y, z / vx, vy, vz)."""
        return cls(vec_enu_from_ned(pos_ned_m), vec_enu_from_ned(vel_ned_m_s))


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
    """

    leader: LeaderState
    leader_mode: int
    follower_modes: IntArray
    target_m: FloatArray | None
    n_obstacles: int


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
        roll_ned_rad, pitch_rad, thrust_frac, each [N].
    accel_cmd_m_s2 : ndarray, [N, 3]
        Virtual acceleration μ of Eq. 2 as the guidance asks for it (before the envelope).
    accel_achieved_m_s2 : ndarray, [N, 3]
        The μ the envelope-limited (T, L, φ) realise (added field).
    vel_cmd_m_s : ndarray, [N, 3]
        Desired velocity v_d after the obstacle term (added field).
    thrust_n, lift_n, bank_rad : ndarray, [N]
        Eq. 3 outputs after the envelope clamps (bank in ENU: positive turns left).
    modes : ndarray of int8, [N]
        Avoidance mode per follower (AvoidanceMode: 0 none, 1 cw, 2 ccw, 3 up, 4 down).
    leader_pos_m, leader_vel_m_s : ndarray, [3]
        Virtual leader after this cycle (added fields).
    diagnostics : Diagnostics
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


def _vec3(value: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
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


def _leader_avoidance_params(params: LawParams) -> AvoidanceParams:
    """The avoidance parameters of the leader: its regions sized by its own speed and turns."""
    return replace(
        params.avoidance,
        reaction_speed_m_s=params.leader.speed_m_s,
        reaction_turn_radius_m=params.leader.turn_radius_min_m,
    )


_leader_avoidance = by_identity(_leader_avoidance_params)
"""``_leader_avoidance_params`` cached by the identity of the LawParams (one object per run,
so the leader's obstacle field is found again by identity every cycle)."""


def _advance_leader(
    memory: LawMemory,
    target: tuple[float, float, float],
    target_vel: tuple[float, float, float],
    obstacles: Sequence[Obstacle],
    n_followers: int,
    params: LawParams,
    dt: float,
) -> tuple[LeaderState, int]:
    lp = params.leader
    state = memory.leader
    if dt == 0.0:
        return state, memory.leader_mode
    force = leader_force_components(state, target, target_vel, lp)
    if lp.model is LeaderModel.DOUBLE_INTEGRATOR:
        return step_double_integrator(state, np.array(force), lp.mass_kg, dt), memory.leader_mode
    direction = force
    mode = memory.leader_mode
    if lp.avoid_obstacles and obstacles:
        r_star = equilibrium_radius_m(params.formation, max(n_followers, 1))
        # The inflated tower is avoided by the leader's own turns: size its region with them.
        leader_avoidance = _leader_avoidance(params)
        field = influence_field(obstacles, leader_avoidance, inflate_m=r_star)
        fx, fy, fz = force
        f_norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        vel = tuple(state.vel_m_s.tolist())
        gain = lp.speed_m_s / f_norm if f_norm > 0.0 else 0.0
        wish = (gain * fx, gain * fy, gain * fz) if f_norm > 0.0 else vel
        res = avoid_components(
            ScalarMath,
            wish,
            tuple(state.pos_m.tolist()),
            vel,
            mode,
            field.regions,
            leader_avoidance,
        )
        direction, mode = res.vel_cmd, int(res.mode)
    return step_fixed_wing(state, direction, lp, dt), mode


class _FollowerCommands(NamedTuple):
    """Steps 3–4 for every follower, as either path computes them."""

    mu: FloatArray
    achieved: FloatArray
    lost: FloatArray
    vel_cmd: FloatArray
    thrust_n: FloatArray
    lift_n: FloatArray
    bank_rad: FloatArray
    setpoints: AttitudeSetpoints
    modes: IntArray
    invalid: BoolArray
    in_region: BoolArray
    inside: BoolArray
    accel_saturated: BoolArray
    limited: tuple[BoolArray, BoolArray, BoolArray, BoolArray, BoolArray]
    n_close: int
    nonfinite: bool
    notes: list[str]


SCALAR_MAX_FOLLOWERS = 10
"""Up to this many followers the cycle runs on plain floats (docs/benchmarks.md)."""
COMPILED_FLOAT_PATH = True
"""The float path runs compiled, leader step included (:mod:`companion.law.compiled`); off,
the same code runs interpreted on Python floats."""


def control_cycle(
    memory: LawMemory,
    followers: FollowerStates,
    target_m: ArrayLike,
    obstacles: Sequence[Obstacle],
    params: LawParams,
    dt_s: float,
) -> CycleOutput:
    """Run one cycle of the law (module docstring).

    Up to :data:`SCALAR_MAX_FOLLOWERS` followers with valid states are computed on plain
    floats (inside influence regions too), otherwise on NumPy arrays; both paths run the same
    per-follower functions, so the results agree to round-off.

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

    Returns
    -------
    CycleOutput

    Raises
    ------
    ValueError
        Only for wrong shapes: follower arrays not [N, 3] with N = len(memory.follower_modes),
        or a target that does not have three components.
    """
    pos = np.asarray(followers.pos_m, dtype=np.float64)
    vel = np.asarray(followers.vel_m_s, dtype=np.float64)
    n = memory.follower_modes.shape[0]
    if pos.shape != (n, 3) or vel.shape != (n, 3):
        raise ValueError(f"follower arrays must be ({n}, 3), got {pos.shape} and {vel.shape}")
    notes: list[str] = []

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
        tx, ty, tz = target.tolist()
        notes.append("non-finite or implausible target replaced by the previous one")
    if memory.target_m is None or dt == 0.0:
        target_vel = (0.0, 0.0, 0.0)
    else:
        px, py, pz = memory.target_m.tolist()
        target_vel = saturate_components(
            ScalarMath,
            (tx - px) / dt,
            (ty - py) / dt,
            (tz - pz) / dt,
            params.leader.target_speed_max_m_s,
        )

    modes = memory.follower_modes
    on_floats = 0 < n <= SCALAR_MAX_FOLLOWERS
    cmd = None
    if on_floats and COMPILED_FLOAT_PATH and params.avoidance.method is not _GENERAL_APF:
        leader_step = _leader_step(params.leader, obstacles, dt)
        leader, leader_mode = memory.leader, memory.leader_mode
        if leader_step is None:  # formation-level avoidance: the leader moves here
            leader, leader_mode = _advance_leader(
                memory, (tx, ty, tz), target_vel, obstacles, n, params, dt
            )
            leader_step = LEADER_KEEP
        leader, cmd = _followers_compiled(
            leader, (tx, ty, tz), target_vel, dt, leader_step, pos, vel, modes, obstacles, params
        )
    else:
        leader, leader_mode = _advance_leader(
            memory, (tx, ty, tz), target_vel, obstacles, n, params, dt
        )
        if on_floats:
            cmd = _followers_on_floats(pos, vel, modes, leader, obstacles, params)
    if cmd is None:
        cmd = _followers_on_arrays(pos, vel, memory.follower_modes, leader, obstacles, params)

    diagnostics = Diagnostics(
        invalid_state=cmd.invalid,
        target_replaced=bool(target_replaced),
        dt_used_s=dt,
        dt_replaced=dt_replaced,
        coincident_pairs=cmd.n_close,
        in_region=cmd.in_region,
        inside_obstacle=cmd.inside,
        accel_saturated=cmd.accel_saturated,
        accel_lost_m_s2=cmd.lost,
        speed_limited=cmd.limited[0],
        gamma_limited=cmd.limited[1],
        lift_limited=cmd.limited[2],
        bank_limited=cmd.limited[3],
        thrust_limited=cmd.limited[4],
        nonfinite_output=cmd.nonfinite,
        notes=tuple(notes + cmd.notes),
    )
    new_memory = LawMemory(
        leader=leader,
        leader_mode=leader_mode,
        follower_modes=cmd.modes,
        target_m=target,
        n_obstacles=len(obstacles),
    )
    return CycleOutput(
        memory=new_memory,
        setpoints=cmd.setpoints,
        accel_cmd_m_s2=cmd.mu,
        accel_achieved_m_s2=cmd.achieved,
        vel_cmd_m_s=cmd.vel_cmd,
        thrust_n=cmd.thrust_n,
        lift_n=cmd.lift_n,
        bank_rad=cmd.bank_rad,
        modes=cmd.modes,
        leader_pos_m=leader.pos_m,
        leader_vel_m_s=leader.vel_m_s,
        diagnostics=diagnostics,
    )


def _unit_leader_dir(leader: LeaderState) -> tuple[float, float, float]:
    """Unit direction of the leader's velocity (+x at rest): the zero-speed fallback."""
    return unit_direction_floats(ScalarMath, tuple(leader.vel_m_s.tolist()))


_GENERAL_APF = AvoidanceMethod.GENERAL_APF


def _leader_step(lp: LeaderParams, obstacles: Sequence[Obstacle], dt: float) -> int | None:
    """How the compiled cycle moves the leader; None with formation-level avoidance."""
    if dt == 0.0:
        return LEADER_KEEP
    if lp.model is LeaderModel.DOUBLE_INTEGRATOR:
        return LEADER_DOUBLE_INTEGRATOR
    if lp.avoid_obstacles and obstacles:
        return None
    return LEADER_FIXED_WING


def _regions(obstacles: Sequence[Obstacle], ap: AvoidanceParams) -> tuple[Region, ...]:
    """The rotational field's regions (none without obstacles or with another method)."""
    if ap.method is AvoidanceMethod.ROTATIONAL and obstacles:
        return influence_field(obstacles, ap).regions
    return ()


def _row_outputs(n: int) -> tuple[FloatArray, BoolArray, IntArray]:
    """Empty rows for :func:`companion.law.followers.follower_rows` to fill."""
    return (
        np.empty((n, VALUE_COLUMNS)),
        np.empty((n, FLAG_COLUMNS), dtype=bool),
        np.empty(n, dtype=np.int8),
    )


def _followers_compiled(
    leader: LeaderState,
    target: tuple[float, float, float],
    target_vel: tuple[float, float, float],
    dt: float,
    leader_step: int,
    pos: FloatArray,
    vel: FloatArray,
    modes: IntArray,
    obstacles: Sequence[Obstacle],
    params: LawParams,
) -> tuple[LeaderState, _FollowerCommands | None]:
    """Steps 2–4 for a few followers in one compiled call (:mod:`companion.law.compiled`).

    Returns the leader after its step and the followers' commands, or None for them where
    the batched path must run instead (an invalid state or a non-finite output).
    """
    ap = params.avoidance
    values, flags, new_modes = _row_outputs(pos.shape[0])
    leader_out = np.empty((4, 3))
    n_close = cycle_compiled(
        leader.pos_m,
        leader.vel_m_s,
        leader.accel_m_s2,
        target,
        target_vel,
        dt,
        leader_step,
        packed_constants(params),
        pos,
        vel,
        modes,
        region_array(_regions(obstacles, ap)),
        leader_out,
        values,
        flags,
        new_modes,
    )
    leader = LeaderState(pos_m=leader_out[0], vel_m_s=leader_out[1], accel_m_s2=leader_out[2])
    if n_close < 0:
        return leader, None
    return leader, _commands(values, flags, new_modes, n_close)


def _followers_on_floats(
    pos: FloatArray,
    vel: FloatArray,
    modes: IntArray,
    leader: LeaderState,
    obstacles: Sequence[Obstacle],
    params: LawParams,
) -> _FollowerCommands | None:
    """Steps 3–4 for a few followers on plain Python floats, one follower at a time.

    :func:`companion.law.followers.follower_rows` interpreted with
    :class:`~companion.law.elementwise.ScalarMath` (what the compiled path runs compiled;
    :data:`COMPILED_FLOAT_PATH` off). Returns None where the batched path must run instead: a
    follower with an invalid state, the general APF, or a non-finite output.
    """
    ap = params.avoidance
    if ap.method is _GENERAL_APF:
        return None
    values, flags, new_modes = _row_outputs(pos.shape[0])
    n_close = follower_rows(
        ScalarMath,
        pos.tolist(),
        vel.tolist(),
        modes.tolist(),
        tuple(leader.pos_m.tolist()),
        tuple(leader.vel_m_s.tolist()),
        tuple(leader.accel_m_s2.tolist()),
        _unit_leader_dir(leader),
        _regions(obstacles, ap),
        params.formation,
        ap,
        envelope_constants(params.envelope),
        values,
        flags,
        new_modes,
    )
    if n_close < 0:
        return None
    return _commands(values, flags, new_modes, n_close)


def _commands(
    values: FloatArray, flags: BoolArray, new_modes: IntArray, n_close: int
) -> _FollowerCommands:
    """The followers' commands from the rows of :func:`companion.law.followers.follower_rows`."""
    table, flag_table = values.T, flags.T
    notes = [f"{n_close} coincident follower pair(s)"] if n_close else []
    inside = flag_table[7]
    if True in inside.tolist():
        notes.append(f"followers {np.flatnonzero(inside).tolist()}: inside an obstacle")
    return _FollowerCommands(
        mu=values[:, 0:3],
        achieved=values[:, 3:6],
        lost=values[:, 15:18],
        vel_cmd=values[:, 6:9],
        thrust_n=table[9],
        lift_n=table[10],
        bank_rad=table[11],
        setpoints=AttitudeSetpoints(table[12], table[13], table[14]),
        modes=new_modes,
        invalid=np.zeros(values.shape[0], dtype=bool),
        in_region=flag_table[6],
        inside=inside,
        accel_saturated=flag_table[0],
        limited=(flag_table[1], flag_table[2], flag_table[3], flag_table[4], flag_table[5]),
        n_close=int(n_close),
        nonfinite=False,
        notes=notes,
    )


def _followers_on_arrays(
    pos: FloatArray,
    vel: FloatArray,
    modes: IntArray,
    leader: LeaderState,
    obstacles: Sequence[Obstacle],
    params: LawParams,
) -> _FollowerCommands:
    """Steps 1 (follower states) and 3–4 for any number of followers on NumPy arrays."""
    fp, ap = params.formation, params.avoidance
    env = envelope_constants(params.envelope)
    n = pos.shape[0]
    notes: list[str] = []
    # NaN compares False, so one bound check also catches NaN and ±inf.
    invalid = ~((np.abs(pos) <= POSITION_ABS_MAX_M) & (np.abs(vel) <= VELOCITY_ABS_MAX_M_S)).all(
        axis=1
    )
    any_invalid = bool(invalid.any())
    if any_invalid:
        notes.append(f"followers {np.flatnonzero(invalid).tolist()}: invalid state, flown level")
        pos, vel = pos.copy(), vel.copy()  # the caller's arrays stay as they were
        pos[invalid] = leader.pos_m
        vel[invalid] = leader.vel_m_s
        valid = ~invalid
        force = np.zeros((n, 3))
        n_close = 0
        if valid.any():
            force[valid], n_close = formation_force(pos[valid], leader.pos_m, fp)
    else:
        force, n_close = formation_force(pos, leader.pos_m, fp)
    if n_close:
        notes.append(f"{n_close} coincident follower pair(s)")
    field = influence_field(obstacles, ap)
    if ap.method is AvoidanceMethod.GENERAL_APF:
        force += khatib_repulsion(pos, field, ap.khatib_eta)
    vel_cmd = nominal_velocity(leader.vel_m_s, force, fp)

    vel_cols = (vel[:, 0], vel[:, 1], vel[:, 2])
    in_region = np.zeros(n, dtype=bool)
    inside = np.zeros(n, dtype=bool)
    new_modes = np.zeros(n, dtype=np.int8)
    terms = []
    if ap.method is AvoidanceMethod.ROTATIONAL and field.count:
        res = avoid_components(
            ArrayMath,
            (vel_cmd[:, 0], vel_cmd[:, 1], vel_cmd[:, 2]),
            (pos[:, 0], pos[:, 1], pos[:, 2]),
            vel_cols,
            modes,
            field.regions,
            ap,
        )
        terms, in_region = res.terms, res.in_region
        new_modes = np.asarray(res.mode, dtype=np.int8)
        if terms:
            vel_cmd = np.stack(res.vel_cmd, axis=1)
            inside = np.asarray(res.inside_obstacle, dtype=bool)
    if inside.any():
        notes.append(f"followers {np.flatnonzero(inside).tolist()}: inside an obstacle")

    *mu_cols, accel_saturated = velocity_tracking(
        ArrayMath,
        (vel_cmd[:, 0], vel_cmd[:, 1], vel_cmd[:, 2]),
        vel_cols,
        tuple(leader.accel_m_s2.tolist()),
        fp,
    )
    if terms:
        *mu_cols, braked = braking_components(
            ArrayMath, mu_cols, vel_cols, terms, ap.safety_m, fp.accel_max_m_s2
        )
        accel_saturated &= ~np.asarray(braked, dtype=bool)
    mu = np.stack(mu_cols, axis=1)
    if any_invalid:
        mu[invalid] = 0.0
        vel_cmd = np.where(invalid[:, None], vel, vel_cmd)
        new_modes = np.where(invalid, int(AvoidanceMode.NONE), new_modes).astype(np.int8)

    basis = basis_components(ArrayMath, *vel_cols, *_unit_leader_dir(leader))
    thrust, lift, bank, ax, ay, az, *limited = envelope_components(
        ArrayMath, mu[:, 0], mu[:, 1], mu[:, 2], basis, env
    )
    achieved = np.stack((ax, ay, az), axis=1)
    roll, pitch, frac = setpoint_components(ArrayMath, thrust, lift, bank, basis[0], basis[1], env)

    # One sum per follower is non-finite iff one of its outputs is (or, harmlessly, overflows).
    row_sum = mu.sum(axis=1) + vel_cmd.sum(axis=1) + thrust + lift + bank + pitch
    bad_rows = ~np.isfinite(row_sum)
    nonfinite = bool(bad_rows.any())
    if nonfinite:
        vel_cmd = vel_cmd.copy()
        notes.append(f"followers {np.flatnonzero(bad_rows).tolist()}: non-finite output replaced")
        mu[bad_rows] = 0.0
        vel_cmd[bad_rows] = 0.0
        achieved[bad_rows] = 0.0
        for arr, value in zip(
            (thrust, lift, bank, roll, pitch, frac), _level_flight(params), strict=True
        ):
            arr[bad_rows] = value
    return _FollowerCommands(
        mu=mu,
        achieved=achieved,
        lost=mu - achieved,
        vel_cmd=vel_cmd,
        thrust_n=thrust,
        lift_n=lift,
        bank_rad=bank,
        setpoints=AttitudeSetpoints(roll, pitch, frac),
        modes=new_modes,
        invalid=invalid,
        in_region=in_region,
        inside=inside,
        accel_saturated=accel_saturated,
        limited=tuple(limited),
        n_close=n_close,
        nonfinite=nonfinite,
        notes=notes,
    )


def _level_flight(params: LawParams) -> tuple[float, float, float, float, float, float]:
    """Wings-level cruise (T, L, φ, roll, pitch, thrust) used if anything came out non-finite."""
    env = params.envelope
    speed = env.airspeed_cruise_m_s
    lift = env.mass_kg * env.g_m_s2
    qs = 0.5 * env.air_density_kg_m3 * env.wing_area_m2 * speed**2
    cl = min(lift / qs, env.cl_max)
    thrust = min(qs * (env.cd0 + env.cd_k * cl**2), env.thrust_max_n)
    alpha = (cl - env.cl0) / env.cl_alpha_per_rad
    return thrust, lift, 0.0, 0.0, alpha, thrust / env.thrust_max_n
