"""What the emulated autopilot flies on its own: loiter, waypoint legs, wings-level (pure).

:func:`guide` turns (state, airframe, target) into an :class:`AttitudeCommand` for the inner loop
of `fake_autopilot.dynamics`. It is stateless (no integrators), so it needs no ``dt``.

Lateral guidance is a course-rate law: a desired course χ_d comes from a vector field, the turn
rate asked for is ψ̇_cmd = k_χ·wrap(χ_d − ψ) (+ the circle's own rate on an orbit), and the bank
that gives that rate in a level coordinated turn is φ = atan(V ψ̇_cmd / g), clamped to the bank
limit. The vector fields are the classic ones for fixed wings (Nelson et al. 2007):

- straight leg a → b: χ_d = χ_ab − χ_∞·(2/π)·atan(e / L_e), with e the cross-track error
  (positive right of the leg), so the aircraft converges on the line and flies along it;
- orbit about c with radius R: χ_d = β + λ(π/2 + atan(k_o (d − R)/R)), with β the bearing of the
  aircraft from c, d its distance, λ = +1 clockwise (seen from above) or −1. Far from c it points
  at c, which is how AUTO.RTL flies home and then circles there.

Longitudinal guidance is a TECS-lite on the point-mass model (the autopilot knows its airframe):
the climb rate asked for is k_h (h_t − h), bounded by the flight-path limit and by the thrust
available; the lift that turns γ toward it at rate k_γ is L = m (g cos γ + V k_γ (γ_cmd − γ))/cos φ,
bounded by the load-factor limit and a margin below stall, encoded as pitch θ = γ + α(L); the thrust
is the drag plus the weight component plus k_V (V_t − V), as a fraction of the maximum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import AttitudeCommand, PlaneState, wrap_angle_rad

__all__ = [
    "DEFAULT_GAINS",
    "GuidanceGains",
    "GuidanceTarget",
    "LegTarget",
    "LevelTarget",
    "LoiterTarget",
    "guide",
    "loiter_entry_center",
]


@dataclass(frozen=True, slots=True)
class GuidanceGains:
    """Gains of the built-in guidance.

    Attributes
    ----------
    course_gain_per_s : float
        k_χ: turn rate per radian of course error.
    leg_approach_rad : float
        χ_∞: course offset used far from a leg (how steeply it cuts in).
    leg_cross_track_m : float
        L_e: cross-track distance over which the approach angle fades.
    orbit_gain : float
        k_o: sharpness of the orbit field around its radius.
    altitude_gain_per_s : float
        k_h: climb rate per metre of altitude error.
    gamma_gain_per_s : float
        k_γ: flight-path-angle tracking rate.
    airspeed_gain_per_s : float
        k_V: acceleration per m/s of airspeed error.
    cl_margin : float
        Fraction of C_Lmax the guidance may ask for (stall margin).
    """

    course_gain_per_s: float = 0.8
    leg_approach_rad: float = math.radians(60.0)
    leg_cross_track_m: float = 40.0
    orbit_gain: float = 2.0
    altitude_gain_per_s: float = 0.25
    gamma_gain_per_s: float = 2.0
    airspeed_gain_per_s: float = 0.5
    cl_margin: float = 0.9

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"GuidanceGains.{name} must be finite and > 0, got {value!r}")
        if self.cl_margin > 1.0:
            raise ValueError(f"GuidanceGains.cl_margin must be <= 1, got {self.cl_margin!r}")


DEFAULT_GAINS = GuidanceGains()


@dataclass(frozen=True, slots=True)
class LoiterTarget:
    """Circle about (center_north_m, center_east_m) at altitude_m (above home).

    ``airspeed_m_s`` None means the airframe's cruise airspeed.
    """

    center_north_m: float
    center_east_m: float
    altitude_m: float
    radius_m: float
    clockwise: bool = True
    airspeed_m_s: float | None = None

    def __post_init__(self) -> None:
        _check_finite(self, ("center_north_m", "center_east_m", "altitude_m", "radius_m"))
        if self.radius_m <= 0.0:
            raise ValueError(f"LoiterTarget.radius_m must be > 0, got {self.radius_m!r}")
        _check_airspeed(self.airspeed_m_s)


@dataclass(frozen=True, slots=True)
class LegTarget:
    """Straight leg from (start) to (end) in NED metres, flown at altitude_m (above home)."""

    start_north_m: float
    start_east_m: float
    end_north_m: float
    end_east_m: float
    altitude_m: float
    airspeed_m_s: float | None = None

    def __post_init__(self) -> None:
        _check_finite(
            self, ("start_north_m", "start_east_m", "end_north_m", "end_east_m", "altitude_m")
        )
        _check_airspeed(self.airspeed_m_s)


@dataclass(frozen=True, slots=True)
class LevelTarget:
    """Wings level, level flight (γ → 0) at the given airspeed (None: cruise)."""

    airspeed_m_s: float | None = None

    def __post_init__(self) -> None:
        _check_airspeed(self.airspeed_m_s)


GuidanceTarget = LoiterTarget | LegTarget | LevelTarget


def _check_finite(obj: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        if not math.isfinite(value):
            raise ValueError(f"{type(obj).__name__}.{name} must be finite, got {value!r}")


def _check_airspeed(airspeed_m_s: float | None) -> None:
    if airspeed_m_s is not None and not (math.isfinite(airspeed_m_s) and airspeed_m_s > 0.0):
        raise ValueError(f"airspeed_m_s must be finite and > 0, got {airspeed_m_s!r}")


def loiter_entry_center(state: PlaneState, radius_m: float, clockwise: bool) -> tuple[float, float]:
    """Centre (north, east) of a circle through the aircraft, tangent to its course.

    The centre lies ``radius_m`` to the right of the course for a clockwise circle (to the left
    for counter-clockwise), so entering the loiter needs no manoeuvre.
    """
    side = 1.0 if clockwise else -1.0
    normal = state.heading_rad + side * 0.5 * math.pi
    return (
        state.north_m + radius_m * math.cos(normal),
        state.east_m + radius_m * math.sin(normal),
    )


def _course_rate_leg(state: PlaneState, target: LegTarget, gains: GuidanceGains) -> float:
    dn = target.end_north_m - target.start_north_m
    de = target.end_east_m - target.start_east_m
    if math.hypot(dn, de) < 1e-9:  # degenerate leg: head straight at its end point
        course_path = math.atan2(
            target.end_east_m - state.east_m, target.end_north_m - state.north_m
        )
        cross = 0.0
    else:
        course_path = math.atan2(de, dn)
        rn = state.north_m - target.start_north_m
        re = state.east_m - target.start_east_m
        cross = -math.sin(course_path) * rn + math.cos(course_path) * re
    course_d = course_path - gains.leg_approach_rad * (2.0 / math.pi) * math.atan(
        cross / gains.leg_cross_track_m
    )
    return gains.course_gain_per_s * wrap_angle_rad(course_d - state.heading_rad)


def _course_rate_orbit(state: PlaneState, target: LoiterTarget, gains: GuidanceGains) -> float:
    rn = state.north_m - target.center_north_m
    re = state.east_m - target.center_east_m
    distance = math.hypot(rn, re)
    direction = 1.0 if target.clockwise else -1.0
    bearing = math.atan2(re, rn)
    course_d = bearing + direction * (
        0.5 * math.pi + math.atan(gains.orbit_gain * (distance - target.radius_m) / target.radius_m)
    )
    # The circle's own turn rate, faded out far away where the field points at the centre.
    feed_forward = direction * state.airspeed_m_s / max(distance, target.radius_m)
    return gains.course_gain_per_s * wrap_angle_rad(course_d - state.heading_rad) + feed_forward


def _bank_for_turn_rate(state: PlaneState, airframe: Airframe, turn_rate: float) -> float:
    bank = math.atan(max(state.airspeed_m_s, 1.0) * turn_rate / airframe.g_m_s2)
    return min(max(bank, -airframe.bank_max_rad), airframe.bank_max_rad)


def _longitudinal(
    state: PlaneState,
    airframe: Airframe,
    altitude_m: float | None,
    airspeed_m_s: float | None,
    gains: GuidanceGains,
) -> tuple[float, float]:
    """(pitch_rad, thrust_frac) holding ``altitude_m`` (None: level flight) and the airspeed."""
    af = airframe
    m, g = af.mass_kg, af.g_m_s2
    v = max(state.airspeed_m_s, 1.0)
    target_v = af.airspeed_cruise_m_s if airspeed_m_s is None else airspeed_m_s
    target_v = min(max(target_v, af.airspeed_min_m_s), af.airspeed_max_m_s)
    qs = 0.5 * af.air_density_kg_m3 * af.wing_area_m2 * v * v
    lift_max = min(af.load_factor_max * m * g, gains.cl_margin * af.cl_max * qs)
    # The lift is asked for at the current bank, never beyond the bank limit (the inner loop is
    # bringing the bank back inside it), so the 1/cos φ below stays bounded.
    cos_roll = max(math.cos(state.roll_rad), math.cos(af.bank_max_rad))
    # Climb limit from the thrust left after level-flight drag at this speed.
    level_drag = af.drag_n(v, af.alpha_for_lift_rad(m * g / cos_roll, v))
    sin_climb = min(math.sin(af.gamma_max_rad), max(0.0, (af.thrust_max_n - level_drag) / (m * g)))
    sin_descent = math.sin(af.gamma_max_rad)
    if altitude_m is None:
        gamma_cmd = 0.0
    else:
        climb = gains.altitude_gain_per_s * (altitude_m + state.down_m)
        gamma_cmd = math.asin(min(max(climb / v, -sin_descent), sin_climb))
    gamma = state.gamma_rad
    lift = m * (g * math.cos(gamma) + v * gains.gamma_gain_per_s * (gamma_cmd - gamma)) / cos_roll
    lift = min(max(lift, 0.0), lift_max)
    alpha = af.alpha_for_lift_rad(lift, v)
    drag = af.drag_n(v, alpha)
    thrust = drag + m * g * math.sin(gamma) + m * gains.airspeed_gain_per_s * (target_v - v)
    return gamma + alpha, min(max(thrust / af.thrust_max_n, 0.0), 1.0)


def guide(
    state: PlaneState,
    airframe: Airframe,
    target: GuidanceTarget,
    gains: GuidanceGains = DEFAULT_GAINS,
) -> AttitudeCommand:
    """Attitude and thrust command that flies ``target``.

    Parameters
    ----------
    state : PlaneState
        Current state (NED about home).
    airframe : Airframe
        The aircraft (limits and aerodynamics the guidance inverts).
    target : LoiterTarget | LegTarget | LevelTarget
        What to fly.
    gains : GuidanceGains
        Guidance gains.

    Returns
    -------
    AttitudeCommand
        Roll within ±bank_max_rad, pitch = γ + α with α below the stall margin and the load limit,
        thrust fraction in [0, 1].
    """
    match target:
        case LoiterTarget():
            roll = _bank_for_turn_rate(state, airframe, _course_rate_orbit(state, target, gains))
            altitude: float | None = target.altitude_m
        case LegTarget():
            roll = _bank_for_turn_rate(state, airframe, _course_rate_leg(state, target, gains))
            altitude = target.altitude_m
        case LevelTarget():
            roll, altitude = 0.0, None
        case _:
            raise TypeError(f"unknown guidance target {target!r}")
    pitch, thrust = _longitudinal(state, airframe, altitude, target.airspeed_m_s, gains)
    return AttitudeCommand(roll, pitch, thrust)
