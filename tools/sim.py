"""A scenario file flown in process: ``python -m tools.sim [SCENARIO]``.

The same flight as ``python -m tools.fly SCENARIO`` without the wire: the emulator's simulation
core and the companion's law and navigator in one process
(:func:`tools.simulation.file_flight.fly_scenario_file`). It writes the same ``summary.json``
(same keys, same meaning; the transport-only counters are 0 or null), ``summary.txt`` and plots,
judged by the file's ``[criteria]``, and ends with the same exit statuses.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from companion.planner import NoSafePath
from mavwire.exit_codes import ExitCode
from tools.report.summary import write_summary
from tools.simulation.file_flight import file_flight_summary, fly_scenario_file
from tools.simulation.inprocess import SimConfig
from tools.simulation.scenario_file import ScenarioFileError

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENARIO = REPO_ROOT / "mission_files" / "fw3_tower.toml"

_EPILOG = """\
exit status:
  0    every [criteria] of the scenario met, no collision
  1    internal error (a traceback on stderr)
  2    bad arguments or scenario file (one line names the file and the table, key or obstacle)
  3    no safe path: with [companion] plan_path, no route round the obstacles reaches the goal
  5    a collision (aircraft-obstacle, aircraft-aircraft or ground)
  6    no collision, but a criterion failed (the goal not reached, envelope, a bound missed)
  130  interrupted (Ctrl-C)

outputs (in --out): summary.txt, summary.json (the keys of python -m tools.fly) and
plots/*.png.
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (``--help`` documents every option and exit status)."""
    p = argparse.ArgumentParser(
        prog="python -m tools.sim",
        description=(
            "Fly a scenario file in process: the emulator's dynamics and the companion's law "
            "and mission logic in one process, no sockets; the summary of python -m tools.fly."
        ),
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "scenario",
        nargs="?",
        type=Path,
        default=DEFAULT_SCENARIO,
        metavar="SCENARIO",
        help="scenario file with a [mission] plan (default: mission_files/fw3_tower.toml)",
    )
    p.add_argument(
        "--max-sim-time-s",
        type=float,
        default=None,
        metavar="S",
        help="end the flight after S simulated seconds (default: the scenario's [mission] "
        "time_limit_s, else fly to the goal)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="output directory (default: runs/<scenario>-sim-<date-time>)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (see ``--help``)."""
    args = build_parser().parse_args(argv)
    path: Path = args.scenario.resolve()
    out = args.out or REPO_ROOT / "runs" / f"{path.stem}-sim-{time.strftime('%Y%m%d-%H%M%S')}"
    start = time.perf_counter()
    try:
        flight = fly_scenario_file(path, SimConfig(wire_float32=True), args.max_sim_time_s)
    except ScenarioFileError as exc:
        print(f"sim: {exc}", file=sys.stderr)
        return int(ExitCode.USAGE)
    except NoSafePath as exc:
        print(f"sim: no safe path: {exc}", file=sys.stderr)
        return int(ExitCode.SETUP_FAILED)
    except KeyboardInterrupt:
        return int(ExitCode.SIGINT)
    summary = file_flight_summary(flight, time.perf_counter() - start)
    text = write_summary(out, flight.scenario.name, flight.record, summary, not args.no_plots)
    if not args.quiet:
        print(text)
        print(f"  summary and plots in   {out}")
    return int(summary["exit_status"])


if __name__ == "__main__":
    sys.exit(main())
