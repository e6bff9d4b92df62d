"""Errors of the reported position and velocity: white Gaussian noise plus a slow bias (pure).

Telemetry reports the true position and ground velocity plus these errors; the truth (the
dynamics, the collision judging, the truth log) never sees them. The parameter names follow
ArduPilot SITL's GPS simulation (``SIM_GPS1_NOISE``; the others are emulator extensions in its
style):

- ``SIM_GPS1_NOISE`` (:attr:`GpsNoiseParams.position_sigma_m`): standard deviation of the white
  position noise on each NED axis (ArduPilot uses it as an amplitude of its position noise);
- ``SIM_GPS1_VNOISE`` (:attr:`GpsNoiseParams.velocity_sigma_m_s`): the same for the velocity;
- ``SIM_GPS1_BIAS`` (:attr:`GpsNoiseParams.bias_sigma_m`): stationary standard deviation of a
  slowly wandering position bias, a first-order Gauss–Markov process on each axis;
- ``SIM_GPS1_BIAS_TC`` (:attr:`GpsNoiseParams.bias_tau_s`): its correlation time τ.

The bias follows ``β_{k+m} = a β_k + σ_β √(1 − a²) n`` with ``a = exp(−m dt/τ)`` over m physics
steps (exact for any m), starting in its stationary distribution; the white errors are drawn
afresh after every advance. Each aircraft draws from its own stream of ``(seed, aircraft index)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["GPS_STREAM", "GpsNoise", "GpsNoiseParams"]

FloatArray = NDArray[np.float64]

#: Sub-stream of an aircraft's seed sequence that its GPS errors draw from.
GPS_STREAM = 1


@dataclass(frozen=True, slots=True)
class GpsNoiseParams:
    """The errors of one aircraft's reported position and velocity; see the module docstring.

    Attributes
    ----------
    position_sigma_m : float
        White position noise σ per axis (``SIM_GPS1_NOISE``), ≥ 0.
    velocity_sigma_m_s : float
        White velocity noise σ per axis (``SIM_GPS1_VNOISE``), ≥ 0.
    bias_sigma_m : float
        Stationary σ of the position bias per axis (``SIM_GPS1_BIAS``), ≥ 0.
    bias_tau_s : float
        Correlation time of the bias (``SIM_GPS1_BIAS_TC``), > 0.
    seed : int
        Seed of the error streams (aircraft i draws from the stream of ``(seed, i)``).
    """

    position_sigma_m: float = 0.0
    velocity_sigma_m_s: float = 0.0
    bias_sigma_m: float = 0.0
    bias_tau_s: float = 60.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("position_sigma_m", "velocity_sigma_m_s", "bias_sigma_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise ValueError(
                    f"GpsNoiseParams.{name} must be a finite number >= 0, got {value!r}"
                )
        tau = self.bias_tau_s
        if not (isinstance(tau, int | float) and math.isfinite(tau) and tau > 0.0):
            raise ValueError(f"GpsNoiseParams.bias_tau_s must be > 0, got {tau!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"GpsNoiseParams.seed must be an int >= 0, got {self.seed!r}")

    @property
    def quiet(self) -> bool:
        """True when the reports are the truth (every σ is 0)."""
        return (
            self.position_sigma_m == 0.0
            and self.velocity_sigma_m_s == 0.0
            and (self.bias_sigma_m == 0.0)
        )


def _stream(seed: int, index: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, index, GPS_STREAM])))


class GpsNoise:
    """The reported-position and -velocity errors of N aircraft over fixed physics steps.

    Parameters
    ----------
    params : sequence of GpsNoiseParams
        One per aircraft.
    dt_s : float
        The physics step.
    """

    def __init__(self, params: Sequence[GpsNoiseParams], dt_s: float) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
        n = len(params)
        self.dt_s = float(dt_s)
        self._params = list(params)
        self._quiet = all(p.quiet for p in self._params)
        self._rngs = [_stream(p.seed, i) for i, p in enumerate(self._params)]
        self._bias_unit = np.array([rng.standard_normal(3) for rng in self._rngs]).reshape(n, 3)
        self.position_error_ned_m = np.zeros((n, 3))
        """Error (N, 3) added to each true position now."""
        self.velocity_error_ned_m_s = np.zeros((n, 3))
        """Error (N, 3) added to each true ground velocity now."""
        for i in range(n):
            self._draw(i, 0)

    @property
    def quiet(self) -> bool:
        """True when every aircraft reports the truth."""
        return self._quiet

    def params(self, index: int) -> GpsNoiseParams:
        """The noise parameters of aircraft ``index``."""
        return self._params[index]

    def set(self, index: int, params: GpsNoiseParams) -> None:
        """Use ``params`` for aircraft ``index`` from now on (a new seed restarts its stream)."""
        if params.seed != self._params[index].seed:
            self._rngs[index] = _stream(params.seed, index)
            self._bias_unit[index] = self._rngs[index].standard_normal(3)
        self._params[index] = params
        self._quiet = all(p.quiet for p in self._params)
        self.position_error_ned_m[index] = params.bias_sigma_m * self._bias_unit[index]
        self.velocity_error_ned_m_s[index] = 0.0

    def advance(self, n_steps: int) -> None:
        """Move the biases on by ``n_steps`` physics steps and draw new white errors."""
        for i, p in enumerate(self._params):
            if not p.quiet:
                self._draw(i, n_steps)

    def _draw(self, index: int, n_steps: int) -> None:
        p = self._params[index]
        if p.quiet:
            return
        rng = self._rngs[index]
        if n_steps > 0 and p.bias_sigma_m > 0.0:
            rate = n_steps * self.dt_s / p.bias_tau_s
            a, b = math.exp(-rate), math.sqrt(-math.expm1(-2.0 * rate))
            self._bias_unit[index] = a * self._bias_unit[index] + b * rng.standard_normal(3)
        white = rng.standard_normal(6)
        self.position_error_ned_m[index] = (
            p.bias_sigma_m * self._bias_unit[index] + p.position_sigma_m * white[:3]
        )
        self.velocity_error_ned_m_s[index] = p.velocity_sigma_m_s * white[3:]
