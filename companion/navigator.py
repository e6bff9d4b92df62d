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

With ``NavigatorParams.plan_inflation_m`` set, the navigator flies a route planned round the
known obstacles (:mod:`companion.planner`) instead of straight at each waypoint: pass the
obstacles and the leader's start position at construction (``Navigator(path, params,
obstacles, start_m)``), and :meth:`Navigator.replan` when the map changes. The points planned
between waypoints are passed, not accepted (see :class:`Navigator`); the waypoints keep the
rules above.

The plan comes either from the companion's download (:class:`~companion.services.mission.
TargetPath`, the waypoints in the law's ENU frame about home) or from plain mission items and a
home (:func:`navigator_from_items`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from companion.geo import Home
from companion.law.obstacles import Obstacle
from companion.law.params import LawParams, LeaderModel
from companion.loiter import LoiterOrbit, LoiterProgress
from companion.planner import PlannedRoute, plan_route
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
    plan_inflation_m : float or None
        Plan the leader's route round the obstacles (:mod:`companion.planner`), keeping this
        far from every obstacle wall (the formation's need, :func:`~companion.planner.
        plan_inflations_m`); None flies straight at each waypoint.
    plan_split_inflation_m : float or None
        One aircraft's inflation, planned with when the formation's leaves no passage (the
        route is then ``split``); None: no such fallback.
    """

    goal_radius_m: float = 30.0
    accept_radius_m: float | None = None
    default_accept_radius_m: float | None = None
    turn_radius_min_m: float = 0.0
    time_limit_s: float | None = None
    plan_inflation_m: float | None = None
    plan_split_inflation_m: float | None = None

    def __post_init__(self) -> None:
        for name in (
            "goal_radius_m",
            "accept_radius_m",
            "default_accept_radius_m",
            "plan_inflation_m",
            "plan_split_inflation_m",
        ):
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
        plan_inflation_m: float | None = None,
        plan_split_inflation_m: float | None = None,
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
            plan_inflation_m=plan_inflation_m,
            plan_split_inflation_m=plan_split_inflation_m,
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


class NavStep(NamedTuple):
    """What :meth:`Navigator.update` judged of the cycle just flown (a named tuple: one is
    built every control cycle).

    Attributes
    ----------
    target_m : ndarray, [3]
        The next cycle's target, ENU metres about home (the route point, or the loiter carrot
        ahead of the leader).
    waypoint : int
        Index of the mission waypoint the next cycle flies towards (it never decreases); with a
        planned route, the waypoint whose leg the target point belongs to.
    reached : int or None
        The mission waypoint accepted in this cycle, if one was (a planned point between
        waypoints is no waypoint).
    distance_m : float
        The leader's distance from the point of the cycle just flown (in the loiter, from
        the circle's centre).
    captured : bool
        The leader captured the loiter circle in this cycle.
    loiter : LoiterProgress or None
        The loiter's progress once the cycle flown was a loiter cycle.
    reason : EndReason or None
        Why the mission is over (goal or loiter before the time limit); None while it goes on.
    route_point : int
        Index in :attr:`Navigator.route_m` of the next cycle's point (the waypoint's index when
        the route is not planned).
    """

    target_m: NDArray[np.float64]
    waypoint: int
    reached: int | None
    distance_m: float
    captured: bool
    loiter: LoiterProgress | None
    reason: EndReason | None
    route_point: int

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
        Radii, time limit, and whether to plan the route (``plan_inflation_m``).
    obstacles : sequence of Obstacle
        The known obstacles (the fence's cylinders), planned round when
        ``params.plan_inflation_m`` is set; ignored otherwise.
    start_m : array_like, [3], or None
        The leader's position the route is planned from (needed when planning).

    The route. Without planning it is the waypoints themselves. With planning
    (:func:`companion.planner.plan_route`) it is the planned polyline: the points the planner
    puts between waypoints are flown like waypoints, but one counts as passed when the leader
    crosses the line through it that bisects the route's corner there (so a fixed-wing leader
    never cuts the corner towards the obstacle it goes round, and never orbits a point inside
    its turning circle); they are never the goal, never a ``reached`` waypoint, and each keeps
    the index of the mission waypoint it leads to. A plan ending in a loiter is planned up to
    the waypoint before the loiter; the way to the loiter circle is the loiter carrot's, as
    without planning.

    Raises
    ------
    ValueError
        An empty plan, or planning without ``start_m``.
    NoSafePath
        The planner finds no route (:func:`companion.planner.plan_route`).

    Attributes
    ----------
    points_m : ndarray, [K, 3]
        The mission's waypoints.
    accept_radius_m : ndarray, [K]
        Acceptance radius of each (:func:`acceptance_radii`).
    orbit : LoiterOrbit or None
        The final loiter circle.
    route : PlannedRoute or None
        The planned route (None without planning).
    route_m : ndarray, [R, 3]
        The points flown in order (the waypoints without planning).
    route_leg : ndarray of int, [R]
        Index of the mission waypoint each route point leads to.
    waypoint : int
        Index of the mission waypoint being flown to.
    route_point : int
        Index of the route point being flown to.
    progress : LoiterProgress
        How far the loiter has come (unchanged before the loiter begins).
    reason : EndReason or None
        Why the mission is over, from the first :meth:`update` that judged it so (None while
        it goes on); :attr:`done` says whether it is.
    """

    def __init__(
        self,
        path: TargetPath,
        params: NavigatorParams,
        obstacles: Sequence[Obstacle] = (),
        start_m: Sequence[float] | NDArray[np.float64] | None = None,
    ) -> None:
        if len(path) == 0:
            raise ValueError("the plan has no waypoint to fly")
        self.params = params
        self.points_m = np.asarray(path.points_m, dtype=float)
        self.accept_radius_m = acceptance_radii(path, params)
        self.orbit: LoiterOrbit | None = path.loiter
        self.waypoint = 0
        self.progress = LoiterProgress()
        self.reason: EndReason | None = None
        self.route: PlannedRoute | None = None
        self.route_m = self.points_m
        self.route_leg = np.arange(len(self.points_m))
        self.route_point = 0
        self._is_waypoint = np.ones(len(self.points_m), dtype=bool)
        self._pass_normal = np.zeros((len(self.points_m), 2))
        if params.plan_inflation_m is not None:
            if start_m is None:
                raise ValueError("planning the route needs the leader's start position")
            self._plan(obstacles, np.asarray(start_m, dtype=float))

    @property
    def done(self) -> bool:
        """True once an :meth:`update` judged the mission over."""
        return self.reason is not None

    @property
    def split(self) -> bool:
        """The planned route is one aircraft's: the formation passes in file."""
        return self.route is not None and self.route.split

    @property
    def loiter_now(self) -> LoiterOrbit | None:
        """The loiter circle while the leader flies it (the last point of a loiter plan)."""
        return self.orbit if self.waypoint == len(self.points_m) - 1 else None

    def replan(
        self,
        obstacles: Sequence[Obstacle],
        leader_pos_m: Sequence[float] | NDArray[np.float64],
    ) -> PlannedRoute | None:
        """Plan the rest of the mission again for a changed map, from ``leader_pos_m``.

        The waypoints not yet reached are planned round ``obstacles`` and the route restarts
        at the new route's first point. Returns the new route (None when nothing is left to
        plan: the loiter or the end). The navigator is unchanged when this raises.

        Raises
        ------
        ValueError
            The navigator does not plan (``params.plan_inflation_m`` is None).
        NoSafePath
            No route from the leader's position (:func:`companion.planner.plan_route`).
        """
        if self.params.plan_inflation_m is None:
            raise ValueError("this navigator does not plan (plan_inflation_m is None)")
        if self.done or self.loiter_now is not None:
            return None
        return self._plan(obstacles, np.asarray(leader_pos_m, dtype=float), self.waypoint)

    def _plan(
        self, obstacles: Sequence[Obstacle], start_m: NDArray[np.float64], first: int = 0
    ) -> PlannedRoute | None:
        """Plan from ``start_m`` through the waypoints from ``first`` on (class docstring).

        None, and the route unchanged, when only the loiter is left.
        """
        planned = len(self.points_m) - (1 if self.orbit is not None else 0)
        if first >= planned:
            return None
        assert self.params.plan_inflation_m is not None
        route = plan_route(
            start_m,
            self.points_m[first:planned],
            obstacles,
            self.params.plan_inflation_m,
            split_inflation_m=self.params.plan_split_inflation_m,
        )
        points, legs, is_waypoint = route.points_m, route.leg + first, route.is_waypoint
        if self.orbit is not None:
            points = np.vstack([points, self.points_m[-1]])
            legs = np.append(legs, len(self.points_m) - 1)
            is_waypoint = np.append(is_waypoint, True)
        self.route, self.route_m, self.route_leg = route, points, legs
        self._is_waypoint = is_waypoint
        self._pass_normal = _corner_bisectors(start_m, points)
        self.route_point = 0
        self.waypoint = int(legs[0])
        return route

    def target_m(self, leader_pos_m: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
        """The target of a cycle that starts with the leader at ``leader_pos_m``."""
        orbit = self.loiter_now
        if orbit is not None:
            return orbit.carrot_m(leader_pos_m)
        return self.route_m[self.route_point]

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
        k = self.route_point
        flown = self.waypoint
        reason = None
        reached = None
        captured = False
        loiter = None
        point = self.route_m[k]
        distance = math.dist(pos.tolist(), point.tolist())
        orbit = self.loiter_now
        if orbit is not None:
            was_captured = self.progress.captured_s is not None
            self.progress = self.progress.update(orbit, pos, flight_s, self.params.goal_radius_m)
            captured = not was_captured and self.progress.captured_s is not None
            loiter = self.progress
            if self.progress.done(orbit, flight_s):
                reason = EndReason.LOITER_FLOWN
        elif self._is_waypoint[k]:
            if distance <= self.accept_radius_m[flown]:
                reached = flown
                if flown == len(self.points_m) - 1:
                    reason = EndReason.GOAL
                else:
                    self._advance()
        elif float(np.dot(pos[:2] - point[:2], self._pass_normal[k])) >= 0.0:
            self._advance()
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
            route_point=self.route_point,
        )

    def _advance(self) -> None:
        """Fly to the next route point."""
        self.route_point += 1
        self.waypoint = int(self.route_leg[self.route_point])


def _corner_bisectors(
    start_m: NDArray[np.float64], points_m: NDArray[np.float64]
) -> NDArray[np.float64]:
    """[R, 2] Unit horizontal normal of the line bisecting the route's corner at each point.

    A leader is past point k once (p − P_k)·n_k ≥ 0, with n_k along the sum of the unit
    directions of the segments into and out of P_k (into it alone at the last point).
    """
    chain = np.vstack([start_m[None, :2], points_m[:, :2]])
    steps = np.diff(chain, axis=0)
    lengths = np.linalg.norm(steps, axis=1, keepdims=True)
    units = np.divide(steps, lengths, out=np.zeros_like(steps), where=lengths > 0.0)
    normals = units.copy()
    normals[:-1] += units[1:]
    norms = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, norms, out=np.zeros_like(normals), where=norms > 0.0)


def navigator_from_items(
    items: Iterable[MissionItem],
    home: Home,
    params: NavigatorParams,
    default_loiter_radius_m: float = math.nan,
    *,
    obstacles: Sequence[Obstacle] = (),
    start_m: Sequence[float] | NDArray[np.float64] | None = None,
) -> Navigator:
    """The navigator of a plan's mission items (e.g. a mission file's) and its home.

    The items are read exactly as the companion reads a downloaded mission
    (:func:`~companion.services.mission.mission_path`): NAV_WAYPOINT items in order, the first
    NAV_LOITER_* item ends the plan as its loiter circle (radius 0 takes
    ``default_loiter_radius_m``, the autopilot's NAV_LOITER_RAD), other commands skipped.
    ``obstacles`` and ``start_m`` are the :class:`Navigator`'s (used when ``params`` plans).

    Raises
    ------
    ValueError
        An item the companion would refuse, or a plan without a waypoint (or planning without
        ``start_m``).
    NoSafePath
        No route round the obstacles (when ``params`` plans).
    """
    path = mission_path(list(items), home, default_loiter_radius_m)
    return Navigator(path, params, obstacles, start_m)
