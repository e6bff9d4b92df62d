"""A scenario file flown in process: ``python -m tools.sim [SCENARIO]``.

The same flight as ``python -m tools.fly SCENARIO`` without the wire: the emulator's simulation
core and the companion's law and navigator in one process
(:func:`tools.simulation.file_flight.fly_scenario_file`). It writes the same ``summary.json``
(same keys, same meaning; the transport-only counters are 0 or null), ``summary.txt`` and plots,
judged by the file's ``[criteria]``, and ends with the same exit statuses.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from mavwire.cli import program_parser
from mavwire.exit_codes import ExitCode
from tools.cli import add_outputs, add_scenario, run_directory
from tools.report.summary import MissionOutcome, flight_summary, loiter_summary, write_summary
from tools.simulation.file_flight import FileFlight, fly_scenario_file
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


def _outcome(flight: FileFlight) -> MissionOutcome:
    """How the navigator ended the mission (the companion's own judgement)."""
    nav, record = flight.navigator, flight.record
    reason = None if nav.reason is None else nav.reason.name
    if nav.orbit is not None:
        orbit = nav.orbit
        done = reason == "LOITER_FLOWN"
        loiter = loiter_summary(
            record,
            orbit.center_m,
            orbit.radius_m,
            flight.loiter_captured_s,
            flight.loiter_second_turn_s,
            nav.progress.turns,
            done,
        )
        unlimited = orbit.end.name == "UNLIMITED"
        reached = done or (unlimited and flight.loiter_captured_s is not None)
        return MissionOutcome(reached, loiter["loiter_captured_s"], None, loiter)
    reached = reason == "GOAL"
    distance_m = math.dist(record.leader_pos_m[-1], nav.points_m[-1])
    return MissionOutcome(
        reached, float(record.time_s[-1]) if reached else float("inf"), distance_m
    )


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
    except KeyboardInterrupt:
        return int(ExitCode.SIGINT)
    wall_s = time.perf_counter() - start
    sim_s = float(flight.record.time_s[-1] - flight.record.time_s[0])
    summary = flight_summary(
        flight.record,
        flight.scenario.criteria,
        _outcome(flight),
        transport="in-process",
        scenario=str(path),
        sim_time_s=sim_s,
        wall_time_s=wall_s,
        x_realtime=sim_s / wall_s if wall_s > 0.0 else math.inf,
    )
    text = write_summary(out, flight.scenario.name, flight.record, summary, not args.no_plots)
    if not args.quiet:
        print(text)
        print(f"  summary and plots in   {out}")
    return int(summary["exit_status"])


if __name__ == "__main__":
    sys.exit(main())
