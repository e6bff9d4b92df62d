"""Replay a flight from its ``.tlog``: ``python -m tools.replay RUN_DIR_OR_TLOG``.

Three uses, none of which flies anything:

- rebuild the summary (``summary.txt``, ``summary.json``) and every plot of a flight from its
  tlog alone (:mod:`tools.flight.tlog_record`), into ``--out`` (default: ``replay/`` in the run
  directory, or ``<tlog stem>-replay/`` beside a bare tlog);
- ``--compare A B``: two flights side by side, one table of the key metrics (printed and
  written as ``compare.md``) and one figure (``compare.png``: each flight's plan view and
  distances);
- ``--udp HOST:PORT [--speed K]``: re-send the tlog's frames, one datagram each, with their
  recorded timing divided by K, so MAVProxy or QGroundControl watch the flight as if live.

A tlog cut short (a killed flight, a damaged copy) is replayed up to its first unreadable
record; one line on stderr says where it stopped.

What the tlog does not carry comes from the scenario file the flight flew: the launcher copies
it with its plan into the run directory's ``scenario/``; a bare tlog takes ``--scenario`` (or
the ``scenario/`` directory beside it). The process facts of the flight (the programs' exit
statuses, wall time, rejected setpoints, lockstep timeouts) are not on the wire: they are null
in a replayed summary, and the verdict takes the companion as having exited normally.
"""

from __future__ import annotations

import argparse
import math
import socket
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavwire.cli import program_parser
from mavwire.exit_codes import ExitCode
from tools.flight.hil_record import companion_law_params
from tools.flight.tlog_record import Tlog, TlogFrame, read_tlog, tlog_record
from tools.fly import companion_outcome
from tools.report.summary import flight_summary, write_summary
from tools.simulation.inprocess import TrajectoryRecord
from tools.simulation.scenario_file import ScenarioFileError, load_scenario_file

__all__ = ["Replay", "build_parser", "load_replay", "main", "send_udp"]

TLOG_NAME = "emulator.tlog"
SCENARIO_DIR = "scenario"

_DESCRIPTION = (
    "Replay a formation flight from its MAVLink log (emulator.tlog): rebuild its summary and "
    "plots, compare two flights, or re-send it over UDP to a ground station."
)

_EPILOG = """\
input: a run directory of python -m tools.fly (its emulator.tlog and scenario/ copy) or a
.tlog file (its scenario from --scenario, else the scenario/ directory beside it).

exit status:
  0    replayed: the flight met every [criteria] of its scenario (--compare, --udp: done)
  1    internal error (a traceback on stderr)
  2    bad arguments, or an input that is missing, unreadable or holds no flight (one line)
  5    the replayed flight had a collision
  6    the replayed flight failed a criterion (the goal not reached, envelope, a bound missed)
  130  interrupted (Ctrl-C)

outputs (in --out): summary.txt, summary.json, plots/*.png; with --compare, compare.md and
compare.png.
"""

#: The metrics the comparison table shows: summary key, label, format.
COMPARE_ROWS = (
    ("verdict", "verdict", "s"),
    ("sim_time_s", "simulated time [s]", ".1f"),
    ("leader_at_goal_s", "leader at goal [s]", ".1f"),
    ("time_to_goal_s", "centroid at goal [s]", ".1f"),
    ("formation_rms_m", "formation RMS e_R [m]", ".2f"),
    ("radius_error_max_m", "max radius error [m]", ".2f"),
    ("reformation_time_s", "re-formation time [s]", ".1f"),
    ("min_pairwise_m", "min separation [m]", ".1f"),
    ("min_clearance_m", "min obstacle clearance [m]", ".1f"),
    ("collisions", "collisions", "d"),
    ("airspeed_min_m_s", "min airspeed [m/s]", ".2f"),
    ("bank_abs_max_deg", "max bank [deg]", ".1f"),
    ("offboard_losses", "OFFBOARD losses", "d"),
)


class ReplayError(Exception):
    """The input cannot be replayed (the message is the one line to show)."""


