"""Benchmark the emulator's physics and its collision judging, optionally before/after.

Physics, for N aircraft: N calls of ``dynamics.step`` per physics step (the compiled model on
plain floats), one call of the compiled fleet kernel ``dynamics.advance_fleet`` per physics step,
one call per control period (5 steps, with the position track and the velocities the in-process
simulation asks for).
The fleet kernel is also timed *interpreted*: the same workloads run in a child process started
with ``NUMBA_DISABLE_JIT=1``, where the model's definitions are plain Python, timed alternately
with the compiled ones in every repeat. Judging: one call of ``world.judge`` for N aircraft
positions, in a *clear* scene (every obstacle far from the fleet) and a *near* scene (the fleet
spread around a tower, nobody inside it), positions passed as the emulator passes them (rows of
floats below ``world.PAIR_TREE_MIN_AIRCRAFT`` aircraft, an (N, 3) array from there), and one call of
``world.CollisionScreen.clear`` on a control period's track.

With ``--baseline REV`` the step and judge measurements are also made on
``fake_autopilot/airframe.py``, ``dynamics.py``, ``world.py`` (and ``jit.py`` or ``point_mass.py``
where they exist) as
they were at git revision REV (read with ``git show`` and loaded as separate modules), timed
alternately with the current code in every repeat, so the before/after ratios come from the same
run on the same, possibly busy, host. ``--compile-times`` measures the import and first call of
the compiled physics in fresh processes, with an empty numba cache (cold) and with the cache it
left (warm).

Usage::

    python -m tools.bench.physics [--sizes 1 3 10 30 100 1000] [--judge-sizes 3 100]
                                  [--seconds 0.5] [--repeats 5] [--baseline REV]
                                  [--compile-times]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from fake_autopilot import airframe as airframe_module
from fake_autopilot import dynamics as dynamics_module
from fake_autopilot import world as world_module
from fake_autopilot.world import PAIR_TREE_MIN_AIRCRAFT
from tools.bench.revision import ROOT, git

DT_S = 0.004  # the emulator's default 250 Hz physics rate
SUBSTEPS = 5  # physics steps per 50 Hz control period


class Impl:
    """One implementation under test: its airframe, dynamics and world modules."""

    def __init__(self, label: str, airframe: Any, dynamics: Any, world: Any) -> None:
        self.label = label
        self.airframe = airframe
        self.dynamics = dynamics
        self.world = world


def load_baseline(rev: str) -> Impl:
    """The physics modules as they were at git revision ``rev``.

    Each file is read with ``git show``, its imports of the others pointed at the copies, and
    written to a temporary directory as a module of its own name (``_baseline_airframe`` ...),
    then imported from there: real files, so numba can cache what a compiled revision compiles.
    """
    short = git("rev-parse", "--short", rev).strip()
    present = set(git("ls-tree", "--name-only", rev, "fake_autopilot/").split())
    names = tuple(
        name
        for name in ("point_mass", "airframe", "jit", "dynamics", "world")
        if f"fake_autopilot/{name}.py" in present
    )
    folder = Path(_BASELINE_DIR.name) / short
    folder.mkdir(exist_ok=True)
    for name in names:
        source = git("show", f"{rev}:fake_autopilot/{name}.py")
        for other in names:
            source = source.replace(f"fake_autopilot.{other} ", f"_baseline_{other} ")
        (folder / f"_baseline_{name}.py").write_text(source, encoding="utf-8")
    sys.path.insert(0, str(folder))
    loaded = {name: importlib.import_module(f"_baseline_{name}") for name in names}
    return Impl(f"baseline {short}", loaded["airframe"], loaded["dynamics"], loaded["world"])


#: Where :func:`load_baseline` writes the old modules (removed when the process ends).
_BASELINE_DIR = tempfile.TemporaryDirectory(prefix="bench_physics_")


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


Run = Callable[[int], float]
"""``run(k)``: do a workload k times, return the seconds it took."""


def _timed(body: Callable[[int], None]) -> Run:
    def run(k: int) -> float:
        start = time.perf_counter()
        body(k)
        return time.perf_counter() - start

    return run


def physics_runs(impl: Impl, n: int) -> dict[str, Run]:
    """The physics workloads of ``impl`` for N aircraft, each advancing the fleet k times.

    ``step``: N calls of ``step`` per physics step; ``fleet``: one ``advance_fleet`` call per
    step; ``period``: one ``advance_fleet`` call of
    ``SUBSTEPS`` steps with track and velocities. The last two only where ``advance_fleet``
    exists (not in revisions before it).
    """
    dyn = impl.dynamics
    airframe = impl.airframe.Airframe.default()
    states, cmds = _fleet(n, dyn)
    step = dyn.step

    def scalar(k: int) -> None:
        fleet = states
        for _ in range(k):
            fleet = [step(s, c, airframe, DT_S) for s, c in zip(fleet, cmds, strict=True)]

    runs = {"step": _timed(scalar)}
    advance_fleet = getattr(dyn, "advance_fleet", None)
    if advance_fleet is not None:
        x0 = dyn.state_array(states)
        u = dyn.command_array(cmds)
        track = np.empty((SUBSTEPS, n, 3))
        velocity = np.empty((n, 3))

        def fleet(k: int) -> None:
            x, spare = x0.copy(), np.empty_like(x0)
            for _ in range(k):
                advance_fleet(x, u, airframe, DT_S, out=spare)
                x, spare = spare, x

        def period(k: int) -> None:
            x, spare = x0.copy(), np.empty_like(x0)
            for _ in range(k):
                advance_fleet(
                    x, u, airframe, DT_S, SUBSTEPS, out=spare, track=track, velocity=velocity
                )
                x, spare = spare, x

        runs["fleet"] = _timed(fleet)
        runs["period"] = _timed(period)
    return runs


class InterpretedWorker:
    """The current code's physics workloads in a child process with ``NUMBA_DISABLE_JIT=1``.

    The child (``python -m tools.bench.physics --worker``) reads one JSON request per line,
    ``[name, n, k]``, runs that workload of :func:`physics_runs` k times and answers with the
    seconds it took, so its runs can be timed alternately with in-process ones.
    """

    def __init__(self) -> None:
        self._child = subprocess.Popen(
            [sys.executable, "-m", "tools.bench.physics", "--worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            cwd=ROOT,
            env={**os.environ, "NUMBA_DISABLE_JIT": "1"},
        )

    def run(self, name: str, n: int) -> Run:
        """The workload ``name`` for N aircraft, run in the child."""
        return lambda k: self._ask(name, n, k)

    def _ask(self, name: str, n: int, k: int) -> float:
        assert self._child.stdin is not None and self._child.stdout is not None
        self._child.stdin.write(json.dumps([name, n, k]) + "\n")
        self._child.stdin.flush()
        answer = self._child.stdout.readline()
        if not answer:
            raise RuntimeError("the interpreted benchmark worker exited")
        return float(answer)

    def close(self) -> None:
        """End the child."""
        if self._child.stdin is not None:
            self._child.stdin.close()
        self._child.wait(timeout=30)


def _serve_worker() -> int:
    """The child side of :class:`InterpretedWorker`."""
    current = Impl("interpreted", airframe_module, dynamics_module, world_module)
    cache: dict[int, dict[str, Run]] = {}
    for line in sys.stdin:
        name, n, k = json.loads(line)
        runs = cache.setdefault(n, physics_runs(current, n))
        print(runs[name](k), flush=True)
    return 0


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
    positions: Any = [list(p) for p in points] if n < PAIR_TREE_MIN_AIRCRAFT else np.array(points)
    judge = w.judge
    verdict = judge(positions, world, 0.0)
    if verdict.events or not verdict.ongoing == frozenset():
        raise AssertionError(f"the {scene} scene for {n} aircraft has collisions")

    def run(k: int) -> None:
        ongoing = verdict.ongoing
        for i in range(k):
            ongoing = judge(positions, world, i * DT_S, ongoing).ongoing

    return _timed(run)


def screen_run(impl: Impl, n: int, scene: str) -> Run | None:
    """k calls of ``CollisionScreen.clear`` on a control period's track (None if absent)."""
    w = impl.world
    if not hasattr(w, "CollisionScreen"):
        return None
    world = w.World(
        w.Home(47.397742, 8.545594, 488.0), tuple(w.Cylinder(*c) for c in SCENES[scene]), 2.0
    )
    screen = w.CollisionScreen(world)
    track = np.repeat(np.array(_formation(n))[None], SUBSTEPS, axis=0)
    clear = screen.clear

    def run(k: int) -> None:
        for _ in range(k):
            clear(track)

    return _timed(run)


