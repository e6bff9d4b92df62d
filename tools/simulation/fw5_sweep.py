"""FW-5 robustness sweep: the loiter next to a tower over tower geometry and law options.

Usage::

    python -m tools.simulation.fw5_sweep [--bearings 0,45,...] [--offsets 30,40,60,-30] [--radii 30]
                              [--margins 0.35] [--directional on|off|both] [--workers 1]
                              [--csv PATH] [--json PATH] [--records DIR]

Each case is one :func:`tools.simulation.fw_scenarios.fw5` geometry (tower bearing, gap between
orbit
and tower surface, tower radius) flown by :func:`tools.simulation.inprocess.fly_loiter` with the
law's
fixed-wing preset, in which two avoidance options are replaced: ``mode_switch_margin`` (``inf``
never switches a latched side) and ``directional_safety``. A case passes when the FW-5
criteria hold (the ``[criteria]`` of ``mission_files/fw5_loiter.toml``, judged by
:func:`tools.report.metrics.failed_criteria`): orbit RMS of the formation
centroid over the judged laps, clearance to the solid tower, follower pair distance, envelope,
no collision. The table lists the numbers and, for a failing case, which criteria failed.

The default grid (eight bearings, three outside gaps and one inside, the suite's tower and
law) is 32 runs; every axis can be widened from the command line. Geometries that cannot be
built (a tower too large for its inside gap) are skipped and named on stderr.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import itertools
import json
import math
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.law.params import AvoidanceMode, LawParams, fixed_wing_scale
from tools.report import metrics
from tools.simulation import fw_scenarios as fw
from tools.simulation.inprocess import TrajectoryRecord, envelope_from_airframe, fly_loiter

DEFAULT_BEARINGS_DEG = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)
DEFAULT_OFFSETS_M = (30.0, 40.0, 60.0, -30.0)
DEFAULT_RADII_M = (30.0,)
DEFAULT_MARGINS = (0.35,)


@dataclass(frozen=True, slots=True)
class Fw5Case:
    """One point of the sweep.

    Attributes
    ----------
    bearing_deg, offset_m, radius_m : float
        Tower geometry, as the arguments of :func:`tools.simulation.fw_scenarios.fw5`.
    mode_switch_margin : float
        ``AvoidanceParams.mode_switch_margin`` (inf: a latched side never switches).
    directional_safety : bool
        ``AvoidanceParams.directional_safety``.
    """

    bearing_deg: float = 0.0
    offset_m: float = 40.0
    radius_m: float = 30.0
    mode_switch_margin: float = 0.35
    directional_safety: bool = True

    def scenario(self) -> fw.LoiterScenario:
        """The FW-5 geometry of this case."""
        return fw.fw5(self.bearing_deg, self.offset_m, self.radius_m)

    def label(self) -> str:
        """Short identifier, usable as a file name."""
        return (
            f"b{self.bearing_deg:g}_o{self.offset_m:g}_r{self.radius_m:g}"
            f"_m{self.mode_switch_margin:g}_{'dir' if self.directional_safety else 'rim'}"
        )


@dataclass(frozen=True, slots=True)
class Fw5Result:
    """Measured outcome of one case.

    Attributes
    ----------
    case : Fw5Case
    orbit_rms_m : float
        RMS of the centroid's orbit-radius error over the judged laps.
    orbit_error_max_m : float
        Largest |orbit-radius error| over the judged laps.
    min_clearance_m, min_pairwise_m : float
        Smallest distance of any follower to the solid tower, and between two followers.
    side_switches : int
        Times a latched rotation changed side (cw ↔ ccw, up ↔ down), summed over followers.
    failures : tuple of str
        The criteria missed (empty: pass).
    """

    case: Fw5Case
    orbit_rms_m: float
    orbit_error_max_m: float
    min_clearance_m: float
    min_pairwise_m: float
    side_switches: int
    failures: tuple[str, ...]

    @property
    def passed(self) -> bool:
        """Every FW-5 criterion met."""
        return not self.failures

    def row(self) -> dict[str, Any]:
        """Flat JSON/CSV row (case fields first)."""
        out: dict[str, Any] = dataclasses.asdict(self.case)
        out.update(
            orbit_rms_m=self.orbit_rms_m,
            orbit_error_max_m=self.orbit_error_max_m,
            min_clearance_m=self.min_clearance_m,
            min_pairwise_m=self.min_pairwise_m,
            side_switches=self.side_switches,
            passed=self.passed,
            failures="; ".join(self.failures),
        )
        return out


def law_for(case: Fw5Case) -> LawParams:
    """The fixed-wing preset for the suite's airframe with the case's two avoidance options."""
    law = fixed_wing_scale(envelope_from_airframe(fw.fw_airframe()))
    avoidance = dataclasses.replace(
        law.avoidance,
        mode_switch_margin=case.mode_switch_margin,
        directional_safety=case.directional_safety,
    )
    return dataclasses.replace(law, avoidance=avoidance)


def orbit_error_m(record: TrajectoryRecord, scenario: fw.LoiterScenario) -> np.ndarray:
    """Orbit-radius error of the formation centroid over the judged laps (after the capture)."""
    err = metrics.orbit_radius_error_m(record, np.array(scenario.center_m), scenario.radius_m)
    return err[record.time_s >= scenario.criteria.loiter_capture_s]


def orbit_rms_m(record: TrajectoryRecord, scenario: fw.LoiterScenario) -> float:
    """RMS of :func:`orbit_error_m`: the FW-5 orbit criterion."""
    return float(np.sqrt(np.mean(orbit_error_m(record, scenario) ** 2)))


def side_switches(mode: np.ndarray) -> int:
    """Changes from one rotation to another without passing through NONE, over (T, N) modes."""
    before, after = mode[:-1], mode[1:]
    none = int(AvoidanceMode.NONE)
    return int(np.count_nonzero((before != after) & (before != none) & (after != none)))


def judge(record: TrajectoryRecord, case: Fw5Case) -> Fw5Result:
    """Measure one flown case against the FW-5 criteria."""
    scenario = case.scenario()
    summary = metrics.summarize(record)
    rms = orbit_rms_m(record, scenario)
    return Fw5Result(
        case=case,
        orbit_rms_m=rms,
        orbit_error_max_m=float(np.abs(orbit_error_m(record, scenario)).max()),
        min_clearance_m=float(summary["min_clearance_m"]),
        min_pairwise_m=float(summary["min_pairwise_m"]),
        side_switches=side_switches(record.mode),
        failures=tuple(metrics.failed_criteria(dict(summary, orbit_rms_m=rms), scenario.criteria)),
    )


def fly_case(case: Fw5Case) -> TrajectoryRecord:
    """Fly one case in process (the suite's realistic airframe, inner-loop lags on)."""
    return fly_loiter(case.scenario(), params=law_for(case))


def run_case(case: Fw5Case, records_dir: Path | None = None) -> Fw5Result:
    """Fly and judge one case; optionally keep its record as ``<records_dir>/<label>.npz``."""
    record = fly_case(case)
    if records_dir is not None:
        record.save_npz(records_dir / f"{case.label()}.npz")
    return judge(record, case)


def buildable(case: Fw5Case) -> bool:
    """Whether :func:`tools.simulation.fw_scenarios.fw5` accepts the case's geometry."""
    try:
        case.scenario()
    except ValueError:
        return False
    return True


def grid(
    bearings_deg: Iterable[float],
    offsets_m: Iterable[float],
    radii_m: Iterable[float],
    margins: Iterable[float],
    directional: Iterable[bool],
) -> list[Fw5Case]:
    """Every combination, geometry varying slowest, law options fastest."""
    return [
        Fw5Case(b, o, r, m, d)
        for b, o, r, m, d in itertools.product(
            bearings_deg, offsets_m, radii_m, margins, directional
        )
    ]


def sweep(
    cases: Sequence[Fw5Case],
    workers: int = 1,
    records_dir: Path | None = None,
    progress: Callable[[Fw5Result], None] | None = None,
) -> list[Fw5Result]:
    """Run the cases (in ``workers`` processes when > 1), results in the order of ``cases``."""
    results: list[Fw5Result] = []
    if workers <= 1:
        for case in cases:
            results.append(run_case(case, records_dir))
            if progress is not None:
                progress(results[-1])
        return results
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for result in pool.map(run_case, cases, itertools.repeat(records_dir)):
            results.append(result)
            if progress is not None:
                progress(result)
    return results


HEADER = (
    "bearing",
    "offset",
    "radius",
    "margin",
    "safety",
    "orbit RMS",
    "max |err|",
    "clearance",
    "min pair",
    "switches",
    "verdict",
)


def table_row(result: Fw5Result) -> tuple[str, ...]:
    """One formatted table row."""
    c = result.case
    return (
        f"{c.bearing_deg:g}",
        f"{c.offset_m:g}",
        f"{c.radius_m:g}",
        f"{c.mode_switch_margin:g}",
        "dir" if c.directional_safety else "rim",
        f"{result.orbit_rms_m:.2f}",
        f"{result.orbit_error_max_m:.1f}",
        f"{result.min_clearance_m:.2f}",
        f"{result.min_pairwise_m:.1f}",
        f"{result.side_switches}",
        "PASS" if result.passed else "FAIL: " + "; ".join(result.failures),
    )


def format_table(results: Sequence[Fw5Result]) -> str:
    """Plain-text table (metres; ``safety`` dir = directional level, rim = rim level)."""
    rows = [HEADER, *(table_row(r) for r in results)]
    widths = [max(len(row[i]) for row in rows) for i in range(len(HEADER) - 1)]
    lines = [
        "  ".join(cell.rjust(w) for cell, w in zip(row[:-1], widths, strict=True)) + "  " + row[-1]
        for row in rows
    ]
    passed = sum(r.passed for r in results)
    lines.append(f"{passed}/{len(results)} cases pass")
    return "\n".join(lines)


def write_csv(results: Sequence[Fw5Result], path: Path) -> None:
    """One row per case with the fields of :meth:`Fw5Result.row`."""
    rows = [r.row() for r in results]
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else [])
        writer.writeheader()
        writer.writerows(rows)


