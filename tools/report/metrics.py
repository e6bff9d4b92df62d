"""Standard formation metrics of one run (pure functions of a trajectory record).

Every metric reads a :class:`tools.simulation.inprocess.TrajectoryRecord` (ENU, the law's frame,
sampled at the
control rate) and returns plain floats or arrays; nothing here integrates, plots or prints.
The definitions are the project's benchmark definitions:

- formation radius error ``e_R(t) = sqrt(mean_n (|p_n - p_l| - R*)^2)`` (leader = virtual leader);
- side spread ``e_S(t) = (max side - min side) / mean side`` over the follower pairs;
- minimum pairwise follower distance, minimum clearance to the **solid** cylinders (signed,
  negative inside), time to goal (formation centroid inside the goal sphere), path-length ratio
  of the centroid against the straight start-goal line;
- re-formation time: from the last exit of any follower from any influence ellipsoid until
  ``e_R < 0.1 R*`` and ``e_S < 0.1`` hold for good;
- envelope violations: seconds during which any aircraft has ``V < V_min``,
  ``|bank| > bank_max + 1 deg`` or ``n > n_max``;
- chatter index: sign changes of the heading rate (dead band 0.02 rad/s) while inside an
  influence region, summed over followers.

:func:`summarize` gathers them in one dictionary used by the tests, the launcher and the docs;
:func:`failed_criteria` judges that dictionary against a scenario file's ``[criteria]``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from tools.simulation.inprocess import TrajectoryRecord
    from tools.simulation.scenario_file import PassCriteria

FloatArray = NDArray[np.float64]

REFORM_RADIUS_FRACTION = 0.1
REFORM_SPREAD = 0.1
BANK_MARGIN_RAD = math.radians(1.0)
CHATTER_DEADBAND_RAD_S = 0.02


def radius_error_m(record: TrajectoryRecord) -> FloatArray:
    """Formation radius error e_R(t) in metres, shape (T,).

    Parameters
    ----------
    record : TrajectoryRecord
        The run; ``formation_radius_m`` is the design radius R* of the formation sphere.
    """
    dist = np.linalg.norm(record.pos_m - record.leader_pos_m[:, None, :], axis=2)
    return np.sqrt(np.mean((dist - record.formation_radius_m) ** 2, axis=1))


def pairwise_distances_m(record: TrajectoryRecord) -> FloatArray:
    """Distances between every follower pair i < j, shape (T, N(N-1)/2); (T, 0) for N < 2."""
    n = record.pos_m.shape[1]
    i, j = np.triu_indices(n, k=1)
    return np.linalg.norm(record.pos_m[:, i, :] - record.pos_m[:, j, :], axis=2)


def side_spread(record: TrajectoryRecord) -> FloatArray:
    """Side spread e_S(t) = (max side − min side)/mean side, shape (T,); zeros for N < 2."""
    sides = pairwise_distances_m(record)
    if sides.shape[1] == 0:
        return np.zeros(record.time_s.shape)
    return (sides.max(axis=1) - sides.min(axis=1)) / sides.mean(axis=1)


def cylinder_distance_m(
    pos_m: FloatArray, center_m: FloatArray, radius_m: float, half_height_m: float
) -> FloatArray:
    """Signed distance from points to a solid vertical cylinder (negative inside).

    Parameters
    ----------
    pos_m : ndarray, [..., 3]
        Points, ENU metres.
    center_m : ndarray, [3]
        Cylinder centre (half-way up its axis), ENU metres.
    radius_m, half_height_m : float
        Radius and half of the height.
    """
    delta = pos_m - center_m
    out_radial = np.hypot(delta[..., 0], delta[..., 1]) - radius_m
    out_vertical = np.abs(delta[..., 2]) - half_height_m
    outside = np.hypot(np.maximum(out_radial, 0.0), np.maximum(out_vertical, 0.0))
    inside = np.minimum(np.maximum(out_radial, out_vertical), 0.0)
    return outside + inside


def obstacle_distances_m(record: TrajectoryRecord) -> FloatArray:
    """Signed distance of every follower to every solid obstacle, shape (T, N, K)."""
    k = record.obstacle_radius_m.shape[0]
    out = np.empty((*record.pos_m.shape[:2], k))
    for m in range(k):
        out[..., m] = cylinder_distance_m(
            record.pos_m,
            record.obstacle_center_m[m],
            float(record.obstacle_radius_m[m]),
            float(record.obstacle_half_height_m[m]),
        )
    return out


def influence_level(record: TrajectoryRecord) -> FloatArray:
    """Ellipsoidal level ρ_E of every follower for every obstacle, shape (T, N, K).

    ρ_E = sqrt(Δx²/A² + Δy²/A² + Δz²/B²) with the influence semi-axes (A, B) stored in the
    record; ρ_E < 1 inside the influence region (paper Eq. 21/27, axis vertical).
    """
    delta = record.pos_m[:, :, None, :] - record.obstacle_center_m[None, None, :, :]
    a = record.obstacle_semi_axes_m[:, 0]
    b = record.obstacle_semi_axes_m[:, 1]
    return np.sqrt((delta[..., 0] ** 2 + delta[..., 1] ** 2) / a**2 + delta[..., 2] ** 2 / b**2)


def inside_influence(record: TrajectoryRecord) -> NDArray[np.bool_]:
    """Whether each follower is inside any influence region, shape (T, N)."""
    if record.obstacle_radius_m.shape[0] == 0:
        return np.zeros(record.pos_m.shape[:2], dtype=bool)
    return np.any(influence_level(record) < 1.0, axis=2)


def centroid_m(record: TrajectoryRecord) -> FloatArray:
    """Centroid of the followers, shape (T, 3): the physical centre of the formation."""
    return record.pos_m.mean(axis=1)


def time_to_goal_s(record: TrajectoryRecord) -> float:
    """First time the follower centroid is inside the goal sphere; inf if it never is."""
    dist = np.linalg.norm(centroid_m(record) - record.goal_m, axis=1)
    hit = np.flatnonzero(dist <= record.goal_radius_m)
    return float(record.time_s[hit[0]]) if hit.size else math.inf


def follower_goal_distance_max_m(record: TrajectoryRecord) -> float:
    """How close the whole formation came to the goal: the smallest, over the run, of the
    largest follower distance from the goal (m). Small only if every follower got there."""
    far = np.linalg.norm(record.pos_m - record.goal_m, axis=2).max(axis=1)
    return float(far.min())


def orbit_radius_error_m(
    record: TrajectoryRecord, center_m: FloatArray, radius_m: float
) -> FloatArray:
    """Horizontal distance of the follower centroid from ``center_m`` minus ``radius_m``, (T,)."""
    delta = centroid_m(record)[:, :2] - np.asarray(center_m, dtype=float)[:2]
    return np.hypot(delta[:, 0], delta[:, 1]) - radius_m


def path_length_m(points_m: FloatArray) -> float:
    """Length of a sampled path, points of shape (T, 3)."""
    return float(np.sum(np.linalg.norm(np.diff(points_m, axis=0), axis=1)))


def path_length_ratio(record: TrajectoryRecord) -> float:
    """Centroid path length up to the goal (or the end) over the straight line to the goal sphere.

    The reference is the straight distance from the start to the goal sphere's surface, so a
    straight flight scores 1 whatever the goal radius.
    """
    centroid = centroid_m(record)
    t_goal = time_to_goal_s(record)
    end = int(np.searchsorted(record.time_s, t_goal)) + 1 if math.isfinite(t_goal) else None
    straight = float(np.linalg.norm(record.goal_m - centroid[0])) - record.goal_radius_m
    if straight <= 0.0:
        return math.nan
    return path_length_m(centroid[:end]) / straight


def _held_from(condition: NDArray[np.bool_]) -> int | None:
    """Index from which ``condition`` holds until the end, or None if it fails at the end."""
    if condition.size == 0 or not condition[-1]:
        return None
    failing = np.flatnonzero(~condition)
    return int(failing[-1]) + 1 if failing.size else 0


def reformation_time_s(record: TrajectoryRecord) -> float:
    """Time from the last exit of any influence region until the formation holds for good.

    Returns 0 when the formation already holds at the exit (or no follower ever entered a
    region and the formation holds at the end) and inf when it does not hold at the end.
    """
    inside = np.any(inside_influence(record), axis=1)
    good = (radius_error_m(record) < REFORM_RADIUS_FRACTION * record.formation_radius_m) & (
        side_spread(record) < REFORM_SPREAD
    )
    held = _held_from(good)
    if held is None:
        return math.inf
    entered = np.flatnonzero(inside)
    if entered.size == 0:
        return 0.0
    exit_index = int(entered[-1]) + 1
    if exit_index >= record.time_s.size:
        return math.inf
    return max(0.0, float(record.time_s[held] - record.time_s[exit_index]))


def settle_time_s(record: TrajectoryRecord, radius_fraction: float, spread: float) -> float:
    """First time after which e_R < fraction·R* and e_S < spread hold for good; inf if never."""
    good = (radius_error_m(record) < radius_fraction * record.formation_radius_m) & (
        side_spread(record) < spread
    )
    held = _held_from(good)
    return math.inf if held is None else float(record.time_s[held])


def _sample_durations_s(time_s: FloatArray) -> FloatArray:
    """Duration each sample stands for (forward difference, last one repeats)."""
    if time_s.size < 2:
        return np.zeros(time_s.shape)
    dt = np.diff(time_s)
    return np.append(dt, dt[-1])


def envelope_violation_s(record: TrajectoryRecord) -> dict[str, float]:
    """Seconds during which any aircraft leaves the flight envelope, per kind.

    NaN entries (a point-mass run has no bank or load factor) never count as violations.
    """
    dt = _sample_durations_s(record.time_s)
    with np.errstate(invalid="ignore"):
        slow = np.any(record.airspeed_m_s < record.airspeed_min_m_s, axis=1)
        fast = np.any(record.airspeed_m_s > record.airspeed_max_m_s, axis=1)
        bank = np.any(np.abs(record.bank_rad) > record.bank_max_rad + BANK_MARGIN_RAD, axis=1)
        load = np.any(record.load_factor > record.load_factor_max, axis=1)
    return {
        "airspeed_below_min_s": float(np.sum(dt[slow])),
        "airspeed_above_max_s": float(np.sum(dt[fast])),
        "bank_over_max_s": float(np.sum(dt[bank])),
        "load_over_max_s": float(np.sum(dt[load])),
    }


def heading_rate_rad_s(record: TrajectoryRecord) -> FloatArray:
    """Heading rate of every follower from the unwrapped heading, shape (T, N)."""
    if record.time_s.size < 2:
        return np.zeros(record.heading_rad.shape)
    return np.gradient(np.unwrap(record.heading_rad, axis=0), record.time_s, axis=0)


def chatter_index(record: TrajectoryRecord) -> int:
    """Sign changes of the heading rate inside influence regions, summed over followers.

    Rates within ±0.02 rad/s count as no sign; a change is counted between consecutive signed
    samples of the same stay inside a region.
    """
    rate = heading_rate_rad_s(record)
    sign = np.where(
        rate > CHATTER_DEADBAND_RAD_S, 1, np.where(rate < -CHATTER_DEADBAND_RAD_S, -1, 0)
    )
    inside = inside_influence(record)
    changes = 0
    for n in range(sign.shape[1]):
        last = 0
        for s, ins in zip(sign[:, n], inside[:, n], strict=True):
            if not ins:
                last = 0
                continue
            if s != 0:
                if last != 0 and s != last:
                    changes += 1
                last = s
    return changes


def summarize(
    record: TrajectoryRecord,
    settle_after_s: float = 0.0,
    settle_radius_fraction: float = 0.05,
    settle_spread: float = 0.05,
) -> dict[str, Any]:
    """All standard metrics of one run as a JSON-friendly dictionary.

    Parameters
    ----------
    record : TrajectoryRecord
        The run.
    settle_after_s : float
        Start of the window over which the formation RMS and side spread are taken.
    settle_radius_fraction, settle_spread : float
        Thresholds of ``settle_time_s`` (e_R below the fraction of R*, e_S below the spread).

    Returns
    -------
    dict
        Floats (inf when a time is never reached), ints and a bool ``success``: goal reached,
        no collision event, no envelope violation.
    """
    e_r = radius_error_m(record)
    e_s = side_spread(record)
    window = record.time_s >= settle_after_s
    pair = pairwise_distances_m(record)
    obstacle = obstacle_distances_m(record)
    envelope = envelope_violation_s(record)
    t_goal = time_to_goal_s(record)
    collisions = int(record.event_kind.size)
    summary: dict[str, Any] = {
        "duration_s": float(record.time_s[-1] - record.time_s[0]),
        "formation_radius_m": float(record.formation_radius_m),
        "goal_radius_m": float(record.goal_radius_m),
        "settle_time_s": settle_time_s(record, settle_radius_fraction, settle_spread),
        "formation_rms_m": float(np.sqrt(np.mean(e_r[window] ** 2))) if window.any() else math.nan,
        "radius_error_max_m": float(e_r.max()),
        "radius_error_final_m": float(e_r[-1]),
        "side_spread_max": float(e_s[window].max()) if window.any() else math.nan,
        "side_spread_final": float(e_s[-1]),
        "min_pairwise_m": float(pair.min()) if pair.size else math.inf,
        "min_clearance_m": float(obstacle.min()) if obstacle.size else math.inf,
        "time_to_goal_s": t_goal,
        "follower_goal_distance_max_m": follower_goal_distance_max_m(record),
        "path_length_ratio": path_length_ratio(record),
        "reformation_time_s": reformation_time_s(record),
        "chatter_index": chatter_index(record),
        "airspeed_min_m_s": float(np.nanmin(record.airspeed_m_s)),
        "airspeed_max_m_s": float(np.nanmax(record.airspeed_m_s)),
        "bank_abs_max_deg": _nan_max_deg(record.bank_rad),
        "load_factor_max": float(np.nanmax(record.load_factor))
        if np.isfinite(record.load_factor).any()
        else math.nan,
        "collisions": collisions,
        **envelope,
    }
    summary["success"] = bool(
        math.isfinite(t_goal) and collisions == 0 and not any(v > 0.0 for v in envelope.values())
    )
    return summary


def _nan_max_deg(angle_rad: FloatArray) -> float:
    """Largest |angle| in degrees ignoring NaN; NaN when every entry is NaN."""
    finite = np.isfinite(angle_rad)
    return float(np.degrees(np.abs(angle_rad[finite]).max())) if finite.any() else math.nan


def failed_criteria(summary: dict[str, Any], criteria: PassCriteria) -> list[str]:
    """The ``[criteria]`` a run misses (empty = pass), each with its measured value.

    ``summary`` is :func:`summarize` of the run, computed with ``settle_after_s =
    criteria.formation_rms_after_s`` and the criteria's settle fractions when those are judged.
    A loiter adds ``orbit_rms_m`` (the centroid's orbit-radius RMS over the judged laps); the
    launcher adds ``goal_reached`` (the companion completed the mission), which otherwise is
    the formation centroid reaching the goal sphere. Orbit, settle, separation, clearance,
    formation, goal, envelope and collisions are reported in that order.
    """
    failures: list[str] = []

    def check(ok: bool, text: str) -> None:
        if not ok:
            failures.append(text)

    def bound(
        limit: float | None, key: str, label: str, unit: str, digits: int, upper: bool
    ) -> None:
        """An upper (or lower) bound on ``summary[key]``, absent when ``limit`` is None."""
        if limit is None:
            return
        value = summary[key]
        ok = value <= limit if upper else value >= limit
        check(ok, f"{label} {value:.{digits}f}{unit} {'>' if upper else '<'} {limit}{unit}")

    c = criteria
    bound(c.orbit_rms_max_m, "orbit_rms_m", "orbit RMS", " m", 2, upper=True)
    bound(c.settle_time_max_s, "settle_time_s", "settle", " s", 1, upper=True)
    bound(c.separation_min_m, "min_pairwise_m", "min pairwise", " m", 2, upper=False)
    bound(c.clearance_min_m, "min_clearance_m", "min clearance", " m", 2, upper=False)
    bound(c.formation_rms_max_m, "formation_rms_m", "formation RMS", " m", 2, upper=True)
    bound(c.side_spread_max, "side_spread_max", "side spread", "", 3, upper=True)
    if c.radius_error_max_fraction is not None:
        limit = c.radius_error_max_fraction * summary["formation_radius_m"]
        worst = summary["radius_error_max_m"]
        check(worst <= limit, f"max e_R {worst:.2f} m > {limit:.2f} m")
    bound(c.reformation_time_max_s, "reformation_time_s", "re-formation", " s", 1, upper=True)
    if c.goal_reached:
        reached = summary.get("goal_reached", math.isfinite(summary["time_to_goal_s"]))
        check(bool(reached), "goal not reached")
        if "follower_goal_distance_max_m" in summary and "orbit_rms_m" not in summary:
            # (a loiter is judged by the centroid's orbit instead)
            # Every follower, not only the leader, near the goal sphere at once: within a
            # slot's diameter 2 R* of it (a follower on its slot is R* beyond the leader; the
            # other R* leaves room for one still closing up, never for one left behind).
            far = summary["follower_goal_distance_max_m"]
            reach = summary["goal_radius_m"] + 2.0 * summary["formation_radius_m"]
            check(far <= reach, f"a follower {far:.1f} m from the goal > {reach:.1f} m")
    bound(c.time_to_goal_max_s, "time_to_goal_s", "time to goal", " s", 1, upper=True)
    if c.envelope_kept:
        for key in (
            "airspeed_below_min_s",
            "airspeed_above_max_s",
            "bank_over_max_s",
            "load_over_max_s",
        ):
            check(summary[key] == 0.0, f"{key} = {summary[key]:.2f}")
    check(
        summary["collisions"] <= c.collisions_max,
        f"{summary['collisions']} collision events > {c.collisions_max}",
    )
    return failures