# --------------------------------------------------------------------------- timing
def _calibrate(run: Run, seconds: float) -> int:
    """Number of iterations per call that makes ``run`` take about ``seconds``."""
    k = 1
    while True:
        elapsed = run(k)
        if elapsed > seconds / 10 or k > 1 << 20:
            return max(1, int(k * seconds / max(elapsed, 1e-9)))
        k *= 2


def race(runs: list[Run], seconds: float, repeats: int) -> list[list[float]]:
    """Seconds per iteration of each run, one list entry per repeat.

    The runs are timed one after the other inside every repeat, so a shared, busy host slows
    them alike and ratios of entries of the same repeat stay meaningful even when the absolute
    times swing.
    """
    ks = [_calibrate(run, seconds) for run in runs]
    times: list[list[float]] = [[] for _ in runs]
    for _ in range(repeats):
        for run, k, out in zip(runs, ks, times, strict=True):
            out.append(run(k) / k)
    return times


def _median_ratio(slow: list[float], fast: list[float]) -> float:
    return statistics.median(a / b for a, b in zip(slow, fast, strict=True))


def _us(values: list[float], per: int = 1) -> str:
    return f"{statistics.median(values) * 1e6 / per:,.1f}"


# --------------------------------------------------------------------------- compile times
_FIRST_CALL = """
import time
start = time.perf_counter()
import numba
numba_s = time.perf_counter() - start
from fake_autopilot import dynamics, world
import_s = time.perf_counter() - start
from fake_autopilot.airframe import Airframe
state = dynamics.PlaneState(0.0, 0.0, -100.0, 18.0, 0.0, 0.0, 0.0, 0.05)
cmd = dynamics.AttitudeCommand(0.1, 0.05, 0.5)
dynamics.step(state, cmd, Airframe(), 0.004)
x = dynamics.state_array([state])
dynamics.advance_fleet(x, dynamics.command_array([cmd]), Airframe(), 0.004, 5)
print(numba_s, import_s, time.perf_counter() - start)
"""


