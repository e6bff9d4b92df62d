"""Formation loiter: where the virtual leader aims while the plan ends in a loiter circle (pure).

A fixed-wing formation cannot hold a point: a plan that ends in NAV_LOITER_UNLIM, _TIME, _TURNS or
_TO_ALT asks every aircraft to circle the item's position at the item's radius, clockwise when the
MAVLink radius is positive. The companion flies that as a formation: the virtual leader pursues a
carrot that runs around the circle ahead of it, and the followers keep their sphere around the
leader, so the formation's centre orbits the loiter point.

Carrot geometry (ENU, in the horizontal plane): with the leader at polar angle θ about the centre,
the carrot sits at θ + s·λ (s = +1 counter-clockwise, −1 clockwise; λ the lead angle) on a circle
of radius R / cos λ. A leader flying straight at it is tangent to the circle of radius R exactly
when it is on that circle; aiming at a point on the circle itself would settle on the smaller
circle R cos λ. The carrot keeps the loiter item's altitude.

:class:`LoiterProgress` says when a loiter that ends is over: the orbit counts as captured once the
leader is within a tolerance of the circle; a LOITER_TIME item then lasts its ``param1`` seconds
and a LOITER_TURNS item its ``param1`` turns (the angle swept about the centre in the orbit's
direction), as PX4 counts them from reaching the loiter. UNLIM and TO_ALT loiters never end by
themselves: the time limit or a signal ends the flight.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["DEFAULT_LEAD_RAD", "LoiterEnd", "LoiterOrbit", "LoiterProgress"]

DEFAULT_LEAD_RAD = 0.6
"""Lead angle λ of the carrot ahead of the leader (rad): about 34°, a gentle pursuit."""

_TWO_PI = 2.0 * math.pi


class LoiterEnd(enum.Enum):
    """What ends the loiter (the item's MAV_CMD)."""

    UNLIMITED = "unlimited"
    """NAV_LOITER_UNLIM and NAV_LOITER_TO_ALT: until the time limit or a signal."""
    TIME = "time"
    """NAV_LOITER_TIME: ``amount`` seconds after the capture."""
    TURNS = "turns"
    """NAV_LOITER_TURNS: ``amount`` turns after the capture."""


@dataclass(frozen=True, slots=True)
class LoiterOrbit:
    """The loiter circle the formation flies.

    Attributes
    ----------
    center_m : tuple of 3 float
        Centre, ENU metres about home (its up component is the loiter altitude).
    radius_m : float
        Orbit radius R of the formation's centre, > 0.
    clockwise : bool
        Seen from above (MAVLink: a positive loiter radius).
    end : LoiterEnd
        What ends the loiter.
    amount : float
        Seconds (TIME) or turns (TURNS) after the capture; 0 for UNLIMITED.
    lead_rad : float
        Lead angle λ of the carrot, in (0, π/2).
    """

    center_m: tuple[float, float, float]
    radius_m: float
    clockwise: bool
    end: LoiterEnd
    amount: float = 0.0
    lead_rad: float = DEFAULT_LEAD_RAD

    def __post_init__(self) -> None:
        if len(self.center_m) != 3 or not all(math.isfinite(c) for c in self.center_m):
            raise ValueError(f"loiter centre must be 3 finite numbers, got {self.center_m!r}")
        if not (math.isfinite(self.radius_m) and self.radius_m > 0.0):
            raise ValueError(f"loiter radius must be > 0 m, got {self.radius_m!r}")
        if not (math.isfinite(self.amount) and self.amount >= 0.0):
            raise ValueError(f"loiter {self.end.value} must be >= 0, got {self.amount!r}")
        if not (0.0 < self.lead_rad < 0.5 * math.pi):
            raise ValueError(f"lead angle must be in (0, pi/2) rad, got {self.lead_rad!r}")

    @property
    def direction(self) -> float:
        """+1 counter-clockwise, −1 clockwise (the sign of the polar angle's rate in ENU)."""
        return -1.0 if self.clockwise else 1.0

    def polar_angle_rad(self, pos_m: Sequence[float] | NDArray[np.float64]) -> float:
        """Polar angle of ``pos_m`` about the centre (ENU: from east, counter-clockwise)."""
        return math.atan2(float(pos_m[1]) - self.center_m[1], float(pos_m[0]) - self.center_m[0])

    def radial_error_m(self, pos_m: Sequence[float] | NDArray[np.float64]) -> float:
        """Horizontal distance from the centre minus R (positive outside the circle)."""
        east = float(pos_m[0]) - self.center_m[0]
        north = float(pos_m[1]) - self.center_m[1]
        return math.hypot(east, north) - self.radius_m

    def carrot_m(self, leader_pos_m: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
        """The virtual leader's target for a leader at ``leader_pos_m`` (module docstring)."""
        angle = self.polar_angle_rad(leader_pos_m) + self.direction * self.lead_rad
        reach = self.radius_m / math.cos(self.lead_rad)
        cx, cy, cz = self.center_m
        return np.array([cx + reach * math.cos(angle), cy + reach * math.sin(angle), cz])


@dataclass(frozen=True, slots=True)
class LoiterProgress:
    """How far the loiter has come (immutable; :meth:`update` returns the next value).

    Attributes
    ----------
    captured_s : float or None
        Flight time at which the leader first came within the capture tolerance of the circle.
    swept_rad : float
        Angle swept about the centre in the orbit's direction since the capture (backwards
        motion counts negative).
    angle_rad : float
        The leader's polar angle at the last update.
    """

    captured_s: float | None = None
    swept_rad: float = 0.0
    angle_rad: float = 0.0

    @property
    def turns(self) -> float:
        """Turns flown since the capture."""
        return self.swept_rad / _TWO_PI

    def update(
        self,
        orbit: LoiterOrbit,
        leader_pos_m: Sequence[float] | NDArray[np.float64],
        flight_s: float,
        capture_tolerance_m: float,
    ) -> LoiterProgress:
        """The progress after the leader moved to ``leader_pos_m`` at ``flight_s``."""
        angle = orbit.polar_angle_rad(leader_pos_m)
        if self.captured_s is None:
            if abs(orbit.radial_error_m(leader_pos_m)) > capture_tolerance_m:
                return self
            return LoiterProgress(captured_s=flight_s, swept_rad=0.0, angle_rad=angle)
        step = math.remainder(angle - self.angle_rad, _TWO_PI)
        return LoiterProgress(
            captured_s=self.captured_s,
            swept_rad=self.swept_rad + orbit.direction * step,
            angle_rad=angle,
        )

    def done(self, orbit: LoiterOrbit, flight_s: float) -> bool:
        """True once a TIME or TURNS loiter has lasted its amount (never for UNLIMITED)."""
        if self.captured_s is None or orbit.end is LoiterEnd.UNLIMITED:
            return False
        if orbit.end is LoiterEnd.TIME:
            return flight_s - self.captured_s >= orbit.amount
        return self.turns >= orbit.amount
