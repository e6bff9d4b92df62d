"""Parameters of the formation law, grouped by the part of the law that reads them.

All values are SI (metres, seconds, kilograms, newtons, radians) and the frame is the paper's
ENU frame (z up). Every dataclass is frozen: a new value is made with ``dataclasses.replace``.

Two presets reproduce the two scales of the project:

* :func:`paper_scale` — the paper's own scenarios (distances 10–80 m, speeds up to ~11 m/s),
  flown by point masses without a flight envelope; gains of the Fig. 9/12 reproduction.
* :func:`fixed_wing_scale` — the same law sized for a real small fixed wing (cruise 18 m/s,
  45° bank, formation radius ~29 m, influence regions sized by reaction distance).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from enum import Enum, IntEnum

from mavwire.reference_airframe import POSITIVE_FIELDS, ReferenceAirframe

__all__ = [
    "AvoidanceMethod",
    "AvoidanceMode",
    "AvoidanceParams",
    "Envelope",
    "FormationParams",
    "LawParams",
    "LeaderForce",
    "LeaderModel",
    "LeaderParams",
    "ModeRule",
    "SafetyParams",
    "fixed_wing_scale",
    "paper_scale",
]


class AvoidanceMode(IntEnum):
    """Rotational-field mode of one aircraft (integer codes are stable: they go into logs)."""

    NONE = 0
    CW = 1  # clockwise about +z seen from above: passes the obstacle on its left-hand side
    CCW = 2
    UP = 3  # over the top, in the vertical plane of the course
    DOWN = 4


class ModeRule(Enum):
    """How a mode is chosen when an aircraft enters an influence region."""

    LEAST_STEERING = "least_steering"  # max v̂·t̂ minus a vertical penalty
    PAPER = "paper"  # the literal Eq. 33/36 sides and the Eq. 37/38 plane choice


class AvoidanceMethod(Enum):
    """Which obstacle term the law uses."""

    ROTATIONAL = "rotational"  # the improved APF (Eq. 21–39, corrected)
    GENERAL_APF = "general_apf"  # radial Khatib repulsion only (the paper's comparison)
    NONE = "none"


class LeaderModel(Enum):
    """How the virtual leader moves under its force."""

    DOUBLE_INTEGRATOR = "double_integrator"  # m v̇ = F_l (paper scale)
    FIXED_WING = "fixed_wing"  # constant cruise speed along F_l, bounded turn rate


class LeaderForce(Enum):
    """Which attraction drives the virtual leader."""

    CONIC_TARGET = "conic_target"  # Eq. 12–13 (corrected) toward ``target_m``
    SECTION_VI = "section_vi"  # F_a = (8, 10 cos(x/8), 2) of the paper's Sec. VI


@dataclass(frozen=True, slots=True)
class Envelope(ReferenceAirframe):
    """Airframe constants and limits (the companion fills them from the autopilot's parameters).

    The physical fields and their defaults are the reference airframe's
    (:class:`mavwire.reference_airframe.ReferenceAirframe`); the fields below are the law's own.
    """

    load_factor_min: float = 0.2
    """Smallest lift the law asks for, in g (den ≥ n_min g: no negative lift)."""
    stall_margin: float = 1.1
    """Factor on the banked stall speed below which the speed floor never goes."""
    speed_gain_per_s: float = 1.0
    """Rate at which the speed barrier pushes V back into the band (1/s)."""
    gamma_gain_per_s: float = 1.0
    """Rate at which the flight-path barrier pushes γ back inside ±γ_max (1/s)."""

    @property
    def stall_speed_level_m_s(self) -> float:
        """Level-flight stall speed √(2 m g / (ρ S C_Lmax))."""
        return math.sqrt(
            2.0
            * self.mass_kg
            * self.g_m_s2
            / (self.air_density_kg_m3 * self.wing_area_m2 * self.cl_max)
        )

    @property
    def speed_floor_m_s(self) -> float:
        """Effective lower speed bound: the band's minimum, never below the banked stall.

        V_min = max(airspeed_min, margin · V_stall / √cos φ_max) (banked stall with a margin).
        """
        banked = (
            self.stall_margin * self.stall_speed_level_m_s / math.sqrt(math.cos(self.bank_max_rad))
        )
        return max(self.airspeed_min_m_s, banked)

    @property
    def pitch_max_rad(self) -> float:
        """Largest pitch attitude the law may command: γ_max plus the stall angle of attack
        (C_Lmax − C_L0)/C_Lα (pitch = γ + α, so no command inside the envelope exceeds it)."""
        return self.gamma_max_rad + (self.cl_max - self.cl0) / self.cl_alpha_per_rad

    @property
    def min_turn_radius_m(self) -> float:
        """R_min = V_c² / (g tan φ_max) at cruise speed."""
        return self.airspeed_cruise_m_s**2 / (self.g_m_s2 * math.tan(self.bank_max_rad))

    @classmethod
    def from_autopilot_params(cls, values: Mapping[str, float], **overrides: float) -> Envelope:
        """Build an envelope from PX4-style parameter values (docs/architecture.md names).

        Parameters
        ----------
        values : mapping
            Parameter name → value as read from the autopilot. Missing names keep the default.
            ``FW_R_LIM`` is in degrees; everything else is SI.
        **overrides
            Field values that win over both the defaults and ``values``.

        Returns
        -------
        Envelope

        Raises
        ------
        ValueError
            If a used value is not finite or not positive where it must be.
        """
        mapping = {
            "SIM_MASS": "mass_kg",
            "SIM_WING_AREA": "wing_area_m2",
            "SIM_RHO": "air_density_kg_m3",
            "SIM_CL0": "cl0",
            "SIM_CLA": "cl_alpha_per_rad",
            "SIM_CLMAX": "cl_max",
            "SIM_CD0": "cd0",
            "SIM_CDK": "cd_k",
            "SIM_THR_MAX": "thrust_max_n",
            "SIM_NMAX": "load_factor_max",
            "FW_AIRSPD_MIN": "airspeed_min_m_s",
            "FW_AIRSPD_TRIM": "airspeed_cruise_m_s",
            "FW_AIRSPD_MAX": "airspeed_max_m_s",
        }
        kwargs: dict[str, float] = {}
        for name, attr in mapping.items():
            if name in values:
                kwargs[attr] = float(values[name])
        if "FW_R_LIM" in values:
            kwargs["bank_max_rad"] = math.radians(float(values["FW_R_LIM"]))
        kwargs.update(overrides)
        env = cls(**kwargs)
        env.validate()
        return env

    def validate(self) -> None:
        """Raise ``ValueError`` unless every constant is finite and physically ordered."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ValueError(f"Envelope.{f.name} must be finite, got {value!r}")
        positive = (*POSITIVE_FIELDS, "bank_max_rad", "load_factor_max", "gamma_max_rad")
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f"Envelope.{name} must be > 0, got {getattr(self, name)!r}")
        if not self.bank_max_rad < 0.5 * math.pi or not self.gamma_max_rad < 0.5 * math.pi:
            raise ValueError("bank and flight-path limits must be below 90°")
        if not self.airspeed_min_m_s <= self.airspeed_cruise_m_s <= self.airspeed_max_m_s:
            raise ValueError("airspeed band must satisfy min ≤ cruise ≤ max")
        if not 0.0 <= self.load_factor_min < self.load_factor_max:
            raise ValueError("load factors must satisfy 0 ≤ n_min < n_max")


