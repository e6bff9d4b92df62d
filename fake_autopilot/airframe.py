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

The aerodynamic force model lives here once, in :func:`force_model`: C_L = C_L0 + C_Lα α clipped
to ±C_Lmax (stall), then to the C_L that keeps |L| ≤ n_max m g (the load-factor limit acts as an
α limiter, so the drag is that of the C_L actually flown), L = q̄ S C_L and D = q̄ S (C_D0 + k C_L²).
It is written against a tiny math namespace (:class:`ScalarMath` for floats, :class:`ArrayMath`
for NumPy arrays, :class:`fake_autopilot.jit.CompiledMath` for floats in compiled code) whose
functions it binds once, and it reads the airframe through the flat tuple of
:func:`aero_constants`, so the per-call cost on plain floats is a handful of float operations.
The dynamics' compiled and batch paths, :func:`aerodynamic_forces_n` and the helpers below (lift
and drag at (V, α)) all use it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "AeroConstants",
    "Airframe",
    "ArrayMath",
    "ForceModel",
    "ScalarMath",
    "aero_constants",
    "aerodynamic_forces_n",
    "force_model",
    "math_for",
]


@dataclass(frozen=True, slots=True)
class Airframe:
    """Constants of one fixed-wing airframe (SI units; angles in radians).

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
        Thrust at thrust_frac = 1.
    bank_max_rad : float
        Bank limit; roll commands are clamped to ±bank_max_rad.
    load_factor_max : float
        Load-factor limit n_max: |L| ≤ n_max m g.
    airspeed_min_m_s, airspeed_cruise_m_s, airspeed_max_m_s : float
        Airspeed band and cruise (trim) airspeed used by the autopilot's own guidance.
    gamma_max_rad : float
        Flight-path-angle limit the guidance respects (|γ| ≤ gamma_max_rad).
    roll_tau_s, pitch_tau_s : float
        Time constants of the first-order inner attitude loops; 0 means ideal tracking.
    roll_rate_max_rad_s, pitch_rate_max_rad_s : float
        Rate limits of the inner attitude loops (used only when the matching tau is > 0).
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
    roll_tau_s: float = 0.15
    pitch_tau_s: float = 0.20
    roll_rate_max_rad_s: float = math.radians(120.0)
    pitch_rate_max_rad_s: float = math.radians(60.0)
    g_m_s2: float = 9.80665

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise TypeError(f"Airframe.{f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"Airframe.{f.name} must be finite, got {value!r}")
        positive = (
            "mass_kg",
            "wing_area_m2",
            "air_density_kg_m3",
            "cl_alpha_per_rad",
            "cl_max",
            "thrust_max_n",
            "airspeed_min_m_s",
            "roll_rate_max_rad_s",
            "pitch_rate_max_rad_s",
            "g_m_s2",
        )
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
        return aerodynamic_forces_n(self, airspeed_m_s, alpha_rad)[0]

    def drag_n(self, airspeed_m_s: float, alpha_rad: float) -> float:
        """Drag D at (V, α) with the stall and load-factor clamps (as the dynamics fly it)."""
        return aerodynamic_forces_n(self, airspeed_m_s, alpha_rad)[1]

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


# --------------------------------------------------------------------------- math namespaces
def _as_is(function: Callable[..., Any]) -> Callable[..., Any]:
    """The identity decorator: plain Python needs no compilation."""
    return function


def _uncompiled(_signature: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """``entry`` of a namespace that does not compile: the identity decorator, whatever the
    signature."""
    return _as_is


class ScalarMath:
    """The few operations the shared maths needs, for Python floats.

    ``inline`` marks a helper of the shared maths: here the identity, in the compiled namespace
    (:class:`fake_autopilot.jit.CompiledMath`) it makes the helper callable from compiled code.
    """

    inline = staticmethod(_as_is)
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    floor = staticmethod(math.floor)
    any = staticmethod(bool)

    @staticmethod
    def clip(x: float, lo: float, hi: float) -> float:
        return lo if x < lo else hi if x > hi else x

    @staticmethod
    def maximum(a: float, b: float) -> float:
        return a if a > b else b

    @staticmethod
    def where(cond: bool, a: Any, b: Any) -> Any:
        return a if cond else b


class ArrayMath:
    """The same operations for NumPy arrays (element-wise).

    ``inline`` and ``entry(signature)`` (the decorator of a function called from Python, given
    its compiled signature) are the identity: NumPy code runs as it is written.
    """

    inline = staticmethod(_as_is)
    entry = staticmethod(_uncompiled)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    floor = staticmethod(np.floor)
    maximum = staticmethod(np.maximum)
    where = staticmethod(np.where)
    any = staticmethod(np.any)

    @staticmethod
    def clip(x: Any, lo: Any, hi: Any) -> Any:
        # Two ufuncs cost less than np.clip's Python-level dispatch on small arrays.
        return np.minimum(np.maximum(x, lo), hi)


def math_for(value: Any) -> type[ScalarMath] | type[ArrayMath]:
    """The namespace for ``value``: :class:`ArrayMath` for an ndarray, else :class:`ScalarMath`."""
    return ArrayMath if isinstance(value, np.ndarray) else ScalarMath


AeroConstants = tuple[float, float, float, float, float, float, float]
"""(½ ρ S, C_L0, C_Lα, C_Lmax, n_max m g, C_D0, k): what :func:`force_model` reads."""

ForceModel = Callable[[AeroConstants, Any, Any], tuple[Any, Any]]
"""``forces(constants, airspeed_m_s, alpha_rad) -> (lift_n, drag_n)``, see :func:`force_model`."""


def aero_constants(airframe: Airframe) -> AeroConstants:
    """The airframe numbers the force model needs, as one flat tuple.

    The products are formed in the order the force model would form them, so reading them from
    here gives bit-identical forces.
    """
    af = airframe
    return (
        0.5 * af.air_density_kg_m3 * af.wing_area_m2,
        af.cl0,
        af.cl_alpha_per_rad,
        af.cl_max,
        af.load_factor_max * af.mass_kg * af.g_m_s2,
        af.cd0,
        af.cd_k,
    )


def force_model(xp: type[ScalarMath] | type[ArrayMath]) -> ForceModel:
    """The lift/drag model with ``xp``'s functions bound once (the one definition of the model).

    Parameters
    ----------
    xp : ScalarMath, ArrayMath or a subclass
        Math namespace of the values the returned function will be called with; the function is
        wrapped by its ``inline`` decorator.

    Returns
    -------
    ForceModel
        ``forces(constants, airspeed_m_s, alpha_rad)`` with ``constants`` from
        :func:`aero_constants`; returns (L, D) = (q̄ S C_L, q̄ S (C_D0 + k C_L²)) with the stall
        cap and the load-factor limit applied to C_L.
    """
    clip, maximum = xp.clip, xp.maximum

    @xp.inline
    def forces(constants: AeroConstants, airspeed_m_s: Any, alpha_rad: Any) -> tuple[Any, Any]:
        half_rho_s, cl0, cl_alpha, cl_max, lift_max, cd0, cd_k = constants
        qs = half_rho_s * airspeed_m_s * airspeed_m_s
        cl = clip(cl0 + cl_alpha * alpha_rad, -cl_max, cl_max)
        # Load-factor limit as an α limiter: the wing flies the C_L that gives |L| ≤ n_max m g.
        cl_load = lift_max / maximum(qs, 1e-12)
        cl = clip(cl, -cl_load, cl_load)
        return qs * cl, qs * (cd0 + cd_k * cl * cl)

    return forces


_FORCE_MODELS = {ScalarMath: force_model(ScalarMath), ArrayMath: force_model(ArrayMath)}


def aerodynamic_forces_n(
    airframe: Airframe, airspeed_m_s: Any, alpha_rad: Any, xp: Any = None
) -> tuple[Any, Any]:
    """Lift and drag (N) at airspeed V and angle of attack α, stall and load clamps applied.

    Parameters
    ----------
    airframe : Airframe
        The aircraft.
    airspeed_m_s, alpha_rad : float or ndarray
        V and α (α = θ − γ without wind).
    xp : ScalarMath or ArrayMath, optional
        Math namespace; chosen from ``airspeed_m_s`` when omitted.

    Returns
    -------
    (lift_n, drag_n)
        L = q̄ S C_L and D = q̄ S (C_D0 + k C_L²) with the C_L actually flown (:func:`force_model`).
    """
    if xp is None:
        xp = math_for(airspeed_m_s)
    forces = _FORCE_MODELS.get(xp) or force_model(xp)
    return forces(aero_constants(airframe), airspeed_m_s, alpha_rad)
