"""The air the aircraft fly in: a constant wind plus Dryden-like gusts, seeded (pure).

The parameters follow ArduPilot SITL's wind parameters (PX4's SITL sets its wind in the
simulator's world file instead, not through autopilot parameters):

- ``SIM_WIND_SPD`` (:attr:`WindParams.speed_m_s`): speed of the mean wind;
- ``SIM_WIND_DIR`` (:attr:`WindParams.from_rad`, degrees on the wire): the direction the wind
  comes FROM, clockwise from true north (a wind from 270° blows towards the east);
- ``SIM_WIND_DIR_Z`` (:attr:`WindParams.dir_z_rad`): elevation of the wind vector, positive
  when the air rises; the horizontal part is ``speed cos(dir_z)``, the vertical
  ``speed sin(dir_z)``;
- ``SIM_WIND_TURB`` (:attr:`WindParams.turbulence_m_s`): the gusts' standard deviation σ on
  each axis (ArduPilot uses it as the amplitude of its random wind variation);
- ``SIM_WIND_TURB_L`` (:attr:`WindParams.turbulence_length_m`, an emulator extension): the
  gusts' length scale L.

The mean wind in NED is ``w̄ = −speed (cos χ cos ζ, sin χ cos ζ, sin ζ)`` with χ the from-direction
and ζ the elevation (the minus sign turns "from" into "towards"; NED down is positive, so a rising
air mass has a negative down component).

Gusts: each NED axis carries a first-order (Dryden-like) shaping filter driven by white Gaussian
noise, the turbulence frozen in the air mass and crossed at the reference airspeed V (Taylor's
hypothesis; V is the airframe's cruise airspeed, so the gust sequence is a function of the seed
and the step count alone, whatever the aircraft does)::

    u̇ = −(V/L) u + σ √(2V/L) ξ(t)

Its autocorrelation is σ² exp(−V|τ|/L): e⁻¹ at the lag L/V. Over a physics step dt the filter is
discretised exactly, ``u_{k+1} = a u_k + σ √(1 − a²) n_k`` with ``a = exp(−V dt/L)`` and ``n_k``
standard normal, so the sequence has exactly the stationary variance σ² and the continuous
autocorrelation at every multiple of dt. The filter state starts in its stationary distribution.
The wind of step k (the one the aircraft flies in over [t_k, t_{k+1})) is the value at t_k.

Each aircraft has its own gust stream, seeded by ``(seed, aircraft index)``, so a fleet's streams
are independent and each one is the same whether the fleet has 2 aircraft or 20.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["WIND_STREAM", "WindField", "WindParams", "gust_coefficients", "mean_wind_ned_m_s"]

FloatArray = NDArray[np.float64]

#: Sub-stream of an aircraft's seed sequence that its gusts draw from.
WIND_STREAM = 0


@dataclass(frozen=True, slots=True)
class WindParams:
    """The wind one aircraft flies in (SI units, radians); see the module docstring.

    Attributes
    ----------
    speed_m_s : float
        Mean wind speed (``SIM_WIND_SPD``), ≥ 0.
    from_rad : float
        Direction the mean wind comes from, clockwise from north (``SIM_WIND_DIR``).
    dir_z_rad : float
        Elevation of the mean wind vector, positive when the air rises (``SIM_WIND_DIR_Z``),
        within ±π/2.
    turbulence_m_s : float
        Gust standard deviation σ on each axis (``SIM_WIND_TURB``), ≥ 0; 0: no gusts.
    turbulence_length_m : float
        Gust length scale L (``SIM_WIND_TURB_L``), > 0.
    seed : int
        Seed of the gust streams (aircraft i draws from the stream of ``(seed, i)``).
    """

    speed_m_s: float = 0.0
    from_rad: float = math.pi
    dir_z_rad: float = 0.0
    turbulence_m_s: float = 0.0
    turbulence_length_m: float = 100.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("speed_m_s", "from_rad", "dir_z_rad", "turbulence_m_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"WindParams.{name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"WindParams.{name} must be finite, got {value!r}")
        if self.speed_m_s < 0.0:
            raise ValueError(f"WindParams.speed_m_s must be >= 0, got {self.speed_m_s!r}")
        if self.turbulence_m_s < 0.0:
            raise ValueError(f"WindParams.turbulence_m_s must be >= 0, got {self.turbulence_m_s!r}")
        if abs(self.dir_z_rad) > 0.5 * math.pi:
            raise ValueError(f"WindParams.dir_z_rad must be within ±π/2, got {self.dir_z_rad!r}")
        length = self.turbulence_length_m
        if not (isinstance(length, int | float) and math.isfinite(length) and length > 0.0):
            raise ValueError(f"WindParams.turbulence_length_m must be > 0, got {length!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"WindParams.seed must be an int >= 0, got {self.seed!r}")

    @property
    def still(self) -> bool:
        """True when there is neither a mean wind nor gusts."""
        return self.speed_m_s == 0.0 and self.turbulence_m_s == 0.0


def mean_wind_ned_m_s(params: WindParams) -> tuple[float, float, float]:
    """The mean wind vector (NED, m/s) of ``params``: where the air moves, not where it comes
    from. Zero speed gives exactly (0.0, 0.0, 0.0)."""
    if params.speed_m_s == 0.0:
        return (0.0, 0.0, 0.0)
    horizontal = params.speed_m_s * math.cos(params.dir_z_rad)
    return (
        -horizontal * math.cos(params.from_rad),
        -horizontal * math.sin(params.from_rad),
        -params.speed_m_s * math.sin(params.dir_z_rad),
    )


def gust_coefficients(length_m: float, airspeed_m_s: float, dt_s: float) -> tuple[float, float]:
    """(a, b) of the exact discretisation ``z_{k+1} = a z_k + b n_k`` of the unit-variance
    first-order filter with time constant L/V over a step ``dt_s``: a = exp(−V dt/L),
    b = √(1 − a²) (formed as √(−expm1(−2V dt/L)) so a short step keeps its digits)."""
    rate = airspeed_m_s * dt_s / length_m
    return math.exp(-rate), math.sqrt(-math.expm1(-2.0 * rate))


def _stream(seed: int, index: int, stream: int) -> np.random.Generator:
    """The generator of aircraft ``index``'s sub-stream ``stream`` of ``seed``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, index, stream])))


