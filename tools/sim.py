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
from mavwire.cli import program_parser
from mavwire.exit_codes import ExitCode
from tools.cli import add_outputs, add_scenario, run_directory
from tools.report.summary import write_summary
from tools.simulation.file_flight import file_flight_summary, fly_scenario_file
from tools.simulation.inprocess import SimConfig
from tools.simulation.scenario_file import ScenarioFileError

_DESCRIPTION = (
    "Fly a scenario file in process: the emulator's dynamics and the companion's law "
    "and mission logic in one process, no sockets; the summary of python -m tools.fly."
)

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
    p = program_parser("python -m tools.sim", _DESCRIPTION, _EPILOG)
    add_scenario(p, "scenario file with a [mission] plan (default: mission_files/fw3_tower.toml)")
    add_outputs(p, "<scenario>-sim-<date-time>", "print nothing but errors")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (see ``--help``)."""
    args = build_parser().parse_args(argv)
    path: Path = args.scenario.resolve()
    out = run_directory(args.out, path, "-sim")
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