def compile_times() -> list[tuple[str, float, float, float]]:
    """(label, numba import s, physics import s, import + first calls s) in fresh processes.

    The first process gets an empty numba cache directory, so it compiles every entry point;
    the second finds what the first cached there.
    """
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold (empty cache)", "warm (cached)"):
            done = subprocess.run(
                [sys.executable, "-c", _FIRST_CALL],
                capture_output=True,
                text=True,
                cwd=ROOT,
                env=env,
                check=True,
            )
            numba_s, import_s, total_s = map(float, done.stdout.split())
            rows.append((label, numba_s, import_s, total_s))
    return rows


# --------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and print Markdown tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes",
        type=int,
        nargs="+",
        default=[1, 3, 10, 30, 100, 1000],
        metavar="N",
        help="fleet sizes for the physics rows (default: 1 3 10 30 100 1000)",
    )
    parser.add_argument(
        "--judge-sizes",
        type=int,
        nargs="+",
        default=[3, 100],
        metavar="N",
        help="fleet sizes for the collision-judging rows (default: 3 100)",
    )
    parser.add_argument(
        "--seconds",
        type=float,
        default=0.5,
        help="wall time spent on each measurement, per repeat (default: 0.5)",
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=5,
        help="alternating repeats; each row reports the median (default: 5)",
    )
    parser.add_argument(
        "--baseline",
        metavar="REV",
        help="also time the physics and judging of this git revision, alternately with the "
        "current code, and report per-repeat speed-ups",
    )
    parser.add_argument(
        "--compile-times",
        action="store_true",
        help="also measure start-up in fresh processes: cold (empty numba cache, everything "
        "compiles) and warm (cache loaded)",
    )
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return _serve_worker()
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
        f"load average {os.getloadavg()[0]:.1f}, dt = {DT_S} s, RK4, default airframe, "
        f"median of {args.repeats} repeats" + (f"; {baseline.label}" if baseline else "")
    )
    print()
    worker = InterpretedWorker()
    try:
        _physics_table(current, worker, baseline, args.sizes, args.seconds, args.repeats)
    finally:
        worker.close()
    print()
    _judge_table(current, baseline, args.judge_sizes, args.seconds, args.repeats)
    if args.compile_times:
        print()
        print("| start-up | import numba s | import physics s | import + first calls s |")
        print("|---|---:|---:|---:|")
        for label, numba_s, import_s, total_s in compile_times():
            print(f"| {label} | {numba_s:.2f} | {import_s:.2f} | {total_s:.2f} |")
    return 0