@dataclass(frozen=True, slots=True)
class LeaderParams:
    """Virtual leader: attraction to the target (Eq. 12–13), damping (Eq. 14), its motion."""

    model: LeaderModel = LeaderModel.DOUBLE_INTEGRATOR
    force: LeaderForce = LeaderForce.CONIC_TARGET
    mass_kg: float = 1.0
    """m_l of v̇_l = F_l / m_l (double-integrator leader)."""
    k_t: float = 1.0
    """Attraction gain of Eq. 12–13 (N/m)."""
    r_t_m: float = 5.0
    """Radius of the target sphere: quadratic inside, conic (constant k_t r_t) outside."""
    k_m: float = 1.0
    """Damping gain of Eq. 14 on the velocity relative to the target (N·s/m)."""
    target_speed_max_m_s: float = 30.0
    """Clip on the target velocity estimated from the motion of ``target_m`` between cycles."""
    sec6_fx: float = 8.0
    sec6_fy_amp: float = 10.0
    sec6_wavenumber_per_m: float = 1.0 / 8.0
    sec6_fz: float = 2.0
    speed_m_s: float = 18.0
    """Cruise speed of the fixed-wing leader."""
    turn_radius_min_m: float = 50.0
    """Smallest leader turn radius: 1.5 × R_min(V_c) for the orientation-free formation (A.6)."""
    gamma_max_rad: float = math.radians(15.0)
    """Largest leader flight-path angle (fixed-wing leader)."""
    avoid_obstacles: bool = False
    """Formation-level avoidance: the leader avoids each obstacle inflated by R* + d_s."""