def write_json(results: Sequence[Fw5Result], path: Path) -> None:
    """A JSON list of :meth:`Fw5Result.row` (inf written as the string "inf")."""

    def clean(value: Any) -> Any:
        return str(value) if isinstance(value, float) and not math.isfinite(value) else value

    rows = [{k: clean(v) for k, v in r.row().items()} for r in results]
    path.write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")


def _float_list(text: str) -> tuple[float, ...]:
    """Comma-separated numbers (``inf`` allowed, NaN refused) for argparse."""
    try:
        values = tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"not a comma-separated list of numbers: {text!r}"
        ) from exc
    if not values or any(math.isnan(v) for v in values):
        raise argparse.ArgumentTypeError(f"need at least one number and no NaN: {text!r}")
    return values


def _finite_list(text: str) -> tuple[float, ...]:
    values = _float_list(text)
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"values must be finite: {text!r}")
    return values


def _margin_list(text: str) -> tuple[float, ...]:
    values = _float_list(text)
    if any(v < 0.0 for v in values):
        raise argparse.ArgumentTypeError(f"margins must be >= 0 (inf: never switch): {text!r}")
    return values


_DIRECTIONAL = {"on": (True,), "off": (False,), "both": (True, False)}


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Command-line options (see the module docstring)."""
    parser = argparse.ArgumentParser(
        prog="python -m tools.simulation.fw5_sweep",
        description="Fly the FW-5 loiter-next-to-a-tower case over a grid of tower geometries "
        "and avoidance options and tabulate orbit RMS, clearance, min pair distance and verdict.",
    )
    parser.add_argument(
        "--bearings",
        type=_finite_list,
        default=DEFAULT_BEARINGS_DEG,
        help="tower bearings from the loiter centre, deg ENU (from east, counter-clockwise); "
        "default: every 45°",
    )
    parser.add_argument(
        "--offsets",
        type=_finite_list,
        default=DEFAULT_OFFSETS_M,
        help="gap orbit → tower surface, m; negative = tower inside the orbit "
        "(default: 30,40,60,-30)",
    )
    parser.add_argument(
        "--radii",
        type=_finite_list,
        default=DEFAULT_RADII_M,
        help="tower radii, m (default: 30)",
    )
    parser.add_argument(
        "--margins",
        type=_margin_list,
        default=DEFAULT_MARGINS,
        help="mode_switch_margin values, inf = never switch (default: 0.35, the preset)",
    )
    parser.add_argument(
        "--directional",
        choices=sorted(_DIRECTIONAL),
        default="on",
        help="directional_safety on (the preset), off, or both",
    )
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--csv", type=Path, help="write the results as CSV")
    parser.add_argument("--json", type=Path, help="write the results as JSON")
    parser.add_argument(
        "--records", type=Path, help="keep every run's trajectory record as DIR/<case>.npz"
    )
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    if args.records is not None and not args.records.is_dir():
        parser.error(f"--records {args.records} is not a directory")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Run the sweep, print the table; exit 0 if every case passes, 1 otherwise."""
    args = parse_args(argv)
    cases = grid(
        args.bearings, args.offsets, args.radii, args.margins, _DIRECTIONAL[args.directional]
    )
    skipped = [c for c in cases if not buildable(c)]
    for c in skipped:
        print(f"skipped (tower does not fit): {c.label()}", file=sys.stderr)
    cases = [c for c in cases if buildable(c)]
    print(f"{len(cases)} cases, {args.workers} worker(s)", file=sys.stderr)

    def progress(result: Fw5Result) -> None:
        verdict = "pass" if result.passed else "FAIL"
        print(f"  {result.case.label()}: {verdict}", file=sys.stderr, flush=True)

    results = sweep(cases, args.workers, args.records, progress)
    print(format_table(results))
    if args.csv is not None:
        write_csv(results, args.csv)
    if args.json is not None:
        write_json(results, args.json)
    return 0 if all(r.passed for r in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
