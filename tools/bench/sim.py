"""Benchmark of the in-process simulation of a scenario file (physics 250 Hz, control 50 Hz).

Usage::

    python -m tools.bench.sim [SCENARIO] [--repeat 3] [--top 15]

SCENARIO is a scenario file (default ``mission_files/fw3_tower.toml``, FW-3(a) with three
followers); one whose plan ends in a loiter is flown as
:func:`tools.simulation.inprocess.fly_loiter` flies it.
Pins itself to one CPU, flies the scenario once to load (or compile) the compiled physics,
then ``--repeat`` times without a profiler (median wall time → × real time), then once under
cProfile and reports where the time goes: the share of the emulator's physics (one
``fake_autopilot.dynamics.advance_fleet`` call per control period), its collision judging
(``fake_autopilot.world.CollisionScreen.clear`` per period, ``judge`` per physics step only
when the screen sees someone near), the law (``companion.law.cycle.control_cycle``) and the
rest (the simulation loop: frame conversion, setpoint packing, recording), plus the top entries
by own time. A benchmark, not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import io
import os
import platform
import pstats
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from mavwire.exit_codes import ExitCode
from tools.simulation.fw_scenarios import FW3_FILE
from tools.simulation.inprocess import SimConfig, TrajectoryRecord, fly_loiter, fly_scenario
from tools.simulation.scenario_file import LoiterScenario, ScenarioFileError, in_process_scenario

COMPONENTS = {
    "physics (dynamics.advance_fleet)": (("fake_autopilot/dynamics.py", "advance_fleet"),),
    "collision judging (world.CollisionScreen.clear, world.judge)": (
        ("fake_autopilot/world.py", "clear"),
        ("fake_autopilot/world.py", "judge"),
    ),
    "law (cycle.control_cycle)": (("companion/law/cycle.py", "control_cycle"),),
}


def _pin_to_one_cpu(cpu: int | None) -> str:
    """Run on a single CPU where the platform supports it (default: the last allowed one).

    The last one, because the lockstep emulator pins itself and its companion to the first.
    """
    if not hasattr(os, "sched_setaffinity"):
        return "not pinned (no sched_setaffinity)"
    allowed = os.sched_getaffinity(0)
    chosen = max(allowed) if cpu is None else cpu
    if chosen not in allowed:
        raise SystemExit(
            f"tools.bench.sim: CPU {chosen} is not available (allowed: {sorted(allowed)})"
        )
    os.sched_setaffinity(0, {chosen})
    return f"pinned to CPU {chosen}"


def _cumulative_s(stats: pstats.Stats, file_suffix: str, name: str) -> float:
    """Cumulative time of the function ``name`` defined in a file ending with ``file_suffix``."""
    total = 0.0
    for (filename, _line, func), row in stats.stats.items():  # type: ignore[attr-defined]
        if func == name and filename.replace(os.sep, "/").endswith(file_suffix):
            total += row[3]
    return total


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print a Markdown report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "scenario",
        nargs="?",
        type=Path,
        default=FW3_FILE,
        metavar="SCENARIO",
        help="scenario file (default: mission_files/fw3_tower.toml, FW-3(a) head-on tower; "
        "fw3b_tower_formation.toml: the leader avoids too; fw1_assembly.toml: assembly)",
    )
    parser.add_argument(
        "--repeat", type=int, default=3, help="unprofiled flights; the median is reported"
    )
    parser.add_argument(
        "--top", type=int, default=15, help="entries of the profile's own-time table"
    )
    parser.add_argument(
        "--physics-rate-hz",
        type=float,
        default=250.0,
        help="physics steps per second (a multiple of the 50 Hz control rate; default 250)",
    )
    parser.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: last)")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be ≥ 1")
    try:
        scenario = in_process_scenario(args.scenario)
    except ScenarioFileError as exc:
        print(f"tools.bench.sim: error: {exc}", file=sys.stderr)
        return int(ExitCode.USAGE)
    pinned = _pin_to_one_cpu(args.cpu)

    config = SimConfig(physics_rate_hz=args.physics_rate_hz)
    if isinstance(scenario, LoiterScenario):  # a loiter flies its judged laps to the end
        config = dataclasses.replace(config, stop_after_goal_s=None)

    def flight() -> TrajectoryRecord:
        if isinstance(scenario, LoiterScenario):
            return fly_loiter(scenario, config=config)
        return fly_scenario(scenario, config=config)

    flight()  # loads the compiled physics from numba's cache
    walls = []
    sim_s = 0.0
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        rec = flight()
        walls.append(time.perf_counter() - t0)
        sim_s = float(rec.time_s[-1])
    wall = statistics.median(walls)
    cycles = round(sim_s * config.control_rate_hz)

    profiler = cProfile.Profile()
    profiler.enable()
    flight()
    profiler.disable()
    stats = pstats.Stats(profiler)
    total = stats.total_tt  # type: ignore[attr-defined]

    print(f"# In-process simulation benchmark: {scenario.name}")
    print()
    print(
        f"Python {platform.python_version()}, {platform.machine()}, {pinned}; "
        f"{rec.pos_m.shape[1]} followers, physics {config.physics_rate_hz:g} Hz, "
        f"control {config.control_rate_hz:g} Hz, {sim_s:.1f} s simulated ({cycles} cycles)."
    )
    print()
    print("| quantity | value |")
    print("|---|---|")
    print(f"| wall time, median of {args.repeat} | {wall:.2f} s |")
    print(f"| × real time | {sim_s / wall:.1f} |")
    print(f"| per control cycle | {1e6 * wall / cycles:.0f} µs |")
    print()
    print(
        "Where the time goes (cProfile, cumulative; the profiler itself inflates call-heavy code):"
    )
    print()
    print("| component | share |")
    print("|---|---|")
    accounted = 0.0
    for label, functions in COMPONENTS.items():
        part = sum(_cumulative_s(stats, suffix, name) for suffix, name in functions)
        accounted += part
        print(f"| {label} | {100.0 * part / total:.0f} % |")
    print(f"| rest (recording, frames, loop) | {100.0 * (total - accounted) / total:.0f} % |")
    print()
    print(f"Top {args.top} by own time:")
    print()
    buffer = io.StringIO()
    pstats.Stats(profiler, stream=buffer).sort_stats("tottime").print_stats(args.top)
    lines = [ln for ln in buffer.getvalue().splitlines() if ln.strip()]
    start = next(i for i, ln in enumerate(lines) if ln.lstrip().startswith("ncalls"))
    print("```")
    print("\n".join(lines[start : start + args.top + 1]))
    print("```")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
