"""Benchmark of one control cycle of the formation law (not a test).

One cycle = virtual leader + every follower's formation and obstacle terms + Eq. 3 within the
envelope + the attitude-setpoint mapping, i.e. one :func:`companion.law.control_cycle` call,
with the fixed-wing preset. Followers sit on a sphere about the leader whose radius grows like
√N (constant spacing), flying cruise speed with a small random spread.

Two scenes: ``clear`` (one tower 700 m ahead, nobody in its influence region) and ``avoiding``
(a tower inside the formation sphere whose influence region holds every follower, so the
rotational field, the modulation and the braking all run).

Run ``python -m tools.bench_law`` (``--help`` for options). Times are medians over repeats of
the wall clock per cycle; the baseline row times a fixed set of 100 small NumPy operations in
the same run, so results from a shared machine can be compared as ratios.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import time

import numpy as np

from companion.law import FollowerStates, Obstacle, control_cycle, fixed_wing_scale, initial_memory
from companion.law.formation import equilibrium_radius_m

SIZES = (3, 10, 100, 1000, 5000)
LEADER = np.array([0.0, 0.0, 100.0])
TARGET = np.array([1600.0, 0.0, 100.0])


def _scene(n: int, avoiding: bool) -> tuple[FollowerStates, list[Obstacle]]:
    params = fixed_wing_scale()
    rng = np.random.default_rng(n)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    radius = equilibrium_radius_m(params.formation, 3) * math.sqrt(max(n, 3) / 3.0)
    pos = LEADER + radius * direction
    vel = np.array([params.envelope.airspeed_cruise_m_s, 0.0, 0.0]) + rng.normal(size=(n, 3))
    if avoiding:
        # A tower inside the formation sphere: every follower is outside the solid but inside
        # the influence region (A, B ≥ 1.2·√3·R/2 > R).
        tower = Obstacle(LEADER, 0.5 * radius, 0.5 * radius)
    else:
        tower = Obstacle(np.array([700.0 + 2.0 * radius, 0.0, 100.0]), 30.0, 100.0)
    return FollowerStates(pos, vel), [tower]


def time_cycle(n: int, avoiding: bool, repeats: int, budget_s: float) -> float:
    """Median wall time (s) of one control cycle for ``n`` followers."""
    params = fixed_wing_scale()
    followers, obstacles = _scene(n, avoiding)
    memory = initial_memory(LEADER, [18.0, 0.0, 0.0], n, len(obstacles), params)
    out = control_cycle(memory, followers, TARGET, obstacles, params, 0.02)
    if avoiding:
        assert out.diagnostics.in_region.all(), "scene must put every follower in the region"
    start = time.perf_counter()
    control_cycle(memory, followers, TARGET, obstacles, params, 0.02)
    single = max(time.perf_counter() - start, 1e-6)
    loops = max(1, int(budget_s / single / repeats))
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(loops):
            control_cycle(memory, followers, TARGET, obstacles, params, 0.02)
        samples.append((time.perf_counter() - start) / loops)
    return statistics.median(samples)


def time_numpy_baseline(repeats: int) -> float:
    """Median wall time (s) of 100 element-wise NumPy operations on (3, 3) arrays."""
    a = np.linspace(0.1, 0.9, 9).reshape(3, 3)
    b = a[::-1].copy()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(200):
            for _ in range(25):
                c = a * b
                c = c + a
                c = np.sqrt(c)
                c = np.minimum(c, b)
        samples.append((time.perf_counter() - start) / 200)
    return statistics.median(samples)


def scaling_exponent(sizes: list[int], seconds: list[float]) -> float:
    """Slope of log(time) against log(N) (least squares)."""
    return float(np.polyfit(np.log(sizes), np.log(seconds), 1)[0])


def main(argv: list[str] | None = None) -> None:
    """Print the benchmark table (Markdown)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--budget-s", type=float, default=0.6, help="time per (N, scene)")
    args = parser.parse_args(argv)
    if any(n < 1 for n in args.sizes) or args.repeats < 1 or not args.budget_s > 0.0:
        parser.error("sizes and repeats must be ≥ 1 and the budget > 0")

    base = time_numpy_baseline(args.repeats)
    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, NumPy {np.__version__}; "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    print(f"Baseline: 100 NumPy ops on (3, 3) arrays = {base * 1e6:.1f} µs\n")
    print("| N | clear (µs) | avoiding (µs) | clear / baseline | µs per follower (clear) |")
    print("|---:|---:|---:|---:|---:|")
    clear_times = []
    for n in args.sizes:
        clear = time_cycle(n, False, args.repeats, args.budget_s)
        avoiding = time_cycle(n, True, args.repeats, args.budget_s)
        clear_times.append(clear)
        print(
            f"| {n} | {clear * 1e6:.0f} | {avoiding * 1e6:.0f} | {clear / base:.1f} | "
            f"{clear / n * 1e6:.2f} |"
        )
    large = [(n, t) for n, t in zip(args.sizes, clear_times, strict=True) if n >= 100]
    if len(large) >= 2:
        exponent = scaling_exponent([n for n, _ in large], [t for _, t in large])
        print(f"\nScaling exponent (clear, N ≥ 100): time ∝ N^{exponent:.2f}")


if __name__ == "__main__":
    main()
