"""Benchmark the emulator's physics step and its collision judging, optionally before/after.

Physics: for N aircraft, one physics step is either N calls of ``dynamics.step`` (plain floats) or
one call of ``dynamics.step_batch`` (NumPy struct-of-arrays). Judging: one call of
``world.judge`` for N aircraft positions, in a *clear* scene (every obstacle far from the fleet)
and a *near* scene (the fleet spread around a tower, nobody inside it). The positions are passed
as the emulator passes them: a list of (north, east, down) tuples for a scalar fleet, an (N, 3)
array once the fleet is stepped as a batch.

With ``--baseline REV`` the same measurements are also made on ``fake_autopilot/airframe.py``,
``dynamics.py`` and ``world.py`` as they were at git revision REV (read with ``git show`` and
loaded as separate modules), timed alternately with the current code in every repeat, so the
before/after ratios come from the same run on the same, possibly busy, host.

Usage::

    python -m tools.bench_physics [--sizes 1 3 10 30 100 1000] [--judge-sizes 3 100]
                                  [--seconds 0.5] [--repeats 5] [--baseline REV]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import subprocess
import sys
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fake_autopilot import airframe as airframe_module
from fake_autopilot import dynamics as dynamics_module
from fake_autopilot import world as world_module
from fake_autopilot.app import BATCH_MIN_AIRCRAFT

DT_S = 0.004  # the emulator's default 250 Hz physics rate
_ROOT = Path(__file__).resolve().parents[1]


class Impl:
    """One implementation under test: its airframe, dynamics and world modules."""

    def __init__(self, label: str, airframe: Any, dynamics: Any, world: Any) -> None:
        self.label = label
        self.airframe = airframe
        self.dynamics = dynamics
        self.world = world


def load_baseline(rev: str) -> Impl:
    """The three physics modules as they were at git revision ``rev``.

    Each file is read with ``git show`` and executed as a module of its own name
    (``_baseline_airframe`` ...); its imports of the other two are pointed at those modules.
    """
    short = _git("rev-parse", "--short", rev).strip()
    names = ("airframe", "dynamics", "world")
    loaded: dict[str, types.ModuleType] = {}
    for name in names:
        source = _git("show", f"{rev}:fake_autopilot/{name}.py")
        for other in names:
            source = source.replace(f"fake_autopilot.{other} ", f"_baseline_{other} ")
        module = types.ModuleType(f"_baseline_{name}")
        module.__file__ = f"<{short}:fake_autopilot/{name}.py>"
        sys.modules[module.__name__] = module
        exec(compile(source, module.__file__, "exec"), module.__dict__)
        loaded[name] = module
    return Impl(f"baseline {short}", loaded["airframe"], loaded["dynamics"], loaded["world"])


def _git(*args: str) -> str:
    done = subprocess.run(
        ["git", "-C", str(_ROOT), *args], capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        raise ValueError(f"git {' '.join(args)}: {done.stderr.strip()}")
    return done.stdout


# --------------------------------------------------------------------------- workloads
def _fleet(n: int, dyn: Any) -> tuple[list[Any], list[Any]]:
    """N aircraft in gentle, different manoeuvres, well above the ground."""
    rng = np.random.default_rng(n)
    states = [
        dyn.PlaneState(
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
        dyn.AttitudeCommand(
            float(rng.uniform(-0.5, 0.5)),
            float(rng.uniform(0.0, 0.1)),
            float(rng.uniform(0.2, 0.6)),
        )
        for _ in range(n)
    ]
    return states, cmds


def physics_runs(impl: Impl, n: int) -> tuple[Callable[[int], None], Callable[[int], None]]:
    """(scalar, batch): each advances the N-aircraft fleet by k steps."""
    dyn = impl.dynamics
    airframe = impl.airframe.Airframe.default()
    states, cmds = _fleet(n, dyn)
    batch_cmds = dyn.AttitudeCommands.from_commands(cmds)
    step, step_batch = dyn.step, dyn.step_batch

    def scalar(k: int) -> None:
        fleet = states
        for _ in range(k):
            fleet = [step(s, c, airframe, DT_S) for s, c in zip(fleet, cmds, strict=True)]

    def batch(k: int) -> None:
        fleet = dyn.PlaneStates.from_states(states)
        for _ in range(k):
            fleet = step_batch(fleet, batch_cmds, airframe, DT_S)

    return scalar, batch


def _formation(n: int) -> list[tuple[float, float, float]]:
    """N aircraft on a jittered 30 m grid about (0, 0) at 80–120 m, nobody closer than 2 m."""
    rng = np.random.default_rng(1000 + n)
    side = int(np.ceil(np.sqrt(n)))
    return [
        (
            30.0 * (k // side) + float(rng.uniform(-5, 5)),
            30.0 * (k % side) + float(rng.uniform(-5, 5)),
            float(rng.uniform(-120, -80)),
        )
        for k in range(n)
    ]


SCENES = {
    # Towers 700 m and 1.2 km away from a fleet spread over at most ~300 m.
    "clear": ((700.0, 0.0, 30.0, 150.0), (-400.0, 1200.0, 20.0, 150.0)),
    # A tower in the middle of the fleet's footprint, too thin to hold anybody.
    "near": ((15.0 + 0.5, 15.0 + 0.5, 0.5, 150.0), (700.0, 0.0, 30.0, 150.0)),
}


def judge_run(impl: Impl, n: int, scene: str) -> Callable[[int], None]:
    """k calls of ``judge`` for N aircraft in ``scene``; asserts the scene has no collision."""
    w = impl.world
    world = w.World(
        w.Home(47.397742, 8.545594, 488.0),
        tuple(w.Cylinder(*c) for c in SCENES[scene]),
        2.0,
    )
    points = _formation(n)
    positions: Any = points if n < BATCH_MIN_AIRCRAFT else np.array(points)
    judge = w.judge
    verdict = judge(positions, world, 0.0)
    if verdict.events or not verdict.ongoing == frozenset():
        raise AssertionError(f"the {scene} scene for {n} aircraft has collisions")

    def run(k: int) -> None:
        ongoing = verdict.ongoing
        for i in range(k):
            ongoing = judge(positions, world, i * DT_S, ongoing).ongoing

    return run


# --------------------------------------------------------------------------- timing
def _calibrate(run: Callable[[int], None], seconds: float) -> int:
    """Number of iterations per call that makes ``run`` take about ``seconds``."""
    k = 1
    while True:
        start = time.perf_counter()
        run(k)
        elapsed = time.perf_counter() - start
        if elapsed > seconds / 10 or k > 1 << 20:
            return max(1, int(k * seconds / max(elapsed, 1e-9)))
        k *= 2


def race(runs: list[Callable[[int], None]], seconds: float, repeats: int) -> list[list[float]]:
    """Seconds per iteration of each run, one list entry per repeat.

    The runs are timed one after the other inside every repeat, so a shared, busy host slows
    them alike and ratios of entries of the same repeat stay meaningful even when the absolute
    times swing.
    """
    ks = [_calibrate(run, seconds) for run in runs]
    times: list[list[float]] = [[] for _ in runs]
    for _ in range(repeats):
        for run, k, out in zip(runs, ks, times, strict=True):
            start = time.perf_counter()
            run(k)
            out.append((time.perf_counter() - start) / k)
    return times


def _median_ratio(slow: list[float], fast: list[float]) -> float:
    return statistics.median(a / b for a, b in zip(slow, fast, strict=True))


def _us(values: list[float], per: int = 1) -> str:
    return f"{statistics.median(values) * 1e6 / per:,.1f}"


# --------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and print Markdown tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 3, 10, 30, 100, 1000])
    parser.add_argument("--judge-sizes", type=int, nargs="+", default=[3, 100])
    parser.add_argument("--seconds", type=float, default=0.5, help="time per measurement")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--baseline", metavar="REV", help="git revision to compare against")
    args = parser.parse_args(argv)
    sizes = [*args.sizes, *args.judge_sizes]
    if any(n < 1 for n in sizes) or args.seconds <= 0 or args.repeats < 1:
        parser.error("sizes must be >= 1, seconds > 0, repeats >= 1")
    current = Impl("current", airframe_module, dynamics_module, world_module)
    try:
        baseline = load_baseline(args.baseline) if args.baseline else None
    except ValueError as exc:
        parser.error(str(exc))
    print(
        f"Python {platform.python_version()}, NumPy {np.__version__}, {platform.machine()}, "
        f"dt = {DT_S} s, RK4, default airframe, median of {args.repeats} repeats"
        + (f"; {baseline.label}" if baseline else "")
    )
    print()
    _physics_table(current, baseline, args.sizes, args.seconds, args.repeats)
    print()
    _judge_table(current, baseline, args.judge_sizes, args.seconds, args.repeats)
    return 0


def _physics_table(
    current: Impl, baseline: Impl | None, sizes: list[int], seconds: float, repeats: int
) -> None:
    head = "| N | scalar µs / aircraft step | batch µs / fleet step | batch / scalar speed |"
    rule = "|---:|---:|---:|---:|"
    if baseline:
        head += " before: scalar µs / aircraft step | scalar speed-up |"
        head += " before: batch µs / fleet step | batch speed-up |"
        rule += "---:|---:|---:|---:|"
    print(head)
    print(rule)
    for n in sizes:
        runs = list(physics_runs(current, n))
        if baseline:
            runs += list(physics_runs(baseline, n))
        times = race(runs, seconds, repeats)
        scalar, batch = times[0], times[1]
        row = f"| {n} | {_us(scalar, n)} | {_us(batch)} | {_median_ratio(scalar, batch):.2f} |"
        if baseline:
            old_scalar, old_batch = times[2], times[3]
            row += (
                f" {_us(old_scalar, n)} | {_median_ratio(old_scalar, scalar):.2f} "
                f"| {_us(old_batch)} | {_median_ratio(old_batch, batch):.2f} |"
            )
        print(row, flush=True)


def _judge_table(
    current: Impl, baseline: Impl | None, sizes: list[int], seconds: float, repeats: int
) -> None:
    head = "| N | scene | positions | judge µs / call |"
    rule = "|---:|---|---|---:|"
    if baseline:
        head += " before: µs / call | speed-up |"
        rule += "---:|---:|"
    print(head)
    print(rule)
    for n in sizes:
        for scene in SCENES:
            runs = [judge_run(current, n, scene)]
            if baseline:
                runs.append(judge_run(baseline, n, scene))
            times = race(runs, seconds, repeats)
            form = "tuples" if n < BATCH_MIN_AIRCRAFT else "array"
            row = f"| {n} | {scene} | {form} | {_us(times[0])} |"
            if baseline:
                row += f" {_us(times[1])} | {_median_ratio(times[1], times[0]):.2f} |"
            print(row, flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
