"""What telemetry reports of one aircraft: its true state and vehicle status as a sample (pure).

:func:`vehicle_sample` turns the simulation's true state of an aircraft (NED), the position and
ground velocity it reports (the truth plus its GPS errors, see
:meth:`~fake_autopilot.simulation.Simulation.reported_position_ned_m`), the command it flies, its
airframe and its vehicle logic into the
:class:`~fake_autopilot.services.telemetry.VehicleSample` every telemetry message is built from:
the reported position also as WGS-84 about the world's origin, attitude and airspeed relative to
the air mass, body rates from the Euler angle rates of the
model's right-hand side, MISSION_CURRENT fields and the ATTITUDE_TARGET echo of the last
accepted setpoint.
"""

from __future__ import annotations

import math

from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import AttitudeCommand, PlaneState, derivatives
from fake_autopilot.persona import FlightMode
from fake_autopilot.services.telemetry import AttitudeTarget, VehicleSample
from fake_autopilot.vehicle import Vehicle
from fake_autopilot.world import Home, ned_to_lla
from mavwire.attitude import euler_to_quaternion
from mavwire.codec import mavlink

__all__ = ["body_rates", "mission_state", "vehicle_sample"]


def vehicle_sample(
    state: PlaneState,
    command: AttitudeCommand,
    airframe: Airframe,
    vehicle: Vehicle,
    origin: Home,
    position_ned_m: tuple[float, float, float],
    velocity_ned_m_s: tuple[float, float, float],
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> VehicleSample:
    """The sample of an aircraft in ``state`` flying ``command`` (``origin``: NED origin) that
    reports ``position_ned_m``, the ground velocity ``velocity_ned_m_s`` and the wind
    ``wind_ned_m_s`` it flies in."""
    s, v = state, vehicle
    vn, ve, vd = velocity_ned_m_s
    lat, lon, alt = ned_to_lla(*position_ned_m, origin)
    rates = derivatives(s, command, airframe)
    target = None
    if v.last_setpoint is not None:
        q = euler_to_quaternion(v.last_setpoint.roll_rad, v.last_setpoint.pitch_rad, s.heading_rad)
        target = AttitudeTarget(7, q, (0.0, 0.0, 0.0), v.last_setpoint.thrust_frac)
    seq = v.mission_current_seq
    return VehicleSample(
        pos_ned_m=position_ned_m,
        vel_ned_m_s=(float(vn), float(ve), float(vd)),
        lat_deg=lat,
        lon_deg=lon,
        alt_amsl_m=alt,
        roll_rad=s.roll_rad,
        pitch_rad=s.pitch_rad,
        yaw_rad=s.heading_rad,
        body_rates_rad_s=body_rates(
            s.roll_rad, s.pitch_rad, rates.roll_rad_s, rates.pitch_rad_s, rates.heading_rad_s
        ),
        airspeed_m_s=s.airspeed_m_s,
        throttle_frac=command.thrust_frac,
        in_air=not s.crashed,
        mission_seq=0 if seq is None else seq,
        mission_total=len(v.mission),
        mission_state=mission_state(v),
        attitude_target=target,
        wind_ned_m_s=wind_ned_m_s,
    )


def body_rates(
    roll_rad: float, pitch_rad: float, roll_dot: float, pitch_dot: float, yaw_dot: float
) -> tuple[float, float, float]:
    """Body rates (p, q, r) from ZYX Euler angle rates (standard kinematic relation)."""
    sr, cr = math.sin(roll_rad), math.cos(roll_rad)
    sp, cp = math.sin(pitch_rad), math.cos(pitch_rad)
    return (
        roll_dot - yaw_dot * sp,
        pitch_dot * cr + yaw_dot * sr * cp,
        -pitch_dot * sr + yaw_dot * cr * cp,
    )


def mission_state(vehicle: Vehicle) -> int:
    """MISSION_STATE of the vehicle's mission (no mission / not started / active / complete)."""
    if not vehicle.mission:
        return mavlink.MISSION_STATE_NO_MISSION
    if vehicle.progress.finished:
        return mavlink.MISSION_STATE_COMPLETE
    if vehicle.mode is FlightMode.AUTO_MISSION:
        return mavlink.MISSION_STATE_ACTIVE
    return mavlink.MISSION_STATE_NOT_STARTED