@dataclass
class Replay:
    """One flight rebuilt from its tlog: ``name`` is the run's (directory or tlog stem),
    ``mission_name`` the scenario's ``[mission] name``."""

    name: str
    mission_name: str
    tlog_path: Path
    scenario_path: Path
    tlog: Tlog
    record: TrajectoryRecord
    summary: dict[str, Any]

    @property
    def stopped_line(self) -> str | None:
        """The one line saying where a damaged tlog stopped (None for a whole one)."""
        t = self.tlog
        if t.stopped_at_byte is None:
            return None
        return (
            f"replay: {self.tlog_path}: stopped at byte {t.stopped_at_byte} of {t.size_bytes} "
            f"({t.stop_reason}); replayed {len(t.frames)} frames, {t.sim_time_s:.2f} s of "
            "simulated time"
        )


def _locate(path: Path, scenario: Path | None) -> tuple[Path, Path]:
    """The tlog and the scenario file of a run directory or a tlog."""
    if path.is_dir():
        tlog, beside = path / TLOG_NAME, path / SCENARIO_DIR
    else:
        tlog, beside = path, path.parent / SCENARIO_DIR
    if not tlog.is_file():
        raise ReplayError(f"{tlog}: no such tlog")
    if scenario is None:
        found = sorted(beside.glob("*.toml")) if beside.is_dir() else []
        if len(found) != 1:
            raise ReplayError(
                f"{tlog}: no scenario file to replay it with ({beside}/ holds "
                f"{len(found)} .toml files, one expected); pass --scenario FILE"
            )
        scenario = found[0]
    return tlog, scenario


def load_replay(path: str | Path, scenario: str | Path | None = None) -> Replay:
    """Rebuild the flight of the run directory or tlog at ``path``: record and summary.

    Raises
    ------
    ReplayError
        When the tlog or its scenario is missing or unreadable, or holds no flight.
    """
    tlog_path, scenario_path = _locate(Path(path), None if scenario is None else Path(scenario))
    try:
        scenario_file = load_scenario_file(scenario_path)
    except ScenarioFileError as exc:
        raise ReplayError(str(exc)) from None
    try:
        tlog = read_tlog(tlog_path)
    except OSError as exc:
        raise ReplayError(f"{tlog_path}: {exc.strerror or exc}") from None
    try:
        record, cycles, counts = tlog_record(tlog, scenario_file)
    except ValueError as exc:
        raise ReplayError(f"{tlog_path}: {exc}") from None
    config, _ = companion_law_params(scenario_file.emulator, scenario_path)
    outcome = companion_outcome(cycles, record, 0, config.goal_radius_m)
    summary = flight_summary(
        record,
        scenario_file.criteria,
        outcome,
        transport="udp",
        scenario=str(scenario_path),
        companion_exit=None,
        emulator_exit=None,
        rejected_setpoints=None,
        lockstep_timeouts=None,
        offboard_losses=counts["offboard_losses"],
        collisions=counts["collisions"],
        sim_time_s=tlog.sim_time_s,
        wall_time_s=None,
        x_realtime=None,
    )
    summary["replayed_from"] = str(tlog_path)
    summary["tlog_stopped_at_byte"] = tlog.stopped_at_byte
    name = Path(path).name if Path(path).is_dir() else tlog_path.stem
    return Replay(name, scenario_file.name, tlog_path, scenario_path, tlog, record, summary)


def _cell(value: Any, fmt: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:{fmt}}" if fmt != "s" else str(value)


def compare_table(replays: Sequence[Replay]) -> str:
    """The key metrics of ``replays`` side by side, as a Markdown table."""
    lines = [
        "| metric | " + " | ".join(r.name for r in replays) + " |",
        "|---|" + "---|" * len(replays),
    ]
    for key, label, fmt in COMPARE_ROWS:
        cells = " | ".join(_cell(r.summary.get(key), fmt) for r in replays)
        lines.append(f"| {label} | {cells} |")
    return "\n".join(lines)


