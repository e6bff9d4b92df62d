"""Benchmark of one control cycle of the formation law (not a test).

One cycle = virtual leader + every follower's formation and obstacle terms + Eq. 3 within the
envelope + the attitude-setpoint mapping, i.e. one :func:`companion.law.control_cycle` call,
with the fixed-wing preset. Followers sit on a sphere about the leader whose radius grows like
√N (constant spacing), flying cruise speed with a small random spread.

Two scenes: ``clear`` (one tower 700 m ahead, nobody in its influence region) and ``avoiding``
(a tower inside the formation sphere whose influence region holds every follower, so the
rotational field, the modulation and the braking all run).

Run ``python -m tools.bench.law`` (``--help`` for options). Times are medians over repeats of
this thread's CPU time per cycle (``time.thread_time``: on a shared host the wall clock also
counts the time other jobs hold the CPU). A baseline, 100 element-wise NumPy operations on
(3, 3) arrays, is timed alternately with every row, and each row also gives the median of the
per-repeat ratios to it, which is what to compare across machines and runs.

``--baseline REV`` also times the law as it was at git revision REV (``companion/law`` and
``companion/frames.py`` read with ``git show`` and imported under other names from a
temporary directory), alternately with the current one in every repeat, and prints the
before/after speed-ups of that same run.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import platform
import statistics
import sys
import tempfile
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import companion.law as law_now
import companion.law.formation  # noqa: F401  (``law.formation`` is read by the scenes)
from tools.bench.revision import git

SIZES = (3, 10, 100, 1000, 5000)
LEADER = np.array([0.0, 0.0, 100.0])
TARGET = np.array([1600.0, 0.0, 100.0])


def load_baseline(rev: str) -> types.ModuleType:
    """The law package (``companion/law/*.py`` and ``companion/frames.py``) at git revision REV.

    The files are read with ``git show``, their imports of each other pointed at other names
    (``_baseline_law``, ``_baseline_frames``), and written as real files under the temporary
    directory (``bench_law_<rev>``), so both versions live in one process and are timed
    alternately. Real files, because a compiled law caches its machine code next to its
    source: the baseline's cache stays there for the next run at that revision.
    """
    short = git("rev-parse", "--short", rev).strip()
    names = git("ls-tree", "--name-only", rev, "companion/law/").split()
    root = Path(tempfile.gettempdir()) / f"bench_law_{short}"
    files = {root / "_baseline_frames.py": git("show", f"{rev}:companion/frames.py")}
    for path in names:
        if path.endswith(".py"):
            files[root / "_baseline_law" / Path(path).name] = git("show", f"{rev}:{path}")
    for file, text in files.items():
        text = text.replace("companion.law.", "_baseline_law.").replace(
            "companion.law ", "_baseline_law "
        )
        text = text.replace("companion.frames", "_baseline_frames")
        file.parent.mkdir(parents=True, exist_ok=True)
        # Rewritten only when it differs: an unchanged file keeps its compiled cache valid.
        if not file.exists() or file.read_text() != text:
            file.write_text(text)
    sys.path.insert(0, str(root))
    return importlib.import_module("_baseline_law")


def _scene(law: Any, n: int, avoiding: bool) -> tuple[Any, list[Any]]:
    params = law.fixed_wing_scale()
    rng = np.random.default_rng(n)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    radius = law.formation.equilibrium_radius_m(params.formation, 3) * math.sqrt(max(n, 3) / 3.0)
    pos = LEADER + radius * direction
    vel = np.array([params.envelope.airspeed_cruise_m_s, 0.0, 0.0]) + rng.normal(size=(n, 3))
    if avoiding:
        # A tower inside the formation sphere: every follower is outside the solid but inside
        # the influence region (A, B ≥ 1.2·√3·R/2 > R).
        tower = law.Obstacle(LEADER, 0.5 * radius, 0.5 * radius)
    else:
        tower = law.Obstacle(np.array([700.0 + 2.0 * radius, 0.0, 100.0]), 30.0, 100.0)
    return law.FollowerStates(pos, vel), [tower]


def _cycle_runner(law: Any, n: int, avoiding: bool) -> Callable[[], object]:
    params = law.fixed_wing_scale()
    followers, obstacles = _scene(law, n, avoiding)
    memory = law.initial_memory(LEADER, [18.0, 0.0, 0.0], n, len(obstacles), params)
    out = law.control_cycle(memory, followers, TARGET, obstacles, params, 0.02)
    if avoiding and not out.diagnostics.in_region.all():
        raise RuntimeError("the avoiding scene must put every follower in the region")
    memory = out.memory  # as in a flight: the memory of the previous cycle
    return lambda: law.control_cycle(memory, followers, TARGET, obstacles, params, 0.02)


def _numpy_baseline() -> None:
    """100 element-wise NumPy operations on (3, 3) arrays."""
    a = np.linspace(0.1, 0.9, 9).reshape(3, 3)
    b = a[::-1].copy()
    for _ in range(25):
        c = a * b
        c = c + a
        c = np.sqrt(c)
        c = np.minimum(c, b)


def _per_call_s(fn: Callable[[], object], loops: int) -> float:
    start = time.thread_time()
    for _ in range(loops):
        fn()
    return (time.thread_time() - start) / loops


def time_row(n: int, repeats: int, budget_s: float, before: Any | None = None) -> dict[str, float]:
    """Median CPU time (s) per call of the baseline and both scenes, and the median ratios.

    With ``before`` (a law package from :func:`load_baseline`) both scenes are also timed on
    it, alternately with the current law, and ``<scene>_speedup`` is the median of the
    per-repeat ratios before / now.
    """
    runners = {
        "baseline": _numpy_baseline,
        "clear": _cycle_runner(law_now, n, False),
        "avoiding": _cycle_runner(law_now, n, True),
    }
    if before is not None:
        runners["clear_before"] = _cycle_runner(before, n, False)
        runners["avoiding_before"] = _cycle_runner(before, n, True)
    per_row = budget_s / repeats / len(runners)
    loops = {k: max(1, int(per_row / max(_per_call_s(f, 3), 1e-7))) for k, f in runners.items()}
    samples: dict[str, list[float]] = {k: [] for k in runners}
    for _ in range(repeats):
        for key, fn in runners.items():
            samples[key].append(_per_call_s(fn, loops[key]))
    result = {key: statistics.median(vals) for key, vals in samples.items()}
    for key in ("clear", "avoiding"):
        ratios = [c / b for c, b in zip(samples[key], samples["baseline"], strict=True)]
        result[f"{key}_ratio"] = statistics.median(ratios)
        if before is not None:
            gains = [b / c for c, b in zip(samples[key], samples[f"{key}_before"], strict=True)]
            result[f"{key}_speedup"] = statistics.median(gains)
    return result


def scaling_exponent(sizes: list[int], seconds: list[float]) -> float:
    """Slope of log(time) against log(N) (least squares)."""
    return float(np.polyfit(np.log(sizes), np.log(seconds), 1)[0])


def main(argv: list[str] | None = None) -> None:
    """Print the benchmark table (Markdown)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--sizes",
        type=int,
        nargs="+",
        default=list(SIZES),
        metavar="N",
        help=f"follower counts, one row each (default: {' '.join(map(str, SIZES))})",
    )
    parser.add_argument(
        "--repeats", type=int, default=7, help="timings per row; the median is reported (default 7)"
    )
    parser.add_argument(
        "--budget-s", type=float, default=1.5, metavar="S", help="CPU seconds per row (default 1.5)"
    )
    parser.add_argument("--baseline", metavar="REV", help="git revision to compare against")
    args = parser.parse_args(argv)
    if any(n < 1 for n in args.sizes) or args.repeats < 1 or not args.budget_s > 0.0:
        parser.error("sizes and repeats must be ≥ 1 and the budget > 0")
    before = None if args.baseline is None else load_baseline(args.baseline)

    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, NumPy {np.__version__}; "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    header = "| N | clear (µs) | avoiding (µs) | baseline (µs) | clear / baseline "
    header += "| avoiding / baseline | clear µs per follower |"
    rule = "|---:|---:|---:|---:|---:|---:|---:|"
    if before is not None:
        header += f" clear at {args.baseline} (µs) | avoiding at {args.baseline} (µs) "
        header += "| clear speed-up | avoiding speed-up |"
        rule += "---:|---:|---:|---:|"
    print(header)
    print(rule)
    clear_times = []
    for n in args.sizes:
        row = time_row(n, args.repeats, args.budget_s, before)
        clear_times.append(row["clear"])
        line = (
            f"| {n} | {row['clear'] * 1e6:.0f} | {row['avoiding'] * 1e6:.0f} "
            f"| {row['baseline'] * 1e6:.1f} | {row['clear_ratio']:.1f} "
            f"| {row['avoiding_ratio']:.1f} | {row['clear'] / n * 1e6:.2f} |"
        )
        if before is not None:
            line += (
                f" {row['clear_before'] * 1e6:.0f} | {row['avoiding_before'] * 1e6:.0f} "
                f"| {row['clear_speedup']:.2f} | {row['avoiding_speedup']:.2f} |"
            )
        print(line)
    large = [(n, t) for n, t in zip(args.sizes, clear_times, strict=True) if n >= 100]
    if len(large) >= 2:
        exponent = scaling_exponent([n for n, _ in large], [t for _, t in large])
        tail = scaling_exponent([n for n, _ in large[-2:]], [t for _, t in large[-2:]])
        print(
            f"\nScaling exponent (clear): N ≥ 100 fit N^{exponent:.2f}; "
            f"between the two largest sizes N^{tail:.2f}"
        )


if __name__ == "__main__":
    main()