def _physics_table(
    current: Impl,
    worker: InterpretedWorker,
    baseline: Impl | None,
    sizes: list[int],
    seconds: float,
    repeats: int,
) -> None:
    head = (
        "| N | step µs / aircraft step | kernel µs / fleet step | kernel µs / aircraft step "
        f"| kernel µs / control period ({SUBSTEPS} steps) "
        "| interpreted kernel µs / fleet step | compiled / interpreted kernel speed |"
    )
    rule = "|---:|---:|---:|---:|---:|---:|---:|"
    if baseline:
        head += " before: step µs / aircraft step | step speed-up |"
        head += f" before: kernel µs / control period ({SUBSTEPS} steps) | kernel speed-up |"
        rule += "---:|---:|---:|---:|"
    print(head)
    print(rule)
    for n in sizes:
        mine = physics_runs(current, n)
        names = ["step", "fleet", "period"]
        runs = [mine[name] for name in names] + [worker.run("fleet", n)]
        if baseline:
            old = physics_runs(baseline, n)
            runs += [old["step"], old["period"]]
        times = race(runs, seconds, repeats)
        step, fleet, period, interpreted = times[:4]
        row = (
            f"| {n} | {_us(step, n)} | {_us(fleet)} | {_us(fleet, n)} | {_us(period)} "
            f"| {_us(interpreted)} | {_median_ratio(interpreted, fleet):.0f} |"
        )
        if baseline:
            old_step, old_period = times[4], times[5]
            row += (
                f" {_us(old_step, n)} | {_median_ratio(old_step, step):.2f} "
                f"| {_us(old_period)} | {_median_ratio(old_period, period):.2f} |"
            )
        print(row, flush=True)


def _judge_table(
    current: Impl, baseline: Impl | None, sizes: list[int], seconds: float, repeats: int
) -> None:
    head = f"| N | scene | positions | judge µs / call | screen µs / period ({SUBSTEPS} steps) |"
    rule = "|---:|---|---|---:|---:|"
    if baseline:
        head += " before: judge µs / call | speed-up |"
        rule += "---:|---:|"
    print(head)
    print(rule)
    for n in sizes:
        for scene in SCENES:
            screen = screen_run(current, n, scene)
            assert screen is not None
            runs = [judge_run(current, n, scene), screen]
            if baseline:
                runs.append(judge_run(baseline, n, scene))
            times = race(runs, seconds, repeats)
            form = "rows of floats" if n < PAIR_TREE_MIN_AIRCRAFT else "array"
            row = f"| {n} | {scene} | {form} | {_us(times[0])} | {_us(times[1])} |"
            if baseline:
                row += f" {_us(times[2])} | {_median_ratio(times[2], times[0]):.2f} |"
            print(row, flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
