"""The virtual leader's route round the known obstacles (pure).

The rotational fields of the law are local: where the safety regions of several obstacles meet
(a wall, a U-shaped dead end, a close pair) the formation can fly into a pocket it cannot turn
out of. The map is known before the flight (the geofence download), so the virtual leader's
path is planned once, globally, round obstacles inflated by what the formation needs, and the
law only has to keep the formation about a leader that never heads into a dead end.

Method: a visibility graph searched by A*, in the horizontal plane of the law's ENU frame.

- Each obstacle (a vertical :class:`~companion.law.obstacles.Obstacle` cylinder) whose height
  band, widened by a vertical margin, meets the altitudes of the route is a disc of radius
  ``r + inflation_m``; the others are flown over (or under) and ignored.
- The graph's nodes are the start, the waypoints, and the vertices of a regular polygon
  circumscribed about each disc (its edges touch the disc and lie outside it); a vertex inside
  another disc is no node. Two nodes are joined when the segment between them meets no disc.
  Discs that overlap leave no edge between them, so a chain of obstacles acts as one wall and a
  U as one solid U: the search never sees a way into its pocket that leads out.
- Each leg (start → waypoint 0 → waypoint 1 …) is the shortest path of that graph (A* with the
  straight-line distance as the heuristic); altitudes are interpolated along each leg.

Since every segment of the route stays outside every inflated disc, a leader that flies the
polyline keeps ``inflation_m`` of clearance from every obstacle wall. At a node the route turns by
at most 360°/``sides`` round the node's own disc (both segments clear a disc whose polygon the
node is a vertex of), so a fixed-wing leader that passes each intermediate point before turning
(:class:`companion.navigator.Navigator` does) overshoots corners outwards, away from that disc.

Split. When the formation's inflation closes every passage (the start inside a ring of
obstacles whose only gap is narrower than the formation), the route is planned again with one
aircraft's inflation (``split_inflation_m``: the safety distance and a turn margin) and marked
``split``. The leader then flies through the gap, and the followers, still drawn to their
slots about it, meet the obstacles one by one: each one's own avoidance field (the law's
rotational field, and the per-aircraft safety layer) takes it round or through on its own,
in file where only one aircraft fits, and the formation re-forms once the gap is behind. The
route is the one-aircraft route; how the followers keep clear in the gap is not this module's.

Bad input is a :class:`NoSafePath` naming the point or the leg and the obstacle: the start or a
waypoint inside an inflated obstacle, or a waypoint no passage reaches even for one aircraft.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.law.formation import equilibrium_radius_m
from companion.law.obstacles import Obstacle
from companion.law.params import LawParams

__all__ = [
    "NoSafePath",
    "PlannedRoute",
    "plan_inflations_m",
    "plan_route",
]

FloatArray = NDArray[np.float64]

PLAN_MARGIN_M = 10.0
"""Margin added to the formation's and to one aircraft's inflation (:func:`plan_inflations_m`)."""

_REL_TOL = 1e-9
"""Relative tolerance of the disc tests: a polygon edge touches its disc, and must count as out."""


class NoSafePath(ValueError):
    """No route keeps the inflated obstacles clear; the message names the point or leg and why."""


@dataclass(frozen=True, slots=True)
class PlannedRoute:
    """A planned route, ENU metres about home.

    Attributes
    ----------
    start_m : ndarray, [3]
        Where the route begins (the leader's position when it was planned).
    points_m : ndarray, [P, 3]
        The points flown after the start, in order; the last one is the last waypoint.
    leg : ndarray of int, [P]
        Index (among the waypoints given to :func:`plan_route`) of the waypoint each point leads
        to: the planned points before waypoint k and waypoint k itself carry k.
    split : bool
        True when only one aircraft's inflation leaves a passage: the formation passes in file.
    inflation_m : float
        The inflation the route keeps clear of (the formation's, or one aircraft's if split).
    obstacles : tuple of int
        Indices of the obstacles planned round (those whose height band meets the route's).
    """

    start_m: FloatArray
    points_m: FloatArray
    leg: NDArray[np.int64]
    split: bool
    inflation_m: float
    obstacles: tuple[int, ...]

    @property
    def vertices_m(self) -> FloatArray:
        """The start followed by the points, [P + 1, 3]: the polyline flown."""
        return np.vstack([self.start_m, self.points_m])

    @property
    def is_waypoint(self) -> NDArray[np.bool_]:
        """[P] True where the point is a waypoint itself, False for the planned points between."""
        last_of_leg = np.ones(len(self.leg), dtype=bool)
        last_of_leg[:-1] = self.leg[1:] != self.leg[:-1]
        return last_of_leg

    @property
    def length_m(self) -> float:
        """Horizontal length of the polyline."""
        steps = np.diff(self.vertices_m[:, :2], axis=0)
        return float(np.linalg.norm(steps, axis=1).sum())


def plan_inflations_m(
    law: LawParams, n_aircraft: int, margin_m: float = PLAN_MARGIN_M
) -> tuple[float, float]:
    """The formation's and one aircraft's inflation for :func:`plan_route`.

    The formation needs its radius R* (Eq. 6 + Eq. 8 equilibrium, every follower is about that
    far from the leader) plus the safety distance d_s of the law; one aircraft needs d_s. Both
    get ``margin_m`` for the followers' lag and the leader's overshoot at a turn.
    """
    if not (math.isfinite(margin_m) and margin_m >= 0.0):
        raise ValueError(f"margin_m must be >= 0 m, got {margin_m!r}")
    safety_m = law.avoidance.safety_m
    radius_m = equilibrium_radius_m(law.formation, n_aircraft)
    return radius_m + safety_m + margin_m, safety_m + margin_m


def plan_route(
    start_m: ArrayLike,
    waypoints_m: ArrayLike,
    obstacles: Sequence[Obstacle],
    inflation_m: float,
    *,
    split_inflation_m: float | None = None,
    vertical_margin_m: float | None = None,
    sides: int = 16,
) -> PlannedRoute:
    """The shortest route from ``start_m`` through ``waypoints_m`` round the inflated obstacles.

    Parameters
    ----------
    start_m : array_like, [3]
        The leader's position, ENU metres.
    waypoints_m : array_like, [K, 3]
        The waypoints to pass in order (K ≥ 1), ENU metres; the last one is the goal.
    obstacles : sequence of Obstacle
        Vertical cylinders, ENU; named by their index in error messages.
    inflation_m : float
        Clearance from every obstacle wall the formation needs (:func:`plan_inflations_m`).
    split_inflation_m : float or None
        One aircraft's clearance, tried when the formation's leaves no route (the route is then
        ``split``); None: no such fallback.
    vertical_margin_m : float or None
        An obstacle counts when its height band widened by this meets the altitudes of the start
        and waypoints; None takes the inflation in use (the formation is a sphere).
    sides : int
        Vertices of the polygon about each disc (≥ 3); the route is at most 1/cos(π/sides) − 1
        longer than the exact one round circles (2 % for 16).

    Raises
    ------
    NoSafePath
        The start or a waypoint lies inside an inflated obstacle, or no passage reaches a
        waypoint, even with ``split_inflation_m`` where given; the message names it.
    ValueError
        Malformed input (not finite, wrong shapes, a negative inflation, too few sides).
    """
    start = np.asarray(start_m, dtype=float).reshape(-1)
    waypoints = np.asarray(waypoints_m, dtype=float)
    if start.shape != (3,) or not np.all(np.isfinite(start)):
        raise ValueError(f"start_m must be 3 finite numbers, got {start_m!r}")
    if waypoints.ndim != 2 or waypoints.shape[1] != 3 or len(waypoints) == 0:
        raise ValueError(f"waypoints_m must be [K, 3] with K >= 1, got shape {waypoints.shape}")
    if not np.all(np.isfinite(waypoints)):
        raise ValueError("waypoints_m must be finite")
    for name, value in (("inflation_m", inflation_m), ("split_inflation_m", split_inflation_m)):
        if value is not None and not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be >= 0 m, got {value!r}")
    if vertical_margin_m is not None and not (
        math.isfinite(vertical_margin_m) and vertical_margin_m >= 0.0
    ):
        raise ValueError(f"vertical_margin_m must be >= 0 m, got {vertical_margin_m!r}")
    if isinstance(sides, bool) or not isinstance(sides, int) or sides < 3:
        raise ValueError(f"sides must be an integer >= 3, got {sides!r}")

    def attempt(inflate_m: float, split: bool) -> PlannedRoute:
        margin = inflate_m if vertical_margin_m is None else vertical_margin_m
        return _plan(start, waypoints, obstacles, inflate_m, margin, sides, split)

    try:
        return attempt(inflation_m, split=False)
    except NoSafePath as formation_failure:
        if split_inflation_m is None:
            raise
        try:
            return attempt(split_inflation_m, split=True)
        except NoSafePath as aircraft_failure:
            raise NoSafePath(f"{formation_failure}; for one aircraft: {aircraft_failure}") from None


def _plan(
    start: FloatArray,
    waypoints: FloatArray,
    obstacles: Sequence[Obstacle],
    inflation_m: float,
    vertical_margin_m: float,
    sides: int,
    split: bool,
) -> PlannedRoute:
    """One attempt of :func:`plan_route` at one inflation."""
    heights = np.concatenate([[start[2]], waypoints[:, 2]])
    low_m, high_m = float(heights.min()), float(heights.max())
    kept = tuple(
        j
        for j, ob in enumerate(obstacles)
        if ob.center_m[2] - ob.half_height_m - vertical_margin_m <= high_m
        and ob.center_m[2] + ob.half_height_m + vertical_margin_m >= low_m
    )
    centres = np.array([obstacles[j].center_m[:2] for j in kept], dtype=float).reshape(-1, 2)
    radii = np.array([obstacles[j].radius_m + inflation_m for j in kept], dtype=float)
    graph = _VisibilityGraph(centres, radii, sides)

    def check_outside(point: FloatArray, what: str) -> None:
        inside = graph.inside(point[:2])
        if inside is not None:
            j = kept[inside]
            ob = obstacles[j]
            raise NoSafePath(
                f"{what} {_fmt(point)} m is inside obstacle {j} (centre "
                f"{_fmt(ob.center_m[:2])} m, radius {ob.radius_m:g} m, inflated by "
                f"{inflation_m:g} m)"
            )

    check_outside(start, "the start")
    for k, wp in enumerate(waypoints):
        check_outside(wp, f"waypoint {k}")

    points, legs = [], []
    origin, origin_name = start, "the start"
    for k, wp in enumerate(waypoints):
        corners = graph.shortest(origin[:2], wp[:2])
        if corners is None:
            blocking = ", ".join(str(kept[i]) for i in graph.blocking(origin[:2], wp[:2]))
            raise NoSafePath(
                f"no passage {inflation_m:g} m clear of the obstacles from {origin_name} "
                f"{_fmt(origin)} m to waypoint {k} {_fmt(wp)} m (in the way: obstacle(s) "
                f"{blocking})"
            )
        for xy, up in _with_altitudes(origin, wp, corners):
            points.append((xy[0], xy[1], up))
            legs.append(k)
        points.append(tuple(wp))
        legs.append(k)
        origin, origin_name = wp, f"waypoint {k}"
    return PlannedRoute(
        start_m=start.copy(),
        points_m=np.array(points, dtype=float).reshape(-1, 3),
        leg=np.array(legs, dtype=np.int64),
        split=split,
        inflation_m=float(inflation_m),
        obstacles=kept,
    )


def _with_altitudes(
    origin: FloatArray, goal: FloatArray, corners: list[FloatArray]
) -> list[tuple[FloatArray, float]]:
    """The corners between ``origin`` and ``goal`` with altitudes linear in horizontal length."""
    chain = [origin[:2], *corners, goal[:2]]
    steps = [float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(chain)]
    total = sum(steps)
    out, flown = [], 0.0
    for corner, step in zip(corners, steps, strict=False):
        flown += step
        fraction = flown / total if total > 0.0 else 1.0
        out.append((corner, float(origin[2] + fraction * (goal[2] - origin[2]))))
    return out


class _VisibilityGraph:
    """Polygon vertices about discs, and A* over the segments that miss every disc.

    Only edges that support the polygons at their ends are searched (the line through a vertex
    leaves both of its polygon neighbours on one side): a shortest path round convex obstacles
    turns only where it wraps one, so no other edge is ever on it, and the search stays small.
    """

    def __init__(self, centres: FloatArray, radii: FloatArray, sides: int) -> None:
        self.centres = centres
        self.radii = radii
        self._rel_sq = np.einsum("mi,mi->m", centres, centres)
        angles = 2.0 * math.pi * np.arange(sides) / sides
        ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        scale = radii / math.cos(math.pi / sides) * (1.0 + _REL_TOL)
        polygons = centres[:, None, :] + scale[:, None, None] * ring[None]  # [M, S, 2]
        vertices = polygons.reshape(-1, 2)
        before = np.roll(polygons, 1, axis=1).reshape(-1, 2)
        after = np.roll(polygons, -1, axis=1).reshape(-1, 2)
        keep = np.array([self.inside(v) is None for v in vertices], dtype=bool)
        self.vertices = vertices[keep].reshape(-1, 2)
        self._before = before[keep].reshape(-1, 2)
        self._after = after[keep].reshape(-1, 2)

    def inside(self, point: FloatArray) -> int | None:
        """Index of the first disc strictly containing ``point``, or None."""
        gap = np.linalg.norm(self.centres - point, axis=1) - self.radii * (1.0 - _REL_TOL)
        hits = np.nonzero(gap < 0.0)[0]
        return int(hits[0]) if len(hits) else None

    def _hits(self, a: FloatArray, bs: FloatArray) -> NDArray[np.bool_]:
        """[B, M] True where the segment a → bs[i] enters disc m."""
        d = bs - a  # [B, 2]
        length_sq = np.maximum(np.einsum("bi,bi->b", d, d), 1e-300)[:, None]
        rel = self.centres - a  # [M, 2]
        along = d @ rel.T  # [B, M]
        t = np.clip(along / length_sq, 0.0, 1.0)
        rel_sq = np.einsum("mi,mi->m", rel, rel)
        dist_sq = rel_sq - 2.0 * t * along + t * t * length_sq
        return dist_sq < (self.radii * (1.0 - _REL_TOL)) ** 2

    def visible(self, a: FloatArray, bs: FloatArray) -> NDArray[np.bool_]:
        """[B] True where the segment a → bs[i] misses every disc."""
        if len(self.centres) == 0:
            return np.ones(len(bs), dtype=bool)
        return ~self._hits(a, bs).any(axis=1)

    def blocking(self, a: FloatArray, b: FloatArray) -> list[int]:
        """The discs the straight segment a → b enters (those that close a failed leg)."""
        if len(self.centres) == 0:
            return []
        return [int(m) for m in np.nonzero(self._hits(a, b[None])[0])[0]]

    def _useful(self, u: int, here: FloatArray) -> NDArray[np.bool_]:
        """[V] Vertices v whose edge from node u supports v's polygon (and u's, if u is one):
        the line u → v leaves each end's polygon neighbours on one side."""
        d = self.vertices - here
        length = np.linalg.norm(d, axis=1, keepdims=True)
        d = np.divide(d, length, out=np.zeros_like(d), where=length > 0.0)
        useful = _one_side(d, self._before - self.vertices, self._after - self.vertices)
        if u < len(self.vertices):
            useful &= _one_side(d, self._before[u] - here, self._after[u] - here)
            useful[u] = False
        return useful

    def shortest(self, start: FloatArray, goal: FloatArray) -> list[FloatArray] | None:
        """The corners of the shortest path start → goal (without either), None if cut off."""
        n_vertices = len(self.vertices)
        nodes = np.vstack([self.vertices, start, goal])
        s, g = n_vertices, n_vertices + 1
        heuristic = np.linalg.norm(nodes - goal, axis=1)
        cost = {s: 0.0}
        previous: dict[int, int] = {}
        closed = set()
        queue = [(heuristic[s], 0.0, s)]
        while queue:
            _, so_far, u = heapq.heappop(queue)
            if u in closed:
                continue
            if u == g:
                corners = []
                while u != s:
                    u = previous[u]
                    corners.append(nodes[u])
                return corners[::-1][1:]
            closed.add(u)
            here = nodes[u]
            useful = self._useful(u, here)
            candidates = np.append(np.nonzero(useful)[0], g)
            candidates = candidates[[int(v) not in closed for v in candidates]]
            if len(candidates) == 0:
                continue
            candidates = candidates[self.visible(here, nodes[candidates])]
            steps = np.linalg.norm(nodes[candidates] - here, axis=1)
            for v, step in zip(candidates.tolist(), steps.tolist(), strict=True):
                total = so_far + step
                if total < cost.get(v, math.inf):
                    cost[v] = total
                    previous[v] = u
                    heapq.heappush(queue, (total + heuristic[v], total, v))
        return None


def _one_side(d: FloatArray, before: FloatArray, after: FloatArray) -> NDArray[np.bool_]:
    """[V] True where ``before`` and ``after`` (offsets from a point of a line) lie on one side
    of the line of unit direction ``d`` (or within a micrometre of it)."""
    side_before = d[:, 0] * before[..., 1] - d[:, 1] * before[..., 0]
    side_after = d[:, 0] * after[..., 1] - d[:, 1] * after[..., 0]
    return side_before * side_after >= -1e-12


def _fmt(point: ArrayLike) -> str:
    """``(E, N[, U])`` rounded to the metre, for messages."""
    return "(" + ", ".join(f"{v:.0f}" for v in np.asarray(point, dtype=float)) + ")"
