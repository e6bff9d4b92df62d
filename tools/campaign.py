"""Campaigns: a scenario family flown over seeds and avoidance modes, tabulated and plotted.

Usage::

    python -m tools.campaign FAMILY [--seeds N] [--first-seed S] [--modes individual,formation]
                             --out DIR [--workers K | --scheduler tcp://HOST:PORT]
                             [--max-sim-time-s S]

For every seed and mode the family's generator (:data:`tools.simulation.families.FAMILIES`)
writes a scenario file pair into ``DIR/scenarios/``; each file is then flown in process as
``python -m tools.sim`` flies it (:mod:`tools.simulation.file_flight`: the companion's law and
navigator) and judged by the same summary (:func:`tools.report.summary.flight_summary`: its own
``[criteria]``, and no collision). A run travels to its
worker as the text of its two files (:class:`Run`), so a worker needs the project's code but no
shared disk: the runs go to a local process pool (``--workers``, default: every CPU; 1 flies
them in this process) or, with ``--scheduler``, to a ``dask.distributed`` cluster (the
``campaign`` extra), the same task function either way, so the results are the same.

Outputs:

- ``DIR/campaign.csv``: one row per run (:data:`CSV_FIELDS`);
- ``DIR/campaign.md``: per mode, success rate, collisions, the share of runs keeping the 10 m
  safety distance and the medians (:func:`summary_markdown`);
- ``DIR/campaign.png``: the per-run values by mode (:func:`tools.report.plotting.plot_campaign`).

A progress bar runs on stderr. The exit status is 0 once the campaign ran, whatever the runs'
verdicts (they are the campaign's data, in the table); 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from mavwire.exit_codes import ExitCode
from tools.simulation.families import FAMILIES, MODES

CLEARANCE_SAFE_M = 10.0
"""The safety distance whose share of runs the summary reports."""

CSV_FIELDS = (
    "family",
    "seed",
    "mode",
    "success",
    "collisions",
    "min_clearance_m",
    "min_separation_m",
    "time_to_goal_s",
    "formation_rms_m",
    "failed_criteria",
)


@dataclass(frozen=True, slots=True)
class Run:
    """One flight of a campaign: which member, and the text of its scenario and plan files.

    Attributes
    ----------
    family, seed, mode : str, int, str
    files : tuple of (name, text)
        The scenario file first, then its plan; written side by side where the run is flown.
    """

    family: str
    seed: int
    mode: str
    files: tuple[tuple[str, str], ...]


@dataclass(frozen=True, slots=True)
class RunResult:
    """What one run measured (metres, seconds; inf for a time never reached).

    Attributes
    ----------
    success : bool
        Every ``[criteria]`` of the file met.
    collisions : int
        Collision events of the world truth.
    min_clearance_m, min_separation_m : float
        Smallest distance of a follower to a solid obstacle (negative inside), and between two
        followers.
    time_to_goal_s : float
        When the mission reached its goal as the companion's navigator judges it (the virtual
        leader at the goal sphere, or the final loiter captured); inf when it never did.
    formation_rms_m : float
        RMS of the formation radius error e_R over the run.
    failed : tuple of str
        The criteria missed, each with its value.
    """

    family: str
    seed: int
    mode: str
    success: bool
    collisions: int
    min_clearance_m: float
    min_separation_m: float
    time_to_goal_s: float
    formation_rms_m: float
    failed: tuple[str, ...]

    def row(self) -> dict[str, str]:
        """The CSV row: floats to the millimetre (millisecond), failures joined by "; "."""
        return {
            "family": self.family,
            "seed": str(self.seed),
            "mode": self.mode,
            "success": str(self.success).lower(),
            "collisions": str(self.collisions),
            "min_clearance_m": f"{self.min_clearance_m:.3f}",
            "min_separation_m": f"{self.min_separation_m:.3f}",
            "time_to_goal_s": f"{self.time_to_goal_s:.3f}",
            "formation_rms_m": f"{self.formation_rms_m:.3f}",
            "failed_criteria": "; ".join(self.failed),
        }


def fly_run(run: Run) -> RunResult:
    """The campaign's task: write the run's files to a scratch directory, fly and judge them."""
    with tempfile.TemporaryDirectory(prefix="campaign-") as scratch:
        for name, text in run.files:
            (Path(scratch) / name).write_text(text, encoding="utf-8")
        # The flight modules are loaded by the worker that flies, not by the program that plans.
        from tools.simulation.file_flight import file_flight_summary, fly_scenario_file

        start = time.perf_counter()
        flight = fly_scenario_file(Path(scratch) / run.files[0][0])
        summary = file_flight_summary(flight, time.perf_counter() - start)
    failed = summary["criteria_failed"]
    return RunResult(
        family=run.family,
        seed=run.seed,
        mode=run.mode,
        success=bool(summary["success"]),
        collisions=int(summary["collisions"]),
        min_clearance_m=float(summary["min_clearance_m"]),
        min_separation_m=float(summary["min_pairwise_m"]),
        time_to_goal_s=float(summary["leader_at_goal_s"]),
        formation_rms_m=float(summary["formation_rms_m"]),
        failed=tuple(failed),
    )


def plan_runs(
    family: str,
    seeds: Iterable[int],
    modes: Sequence[str],
    directory: Path,
    max_sim_time_s: float | None = None,
) -> list[Run]:
    """Write every (seed, mode) member of ``family`` into ``directory``; the runs, seed-major."""
    write = FAMILIES[family].write
    runs = []
    for seed in seeds:
        for mode in modes:
            path = write(seed, directory, mode=mode, time_limit_s=max_sim_time_s)
            plan = path.with_suffix(".plan")
            files = tuple((p.name, p.read_text(encoding="utf-8")) for p in (path, plan))
            runs.append(Run(family, seed, mode, files))
    return runs


class ProgressBar:
    """A plain-text progress bar on a stream: redrawn in place on a terminal, else a line for
    every tenth of the campaign."""

    WIDTH = 30

    def __init__(self, total: int, stream: TextIO | None = None) -> None:
        self._total = total
        self._stream = sys.stderr if stream is None else stream
        self._tty = self._stream.isatty()
        self._start = time.monotonic()
        self._done = 0
        self._ok = 0
        self._last_tenth = -1

    def __call__(self, result: RunResult) -> None:
        """Count one finished run and redraw."""
        self._done += 1
        self._ok += result.success
        tenth = 10 * self._done // max(self._total, 1)
        if not self._tty and tenth == self._last_tenth:
            return
        self._last_tenth = tenth
        elapsed = time.monotonic() - self._start
        eta = elapsed / self._done * (self._total - self._done)
        filled = self.WIDTH * self._done // max(self._total, 1)
        line = (
            f"[{'#' * filled}{'.' * (self.WIDTH - filled)}] {self._done}/{self._total} runs, "
            f"{self._ok} pass | {elapsed:5.0f} s, about {eta:4.0f} s to go"
        )
        end = "" if self._tty and self._done < self._total else "\n"
        print(("\r" if self._tty else "") + line, end=end, file=self._stream, flush=True)


def _local(runs: Sequence[Run], workers: int) -> Iterator[RunResult]:
    if workers <= 1:
        yield from map(fly_run, runs)
        return
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for future in as_completed([pool.submit(fly_run, run) for run in runs]):
            yield future.result()


def _dask(runs: Sequence[Run], scheduler: str) -> Iterator[RunResult]:
    import distributed

    with distributed.Client(scheduler) as client:
        futures = client.map(fly_run, runs, pure=False)
        for future in distributed.as_completed(futures):
            yield future.result()


def fly_runs(
    runs: Sequence[Run],
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[RunResult], None] | None = None,
) -> list[RunResult]:
    """Fly the runs on ``workers`` local processes, or on the dask cluster at ``scheduler``.

    Results come back in the order of ``runs`` whichever finished first.
    """
    results = {}
    stream = _local(runs, workers) if scheduler is None else _dask(runs, scheduler)
    for result in stream:
        results[(result.seed, result.mode)] = result
        if progress is not None:
            progress(result)
    return [results[(run.seed, run.mode)] for run in runs]


# --------------------------------------------------------------------------- outputs
def write_csv(results: Sequence[RunResult], path: Path) -> None:
    """One row per run, the columns of :data:`CSV_FIELDS`."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        writer.writeheader()
        writer.writerows(r.row() for r in results)