class WindField:
    """The wind of N aircraft over fixed physics steps: mean wind plus each one's gust filter.

    Parameters
    ----------
    params : sequence of WindParams
        One per aircraft.
    airspeeds_m_s : sequence of float
        Reference airspeed V of each aircraft's gust filter (its cruise airspeed), > 0.
    dt_s : float
        The physics step the filters are discretised for.
    """

    def __init__(
        self, params: Sequence[WindParams], airspeeds_m_s: Sequence[float], dt_s: float
    ) -> None:
        n = len(params)
        if len(airspeeds_m_s) != n:
            raise ValueError(f"{n} wind parameter sets need as many airspeeds")
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
        self.dt_s = float(dt_s)
        self._params: list[WindParams] = []
        self._rngs: list[np.random.Generator] = []
        self._mean = np.zeros((n, 3))
        self._sigma = np.zeros(n)
        self._a = np.zeros(n)
        self._b = np.zeros(n)
        self._z = np.zeros((n, 3))
        self._now = np.zeros((n, 3))
        for i, (p, v) in enumerate(zip(params, airspeeds_m_s, strict=True)):
            self._params.append(p)
            self._rngs.append(_stream(p.seed, i, WIND_STREAM))
            self._z[i] = self._rngs[i].standard_normal(3)
            self._configure(i, p, v)
        self._still = all(p.still for p in self._params)

    @property
    def n_aircraft(self) -> int:
        """Number of aircraft N."""
        return len(self._params)

    @property
    def still(self) -> bool:
        """True when every aircraft flies in still air (no mean wind, no gusts)."""
        return self._still

    def params(self, index: int) -> WindParams:
        """The wind parameters of aircraft ``index``."""
        return self._params[index]

    @property
    def now_ned_m_s(self) -> FloatArray:
        """The wind (N, 3) (NED, m/s) at the current time, the one the next step flies in."""
        return self._now

    def set(self, index: int, params: WindParams, airspeed_m_s: float) -> None:
        """Fly aircraft ``index`` in ``params`` (reference airspeed ``airspeed_m_s``) from now on.

        The gust filter keeps its state, so a new σ or L takes effect smoothly; a new seed
        starts the aircraft's stream afresh.
        """
        if params.seed != self._params[index].seed:
            self._rngs[index] = _stream(params.seed, index, WIND_STREAM)
            self._z[index] = self._rngs[index].standard_normal(3)
        self._params[index] = params
        self._still = all(p.still for p in self._params)
        self._configure(index, params, airspeed_m_s)

    def _configure(self, index: int, params: WindParams, airspeed_m_s: float) -> None:
        if not (math.isfinite(airspeed_m_s) and airspeed_m_s > 0.0):
            raise ValueError(f"the gusts' reference airspeed must be > 0, got {airspeed_m_s!r}")
        self._mean[index] = mean_wind_ned_m_s(params)
        self._sigma[index] = params.turbulence_m_s
        a, b = gust_coefficients(params.turbulence_length_m, airspeed_m_s, self.dt_s)
        self._a[index], self._b[index] = a, b
        self._now[index] = self._mean[index] + params.turbulence_m_s * self._z[index]

    def advance(self, out: FloatArray) -> None:
        """Fill ``out`` (n_steps, N, 3) with the wind of each of the next steps, then advance
        the filters by those steps (:attr:`now_ned_m_s` is then the wind after them)."""
        n_steps = out.shape[0]
        out[:] = self._mean
        gusty = np.flatnonzero(self._sigma > 0.0)
        if gusty.size == 0:
            return
        noise = np.stack(
            [self._rngs[i].standard_normal((n_steps, 3)) for i in gusty.tolist()], axis=1
        )
        sigma = self._sigma[gusty, None]
        a = self._a[gusty, None]
        b = self._b[gusty, None]
        z = self._z[gusty]
        for k in range(n_steps):
            out[k, gusty] += sigma * z
            z = a * z + b * noise[k]
        self._z[gusty] = z
        self._now[gusty] = self._mean[gusty] + sigma * z
