"""One-command formation flight on localhost: ``python -m tools.fly [SCENARIO]``.

Starts the autopilot emulator and the companion computer as separate processes on free loopback
ports, acts as the ground station (uploads the scenario's mission and exclusion fences), shows a
live progress line while the formation flies, and ends with a summary as text and JSON and PNG
plots. The collisions in the summary are the emulator's world truth, not the companion's belief.

The flight is judged by the scenario file's ``[criteria]``
(:func:`tools.report.metrics.failed_criteria`)
and ends with one status of :class:`mavwire.exit_codes.ExitCode` (listed in ``--help``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from companion.law.formation import equilibrium_radius_m
from mavwire.cli import program_parser
from mavwire.exit_codes import ExitCode
from tools.cli import add_outputs, add_scenario, run_directory
from tools.flight.gcs import GroundStation
from tools.flight.hil import FlightResult, FlightSetupError, fly
from tools.flight.hil_record import companion_law_params, hil_record
from tools.report.summary import MissionOutcome, flight_summary, loiter_summary, write_summary
from tools.simulation.scenario_file import ScenarioFileError, load_scenario_file

_DESCRIPTION = (
    "Fly a fixed-wing formation on localhost: the autopilot emulator and the companion "
    "computer as two processes talking MAVLink 2 over UDP, this launcher as their "
    "ground station."
)

_EPILOG = """\
exit status:
  0    every [criteria] of the scenario met (e.g. the goal reached, or the plan's final
       loiter flown), no collision
  1    internal error (a traceback on stderr, or the companion's in companion.stderr.txt)
  2    bad arguments or scenario file (one line names the file and the table, key or obstacle)
  3    the flight could not be set up (a program did not start, an upload failed, OFFBOARD
       refused, no telemetry)
  4    a link was lost in flight
  5    a collision (aircraft-obstacle, aircraft-aircraft or ground), judged by the emulator
  6    no collision, but a criterion failed (the goal not reached, envelope, a bound missed)
  130  interrupted (Ctrl-C)

outputs (in --out): summary.txt, summary.json, plots/*.png, emulator.tlog (MAVLink log),
events.jsonl and truth.csv (emulator world truth), companion.jsonl (every control cycle),
and both programs' stderr.
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (``--help`` documents every option and exit status)."""
    p = program_parser("python -m tools.fly", _DESCRIPTION, _EPILOG)
    add_scenario(
        p,
        "scenario file with a [mission] plan (default: mission_files/fw3_tower.toml, "
        "three followers avoiding a tower)",
    )
    p.add_argument(
        "--clock",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="emulator clock: lockstep (deterministic, as fast as the machine allows; default) "
        "or realtime (wall clock × --speedup)",
    )
    p.add_argument(
        "--speedup",
        type=float,
        default=1.0,
        metavar="K",
        help="realtime clock: simulated seconds per wall second (default 1)",
    )
    add_outputs(p, "<scenario>-<date-time>", "no progress line, only the summary")
    return p


class _Progress:
    """A live status line on stderr: simulated time, distance to goal, formation error."""

    def __init__(self, gcs_positions: Any, formation_radius_m: float, quiet: bool) -> None:
        self._quiet = quiet
        self._tty = sys.stderr.isatty()
        self._start = time.monotonic()
        self._last_line = 0.0
        self._radius = formation_radius_m
        self._positions = gcs_positions

    def __call__(self, record: dict[str, Any]) -> None:
        if self._quiet:
            return
        leader = np.asarray(record["leader"]["pos_m"])
        loiter = record.get("loiter")
        if loiter is not None and loiter["captured_s"] is not None:
            where = f"loiter {loiter['turns']:4.2f} turns"
        else:
            goal = np.asarray(record["target_m"] if loiter is None else loiter["center_m"])
            where = f"goal {np.linalg.norm(goal - leader):6.0f} m"
        wall = time.monotonic() - self._start
        line = (
            f"t {record['t_s']:7.1f} s sim | {where} | "
            f"formation error {self._formation_error(record)} | "
            f"modes {''.join(str(a.get('avoidance', 0)) for a in record['aircraft'])} | "
            f"x{record['t_s'] / max(wall, 1e-9):5.1f} real time"
        )
        if self._tty:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        elif wall - self._last_line >= 5.0:
            print(line, file=sys.stderr, flush=True)
            self._last_line = wall

    def _formation_error(self, record: dict[str, Any]) -> str:
        samples = self._positions()
        if not samples:
            return "   - m"
        leader = np.asarray(record["leader"]["pos_m"])
        leader_vel = np.asarray(record["leader"]["vel_m_s"])
        # The ground station's positions are older than the companion's latest cycle: compare
        # each with the leader moved back to that sample's time.
        dist = [
            np.linalg.norm(p - (leader - leader_vel * (record["t_s"] - t_s))) for t_s, p in samples
        ]
        return f"{math.sqrt(np.mean([(d - self._radius) ** 2 for d in dist])):5.1f} m"

    def done(self) -> None:
        if self._tty and not self._quiet:
            print(file=sys.stderr)


def _cycles(log_path: Path) -> list[dict[str, Any]]:
    """The companion's complete cycle records, in order."""
    with log_path.open() as f:
        return [json.loads(line) for line in f if line.endswith("\n")]


def companion_outcome(
    cycles: list[dict[str, Any]], record: Any, companion_code: int, goal_radius_m: float
) -> MissionOutcome:
    """How the companion's mission ended, read back from its log (its own end condition).

    Times are the autopilot's (``t_s``), as the record's. A loiter is captured when the leader
    first comes within the goal radius of the circle; the plan is complete once the companion
    has flown it (its turns or time; an unlimited loiter once captured). Without a loiter the
    mission is complete when the leader is within the goal radius of the last waypoint; the
    formation centroid's arrival ("time_to_goal_s") can trail it by a fraction of a second.
    """
    final = cycles[-1]
    loiter = final.get("loiter")
    if loiter is not None:
        orbiting = [c for c in cycles if c.get("loiter", {}).get("captured_s") is not None]
        captured = orbiting[0]["t_s"] if orbiting else None
        second = next((c["t_s"] for c in orbiting if c["loiter"]["turns"] >= 1.0), None)
        summary = loiter_summary(
            record,
            loiter["center_m"],
            loiter["radius_m"],
            captured,
            second,
            loiter["turns"],
            loiter["done"],
        )
        unlimited = loiter["end"] == "unlimited"
        reached = companion_code == 0 and (
            bool(loiter["done"]) or (unlimited and captured is not None)
        )
        return MissionOutcome(
            reached, summary["loiter_captured_s"], None, summary, companion_exit=companion_code
        )
    distance_m = float(np.linalg.norm(np.subtract(final["leader"]["pos_m"], final["target_m"])))
    reached = companion_code == 0 and distance_m <= goal_radius_m + 1e-6
    return MissionOutcome(
        reached, final["t_s"] if reached else math.inf, distance_m, companion_exit=companion_code
    )


def _offboard_losses(events_path: Path) -> int:
    if not events_path.exists():
        return 0
    count = 0
    with events_path.open() as f:
        for line in f:
            event = json.loads(line)
            if event.get("event") == "mode" and event.get("reason") == "offboard_loss":
                count += 1
    return count


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (see ``--help``)."""
    args = build_parser().parse_args(argv)
    scenario_path: Path = args.scenario.resolve()
    try:
        scenario_file = load_scenario_file(scenario_path)
    except ScenarioFileError as exc:
        print(f"fly: {exc}", file=sys.stderr)
        return int(ExitCode.USAGE)
    scenario = scenario_file.emulator
    criteria = scenario_file.criteria
    out = run_directory(args.out, scenario_path)

    config, params = companion_law_params(scenario, scenario_path)
    radius = equilibrium_radius_m(params.formation, len(scenario.aircraft))
    positions: list[tuple[float, np.ndarray]] = []
    progress = _Progress(lambda: positions, formation_radius_m=radius, quiet=args.quiet)

    def on_progress(record: dict[str, Any], gcs: GroundStation) -> None:
        positions[:] = [
            (lpn.time_boot_ms / 1000.0, np.array([lpn.y, lpn.x, -lpn.z]))
            for lpn in (
                m["LOCAL_POSITION_NED"] for m in gcs.latest.values() if "LOCAL_POSITION_NED" in m
            )
        ]
        progress(record)

    if not args.quiet:
        print(
            f"fly: {scenario_path.name}: starting the emulator and the companion "
            "(the first run after an install or a change of the code compiles for about 10 s)",
            file=sys.stderr,
            flush=True,
        )
    try:
        result: FlightResult = fly(
            scenario_path,
            out,
            clock=args.clock,
            speedup=args.speedup,
            max_sim_time_s=args.max_sim_time_s or scenario_file.time_limit_s,
            progress=on_progress,
        )
    except FlightSetupError as exc:
        progress.done()
        print(f"fly: {exc}", file=sys.stderr)
        return int(ExitCode.SETUP_FAILED)
    except KeyboardInterrupt:
        progress.done()
        return int(ExitCode.SIGINT)
    progress.done()

    files = result.files
    try:
        record = hil_record(scenario, scenario_path, files.truth, files.companion_log, files.events)
    except (OSError, ValueError) as exc:
        print(
            f"fly: the flight left no usable record ({exc}); see {files.companion_stderr}",
            file=sys.stderr,
        )
        companion_code = result.companion_returncode
        return companion_code if companion_code > 0 else int(ExitCode.SETUP_FAILED)
    emu = result.emulator_summary
    sim_time = float(emu.get("sim_time_s", record.time_s[-1]))
    outcome = companion_outcome(
        _cycles(files.companion_log), record, result.companion_returncode, config.goal_radius_m
    )
    summary = flight_summary(
        record,
        criteria,
        outcome,
        transport="udp",
        scenario=str(scenario_path),
        companion_exit=result.companion_returncode,
        emulator_exit=result.emulator_returncode,
        rejected_setpoints=int(emu.get("rejected_setpoints", 0)),
        lockstep_timeouts=int(emu.get("lockstep_timeouts", 0)),
        offboard_losses=_offboard_losses(files.events),
        collisions=int(emu.get("collisions", 0)),
        sim_time_s=sim_time,
        wall_time_s=result.wall_time_s,
        x_realtime=sim_time / result.wall_time_s,
    )
    text = write_summary(files.directory, scenario_file.name, record, summary, not args.no_plots)
    print(text)
    print(f"  records and plots in   {files.directory}")
    return int(summary["exit_status"])


if __name__ == "__main__":
    sys.exit(main())
