"""Benchmark the emulator's physics step: scalar loop vs the vectorised batch path.

For N aircraft, one physics step is either N calls of ``dynamics.step`` (plain floats) or one
call of ``dynamics.step_batch`` (NumPy struct-of-arrays). The benchmark times both for several N
and prints a Markdown table: fleet steps per second (one step of all N aircraft), aircraft steps
per second, and the batch/scalar speed ratio measured in the same run.

Usage::

    python -m tools.bench_physics [--sizes 1 3 100 1000] [--seconds 0.5] [--repeats 5]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np

from fake_autopilot.airframe import Airframe
from fake_autopilot.dynamics import (
    AttitudeCommand,
    AttitudeCommands,
    PlaneState,
    PlaneStates,
    step,
    step_batch,
)

DT_S = 0.004  # the emulator's default 250 Hz physics rate


def _fleet(n: int) -> tuple[list[PlaneState], list[AttitudeCommand]]:
    """N aircraft in gentle, different manoeuvres, well above the ground."""
    rng = np.random.default_rng(n)
    states = [
        PlaneState(
            float(rng.uniform(-500, 500)),
            float(rng.uniform(-500, 500)),
            float(rng.uniform(-300, -100)),
            float(rng.uniform(15, 22)),
            float(rng.uniform(-0.1, 0.1)),
            float(rng.uniform(-3, 3)),
            float(rng.uniform(-0.3, 0.3)),
            float(rng.uniform(0.0, 0.1)),
        )
        for _ in range(n)
    ]
    cmds = [
        AttitudeCommand(
            float(rng.uniform(-0.5, 0.5)),
            float(rng.uniform(0.0, 0.1)),
            float(rng.uniform(0.2, 0.6)),
        )
        for _ in range(n)
    ]
    return states, cmds


def _calibrate(run: Callable[[int], None], seconds: float) -> int:
    """Number of steps per call that makes ``run`` take about ``seconds``."""
    k = 1
    while True:
        start = time.perf_counter()
        run(k)
        elapsed = time.perf_counter() - start
        if elapsed > seconds / 10 or k > 1 << 20:
            return max(1, int(k * seconds / max(elapsed, 1e-9)))
        k *= 2


def _timed_rate(run: Callable[[int], None], k: int) -> float:
    start = time.perf_counter()
    run(k)
    return k / (time.perf_counter() - start)


def measure(n: int, airframe: Airframe, seconds: float, repeats: int) -> tuple[float, float, float]:
    """Median (scalar, batch) fleet steps per second for ``n`` aircraft, and the median ratio.

    The two paths are timed alternately in each repeat, so a shared, busy host slows both alike
    and the ratio stays meaningful even when the absolute rates swing.
    """
    states, cmds = _fleet(n)
    batch_cmds = AttitudeCommands.from_commands(cmds)

    def scalar(k: int) -> None:
        fleet = states
        for _ in range(k):
            fleet = [step(s, c, airframe, DT_S) for s, c in zip(fleet, cmds, strict=True)]

    def batch(k: int) -> None:
        fleet = PlaneStates.from_states(states)
        for _ in range(k):
            fleet = step_batch(fleet, batch_cmds, airframe, DT_S)

    k_scalar = _calibrate(scalar, seconds)
    k_batch = _calibrate(batch, seconds)
    scalar_rates, batch_rates, ratios = [], [], []
    for _ in range(repeats):
        scalar_rates.append(_timed_rate(scalar, k_scalar))
        batch_rates.append(_timed_rate(batch, k_batch))
        ratios.append(batch_rates[-1] / scalar_rates[-1])
    return (
        statistics.median(scalar_rates),
        statistics.median(batch_rates),
        statistics.median(ratios),
    )


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the Markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 3, 10, 30, 100, 1000])
    parser.add_argument("--seconds", type=float, default=0.5, help="time per measurement")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    if any(n < 1 for n in args.sizes) or args.seconds <= 0 or args.repeats < 1:
        parser.error("sizes must be >= 1, seconds > 0, repeats >= 1")
    airframe = Airframe.default()
    print(
        f"Python {platform.python_version()}, NumPy {np.__version__}, "
        f"{platform.machine()}, dt = {DT_S} s, RK4, default airframe"
    )
    print()
    print(
        "| N | scalar fleet steps/s | batch fleet steps/s | scalar aircraft steps/s "
        "| batch aircraft steps/s | batch / scalar |"
    )
    print("|---:|---:|---:|---:|---:|---:|")
    for n in args.sizes:
        scalar, batch, ratio = measure(n, airframe, args.seconds, args.repeats)
        print(
            f"| {n} | {scalar:,.0f} | {batch:,.0f} | {scalar * n:,.0f} | {batch * n:,.0f} "
            f"| {ratio:.2f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
