"""The reference airframe: the physical numbers of the project's default fixed wing, once.

Both ends of the link describe the same aircraft: the emulator flies it (its parameter table
publishes these numbers by default) and the companion reads them back from the parameters, or
falls back to them when a parameter is missing. Each side subclasses :class:`ReferenceAirframe`
to add what only it needs (the emulator's inner-loop lags, the law's barrier tuning), so the
shared numbers have one definition (docs/architecture.md, "Default airframe").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["POSITIVE_FIELDS", "ReferenceAirframe"]


@dataclass(frozen=True, slots=True)
class ReferenceAirframe:
    """Physical constants and flight envelope of the reference fixed wing (SI; angles in rad).

    Attributes
    ----------
    mass_kg : float
        Aircraft mass.
    wing_area_m2 : float
        Reference wing area S.
    air_density_kg_m3 : float
        Air density ρ (constant: no altitude model).
    cl0 : float
        Lift coefficient at zero angle of attack.
    cl_alpha_per_rad : float
        Lift-curve slope C_Lα.
    cl_max : float
        Stall cap: |C_L| never exceeds it.
    cd0 : float
        Zero-lift drag coefficient of the polar C_D = C_D0 + k C_L².
    cd_k : float
        Induced-drag factor k of the polar.
    thrust_max_n : float
        Thrust at full throttle.
    bank_max_rad : float
        Bank limit.
    load_factor_max : float
        Load-factor limit n_max: |L| ≤ n_max m g.
    airspeed_min_m_s, airspeed_cruise_m_s, airspeed_max_m_s : float
        Airspeed band and cruise (trim) airspeed.
    gamma_max_rad : float
        Flight-path-angle limit (|γ| ≤ gamma_max_rad).
    g_m_s2 : float
        Gravitational acceleration.
    """

    mass_kg: float = 3.0
    wing_area_m2: float = 0.40
    air_density_kg_m3: float = 1.225
    cl0: float = 0.20
    cl_alpha_per_rad: float = 5.0
    cl_max: float = 1.0
    cd0: float = 0.030
    cd_k: float = 0.050
    thrust_max_n: float = 15.0
    bank_max_rad: float = math.radians(45.0)
    load_factor_max: float = 2.5
    airspeed_min_m_s: float = 14.0
    airspeed_cruise_m_s: float = 18.0
    airspeed_max_m_s: float = 24.0
    gamma_max_rad: float = math.radians(25.0)
    g_m_s2: float = 9.80665


POSITIVE_FIELDS = (
    "mass_kg",
    "wing_area_m2",
    "air_density_kg_m3",
    "cl_alpha_per_rad",
    "cl_max",
    "thrust_max_n",
    "airspeed_min_m_s",
    "g_m_s2",
)
"""Fields of :class:`ReferenceAirframe` that only make sense above zero (every extension checks
them; the angle and load-factor limits each side bounds in its own way)."""