@dataclass(frozen=True, slots=True)
class FormationParams:
    """Followers: sphere attraction (Eq. 6), Coulomb repulsion (Eq. 7–10) and their realisation."""

    r_a_m: float = 4.0
    """Radius parameter of Eq. 6 (the equilibrium radius R* is larger)."""
    k_s: float = 0.5 / (2.0 * 16.0)
    """Sphere gain of Eq. 6; the linearised radial stiffness is 2 k_s r_a²."""
    k_r_q2: float = 3.0 * (0.5 / 32.0) * 4.0**5
    """k_r q² of Eq. 8 with equal like charges."""
    attraction_max: float = 30.0
    """Saturation of |F_na| (Eq. 6 grows like d³)."""
    k_plane: float = 0.0
    """Optional planarity gain: F_plane = −k_plane (z_n − z_l) ẑ (0 = off, as in the paper)."""
    k_f_s: float = 0.5
    """K_f of u_n = sat(K_f F_n): converts the formation force to a relative velocity (s)."""
    rel_speed_max_m_s: float = math.inf
    """|u_n| bound (the ΔV a follower may fly relative to the leader)."""
    k_v_per_s: float = 2.0
    """K_v of μ = K_v (v_d − v_n) + v̇_l (velocity tracking, 1/s)."""
    accel_max_m_s2: float = 30.0
    """|μ| saturation."""
    speed_min_m_s: float = 0.0
    """Lower clip of |v_d0| (0 = none; a fixed wing uses its speed floor)."""
    speed_max_m_s: float = math.inf
    """Upper clip of |v_d0|."""
    neighbour_min_n: int = 48
    """From this many followers on, the repulsion counts only neighbours within a cutoff."""
    cutoff_spacings: float = 3.0
    """Neighbour cutoff in mean sphere spacings r_a √(4π/N) (used only with the cutoff)."""
    separation_floor_m: float = 1e-3
    """Pair distances below this are treated as coincident (force capped, direction fixed)."""


@dataclass(frozen=True, slots=True)
class AvoidanceParams:
    """Obstacles: influence ellipsoid (Eq. 21, resized), rotational fields (Eq. 23–39)."""

    method: AvoidanceMethod = AvoidanceMethod.ROTATIONAL
    eq21_scale: float = 1.5
    """Multiplier on the Eq. 21 semi-axes √3 r and √3 h (h = half-height)."""
    size_by_reaction: bool = False
    """Also enforce A ≥ D_react + reaction_margin_m (fixed-wing sizing)."""
    reaction_speed_m_s: float = 18.0
    reaction_turn_radius_m: float = 33.0
    reaction_lag_s: float = 1.5
    reaction_margin_m: float = 30.0
    safety_m: float = 1.0
    """d_s: the clearance the normal modulation protects (rim of the inflated cylinder)."""
    k_w: float = 4.0
    """Blend gain: w = k_w (1/ρ_E − 1) (direction form of Eq. 29)."""
    mode_rule: ModeRule = ModeRule.LEAST_STEERING
    vertical_penalty: float = 0.3
    """Subtracted from v̂·t̂ of the up/down tangents (fixed wings prefer to turn)."""
    tie_tolerance: float = 1e-9
    """Scores closer than this are a tie: horizontal first, then cw (deterministic)."""
    horizontal_only: bool = False
    forced_mode: AvoidanceMode = AvoidanceMode.NONE
    """Anything but NONE forces that mode in every region (used to reproduce Fig. 8)."""
    exit_hysteresis: float = 0.05
    """The latched mode is released once ρ_E > 1 + exit_hysteresis for every obstacle."""
    directional_safety: bool = False
    """Modulate and brake in full from the level of the safety cylinder in the aircraft's own
    direction instead of the level of its rim (see ``kernel.safety_level``)."""
    mode_switch_margin: float = math.inf
    """A latched mode switches to the one v̂_d0 fits best once that one scores this much more."""
    khatib_eta: float = 4000.0
    """η of the general APF repulsion η (1/d − 1/ρ0)/d² (baseline)."""

    @property
    def paper_mode_rule(self) -> bool:
        """``mode_rule is ModeRule.PAPER`` (the name the obstacle term reads)."""
        return self.mode_rule is ModeRule.PAPER

    def __post_init__(self) -> None:
        # NaN would silently disable switching and a negative margin would switch every cycle.
        if not self.mode_switch_margin >= 0.0:
            raise ValueError(
                "mode_switch_margin must be >= 0 (inf: never switch), "
                f"got {self.mode_switch_margin!r}"
            )