def send_udp(
    frames: Sequence[TlogFrame],
    address: tuple[str, int],
    speed: float,
    *,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> int:
    """Send each frame as one datagram to ``address``, at its recorded time divided by ``speed``.

    Deadlines are absolute (the first frame's stamp is time 0), so a late wake-up does not
    delay the frames after it. Returns the number of frames sent.
    """
    if not frames:
        return 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        start_wall = clock()
        start_us = frames[0].stamp_us
        for f in frames:
            delay = start_wall + (f.stamp_us - start_us) / 1e6 / speed - clock()
            if delay > 0.0:
                sleep(delay)
            sock.sendto(f.raw, address)
    return len(frames)


def _address(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def _speed(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (``--help`` documents every option and exit status)."""
    p = program_parser("python -m tools.replay", _DESCRIPTION, _EPILOG)
    p.add_argument(
        "input", nargs="?", type=Path, metavar="RUN_DIR_OR_TLOG", help="the flight to replay"
    )
    p.add_argument(
        "--compare",
        nargs=2,
        type=Path,
        metavar=("A", "B"),
        help="put two flights (run directories or tlogs) side by side",
    )
    p.add_argument(
        "--udp",
        type=_address,
        metavar="HOST:PORT",
        help="re-send the tlog's frames to HOST:PORT as if live (e.g. 127.0.0.1:14550)",
    )
    p.add_argument(
        "--speed",
        type=_speed,
        default=1.0,
        metavar="K",
        help="with --udp: K times faster than recorded (default 1)",
    )
    p.add_argument(
        "--scenario",
        type=Path,
        metavar="FILE",
        help="the scenario file the flight flew (default: the scenario/ copy beside the tlog)",
    )
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output directory (default: RUN_DIR/replay, or <tlog stem>-replay beside a tlog; "
        "--compare: compare-A-B beside A)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no summary on stdout")
    return p


def _default_out(path: Path) -> Path:
    return path / "replay" if path.is_dir() else path.parent / f"{path.stem}-replay"


def _run(args: argparse.Namespace) -> int:
    if args.compare is not None:
        if args.input is not None or args.udp is not None:
            raise ReplayError("--compare takes its two flights alone (no RUN_DIR_OR_TLOG, --udp)")
        a, b = (load_replay(p) for p in args.compare)
        for r in (a, b):
            if r.stopped_line:
                print(r.stopped_line, file=sys.stderr)
        from tools.report.plotting import plot_compare

        out = args.out or args.compare[0].parent / f"compare-{a.name}-{b.name}"
        out.mkdir(parents=True, exist_ok=True)
        table = compare_table([a, b])
        (out / "compare.md").write_text(table + "\n")
        plot_compare([(a.name, a.record), (b.name, b.record)], out / "compare.png")
        if not args.quiet:
            print(table)
            print(f"\ntable and figure in {out}")
        return int(ExitCode.OK)
    if args.input is None:
        raise ReplayError("give RUN_DIR_OR_TLOG (or --compare A B)")
    if args.udp is not None:
        tlog_path = args.input / TLOG_NAME if args.input.is_dir() else args.input
        try:
            tlog = read_tlog(tlog_path)
        except OSError as exc:
            raise ReplayError(f"{tlog_path}: {exc.strerror or exc}") from None
        if tlog.stopped_at_byte is not None:
            print(
                f"replay: {tlog_path}: stopped at byte {tlog.stopped_at_byte} of "
                f"{tlog.size_bytes} ({tlog.stop_reason}); sending the {len(tlog.frames)} frames "
                "before it",
                file=sys.stderr,
            )
        sent = send_udp(tlog.frames, args.udp, args.speed)
        if not args.quiet:
            print(f"replay: sent {sent} frames to {args.udp[0]}:{args.udp[1]}")
        return int(ExitCode.OK)
    replay = load_replay(args.input, args.scenario)
    if replay.stopped_line:
        print(replay.stopped_line, file=sys.stderr)
    out = args.out or _default_out(args.input)
    text = write_summary(out, replay.mission_name, replay.record, replay.summary, not args.no_plots)
    if not args.quiet:
        print(text)
        print(f"  replayed summary in    {out}")
    return int(replay.summary["exit_status"])


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (see ``--help``)."""
    args = build_parser().parse_args(argv)
    try:
        return _run(args)
    except ReplayError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return int(ExitCode.USAGE)
    except KeyboardInterrupt:
        return int(ExitCode.SIGINT)


if __name__ == "__main__":
    sys.exit(main())
