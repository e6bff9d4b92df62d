"""Airframe constants of the emulated fixed wing, in SI units.

One frozen dataclass holds every number the point-mass model of `fake_autopilot.dynamics` needs:
mass, wing and air, the lift curve with its stall cap, the drag polar, the thrust ceiling, the
flight envelope (bank, load factor, airspeed band, flight-path angle) and the inner attitude loop
(first-order lag time constants and rate limits for roll and pitch).

Two presets exist:

- ``Airframe()`` / ``Airframe.default()``: the "realistic" airframe of docs/architecture.md
  (roll lag 0.15 s, pitch lag 0.20 s).
- ``Airframe.ideal()``: the same aircraft with zero lags, so roll and pitch equal their commands
  and the model is exactly the corrected paper Eq. 1.

The aerodynamic force model (C_L = C_L0 + C_Lα α clipped to ±C_Lmax, then to the C_L that keeps
|L| ≤ n_max m g; L = q̄ S C_L, D = q̄ S (C_D0 + k C_L²)) is compiled with the rest of the model in
:mod:`fake_autopilot.point_mass`; :meth:`Airframe.lift_n` and :meth:`Airframe.drag_n` call it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from fake_autopilot.point_mass import constants_of, forces_n
from mavwire.reference_airframe import POSITIVE_FIELDS, ReferenceAirframe

__all__ = ["Airframe"]


@dataclass(frozen=True, slots=True)
class Airframe(ReferenceAirframe):
    """Constants of one fixed-wing airframe (SI units; angles in radians).

    The physical fields and their defaults are the reference airframe's
    (:class:`mavwire.reference_airframe.ReferenceAirframe`, whose numbers the parameter table
    publishes by default); the fields below are the emulator's inner attitude loop.

    Attributes
    ----------
    roll_tau_s, pitch_tau_s : float
        Time constants of the first-order inner attitude loops; 0 means ideal tracking.
    roll_rate_max_rad_s, pitch_rate_max_rad_s : float
        Rate limits of the inner attitude loops (used only when the matching tau is > 0).
    """

    roll_tau_s: float = 0.15
    pitch_tau_s: float = 0.20
    roll_rate_max_rad_s: float = math.radians(120.0)
    pitch_rate_max_rad_s: float = math.radians(60.0)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise TypeError(f"Airframe.{f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"Airframe.{f.name} must be finite, got {value!r}")
        positive = (*POSITIVE_FIELDS, "roll_rate_max_rad_s", "pitch_rate_max_rad_s")
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f"Airframe.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("cd0", "cd_k", "roll_tau_s", "pitch_tau_s"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"Airframe.{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.cl0 < self.cl_max:
            raise ValueError(f"Airframe.cl0 ({self.cl0}) must be below cl_max ({self.cl_max})")
        for name in ("bank_max_rad", "gamma_max_rad"):
            if not 0.0 < getattr(self, name) < math.pi / 2:
                raise ValueError(
                    f"Airframe.{name} must be in (0, pi/2) rad, got {getattr(self, name)!r}"
                )
        if self.load_factor_max < 1.0:
            raise ValueError(
                f"Airframe.load_factor_max must be >= 1 (level flight), got {self.load_factor_max}"
            )
        if not self.airspeed_min_m_s <= self.airspeed_cruise_m_s <= self.airspeed_max_m_s:
            raise ValueError(
                "Airframe airspeeds must satisfy airspeed_min_m_s <= airspeed_cruise_m_s <= "
                f"airspeed_max_m_s, got {self.airspeed_min_m_s}, {self.airspeed_cruise_m_s}, "
                f"{self.airspeed_max_m_s}"
            )

    # ----------------------------------------------------------------- presets
    @classmethod
    def default(cls) -> Airframe:
        """The realistic preset: the defaults of docs/architecture.md with inner-loop lags."""
        return cls()

    @classmethod
    def ideal(cls) -> Airframe:
        """The same aircraft with ideal inner loops (zero lags): the model is exactly Eq. 1."""
        return cls(roll_tau_s=0.0, pitch_tau_s=0.0)

    # ----------------------------------------------------------------- derived helpers
    def dynamic_pressure_pa(self, airspeed_m_s: float) -> float:
        """Dynamic pressure q̄ = ½ ρ V² at the given airspeed."""
        return 0.5 * self.air_density_kg_m3 * airspeed_m_s * airspeed_m_s

    def lift_n(self, airspeed_m_s: float, alpha_rad: float) -> float:
        """Lift L at (V, α) with the stall and load-factor clamps (as the dynamics fly it)."""
        return forces_n(constants_of(self), airspeed_m_s, alpha_rad)[0]

    def drag_n(self, airspeed_m_s: float, alpha_rad: float) -> float:
        """Drag D at (V, α) with the stall and load-factor clamps (as the dynamics fly it)."""
        return forces_n(constants_of(self), airspeed_m_s, alpha_rad)[1]

    def alpha_for_lift_rad(self, lift_n: float, airspeed_m_s: float) -> float:
        """Angle of attack that gives ``lift_n`` at ``airspeed_m_s`` on the linear lift curve.

        This is the companion's encoding of lift as pitch (docs/architecture.md): C_L = L/(q̄ S),
        α = (C_L − C_L0)/C_Lα. It does not apply the stall cap; callers check C_L ≤ C_Lmax.
        """
        if airspeed_m_s <= 0.0:
            raise ValueError(f"airspeed_m_s must be > 0, got {airspeed_m_s!r}")
        cl = lift_n / (self.dynamic_pressure_pa(airspeed_m_s) * self.wing_area_m2)
        return (cl - self.cl0) / self.cl_alpha_per_rad

    def stall_speed_m_s(self, bank_rad: float = 0.0) -> float:
        """Stall speed in a level turn at ``bank_rad``: √(2 m g / (ρ S C_Lmax cos φ))."""
        cos_bank = math.cos(bank_rad)
        if cos_bank <= 0.0:
            raise ValueError(f"a level turn needs |bank| < pi/2, got {bank_rad!r}")
        return math.sqrt(
            2.0
            * self.mass_kg
            * self.g_m_s2
            / (self.air_density_kg_m3 * self.wing_area_m2 * self.cl_max * cos_bank)
        )

    def min_turn_radius_m(self, airspeed_m_s: float) -> float:
        """Smallest level-turn radius V²/(g tan φ) at ``airspeed_m_s`` within every limit.

        The usable bank is the smaller of the bank limit and the bank at which the load factor
        (1/cos φ), or the stall cap at this airspeed, is reached.
        """
        if airspeed_m_s <= 0.0:
            raise ValueError(f"airspeed_m_s must be > 0, got {airspeed_m_s!r}")
        lift_max = min(
            self.load_factor_max * self.mass_kg * self.g_m_s2,
            self.dynamic_pressure_pa(airspeed_m_s) * self.wing_area_m2 * self.cl_max,
        )
        weight = self.mass_kg * self.g_m_s2
        if lift_max <= weight:
            raise ValueError(f"cannot hold level flight at {airspeed_m_s} m/s (below stall)")
        bank = min(self.bank_max_rad, math.acos(weight / lift_max))
        return airspeed_m_s * airspeed_m_s / (self.g_m_s2 * math.tan(bank))