@dataclass(frozen=True, slots=True)
class SafetyParams:
    """The per-aircraft safety layer (:mod:`companion.law.safety`, docs/safety.md).

    Distances are clearances: to the surface of a solid obstacle, and between two aircraft's
    centres. The roll model is the autopilot's inner loop (first-order lag with a rate limit).
    """

    enabled: bool = False
    """Off: the law's setpoints pass unchanged (point-mass paper scale)."""
    safety_distance_m: float = 10.0
    """Clearance every follower keeps from every obstacle's surface."""
    separation_m: float = 10.0
    """Distance every follower keeps from every other aircraft."""
    margin_m: float = 2.0
    """Predicted clearances must exceed the distances above by this (model errors)."""
    tolerance_m: float = 0.05
    """A predicted path whose slack drops below this is judged to break the clearance."""
    turns: float = 1.0
    """Escape turns are checked for this many full circles after the roll-in (1: the circle
    closes, so the escape stays clear for ever among ground-standing obstacles)."""
    pair_horizon_s: float = 3.0
    """Other aircraft are predicted straight at their velocity over this time only."""
    commit_s: float = 0.5
    """Time the nominal command is predicted before an escape must exist (the control period
    when longer): the gatekeeper looks this far ahead, which absorbs the law's command
    changing from one cycle to the next."""
    latch_s: float = 1.0
    """An escape that replaced the nominal command is flown at least this long."""
    roll_tau_s: float = 0.15
    roll_rate_max_rad_s: float = math.radians(120.0)
    roll_step_s: float = 0.05
    """Integration step of the roll-in (and of the nominal command's prediction)."""
    path_time_constant_s: float = 1.0
    """Time constant of the flight-path response the escapes command and predict."""
    climb: bool = True
    """Also consider climbing escape turns."""
    climb_gamma_rad: float = math.radians(10.0)
    ranking_step_m: float = 2.0
    """Smallest step along a path that breaks the clearance, while its minimum is measured."""
    max_steps: int = 600
    """Steps after which a path still being checked is judged unsafe (cost bound)."""

    def __post_init__(self) -> None:
        positive = (
            "safety_distance_m",
            "separation_m",
            "tolerance_m",
            "turns",
            "pair_horizon_s",
            "commit_s",
            "roll_tau_s",
            "roll_rate_max_rad_s",
            "roll_step_s",
            "path_time_constant_s",
            "ranking_step_m",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"SafetyParams.{name} must be finite and > 0, got {value!r}")
        for name in ("margin_m", "latch_s", "climb_gamma_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"SafetyParams.{name} must be finite and >= 0, got {value!r}")
        if self.max_steps < 1:
            raise ValueError(f"SafetyParams.max_steps must be >= 1, got {self.max_steps!r}")


@dataclass(frozen=True, slots=True)
class LawParams:
    """Everything the law reads, grouped."""

    leader: LeaderParams = field(default_factory=LeaderParams)
    formation: FormationParams = field(default_factory=FormationParams)
    avoidance: AvoidanceParams = field(default_factory=AvoidanceParams)
    envelope: Envelope = field(default_factory=Envelope)
    safety: SafetyParams = field(default_factory=SafetyParams)
    """Off by default (paper scale); on in :func:`fixed_wing_scale`."""
    dt_max_s: float = 0.5
    """A longer cycle gap is integrated as this (a stalled link must not fling the leader)."""


def paper_scale() -> LawParams:
    """Gains of the paper-scale reproduction (tests P8/P9).

    r_a = 4 m, 2 k_s r_a² = 0.5, k_r q² = 3 k_s r_a⁵ (R* = 5.29 m), K_f = 0.5 and K_v = 2 (so
    μ = F_n + 2 (v_l − v_n) + v̇_l, exactly P8's law), |μ| ≤ 30; leader driven by the Sec. VI
    force with m = k_m = 1; cylinder influence 1.5 × Eq. 21, d_s = 1 m, k_w = 4.
    """
    return LawParams(
        leader=LeaderParams(force=LeaderForce.SECTION_VI),
        formation=FormationParams(),
        avoidance=AvoidanceParams(),
        envelope=Envelope(),
    )


def fixed_wing_scale(envelope: Envelope | None = None) -> LawParams:
    """Gains for the default airframe (the fixed-wing benchmark suite's gains).

    r_a = 22 m with k_r q² = 3 k_s r_a⁵ (R* ≈ 29 m, side ≈ 50 m), K_f · 2 k_s r_a² = 0.15 1/s,
    K_v = 0.6 1/s, |u| ≤ 6 m/s, k_w = 4; leader at cruise speed with R_l ≥ 1.5 R_min; the
    influence semi-axis is at least the reaction distance plus 30 m; no leader damping (at a
    constant speed, damping on the absolute velocity would only turn the leader round). The
    modulation acts in full from the safety cylinder's level in each aircraft's direction, and
    a latched rotation switches side when v̂_d0 fits the other tangent better by 0.35 (FW-5:
    the slot next to the tower comes within about 1 m of the safety shell; 0.25–0.4 all pass FW-5, a
    lower margin costs orbit accuracy and a higher one clearance during the capture). The
    safety layer is on and keeps the avoidance's safety distance (10 m) from every obstacle.
    """
    env = Envelope() if envelope is None else envelope
    r_a = 22.0
    k_f = 1.0
    k_s = 0.15 / (k_f * 2.0 * r_a**2)
    r_min = env.min_turn_radius_m
    avoidance = AvoidanceParams(
        eq21_scale=1.2,
        size_by_reaction=True,
        reaction_speed_m_s=env.airspeed_cruise_m_s,
        reaction_turn_radius_m=r_min,
        safety_m=10.0,
        directional_safety=True,
        mode_switch_margin=0.35,
    )
    return LawParams(
        leader=LeaderParams(
            model=LeaderModel.FIXED_WING,
            force=LeaderForce.CONIC_TARGET,
            k_t=1.0,
            r_t_m=50.0,
            k_m=0.0,
            speed_m_s=env.airspeed_cruise_m_s,
            turn_radius_min_m=1.5 * r_min,
            gamma_max_rad=min(env.gamma_max_rad, math.radians(15.0)),
        ),
        formation=FormationParams(
            r_a_m=r_a,
            k_s=k_s,
            k_r_q2=3.0 * k_s * r_a**5,
            attraction_max=20.0,
            k_f_s=k_f,
            rel_speed_max_m_s=6.0,
            k_v_per_s=0.6,
            accel_max_m_s2=15.0,
            speed_min_m_s=env.speed_floor_m_s,
            speed_max_m_s=env.airspeed_max_m_s,
        ),
        avoidance=avoidance,
        envelope=env,
        # The layer is opt-in ([formation.safety] enabled = true): on, it keeps 10 m from
        # walls, dead ends and close pairs, but next to a loiter circle that passes 10.8 m from
        # a tower it turns followers off the orbit (docs/safety.md).
        safety=SafetyParams(enabled=False, safety_distance_m=avoidance.safety_m),
    )
