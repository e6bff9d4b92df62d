"""World truth: home, geodetic ↔ local conversion, obstacles and collision judging (pure).

Local coordinates are NED metres about home. :func:`lla_to_ned` and :func:`ned_to_lla` use an
equirectangular (flat-earth) approximation on a sphere of radius 6 371 km about the home point:
north = R·Δφ, east = R·cos φ₀·Δλ, down = −(alt − alt_home). Over the few kilometres of a
formation flight the error against an ellipsoidal projection is far below a metre, and the two
functions are exact inverses of each other, so positions round-trip through GLOBAL_POSITION_INT.

Obstacles are vertical cylinders standing on the ground (the home altitude): a point is inside
when its horizontal distance to the axis is below ``radius_m`` and its altitude above home lies
in [0, ``height_m``]. :func:`judge` finds, for N aircraft positions, who is inside an obstacle,
which pairs are closer than the collision distance and who touched the ground; an ongoing
collision is reported once, when it starts: the caller passes back the ``ongoing`` set of the
previous call. It runs after every physics step, so a few aircraft are judged on plain floats
without NumPy and far obstacles cost one bounding-box test each. A caller that advances a fleet
through several steps at once can first ask a :class:`CollisionScreen` (one compiled pass over
the positions of all those steps) whether any of them holds anything :func:`judge` could report,
and judge the steps one by one only then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

__all__ = [
    "EARTH_RADIUS_M",
    "PAIR_TREE_MIN_AIRCRAFT",
    "CollisionEvent",
    "CollisionKind",
    "CollisionScreen",
    "Cylinder",
    "Home",
    "Judgement",
    "World",
    "judge",
    "lla_to_ned",
    "ned_to_lla",
]

EARTH_RADIUS_M = 6_371_000.0
"""Sphere radius of the equirectangular approximation (PX4's CONSTANTS_RADIUS_OF_EARTH)."""


def _finite(owner: str, **values: float) -> None:
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{owner}.{name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{owner}.{name} must be finite, got {value!r}")


@dataclass(frozen=True, slots=True)
class Home:
    """Origin of the local NED frame: latitude/longitude (degrees) and altitude AMSL (m)."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float

    def __post_init__(self) -> None:
        _finite("Home", lat_deg=self.lat_deg, lon_deg=self.lon_deg, alt_amsl_m=self.alt_amsl_m)
        if not -89.0 <= self.lat_deg <= 89.0:
            raise ValueError(f"Home.lat_deg must be within ±89° (flat-earth), got {self.lat_deg}")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"Home.lon_deg must be within ±180°, got {self.lon_deg}")


def lla_to_ned(lat_deg: Any, lon_deg: Any, alt_amsl_m: Any, home: Home) -> tuple[Any, Any, Any]:
    """Geodetic position (degrees, m AMSL) → local NED metres about ``home``.

    Works on floats or NumPy arrays. The longitude difference is wrapped to ±180°.
    """
    lat0 = math.radians(home.lat_deg)
    dlon = (np.asarray(lon_deg, dtype=float) - home.lon_deg + 180.0) % 360.0 - 180.0
    north = EARTH_RADIUS_M * np.radians(np.asarray(lat_deg, dtype=float) - home.lat_deg)
    east = EARTH_RADIUS_M * math.cos(lat0) * np.radians(dlon)
    down = home.alt_amsl_m - np.asarray(alt_amsl_m, dtype=float)
    return _unwrap(north), _unwrap(east), _unwrap(down)


def ned_to_lla(north_m: Any, east_m: Any, down_m: Any, home: Home) -> tuple[Any, Any, Any]:
    """Local NED metres about ``home`` → (latitude °, longitude °, altitude m AMSL).

    Exact inverse of :func:`lla_to_ned`; floats or NumPy arrays.
    """
    lat0 = math.radians(home.lat_deg)
    lat = home.lat_deg + np.degrees(np.asarray(north_m, dtype=float) / EARTH_RADIUS_M)
    lon = home.lon_deg + np.degrees(
        np.asarray(east_m, dtype=float) / (EARTH_RADIUS_M * math.cos(lat0))
    )
    lon = (lon + 180.0) % 360.0 - 180.0
    alt = home.alt_amsl_m - np.asarray(down_m, dtype=float)
    return _unwrap(lat), _unwrap(lon), _unwrap(alt)


def _unwrap(value: np.ndarray) -> Any:
    """A 0-d result back to a Python float; arrays stay arrays."""
    return float(value) if np.ndim(value) == 0 else value


@dataclass(frozen=True, slots=True)
class Cylinder:
    """Vertical cylinder obstacle: axis at (north_m, east_m), base on the ground, top at height_m
    above home."""

    north_m: float
    east_m: float
    radius_m: float
    height_m: float

    def __post_init__(self) -> None:
        _finite(
            "Cylinder",
            north_m=self.north_m,
            east_m=self.east_m,
            radius_m=self.radius_m,
            height_m=self.height_m,
        )
        if self.radius_m <= 0.0:
            raise ValueError(f"Cylinder.radius_m must be > 0, got {self.radius_m}")
        if self.height_m <= 0.0:
            raise ValueError(f"Cylinder.height_m must be > 0, got {self.height_m}")


@dataclass(frozen=True, slots=True)
class World:
    """Everything the emulator judges collisions against."""

    home: Home
    obstacles: tuple[Cylinder, ...] = ()
    collision_distance_m: float = 2.0

    def __post_init__(self) -> None:
        _finite("World", collision_distance_m=self.collision_distance_m)
        if self.collision_distance_m <= 0.0:
            raise ValueError(
                f"World.collision_distance_m must be > 0, got {self.collision_distance_m}"
            )
        if not all(isinstance(o, Cylinder) for o in self.obstacles):
            raise ValueError("World.obstacles must all be Cylinder")
        object.__setattr__(self, "obstacles", tuple(self.obstacles))


class CollisionKind(Enum):
    """What was hit."""

    OBSTACLE = "obstacle"
    PAIR = "pair"
    GROUND = "ground"


CollisionKey = tuple[CollisionKind, int, int]
"""(kind, a, b): OBSTACLE (aircraft, obstacle), PAIR (i, j) with i < j, GROUND (aircraft, −1)."""


@dataclass(frozen=True, slots=True)
class CollisionEvent:
    """The start of one collision.

    Attributes
    ----------
    kind : CollisionKind
        Obstacle, aircraft pair or ground.
    aircraft : tuple[int, ...]
        0-based aircraft index (two for a pair, lower first).
    obstacle : int | None
        0-based obstacle index for OBSTACLE events.
    time_s : float
        Simulated time of the judgement.
    position_ned_m : tuple[float, float, float]
        Where it happened (for a pair: the midpoint).
    distance_m : float | None
        Separation for a pair.
    statustext : str
        STATUSTEXT wording (≤ 50 characters; vehicles named by sysid = index + 1).
    """

    kind: CollisionKind
    aircraft: tuple[int, ...]
    obstacle: int | None
    time_s: float
    position_ned_m: tuple[float, float, float]
    distance_m: float | None
    statustext: str

    @property
    def key(self) -> CollisionKey:
        """Identity of the collision while it lasts."""
        if self.kind is CollisionKind.PAIR:
            return (self.kind, self.aircraft[0], self.aircraft[1])
        if self.kind is CollisionKind.OBSTACLE:
            assert self.obstacle is not None
            return (self.kind, self.aircraft[0], self.obstacle)
        return (self.kind, self.aircraft[0], -1)


@dataclass(frozen=True, slots=True)
class Judgement:
    """Result of :func:`judge`: the collisions that started now and every ongoing one."""

    events: tuple[CollisionEvent, ...]
    ongoing: frozenset[CollisionKey]


#: From this many aircraft on, :func:`judge` finds close pairs with a ``cKDTree``; below it, by
#: testing every pair on plain floats, which is cheaper up to about this size for a formation
#: (measured crossover 16–24 aircraft; docs/benchmarks.md).
PAIR_TREE_MIN_AIRCRAFT = 20


def _small_points(positions: Any) -> list[Any] | None:
    """``positions`` itself when it is a short list/tuple of finite (north, east, down) floats.

    That is what a scalar fleet passes; anything else (arrays, other numbers, bad shapes, NaN)
    returns None and goes through NumPy, which converts it or raises.
    """
    if type(positions) not in _SEQUENCES or len(positions) >= PAIR_TREE_MIN_AIRCRAFT:
        return None
    check = 0.0
    for row in positions:
        if type(row) not in _SEQUENCES or len(row) != 3:
            return None
        n, e, d = row
        if type(n) is not float or type(e) is not float or type(d) is not float:
            return None
        check += (n - n) + (e - e) + (d - d)  # 0 for finite floats, NaN otherwise
    return positions if check == 0.0 else None


_SEQUENCES = (list, tuple)


def _checked_array(positions: ArrayLike) -> np.ndarray:
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"positions_ned_m must have shape (N, 3), got {pos.shape}")
    if not np.isfinite(pos).all():
        raise ValueError("positions_ned_m must be finite")
    return pos


class _ArrayRows:
    """The rows of an (N, 3) array as lists of floats, each converted when it is read."""

    __slots__ = ("_array",)

    def __init__(self, array: np.ndarray) -> None:
        self._array = array

    def __len__(self) -> int:
        return len(self._array)

    def __getitem__(self, i: int) -> list[float]:
        return self._array[i].tolist()  # type: ignore[no-any-return]


def _close_pairs_direct(points: Any, limit: float) -> list[tuple[int, int, float]]:
    """(i, j, distance) with i < j for every pair closer than ``limit``, by testing all pairs."""
    dist = math.dist
    found = []
    for i, p in enumerate(points):
        north = p[0]
        for j in range(i + 1, len(points)):
            q = points[j]
            # |Δnorth| ≤ distance, so a pair this far apart in north cannot be close.
            if -limit < north - q[0] < limit:
                distance = dist(p, q)
                if distance < limit:
                    found.append((i, j, distance))
    return found


def _close_pairs_tree(points: Any, array: np.ndarray, limit: float) -> list[tuple[int, int, float]]:
    """The same pairs as :func:`_close_pairs_direct`, the candidates found with a ``cKDTree``.

    The tree is asked for a slightly larger radius and every candidate is decided with the same
    ``math.dist(p, q) < limit`` as the direct test, so the two agree exactly, boundaries
    included.
    """
    dist = math.dist
    found = []
    for i, j in sorted(cKDTree(array).query_pairs(limit * (1.0 + 1e-9))):
        distance = dist(points[i], points[j])
        if distance < limit:
            found.append((i, j, distance))
    return found


def judge(
    positions_ned_m: ArrayLike,
    world: World,
    t_s: float,
    already: frozenset[CollisionKey] = frozenset(),
) -> Judgement:
    """Judge collisions of N aircraft at one instant.

    Parameters
    ----------
    positions_ned_m : array_like, shape (N, 3)
        Aircraft positions, NED metres about home.
    world : World
        Obstacles and the collision distance.
    t_s : float
        Simulated time stamped on the events.
    already : frozenset
        ``Judgement.ongoing`` of the previous call; collisions in it are not reported again.

    Returns
    -------
    Judgement
        ``events``: collisions that are present now and were not in ``already`` (ordered:
        ground, obstacles, pairs; each by index); ``ongoing``: all collisions present now.

    Notes
    -----
    Built for being called after every physics step: a short list of float triples (what a
    scalar fleet passes) is judged on plain floats without NumPy, an obstacle is tested per
    aircraft only when the fleet's bounding box reaches into it, and close pairs are found by
    testing every pair below ``PAIR_TREE_MIN_AIRCRAFT`` aircraft and with a ``cKDTree`` from
    there (both decide a pair with the same distance, so they agree exactly).
    """
    points: Any = _small_points(positions_ned_m)
    array = None
    if points is None:
        array = _checked_array(positions_ned_m)
        # A long fleet's rows are converted only where a candidate needs its floats.
        points = array.tolist() if len(array) < PAIR_TREE_MIN_AIRCRAFT else _ArrayRows(array)
    found: list[CollisionEvent] = []
    # With an array, NumPy picks the candidates and the rule below decides; without, all are.
    for i in range(len(points)) if array is None else np.flatnonzero(array[:, 2] >= 0.0).tolist():
        p = points[i]
        if p[2] >= 0.0:
            found.append(
                CollisionEvent(
                    CollisionKind.GROUND,
                    (i,),
                    None,
                    t_s,
                    (p[0], p[1], p[2]),
                    None,
                    f"Crash: vehicle {i + 1} hit the ground",
                )
            )
    if world.obstacles and points:
        found.extend(_obstacle_events(points, array, world.obstacles, t_s))
    limit = world.collision_distance_m
    if array is None or len(points) < PAIR_TREE_MIN_AIRCRAFT:
        pairs = _close_pairs_direct(points, limit)
    else:
        pairs = _close_pairs_tree(points, array, limit)
    for i, j, distance in pairs:
        p, q = points[i], points[j]
        found.append(
            CollisionEvent(
                CollisionKind.PAIR,
                (i, j),
                None,
                t_s,
                (0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1]), 0.5 * (p[2] + q[2])),
                distance,
                f"Collision: vehicles {i + 1} and {j + 1} ({distance:.1f} m)",
            )
        )
    if not found:
        return _NO_COLLISION
    ongoing = frozenset(event.key for event in found)
    fresh = tuple(event for event in found if event.key not in already)
    return Judgement(fresh, ongoing)


_NO_COLLISION = Judgement((), frozenset())


def _obstacle_events(
    points: Any, array: np.ndarray | None, obstacles: tuple[Cylinder, ...], t_s: float
) -> list[CollisionEvent]:
    """OBSTACLE events, by obstacle then aircraft; a far obstacle costs one bounding-box test.

    Inside means hypot(Δnorth, Δeast) < radius and 0 ≤ altitude ≤ height, decided here on
    floats. That needs |Δnorth| < radius and |Δeast| < radius, and the rounded differences are
    monotonic in the position, so the fleet's extremes rule out an obstacle without missing a
    boundary case, and with an array NumPy preselects the aircraft by the same two differences.
    """
    if array is None:
        norths, easts, downs = zip(*points, strict=True)
        n_min, n_max, e_min, e_max = min(norths), max(norths), min(easts), max(easts)
        d_min, d_max = min(downs), max(downs)
    else:
        (n_min, e_min, d_min), (n_max, e_max, d_max) = array.min(0).tolist(), array.max(0).tolist()
    hypot = math.hypot
    found = []
    for k, obstacle in enumerate(obstacles):
        on, oe, r, h = obstacle.north_m, obstacle.east_m, obstacle.radius_m, obstacle.height_m
        if not (
            n_min - on < r
            and n_max - on > -r
            and e_min - oe < r
            and e_max - oe > -r
            and d_min <= 0.0
            and -d_max <= h
        ):
            continue
        if array is None:
            candidates: Any = range(len(points))
        else:
            near = (np.abs(array[:, 0] - on) < r) & (np.abs(array[:, 1] - oe) < r)
            candidates = np.flatnonzero(near).tolist()
        for i in candidates:
            p = points[i]
            altitude = -p[2]
            if altitude >= 0.0 and altitude <= h and hypot(p[0] - on, p[1] - oe) < r:
                found.append(
                    CollisionEvent(
                        CollisionKind.OBSTACLE,
                        (i,),
                        k,
                        t_s,
                        (p[0], p[1], p[2]),
                        None,
                        f"Collision: vehicle {i + 1} hit obstacle {k + 1}",
                    )
                )
    return found


#: Relative margin of the screen's pair test on squared distances: far above the rounding of a
#: sum of three squares, far below anything that matters.
_PAIR_MARGIN = 1e-6


@numba.njit("boolean(float64[:, :, :], float64[:, :], float64)", cache=True)
def _track_is_clear(
    track: NDArray[np.float64], obstacles: NDArray[np.float64], limit: float
) -> bool:
    """True when no instant of ``track`` (K, N, 3) holds a candidate of :func:`judge`.

    Candidates: down ≥ 0 or a non-finite coordinate; inside an obstacle's bounding box
    (|Δnorth| and |Δeast| below the radius, altitude not above the top), which :func:`judge`'s
    inside test implies; a pair whose squared distance is below the limit's square enlarged by
    ``_PAIR_MARGIN``.
    """
    reach2 = limit * limit * (1.0 + _PAIR_MARGIN)
    n_aircraft = track.shape[1]
    for k in range(track.shape[0]):
        for i in range(n_aircraft):
            north, east, down = track[k, i, 0], track[k, i, 1], track[k, i, 2]
            if not (down < 0.0 and north - north == 0.0 and east - east == 0.0):
                return False  # on the ground, or not finite: judge decides (and raises)
            for j in range(obstacles.shape[0]):
                if (
                    abs(north - obstacles[j, 0]) < obstacles[j, 2]
                    and abs(east - obstacles[j, 1]) < obstacles[j, 2]
                    and -down <= obstacles[j, 3]
                ):
                    return False
            for m in range(i + 1, n_aircraft):
                dn = north - track[k, m, 0]
                de = east - track[k, m, 1]
                dd = down - track[k, m, 2]
                if dn * dn + de * de + dd * dd < reach2:
                    return False
    return True


class CollisionScreen:
    """A quick test that a stretch of fleet positions holds no collision :func:`judge` would see.

    :meth:`clear` is conservative: when it says clear, :func:`judge` finds nothing (no event and
    no ongoing collision) at any of the instants, whatever it was told before; when it does not,
    the caller judges the instants one by one, so events keep their instant and their order.
    """

    __slots__ = ("_limit_m", "_obstacles")

    def __init__(self, world: World) -> None:
        self._obstacles = np.array(
            [(o.north_m, o.east_m, o.radius_m, o.height_m) for o in world.obstacles],
            dtype=np.float64,
        ).reshape(len(world.obstacles), 4)
        self._limit_m = world.collision_distance_m

    def clear(self, track_ned_m: NDArray[np.float64]) -> bool:
        """True when no instant of ``track_ned_m`` (K instants, N aircraft, 3) needs judging.

        Raises
        ------
        ValueError
            ``track_ned_m`` is not a float64 array of shape (K, N, 3).
        """
        if not (
            type(track_ned_m) is np.ndarray
            and track_ned_m.ndim == 3
            and track_ned_m.shape[2] == 3
            and track_ned_m.dtype == np.float64
        ):
            raise ValueError("track_ned_m must be a float64 array of shape (K, N, 3)")
        return bool(_track_is_clear(track_ned_m, self._obstacles, self._limit_m))
