"""In-process simulation: the companion's law flying the emulator's aircraft, without the wire.

RECORD_PART
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion import frames
from companion.law.params import Envelope
from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import PlaneStates
from tools.fw_scenarios import Tower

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

    @property
    def n_followers(self) -> int:
        """Number of followers N."""
        return int(self.pos_m.shape[1])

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
        **_tower_arrays(towers),
        goal_m=np.asarray(goal_m, dtype=float),
        goal_radius_m=float(goal_radius_m),
        formation_radius_m=float(formation_radius_m),
        airspeed_min_m_s=0.0,
        bank_max_rad=math.inf,
        load_factor_max=math.inf,
        **_no_events(),
    )


def _tower_arrays(towers: Sequence[Tower]) -> dict[str, FloatArray]:
    """Obstacle fields of a record from scenario towers."""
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
    fields that carry the same name in both dataclasses are copied directly (mass, wing, air,
    lift curve, drag polar, thrust, bank, load factor, airspeed band, γ limit, g). The law's
    own tuning fields (n_min, stall margin, barrier gains) keep their defaults.
    """
    shared = {f.name for f in fields(Envelope)} & {f.name for f in fields(Airframe)}
    env = Envelope(**{name: float(getattr(airframe, name)) for name in sorted(shared)})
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