def _median(values: Iterable[float]) -> float:
    kept = [v for v in values if math.isfinite(v)]
    return statistics.median(kept) if kept else math.nan


def mode_summary(results: Sequence[RunResult]) -> dict[str, float]:
    """Aggregates of one mode's runs: rates in [0, 1], medians over the runs (time to goal over
    the runs that reached it)."""
    n = len(results)
    return {
        "runs": n,
        "success_rate": sum(r.success for r in results) / n,
        "collision_runs": sum(r.collisions > 0 for r in results),
        "collision_events": sum(r.collisions for r in results),
        "clearance_safe_share": sum(r.min_clearance_m >= CLEARANCE_SAFE_M for r in results) / n,
        "median_min_clearance_m": _median(r.min_clearance_m for r in results),
        "median_min_separation_m": _median(r.min_separation_m for r in results),
        "goal_reached_share": sum(math.isfinite(r.time_to_goal_s) for r in results) / n,
        "median_time_to_goal_s": _median(r.time_to_goal_s for r in results),
        "median_formation_rms_m": _median(r.formation_rms_m for r in results),
    }


def _cell(value: float) -> str:
    """A median in a table cell: one decimal, a dash when no run gave one."""
    return "–" if math.isnan(value) else f"{value:.1f}"


def summary_markdown(
    family: str, results: Sequence[RunResult], modes: Sequence[str], wall_time_s: float
) -> str:
    """The campaign's summary: the family, then one table row per mode."""
    seeds = sorted({r.seed for r in results})
    info = FAMILIES[family]
    lines = [
        f"# Campaign: {family}",
        "",
        f"{info.description}; safe path by construction: {info.safe_path}.",
        f"Seeds {seeds[0]}–{seeds[-1]} ({len(seeds)}), {len(results)} runs, "
        f"wall time {wall_time_s:.1f} s.",
        "",
        "| mode | runs | success | runs with collisions (events) | clearance ≥ 10 m "
        "| median min clearance m | median min separation m | goal reached "
        "| median time to goal s | median formation RMS m |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for mode in modes:
        s = mode_summary([r for r in results if r.mode == mode])
        medians = (_cell(s[key]) for key in ("median_min_clearance_m", "median_min_separation_m"))
        lines.append(
            f"| {mode} | {s['runs']} | {s['success_rate']:.0%} | {s['collision_runs']} "
            f"({s['collision_events']}) | {s['clearance_safe_share']:.0%} "
            f"| {' | '.join(medians)} | {s['goal_reached_share']:.0%} "
            f"| {_cell(s['median_time_to_goal_s'])} | {_cell(s['median_formation_rms_m'])} |"
        )
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- command line
def _modes(text: str) -> tuple[str, ...]:
    modes = tuple(part.strip() for part in text.split(",") if part.strip())
    unknown = [m for m in modes if m not in MODES]
    if not modes or unknown or len(set(modes)) != len(modes):
        raise argparse.ArgumentTypeError(
            f"expected distinct modes among {', '.join(MODES)}, got {text!r}"
        )
    return modes


def parser() -> argparse.ArgumentParser:
    """The command line (see the module docstring)."""
    p = argparse.ArgumentParser(
        prog="python -m tools.campaign",
        description="Fly a scenario family over seeds and avoidance modes in process; write "
        "DIR/campaign.csv (one row per run), DIR/campaign.md (per mode: success rate, "
        "collisions, share keeping 10 m clearance, medians) and DIR/campaign.png.",
        epilog="Families: "
        + "; ".join(f"{f.name}: {f.description}" for f in FAMILIES.values())
        + ". Exit status: 0 once the campaign ran (the runs' verdicts are in the table), "
        "2 for bad arguments.",
    )
    p.add_argument("family", metavar="FAMILY", choices=sorted(FAMILIES), help="the family")
    p.add_argument("--seeds", type=int, default=20, metavar="N", help="seeds per mode (20)")
    p.add_argument("--first-seed", type=int, default=0, metavar="S", help="first seed (0)")
    p.add_argument(
        "--modes",
        type=_modes,
        default=MODES[:2],
        metavar="LIST",
        help="comma-separated avoidance modes: individual (each follower avoids on its own), "
        "formation (the virtual leader avoids the obstacles inflated by R*), each also with "
        "+layer (the per-aircraft safety layer on) and +layer+plan (and the leader's route "
        "planned round the obstacles); default individual,formation",
    )
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="output directory (created; the scenario files go to DIR/scenarios)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="K",
        help="local worker processes (default: the CPU count; 1 flies in this process)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="fly on the dask.distributed cluster of this scheduler (tcp://HOST:PORT) instead "
        "of local processes; needs the 'campaign' extra",
    )
    p.add_argument(
        "--max-sim-time-s",
        type=float,
        default=None,
        metavar="S",
        help="end each flight after S seconds of simulated time (the files' [mission] "
        "time_limit_s; default: twice the straight flight to the goal; a loiter in process "
        "always flies its capture and judged laps)",
    )
    return p


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parsed and checked options (argparse exits 2 on bad ones)."""
    p = parser()
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error("--seeds must be >= 1")
    if args.first_seed < 0:
        p.error("--first-seed must be >= 0")
    if args.workers is not None and args.scheduler is not None:
        p.error("--workers and --scheduler exclude each other")
    if args.workers is not None and args.workers < 1:
        p.error("--workers must be >= 1")
    limit = args.max_sim_time_s
    if limit is not None and not (math.isfinite(limit) and limit > 0.0):
        p.error("--max-sim-time-s must be a finite number > 0")
    if args.scheduler is not None:
        try:
            import distributed  # noqa: F401
        except ImportError:
            p.error("--scheduler needs dask.distributed: pip install -e '.[campaign]'")
    return args


def run_campaign(args: argparse.Namespace) -> list[RunResult]:
    """Generate, fly and write the outputs of the campaign the options describe."""
    out: Path = args.out
    scenarios = out / "scenarios"
    scenarios.mkdir(parents=True, exist_ok=True)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    runs = plan_runs(args.family, seeds, args.modes, scenarios, args.max_sim_time_s)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    where = args.scheduler or f"{workers} local worker(s)"
    print(f"{args.family}: {len(runs)} runs on {where}", file=sys.stderr)
    start = time.monotonic()
    results = fly_runs(runs, workers, args.scheduler, ProgressBar(len(runs)))
    wall_time_s = time.monotonic() - start
    write_csv(results, out / "campaign.csv")
    text = summary_markdown(args.family, results, args.modes, wall_time_s)
    (out / "campaign.md").write_text(text, encoding="utf-8")
    from tools.report.plotting import plot_campaign

    plot_campaign(
        [r.row() for r in results], args.modes, out / "campaign.png", f"Campaign: {args.family}"
    )
    print(text, end="")
    return results


def main(argv: Sequence[str] | None = None) -> int:
    """Run the campaign; 0 once it ran, 2 for bad arguments (see the module docstring)."""
    run_campaign(parse_args(argv))
    return int(ExitCode.OK)


if __name__ == "__main__":
    raise SystemExit(main())
