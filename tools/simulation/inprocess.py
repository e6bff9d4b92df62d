"""In-process simulation: the companion's law flying the emulator's aircraft, without the wire.

:func:`fly` runs the same code paths as a real flight except the sockets: the emulator's
simulation core (:class:`fake_autopilot.simulation.Simulation`: point-mass dynamics and inner
loop at the physics rate, collision judging after every physics step), and the companion's
control cycle (:mod:`companion.law.cycle`) at the control rate, fed the NED states through
:mod:`companion.frames` and answering with the ``SET_ATTITUDE_TARGET`` fields (NED roll, pitch,
thrust fraction), optionally rounded to float32 as on the wire. :func:`fly_scenario` flies a
fixed-wing benchmark scenario of :mod:`tools.simulation.fw_scenarios`.

Paper-scale runs (no flight envelope, as in the paper) integrate the law's own functions on
point masses: :func:`fly_point_mass_formation` (double integrators through the control cycle,
Figs. 9/12) and :func:`fly_single_uav` (first-order kinematics, Figs. 8/10/11).

Every run returns a :class:`TrajectoryRecord` (ENU, sampled at the control rate) that
:mod:`tools.report.metrics` summarises and :mod:`tools.report.plotting` draws.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from companion import frames
from companion.law.baseline import khatib_repulsion
from companion.law.cycle import FollowerStates, control_cycle, initial_memory
from companion.law.formation import equilibrium_radius_m, saturate_norm
from companion.law.leader import conic_attraction
from companion.law.obstacles import Obstacle, avoid, influence_field
from companion.law.params import AvoidanceParams, Envelope, LawParams, fixed_wing_scale
from companion.loiter import DEFAULT_LEAD_RAD, LoiterEnd, LoiterOrbit
from companion.navigator import Navigator, NavigatorParams, NavStep
from companion.services.mission import TargetPath
from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import (
    COMMAND_COLUMNS,
    STATE_COLUMNS,
    PlaneState,
    PlaneStates,
    load_factor,
    state_array,
)
from fake_autopilot.simulation import Simulation
from fake_autopilot.wind import WindParams
from fake_autopilot.world import CollisionEvent, CollisionKind, Cylinder, Home, World
from mavwire.reference_airframe import ReferenceAirframe
from tools.simulation.fw_scenarios import (
    FwScenario,
    LoiterScenario,
    Tower,
    circle_followers,
    curved_path_point,
    fw_airframe,
)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TrajectoryRecord:
    """One run sampled at the control rate, in the law's ENU frame (x east, y north, z up).

    Shapes: T samples, N followers, K obstacles, E events. Angles follow the law's
    convention (heading from +x counter-clockwise, bank positive in a left turn); the
    commanded setpoints are kept exactly as sent (NED roll, pitch, thrust fraction).

    Attributes
    ----------
    time_s : (T,)
        Simulated time of each sample.
    leader_pos_m, leader_vel_m_s : (T, 3)
        Virtual leader state.
    pos_m, vel_m_s : (T, N, 3)
        Follower positions and inertial velocities.
    airspeed_m_s, heading_rad, gamma_rad, bank_rad, load_factor : (T, N)
        Follower flight state; bank and load factor are NaN for point-mass runs.
    roll_cmd_ned_rad, pitch_cmd_rad, thrust_frac_cmd : (T, N)
        The setpoint answering each sample (NaN for point-mass runs).
    mode : (T, N) int
        Avoidance mode per follower (the law's integer codes; 0 = none).
    obstacle_center_m : (K, 3), obstacle_radius_m, obstacle_half_height_m : (K,)
        Solid vertical cylinders.
    obstacle_semi_axes_m : (K, 2)
        Influence ellipsoid semi-axes (A horizontal, B vertical).
    goal_m : (3,), goal_radius_m : float
        Goal sphere of the formation centroid.
    formation_radius_m : float
        Design radius R* of the formation sphere.
    airspeed_min_m_s, bank_max_rad, load_factor_max : float
        The envelope the run is judged against; ``airspeed_max_m_s`` too (inf: no maximum).
        Envelope the metrics judge against.
    event_time_s : (E,), event_kind : (E,) str, event_aircraft, event_other : (E,) int
        World events (collisions, crashes); ``event_other`` is -1 when no second party.
    """

    time_s: FloatArray
    leader_pos_m: FloatArray
    leader_vel_m_s: FloatArray
    pos_m: FloatArray
    vel_m_s: FloatArray
    airspeed_m_s: FloatArray
    heading_rad: FloatArray
    gamma_rad: FloatArray
    bank_rad: FloatArray
    load_factor: FloatArray
    roll_cmd_ned_rad: FloatArray
    pitch_cmd_rad: FloatArray
    thrust_frac_cmd: FloatArray
    mode: NDArray[np.int64]
    obstacle_center_m: FloatArray
    obstacle_radius_m: FloatArray
    obstacle_half_height_m: FloatArray
    obstacle_semi_axes_m: FloatArray
    goal_m: FloatArray
    goal_radius_m: float
    formation_radius_m: float
    airspeed_min_m_s: float
    bank_max_rad: float
    load_factor_max: float
    event_time_s: FloatArray
    event_kind: NDArray[np.str_]
    event_aircraft: NDArray[np.int64]
    event_other: NDArray[np.int64]
    airspeed_max_m_s: float = math.inf

    @property
    def n_followers(self) -> int:
        """Number of followers N."""
        return int(self.pos_m.shape[1])

    def window(self, start_s: float, end_s: float) -> TrajectoryRecord:
        """The samples with start_s ≤ t ≤ end_s (events likewise); everything else is kept."""
        keep = (self.time_s >= start_s) & (self.time_s <= end_s)
        ev = (self.event_time_s >= start_s) & (self.event_time_s <= end_s)
        sliced: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _SAMPLED:
                sliced[f.name] = value[keep]
            elif f.name.startswith("event_"):
                sliced[f.name] = value[ev]
        return dataclasses.replace(self, **sliced)

    def save_npz(self, path: str | Path) -> None:
        """Write every field to a compressed ``.npz`` (no pickled objects)."""
        np.savez_compressed(
            path, **{f.name: np.asarray(getattr(self, f.name)) for f in fields(self)}
        )

    @classmethod
    def load_npz(cls, path: str | Path) -> TrajectoryRecord:
        """Read a record written by :meth:`save_npz`."""
        with np.load(path, allow_pickle=False) as data:
            values = {}
            for f in fields(cls):
                if f.name not in data and f.default is not dataclasses.MISSING:
                    continue  # a field added after the file was written: its default
                value = data[f.name]
                values[f.name] = value.item() if value.ndim == 0 else value
        return cls(**values)


def kinematic_record(
    time_s: FloatArray,
    leader_pos_m: FloatArray,
    leader_vel_m_s: FloatArray,
    pos_m: FloatArray,
    vel_m_s: FloatArray,
    *,
    towers: Sequence[Tower] = (),
    goal_m: Sequence[float] = (0.0, 0.0, 0.0),
    goal_radius_m: float = 0.5,
    formation_radius_m: float = 0.0,
    mode: NDArray[np.int64] | None = None,
) -> TrajectoryRecord:
    """A record of a point-mass run: speed, heading and flight-path angle from the velocity.

    Bank, load factor and setpoints are NaN (a point mass has none) and the envelope is open
    (V_min 0, no bank or load limit), so the envelope metrics judge nothing.
    """
    vel = np.asarray(vel_m_s, dtype=float)
    speed = np.linalg.norm(vel, axis=2)
    nan = np.full(speed.shape, np.nan)
    return TrajectoryRecord(
        time_s=np.asarray(time_s, dtype=float),
        leader_pos_m=np.asarray(leader_pos_m, dtype=float),
        leader_vel_m_s=np.asarray(leader_vel_m_s, dtype=float),
        pos_m=np.asarray(pos_m, dtype=float),
        vel_m_s=vel,
        airspeed_m_s=speed,
        heading_rad=np.arctan2(vel[..., 1], vel[..., 0]),
        gamma_rad=np.arctan2(vel[..., 2], np.hypot(vel[..., 0], vel[..., 1])),
        bank_rad=nan,
        load_factor=nan,
        roll_cmd_ned_rad=nan,
        pitch_cmd_rad=nan,
        thrust_frac_cmd=nan,
        mode=np.zeros(speed.shape, dtype=np.int64) if mode is None else np.asarray(mode),
        **tower_arrays(towers),
        goal_m=np.asarray(goal_m, dtype=float),
        goal_radius_m=float(goal_radius_m),
        formation_radius_m=float(formation_radius_m),
        airspeed_min_m_s=0.0,
        bank_max_rad=math.inf,
        load_factor_max=math.inf,
        **_no_events(),
    )


def tower_arrays(towers: Sequence[Tower]) -> dict[str, FloatArray]:
    """The obstacle fields of a :class:`TrajectoryRecord` from towers."""
    return {
        "obstacle_center_m": np.array([t.center_m for t in towers], dtype=float).reshape(-1, 3),
        "obstacle_radius_m": np.array([t.radius_m for t in towers], dtype=float),
        "obstacle_half_height_m": np.array([t.half_height_m for t in towers], dtype=float),
        "obstacle_semi_axes_m": np.array(
            [(t.semi_axis_h_m, t.semi_axis_v_m) for t in towers], dtype=float
        ).reshape(-1, 2),
    }


def _no_events() -> dict[str, NDArray[Any]]:
    """Empty event fields."""
    return {
        "event_time_s": np.zeros(0),
        "event_kind": np.zeros(0, dtype="<U16"),
        "event_aircraft": np.zeros(0, dtype=np.int64),
        "event_other": np.zeros(0, dtype=np.int64),
    }


def envelope_from_airframe(airframe: Airframe) -> Envelope:
    """The law's :class:`Envelope` from the emulator's :class:`Airframe`, field by field.

    The real program reads these constants through the autopilot's parameters; in process the
    fields both dataclasses take from :class:`ReferenceAirframe` are copied directly (mass, wing,
    air, lift curve, drag polar, thrust, bank, load factor, airspeed band, γ limit, g). The law's
    own tuning fields (n_min, stall margin, barrier gains) keep their defaults.
    """
    shared = (f.name for f in fields(ReferenceAirframe))
    env = Envelope(**{name: float(getattr(airframe, name)) for name in shared})
    env.validate()
    return env


def trimmed_states(
    pos_enu_m: FloatArray, vel_enu_m_s: FloatArray, airframe: Airframe
) -> PlaneStates:
    """Aircraft at the given ENU positions and velocities, wings level, lift trimmed to weight.

    Roll 0 and pitch γ + α with α giving L = m g cos γ, so that the flight path starts straight
    (the inner loop, if it has lags, starts at its trim attitude).
    """
    pos_ned = frames.vec_ned_from_enu(pos_enu_m)
    vel = np.asarray(vel_enu_m_s, dtype=float)
    speed = np.linalg.norm(vel, axis=1)
    if np.any(speed <= 0.0) or not np.all(np.isfinite(vel)):
        raise ValueError("initial airspeeds must be finite and > 0")
    gamma = frames.flight_path_angle_rad(vel)
    weight_n = airframe.mass_kg * airframe.g_m_s2
    alpha = np.array(
        [
            airframe.alpha_for_lift_rad(weight_n * math.cos(g), v)
            for g, v in zip(gamma, speed, strict=True)
        ]
    )
    heading_ned = frames.heading_ned_from_heading_enu(frames.heading_enu_rad(vel))
    n = speed.size
    return PlaneStates(
        north_m=pos_ned[:, 0].copy(),
        east_m=pos_ned[:, 1].copy(),
        down_m=pos_ned[:, 2].copy(),
        airspeed_m_s=speed,
        gamma_rad=gamma,
        heading_rad=np.asarray(frames.wrap_pi(heading_ned)),
        roll_rad=np.zeros(n),
        pitch_rad=gamma + alpha,
        crashed=np.zeros(n, dtype=bool),
    )


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Rates and options of an in-process run.

    Attributes
    ----------
    control_rate_hz : float
        Law cycles per simulated second (the lockstep control period of the real run).
    physics_rate_hz : float
        RK4 steps per simulated second; must be a whole multiple of the control rate.
    wire_float32 : bool
        Round telemetry and setpoints to float32, the precision of the MAVLink fields, so a
        run can be compared sample for sample with a hardware-in-the-loop flight.
    stop_after_goal_s : float or None
        End the run this long after the formation centroid reached the goal sphere
        (None: always run the full duration).
    end_with_mission : bool
        End the run in the cycle where the mission is over (goal, loiter flown, time limit),
        as the companion ends its flight there.
    wind : WindParams or None
        The wind every aircraft flies in (each its own gust stream); None: the scenario's
        (:func:`fly_scenario`, :func:`fly_loiter`), still air for :func:`fly`. The law is fed
        the ground-relative positions and velocities, as telemetry reports them, and each
        aircraft's true wind (mean plus gust) as the emulator's WIND_COV reports it.
    """

    control_rate_hz: float = 50.0
    physics_rate_hz: float = 250.0
    wire_float32: bool = False
    stop_after_goal_s: float | None = 20.0
    end_with_mission: bool = False
    wind: WindParams | None = None

    def substeps(self) -> int:
        """Physics steps per control period."""
        ratio = self.physics_rate_hz / self.control_rate_hz
        if not (math.isfinite(ratio) and ratio >= 1.0 and abs(ratio - round(ratio)) < 1e-9):
            raise ValueError(
                f"physics rate {self.physics_rate_hz} Hz must be a whole multiple of the "
                f"control rate {self.control_rate_hz} Hz"
            )
        return round(ratio)


class Mission(Protocol):
    """What the virtual leader flies to: the companion's :class:`~companion.navigator.Navigator`
    (every plan the companion flies), or :class:`CurvedPathCarrot` (the FW-2 reference path)."""

    def target_m(self, leader_pos_m: FloatArray) -> FloatArray:
        """The target of the first cycle, with the leader at ``leader_pos_m``."""
        ...

    def update(self, leader_pos_m: FloatArray, flight_s: float) -> NavStep:
        """Judge the cycle that brought the leader to ``leader_pos_m``; the next target."""
        ...


def goal_navigator(goal_m: Sequence[float], goal_radius_m: float) -> Navigator:
    """The companion's navigator for a plan of one waypoint, the goal (its target never moves)."""
    path = TargetPath(np.array([goal_m], dtype=float), np.array([math.nan]))
    return Navigator(path, NavigatorParams(goal_radius_m=goal_radius_m))


def loiter_navigator(
    center_m: Sequence[float], radius_m: float, lead_rad: float = DEFAULT_LEAD_RAD
) -> Navigator:
    """The companion's navigator for a plan of one unlimited loiter, counter-clockwise.

    The leader pursues the companion's formation-loiter carrot
    (:meth:`companion.loiter.LoiterOrbit.carrot_m`, ``lead_rad`` ahead of the leader on a
    circle of radius R / cos(lead)), as the companion flies a plan's final loiter item.
    """
    cx, cy, cz = (float(c) for c in center_m)
    orbit = LoiterOrbit((cx, cy, cz), radius_m, False, LoiterEnd.UNLIMITED, lead_rad=lead_rad)
    path = TargetPath(np.array([[cx, cy, cz]]), np.array([math.nan]), orbit)
    return Navigator(path, NavigatorParams(goal_radius_m=radius_m))


@dataclass(frozen=True, slots=True)
class CurvedPathCarrot:
    """FW-2: a carrot on the §VI path shape, ``lookahead_m`` ahead of the leader along x.

    A reference path rather than a plan (the companion flies plans through its navigator);
    the mission never ends by itself.
    """

    scale: float
    lookahead_m: float = 60.0

    def target_m(self, leader_pos_m: FloatArray) -> FloatArray:
        """The path point ``lookahead_m`` ahead of the leader's x."""
        return curved_path_point(float(leader_pos_m[0]) + self.lookahead_m, self.scale)

    def update(self, leader_pos_m: FloatArray, flight_s: float) -> NavStep:
        """The next carrot; never done."""
        target = self.target_m(leader_pos_m)
        distance = float(np.linalg.norm(np.asarray(leader_pos_m) - target))
        return NavStep(target, 0, None, distance, False, None, None, 0)


def law_obstacles(towers: Sequence[Tower]) -> list[Obstacle]:
    """The law's obstacle list from scenario towers (same ENU cylinders)."""
    return [Obstacle(np.asarray(t.center_m, float), t.radius_m, t.half_height_m) for t in towers]


def law_towers(obstacles: Sequence[Obstacle], avoidance: AvoidanceParams) -> tuple[Tower, ...]:
    """Towers carrying the influence semi-axes the law actually uses (it sizes its own)."""
    field = influence_field(obstacles, avoidance)
    return tuple(
        Tower(
            center_m=tuple(float(c) for c in o.center_m),  # type: ignore[arg-type]
            radius_m=o.radius_m,
            half_height_m=o.half_height_m,
            semi_axis_h_m=float(a),
            semi_axis_v_m=float(b),
        )
        for o, a, b in zip(obstacles, field.semi_axis_h_m, field.semi_axis_v_m, strict=True)
    )


SIM_HOME = Home(lat_deg=47.397742, lon_deg=8.545594, alt_amsl_m=488.0)
"""Home of in-process runs (PX4 SITL's default); collision judging does not depend on it."""


def world_cylinders(towers: Sequence[Tower]) -> tuple[Cylinder, ...]:
    """The emulator's world obstacles (NED, base on the ground) for scenario towers.

    Raises
    ------
    ValueError
        A tower that does not stand on the ground (z_centre − half-height ≠ 0), which the
        emulator's world cannot represent.
    """
    out = []
    for t in towers:
        base = t.center_m[2] - t.half_height_m
        if abs(base) > 1e-9:
            raise ValueError(
                f"tower at {t.center_m} must stand on the ground, its base is {base} m"
            )
        out.append(Cylinder(t.center_m[1], t.center_m[0], t.radius_m, 2.0 * t.half_height_m))
    return tuple(out)


def _event_row(event: CollisionEvent) -> tuple[float, str, int, int]:
    """(time, kind, aircraft, other) of a world event; other = pair partner, obstacle or −1."""
    if event.kind is CollisionKind.PAIR:
        other = event.aircraft[1]
    elif event.kind is CollisionKind.OBSTACLE:
        other = -1 if event.obstacle is None else event.obstacle
    else:
        other = -1
    return (event.time_s, event.kind.value, event.aircraft[0], other)


def _f32(values: FloatArray, enabled: bool) -> FloatArray:
    """Round to float32 and back when the wire precision is simulated."""
    return values.astype(np.float32).astype(np.float64) if enabled else values


def _centroid_distance_m(pos_ned_m: FloatArray, goal_enu_m: Sequence[float]) -> float:
    """Distance from the centroid of N true NED positions to a goal given in ENU (floats)."""
    north, east, down = map(sum, zip(*pos_ned_m.tolist(), strict=True))
    n = len(pos_ned_m)
    return math.dist((east / n, north / n, -down / n), goal_enu_m)


def fly(
    follower_pos_m: FloatArray,
    follower_vel_m_s: FloatArray,
    leader_pos_m: Sequence[float],
    leader_vel_m_s: Sequence[float],
    towers: Sequence[Tower],
    mission: Mission,
    params: LawParams,
    airframe: Airframe,
    duration_s: float,
    goal_m: Sequence[float],
    goal_radius_m: float,
    config: SimConfig = SimConfig(),
    initial_states: Sequence[PlaneState] | None = None,
    on_step: Callable[[float, NavStep], None] | None = None,
) -> TrajectoryRecord:
    """Fly the law against the emulator's dynamics in process and record the run.

    Each control period: the aircraft states (NED) are converted to ENU by
    ``companion.frames`` exactly as the telemetry would be, the law runs one
    :func:`companion.law.cycle.control_cycle`, and its ``SET_ATTITUDE_TARGET`` fields
    (roll_ned, pitch, thrust_frac) are held over the period's physics steps by the emulator's
    own simulation core (:class:`fake_autopilot.simulation.Simulation`, without vehicles: the
    setpoints are flown as a perfect offboard link delivers them): its inner loop and RK4 and
    its collision judging after every physics step, each collision reported once, when it
    starts.
    ``dt`` of the law is the control period of the simulated clock, as the real program takes
    it from ``time_boot_ms``.

    Parameters
    ----------
    follower_pos_m, follower_vel_m_s : ndarray, [N, 3]
        Initial follower states, ENU; aircraft start trimmed wings-level.
    leader_pos_m, leader_vel_m_s : sequence of 3 floats
        Initial virtual leader, ENU.
    towers : sequence of Tower
        Obstacles (the law sizes its own influence regions; the record keeps those).
    mission : Mission
        What the virtual leader flies to: each cycle's target is the one the mission gave after
        the previous cycle (:meth:`companion.navigator.Navigator.update`, as the companion's
        flight loop does).
    params : LawParams
        Law parameters; the envelope should come from :func:`envelope_from_airframe`.
    airframe : Airframe
        Emulator airframe (inner-loop lags included).
    duration_s : float
        Timeout.
    goal_m, goal_radius_m
        Goal sphere of the formation centroid (for the early stop and the metrics).
    config : SimConfig
    initial_states : sequence of PlaneState, optional
        The aircraft's full initial states (inner-loop attitude included), e.g. taken from a
        HIL flight's truth to replay it in process; ``follower_pos_m``/``follower_vel_m_s``
        must then describe the same states. Default: trimmed wings-level states built from them.
    on_step : callable, optional
        Called with (flight time, the mission's judgement) after every cycle.

    Returns
    -------
    TrajectoryRecord
    """
    substeps = config.substeps()
    dt_control = 1.0 / config.control_rate_hz
    n = int(np.shape(follower_pos_m)[0])
    initial = (
        list(initial_states)
        if initial_states is not None
        else trimmed_states(follower_pos_m, follower_vel_m_s, airframe).to_states()
    )
    if len(initial) != n:
        raise ValueError(f"{len(initial)} initial states for {n} followers")
    obstacles = law_obstacles(towers)
    sim = Simulation(
        World(SIM_HOME, world_cylinders(towers)),
        [airframe] * n,
        initial,
        dt_control / substeps,
        winds=None if config.wind is None else [config.wind] * n,
    )
    memory = initial_memory(leader_pos_m, leader_vel_m_s, n, len(obstacles), params)
    goal = np.asarray(goal_m, dtype=float)
    goal_enu = goal.tolist()
    wire = config.wire_float32
    windy = config.wind is not None and not config.wind.still
    n_cycles = math.floor(duration_s / dt_control + 1e-9) + 1
    # Everything a sample holds, preallocated; the setpoints go where the simulation reads them.
    time_s = np.empty(n_cycles)
    states = np.empty((n_cycles, n, len(STATE_COLUMNS)))
    states[0] = state_array(initial)
    vel_ned = np.empty((n_cycles, n, 3))
    vel_ned[0] = [sim.ground_velocity_ned_m_s(i) for i in range(n)]
    setpoints = np.empty((n_cycles, n, len(COMMAND_COLUMNS)))
    leader = np.empty((n_cycles, 2, 3))
    modes = np.empty((n_cycles, n), dtype=np.int64)
    events: list[tuple[float, str, int, int]] = []
    stop_at = math.inf
    target = mission.target_m(memory.leader.pos_m)
    k = 0
    for k in range(n_cycles):
        t = time_s[k] = sim.t_s
        pos = states[k, :, :3]
        wind = None
        if windy:  # what WIND_COV carries: each aircraft's wind now
            wind = _f32(np.array([sim.wind_ned_m_s(i) for i in range(n)]), wire)
        followers = FollowerStates.from_ned(_f32(pos, wire), _f32(vel_ned[k], wire), wind)
        out = control_cycle(
            memory,
            followers,
            target,
            obstacles,
            params,
            0.0 if k == 0 else dt_control,
        )
        memory = out.memory
        sp = out.setpoints
        cmd = setpoints[k]
        cmd[:, 0] = _f32(sp.roll_ned_rad, wire)
        cmd[:, 1] = _f32(sp.pitch_rad, wire)
        cmd[:, 2] = _f32(sp.thrust_frac, wire)
        leader[k, 0] = out.leader_pos_m
        leader[k, 1] = out.leader_vel_m_s
        modes[k] = out.modes
        step = mission.update(out.leader_pos_m, t)
        target = step.target_m
        if on_step is not None:
            on_step(t, step)
        if config.end_with_mission and step.done:
            break
        if (
            config.stop_after_goal_s is not None
            and math.isinf(stop_at)
            and _centroid_distance_m(pos, goal_enu) <= goal_radius_m
        ):
            stop_at = t + config.stop_after_goal_s
        if t >= stop_at - 1e-9 or k == n_cycles - 1:
            break
        result = sim.step(cmd, substeps)
        states[k + 1] = result.states
        vel_ned[k + 1] = result.velocity_ned_m_s
        if result.collisions:
            events.extend(_event_row(e) for e in result.collisions)
    n_samples = k + 1
    return _build_record(
        time_s[:n_samples],
        states[:n_samples],
        vel_ned[:n_samples],
        setpoints[:n_samples],
        leader[:n_samples],
        modes[:n_samples],
        events,
        towers=law_towers(obstacles, params.avoidance),
        goal_m=goal,
        goal_radius_m=goal_radius_m,
        formation_radius_m=equilibrium_radius_m(params.formation, n),
        airframe=airframe,
    )


_SAMPLED = (
    "time_s",
    "leader_pos_m",
    "leader_vel_m_s",
    "pos_m",
    "vel_m_s",
    "airspeed_m_s",
    "heading_rad",
    "gamma_rad",
    "bank_rad",
    "load_factor",
    "roll_cmd_ned_rad",
    "pitch_cmd_rad",
    "thrust_frac_cmd",
    "mode",
)


def _build_record(
    time_s: FloatArray,
    states: FloatArray,
    vel_ned: FloatArray,
    setpoints: FloatArray,
    leader: FloatArray,
    modes: NDArray[np.int64],
    events: Sequence[tuple[float, str, int, int]],
    *,
    towers: Sequence[Tower],
    goal_m: FloatArray,
    goal_radius_m: float,
    formation_radius_m: float,
    airframe: Airframe,
) -> TrajectoryRecord:
    """A record from the run's sample arrays, converted to the law's ENU conventions at once.

    ``states`` (T, N, 9) are fleet state rows (NED), ``vel_ned`` (T, N, 3) their velocities,
    ``setpoints`` (T, N, 3) the commands answering each sample, ``leader`` (T, 2, 3) the
    virtual leader's position and velocity.
    """
    n_samples, n = states.shape[:2]
    return TrajectoryRecord(
        time_s=time_s,
        leader_pos_m=leader[:, 0].copy(),
        leader_vel_m_s=leader[:, 1].copy(),
        pos_m=frames.vec_enu_from_ned(states[..., :3]),
        vel_m_s=frames.vec_enu_from_ned(vel_ned),
        airspeed_m_s=states[..., 3].copy(),
        heading_rad=frames.heading_enu_from_heading_ned(states[..., 5]),
        gamma_rad=states[..., 4].copy(),
        bank_rad=frames.bank_enu_from_roll_ned(states[..., 6]),
        load_factor=load_factor(PlaneStates.from_array(states.reshape(-1, 9)), airframe).reshape(
            n_samples, n
        ),
        roll_cmd_ned_rad=setpoints[..., 0].copy(),
        pitch_cmd_rad=setpoints[..., 1].copy(),
        thrust_frac_cmd=setpoints[..., 2].copy(),
        mode=modes,
        **tower_arrays(towers),
        goal_m=np.asarray(goal_m, dtype=float),
        goal_radius_m=float(goal_radius_m),
        formation_radius_m=float(formation_radius_m),
        airspeed_min_m_s=float(airframe.airspeed_min_m_s),
        airspeed_max_m_s=float(airframe.airspeed_max_m_s),
        bank_max_rad=float(airframe.bank_max_rad),
        load_factor_max=float(airframe.load_factor_max),
        event_time_s=np.array([e[0] for e in events], dtype=float),
        event_kind=np.array([e[1] for e in events], dtype="<U16"),
        event_aircraft=np.array([e[2] for e in events], dtype=np.int64),
        event_other=np.array([e[3] for e in events], dtype=np.int64),
    )


def scenario_params(scenario: FwScenario, airframe: Airframe) -> LawParams:
    """The law's fixed-wing gains for a scenario, with the envelope read from the airframe.

    FW-3(b) switches on the leader's formation-level avoidance (tower inflated by R*) and sizes
    the influence regions by Eq. 21 (× ``eq21_scale``) instead of by the reaction distance. The
    followers then keep only a 62 m shell round the real tower as a safety net, which the
    leader's detour lets them graze at most. With reaction sizing each follower has its own 122 m
    region, enters it during the leader's detour, and its own avoidance pulls it off its slot
    (max e_R 9.2 m = 0.32 R*, over the suite's 0.3 R*).
    """
    params = fixed_wing_scale(envelope_from_airframe(airframe))
    if scenario.formation_level:
        params = dataclasses.replace(
            params,
            leader=dataclasses.replace(params.leader, avoid_obstacles=True),
            avoidance=dataclasses.replace(params.avoidance, size_by_reaction=False),
        )
    return params


def fly_loiter(
    scenario: LoiterScenario,
    with_tower: bool = True,
    airframe: Airframe | None = None,
    params: LawParams | None = None,
    config: SimConfig = SimConfig(stop_after_goal_s=None),
) -> TrajectoryRecord:
    """Fly FW-5: the formation's leader captures the loiter circle, optionally next to the tower.

    Followers start on the formation circle around the leader; the run lasts the scenario's
    duration (capture plus the judged laps). The record's goal is the loiter centre with the
    loiter radius (its time to goal is the first time the centroid is within the circle).
    """
    af = fw_airframe() if airframe is None else airframe
    law = fixed_wing_scale(envelope_from_airframe(af)) if params is None else params
    if config.wind is None:
        config = dataclasses.replace(config, wind=scenario.wind)
    pos, vel = circle_followers(scenario.start_m, scenario.start_vel_m_s)
    return fly(
        np.array(pos, dtype=float),
        np.array(vel, dtype=float),
        scenario.start_m,
        scenario.start_vel_m_s,
        (scenario.tower,) if with_tower else (),
        loiter_navigator(scenario.center_m, scenario.radius_m),
        law,
        af,
        scenario.duration_s,
        scenario.center_m,
        scenario.radius_m,
        config,
    )


def fly_scenario(
    scenario: FwScenario,
    airframe: Airframe | None = None,
    params: LawParams | None = None,
    config: SimConfig = SimConfig(),
) -> TrajectoryRecord:
    """Fly one fixed-wing benchmark scenario (``tools.simulation.fw_scenarios``) in process.

    Parameters
    ----------
    scenario : FwScenario
    airframe : Airframe, optional
        Defaults to the suite's realistic airframe (``fw_airframe()``, inner-loop lags on).
    params : LawParams, optional
        Defaults to :func:`scenario_params`.
    config : SimConfig

    Returns
    -------
    TrajectoryRecord
    """
    af = fw_airframe() if airframe is None else airframe
    law = scenario_params(scenario, af) if params is None else params
    if config.wind is None:
        config = dataclasses.replace(config, wind=scenario.wind)
    mission: Mission = (
        goal_navigator(scenario.goal_m, scenario.goal_radius_m)
        if scenario.path_scale is None
        else CurvedPathCarrot(scenario.path_scale)
    )
    return fly(
        np.array(scenario.follower_pos_m, dtype=float),
        np.array(scenario.follower_vel_m_s, dtype=float),
        scenario.leader_pos_m,
        scenario.leader_vel_m_s,
        scenario.towers,
        mission,
        law,
        af,
        scenario.duration_s,
        scenario.goal_m,
        scenario.goal_radius_m,
        config,
    )


# ---------------------------------------------------------------------------------------------
# Paper scale: point masses without a flight envelope, as the paper simulated.


def fly_point_mass_formation(
    follower_pos_m: FloatArray,
    leader_pos_m: Sequence[float],
    obstacles: Sequence[Obstacle],
    params: LawParams,
    duration_s: float,
    dt_s: float = 0.01,
    target_m: Sequence[float] = (0.0, 0.0, 0.0),
) -> TrajectoryRecord:
    """Followers as double integrators p̈ = μ driven by :func:`control_cycle` (Figs. 9/12).

    Every term comes from the law; only the integration is here: semi-implicit Euler
    (v += μ dt, then p += v dt), followers and leader starting at rest. The record's goal is the
    target with a zero radius (time to goal is not meaningful for the Sec. VI leader).

    Parameters
    ----------
    follower_pos_m : ndarray, [N, 3]
        Initial follower positions, ENU.
    leader_pos_m : sequence of 3 floats
        Initial virtual leader.
    obstacles : sequence of Obstacle
    params : LawParams
        Usually :func:`companion.law.params.paper_scale`.
    duration_s, dt_s : float
        Length and step (0.01 s: ≥ 50 steps per fastest time constant of the paper gains).
    target_m : sequence of 3 floats
        Target of the leader (unused by the Sec. VI forcing).
    """
    pos = np.array(follower_pos_m, dtype=float)
    vel = np.zeros_like(pos)
    n = pos.shape[0]
    memory = initial_memory(leader_pos_m, np.zeros(3), n, len(obstacles), params)
    steps = round(duration_s / dt_s)
    cols: dict[str, list[Any]] = {k: [] for k in ("t", "lp", "lv", "p", "v", "mode")}
    out = control_cycle(memory, FollowerStates(pos, vel), target_m, obstacles, params, 0.0)
    for k in range(steps + 1):
        cols["t"].append(k * dt_s)
        cols["lp"].append(out.leader_pos_m)
        cols["lv"].append(out.leader_vel_m_s)
        cols["p"].append(pos.copy())
        cols["v"].append(vel.copy())
        cols["mode"].append(out.modes.astype(np.int64))
        if k == steps:
            break
        vel = vel + out.accel_cmd_m_s2 * dt_s
        pos = pos + vel * dt_s
        out = control_cycle(out.memory, FollowerStates(pos, vel), target_m, obstacles, params, dt_s)
    return kinematic_record(
        np.array(cols["t"]),
        np.array(cols["lp"]),
        np.array(cols["lv"]),
        np.array(cols["p"]),
        np.array(cols["v"]),
        towers=law_towers(obstacles, params.avoidance),
        goal_m=target_m,
        goal_radius_m=0.0,
        formation_radius_m=equilibrium_radius_m(params.formation, n),
        mode=np.array(cols["mode"]),
    )


@dataclass(frozen=True, slots=True)
class SingleUavSetup:
    """The Fig. 8 single-UAV set-up (the paper-scale defaults of tests/test_paper_scale.py).

    Attributes
    ----------
    k_t, r_t_m : float
        Conic attraction to the goal (Eq. 12–13 corrected).
    speed_max_m_s : float
        ṗ = sat(F) bound.
    dt_s : float
        Explicit Euler step.
    goal_radius_m : float
        Goal reached within this distance.
    """

    k_t: float = 1.0
    r_t_m: float = 5.0
    speed_max_m_s: float = 10.0
    dt_s: float = 0.005
    goal_radius_m: float = 0.5


def fly_single_uav(
    start_m: Sequence[float],
    goal_m: Sequence[float],
    obstacles: Sequence[Obstacle],
    avoidance: AvoidanceParams,
    duration_s: float,
    *,
    baseline: bool = False,
    planar: bool = False,
    setup: SingleUavSetup = SingleUavSetup(),
) -> TrajectoryRecord:
    """One UAV with first-order kinematics ṗ = v (Fig. 8, Figs. 10/11).

    v_nominal = sat(F_a) with F_a the goal attraction; ``baseline`` adds the general APF's
    radial Khatib repulsion (the paper's comparison), otherwise the law's rotational-field
    avoidance (blend + normal modulation, latched modes) shapes the velocity. ``planar`` zeroes
    every vertical component (the horizontal-plane trap of P3b). The record holds the UAV as
    its single follower and as its own leader (formation radius 0).
    """
    field = influence_field(obstacles, avoidance)
    goal = np.asarray(goal_m, dtype=float)
    p = np.asarray(start_m, dtype=float)[None, :].copy()
    v = np.zeros((1, 3))
    modes = np.zeros(1, np.int8)
    steps = round(duration_s / setup.dt_s)
    path, vels, mode_log = [p[0].copy()], [v[0].copy()], [0]
    for _ in range(steps):
        force = conic_attraction(p, goal, setup.k_t, setup.r_t_m)
        if baseline:
            force = force + khatib_repulsion(p, field, avoidance.khatib_eta)
        if planar:
            force[:, 2] = 0.0
        v_cmd = saturate_norm(force, setup.speed_max_m_s)
        if not baseline:
            res = avoid(v_cmd, p, v if np.any(v) else v_cmd, modes, field, avoidance)
            v_cmd, modes = res.vel_cmd_m_s, res.modes
            if planar:
                v_cmd[:, 2] = 0.0
        p = p + v_cmd * setup.dt_s
        v = v_cmd
        path.append(p[0].copy())
        vels.append(v[0].copy())
        mode_log.append(int(modes[0]))
    pos = np.array(path)
    vel = np.array(vels)
    return kinematic_record(
        np.arange(steps + 1) * setup.dt_s,
        pos,
        vel,
        pos[:, None, :],
        vel[:, None, :],
        towers=law_towers(obstacles, avoidance),
        goal_m=goal,
        goal_radius_m=setup.goal_radius_m,
        formation_radius_m=0.0,
        mode=np.array(mode_log)[:, None],
    )
