"""Mission logic of the virtual leader: which point it aims at, and when the mission ends (pure).

The formation law flies the virtual leader towards one target point per control cycle; this
module says which. It owns everything about the mission that is not the law or the wire: the
current waypoint, its acceptance, the final formation loiter (:mod:`companion.loiter`), the time
limit and why the flight ends. It touches no socket, clock or MAVLink object, so the companion
(over UDP) and an in-process simulation fly the same mission logic and differ only in how the
aircraft are reached.

Interface (one :class:`Navigator` per flight; an in-process simulation drives it the same way)::

    params = NavigatorParams.for_law(law_params, goal_radius_m=30.0, time_limit_s=600.0)
    nav = navigator_from_items(items, home, params)   # or Navigator(target_path, params)
    target_m = nav.target_m(leader_pos_m)             # the target of the first cycle
    while not nav.done:
        leader_pos_m = <one law cycle towards target_m>   # the leader's position after it
        step = nav.update(leader_pos_m, flight_s)         # judge that cycle
        target_m = step.target_m                          # the next cycle's target
    nav.reason                                        # why it ended (an EndReason)

``flight_s`` is the flight time of the cycle just flown, in seconds from the first cycle (which
is at 0): the companion takes it from the autopilot's ``time_boot_ms``, a simulation from its
own clock. :meth:`Navigator.update` judges the position the law has just moved the leader to,
against the target that cycle flew towards:

- **waypoint** (every point but a final loiter's): accepted when the leader is within the
  waypoint's acceptance radius (:func:`acceptance_radii`); the next waypoint follows, and
  accepting the last one, when the plan ends in no loiter, is the goal (:attr:`EndReason.GOAL`);
- **loiter** (the last point of a plan ending in a loiter item): the target is the loiter carrot
  ahead of the leader; the circle is captured once the leader is within the goal radius of it,
  and a LOITER_TIME / LOITER_TURNS item ends its seconds or turns later
  (:attr:`EndReason.LOITER_FLOWN`); an unlimited loiter goes on;
- **time limit**: a flight time at or past ``time_limit_s`` ends the flight
  (:attr:`EndReason.TIME_LIMIT`) whatever the phase.

The plan comes either from the companion's download (:class:`~companion.services.mission.
TargetPath`, the waypoints in the law's ENU frame about home) or from plain mission items and a
home (:func:`navigator_from_items`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.geo import Home
from companion.law.params import LawParams, LeaderModel
from companion.loiter import LoiterOrbit, LoiterProgress
from companion.services.mission import TargetPath, mission_path
from mavwire.mission_items import MissionItem

__all__ = [
    "EndReason",
    "NavStep",
    "Navigator",
    "NavigatorParams",
    "acceptance_radii",
    "navigator_from_items",
]

WAYPOINT_TURN_MARGIN = 1.1
"""An intermediate waypoint's acceptance radius is at least this × the leader's turn radius."""


class EndReason(enum.Enum):
    """Why the mission is over."""

    GOAL = "goal reached"
    """The leader came within the goal radius of the last waypoint (a plan without a loiter)."""
    LOITER_FLOWN = "loiter flown"
    """A LOITER_TIME / LOITER_TURNS item has lasted its seconds or turns."""
    TIME_LIMIT = "time limit"
    """The flight time reached ``NavigatorParams.time_limit_s``."""


@dataclass(frozen=True, slots=True)
class NavigatorParams:
    """How the mission is judged.

    Attributes
    ----------
    goal_radius_m : float
        Acceptance radius of the last waypoint, and the tolerance within which the leader has
        captured a loiter circle.
    accept_radius_m : float or None
        One acceptance radius for every other waypoint (None: the item's own, else
        ``default_accept_radius_m``).
    default_accept_radius_m : float or None
        Radius of a waypoint whose item gives none (the autopilot's NAV_ACC_RAD); None takes
        ``goal_radius_m``.
    turn_radius_min_m : float
        Minimum turn radius of a fixed-wing leader, 0 for a leader that can close in on any
        point: no intermediate waypoint's radius is below 1.1 × this, since a fixed-wing leader
        cannot always reach a point inside its turning circle.
    time_limit_s : float or None
        Flight time that ends the flight (None: fly until the goal).
    """

    goal_radius_m: float = 30.0
    accept_radius_m: float | None = None
    default_accept_radius_m: float | None = None
    turn_radius_min_m: float = 0.0
    time_limit_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("goal_radius_m", "accept_radius_m", "default_accept_radius_m"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be >= 0 m, got {value!r}")
        if not (math.isfinite(self.turn_radius_min_m) and self.turn_radius_min_m >= 0.0):
            raise ValueError(f"turn_radius_min_m must be >= 0 m, got {self.turn_radius_min_m!r}")
        if self.time_limit_s is not None and not math.isfinite(self.time_limit_s):
            raise ValueError(f"time_limit_s must be finite, got {self.time_limit_s!r}")

    @classmethod
    def for_law(
        cls,
        law: LawParams,
        *,
        goal_radius_m: float,
        accept_radius_m: float | None = None,
        default_accept_radius_m: float | None = None,
        time_limit_s: float | None = None,
    ) -> NavigatorParams:
        """The parameters for a virtual leader flown by ``law`` (its turn radius if fixed-wing)."""
        leader = law.leader
        turn_m = leader.turn_radius_min_m if leader.model is LeaderModel.FIXED_WING else 0.0
        return cls(
            goal_radius_m=goal_radius_m,
            accept_radius_m=accept_radius_m,
            default_accept_radius_m=default_accept_radius_m,
            turn_radius_min_m=float(turn_m),
            time_limit_s=time_limit_s,
        )


def acceptance_radii(path: TargetPath, params: NavigatorParams) -> NDArray[np.float64]:
    """Acceptance radius of each waypoint of ``path``, shape (K,).

    ``params.accept_radius_m`` where set, else the item's own, else the default radius; never
    below 1.1 × the leader's minimum turn radius; the last point (the goal) takes the goal
    radius as given.
    """
    if params.accept_radius_m is not None:
        radii = np.full(len(path), params.accept_radius_m)
    else:
        fallback = params.default_accept_radius_m
        fallback = params.goal_radius_m if fallback is None else fallback
        radii = np.where(np.isnan(path.accept_radius_m), fallback, path.accept_radius_m)
    if params.turn_radius_min_m > 0.0:
        radii = np.maximum(radii, WAYPOINT_TURN_MARGIN * params.turn_radius_min_m)
    radii[-1] = params.goal_radius_m
    return radii


@dataclass(frozen=True, slots=True)
class NavStep:
    """What :meth:`Navigator.update` judged of the cycle just flown.

    Attributes
    ----------
    target_m : ndarray, [3]
        The next cycle's target, ENU metres about home (the waypoint, or the loiter carrot
        ahead of the leader).
    waypoint : int
        Index of the waypoint the next cycle flies to (it never decreases).
    reached : int or None
        The waypoint accepted in this cycle, if one was.
    distance_m : float
        The leader's distance from the waypoint of the cycle just flown (in the loiter, from
        the circle's centre).
    captured : bool
        The leader captured the loiter circle in this cycle.
    loiter : LoiterProgress or None
        The loiter's progress once the cycle flown was a loiter cycle.
    reason : EndReason or None
        Why the mission is over (goal or loiter before the time limit); None while it goes on.
    """

    target_m: NDArray[np.float64]
    waypoint: int
    reached: int | None
    distance_m: float
    captured: bool
    loiter: LoiterProgress | None
    reason: EndReason | None

    @property
    def done(self) -> bool:
        """True when the mission is over."""
        return self.reason is not None


class Navigator:
    """The mission logic of one flight (see the module docstring).

    Parameters
    ----------
    path : TargetPath
        Waypoints (ENU metres about home, at least one), the acceptance radius each item asks
        for (NaN where none), and the final loiter circle if the plan ends in one.
    params : NavigatorParams
        Radii and time limit.

    Attributes
    ----------
    points_m : ndarray, [K, 3]
        The waypoints.
    accept_radius_m : ndarray, [K]
        Acceptance radius of each (:func:`acceptance_radii`).
    orbit : LoiterOrbit or None
        The final loiter circle.
    waypoint : int
        Index of the waypoint being flown to.
    progress : LoiterProgress
        How far the loiter has come (unchanged before the loiter begins).
    reason : EndReason or None
        Why the mission is over, from the first :meth:`update` that judged it so (None while
        it goes on); :attr:`done` says whether it is.
    """

    def __init__(self, path: TargetPath, params: NavigatorParams) -> None:
        if len(path) == 0:
            raise ValueError("the plan has no waypoint to fly")
        self.params = params
        self.points_m = np.asarray(path.points_m, dtype=float)
        self._points = [tuple(p) for p in self.points_m.tolist()]  # for cheap distances
        self.accept_radius_m = acceptance_radii(path, params)
        self.orbit: LoiterOrbit | None = path.loiter
        self.waypoint = 0
        self.progress = LoiterProgress()
        self.reason: EndReason | None = None

    @property
    def done(self) -> bool:
        """True once an :meth:`update` judged the mission over."""
        return self.reason is not None

    @property
    def loiter_now(self) -> LoiterOrbit | None:
        """The loiter circle while the leader flies it (the last point of a loiter plan)."""
        return self.orbit if self.waypoint == len(self.points_m) - 1 else None

    def target_m(self, leader_pos_m: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
        """The target of a cycle that starts with the leader at ``leader_pos_m``."""
        orbit = self.loiter_now
        if orbit is not None:
            return orbit.carrot_m(leader_pos_m)
        return self.points_m[self.waypoint]

    def update(
        self, leader_pos_m: Sequence[float] | NDArray[np.float64], flight_s: float
    ) -> NavStep:
        """Judge the cycle that brought the leader to ``leader_pos_m`` at ``flight_s``.

        Parameters
        ----------
        leader_pos_m : array_like, [3]
            The virtual leader after the cycle, ENU metres about home.
        flight_s : float
            Flight time of the cycle, seconds from the first cycle.
        """
        pos = np.asarray(leader_pos_m, dtype=float)
        flown = self.waypoint
        reason = None
        reached = None
        captured = False
        loiter = None
        distance = math.dist(pos.tolist(), self._points[flown])
        orbit = self.loiter_now
        if orbit is not None:
            was_captured = self.progress.captured_s is not None
            self.progress = self.progress.update(orbit, pos, flight_s, self.params.goal_radius_m)
            captured = not was_captured and self.progress.captured_s is not None
            loiter = self.progress
            if self.progress.done(orbit, flight_s):
                reason = EndReason.LOITER_FLOWN
        elif distance <= self.accept_radius_m[flown]:
            reached = flown
            if flown == len(self.points_m) - 1:
                reason = EndReason.GOAL
            else:
                self.waypoint = flown + 1
        limit_s = self.params.time_limit_s
        if reason is None and limit_s is not None and flight_s >= limit_s:
            reason = EndReason.TIME_LIMIT
        if self.reason is None:
            self.reason = reason
        return NavStep(
            target_m=self.target_m(pos),
            waypoint=self.waypoint,
            reached=reached,
            distance_m=distance,
            captured=captured,
            loiter=loiter,
            reason=reason,
        )


def navigator_from_items(
    items: Iterable[MissionItem],
    home: Home,
    params: NavigatorParams,
    default_loiter_radius_m: float = math.nan,
) -> Navigator:
    """The navigator of a plan's mission items (e.g. a mission file's) and its home.

    The items are read exactly as the companion reads a downloaded mission
    (:func:`~companion.services.mission.mission_path`): NAV_WAYPOINT items in order, the first
    NAV_LOITER_* item ends the plan as its loiter circle (radius 0 takes
    ``default_loiter_radius_m``, the autopilot's NAV_LOITER_RAD), other commands skipped.

    Raises
    ------
    ValueError
        An item the companion would refuse, or a plan without a waypoint.
    """
    return Navigator(mission_path(list(items), home, default_loiter_radius_m), params)
