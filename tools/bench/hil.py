"""Benchmark: a whole lockstep HIL flight over UDP against the bare transport ceiling.

``python -m tools.bench.hil`` measures, in one run on one machine:

1. the **ceiling**: a bare UDP + pymavlink ping-pong of the same frames between two processes
   pinned to one CPU (no physics, no law, no services; ``tools.bench.emulator``'s);
2. the **flight**: ``mission_files/fw3_tower.toml`` flown by the real emulator and companion
   processes in lockstep (``tools.flight.hil.fly``), control cycles per wall second while every
   aircraft is in OFFBOARD, from the emulator's own event stamps;
3. optionally (``--profile``) the same flight under cProfile, with each program's time split
   into codec (pymavlink and the codec modules), asyncio and sockets, law, physics and world,
   services, logging and the rest.

It prints a table: cycles/s, × real time at the 50 Hz control rate, and the flight as a share of
the ceiling. Nothing is asserted: this is a measurement, see docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import pstats
import tempfile
from collections.abc import Sequence
from pathlib import Path

from tools.bench.emulator import measure_ceiling
from tools.flight.hil import fly

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "mission_files" / "fw3_tower.toml"
CONTROL_RATE_HZ = 50.0

# Ordered: the first category whose marker appears in a function's file path wins.
CATEGORIES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("codec", ("pymavlink", "codec.py", "fastframes.py", "fastcrc")),
    ("law", ("companion/law/", "companion/frames.py")),
    ("physics", ("fake_autopilot/dynamics.py", "fake_autopilot/airframe.py")),
    ("world", ("fake_autopilot/world.py",)),
    ("guidance/vehicle", ("fake_autopilot/guidance.py", "fake_autopilot/vehicle.py")),
    ("telemetry/services", ("/services/", "telemetry.py", "streamer.py")),
    ("asyncio+sockets", ("asyncio", "selectors.py", "socket.py", "link.py")),
    ("logging (json/csv/tlog)", ("json/", "csv.py", "tlog.py", "logging/")),
    ("numpy", ("numpy/",)),
)


WAITING = "waiting for the other process"
BUILTIN_CATEGORIES: tuple[tuple[str, tuple[str, ...]], ...] = (
    (WAITING, ("epoll", "select")),
    ("asyncio+sockets", ("sendto", "recvfrom", "recv_into", "socket")),
    ("codec", ("crc", "struct", "pack", "unpack")),
    ("logging (json/csv/tlog)", ("write", "flush", "encode_basestring", "json")),
)


def offboard_rate(events_path: Path) -> tuple[float, float, float]:
    """(cycles/s, simulated s, wall s) from the last OFFBOARD entry to the first hold."""
    events = [json.loads(line) for line in events_path.read_text().splitlines()]
    entered = [e for e in events if e["event"] == "mode" and e["new"] == "OFFBOARD"]
    left = [e for e in events if e["event"] == "mode" and e["old"] == "OFFBOARD"]
    start = max(entered, key=lambda e: e["t_sim_s"])
    end = min(left, key=lambda e: e["t_sim_s"])
    sim_s = end["t_sim_s"] - start["t_sim_s"]
    wall_s = end["wall_s"] - start["wall_s"]
    return sim_s * CONTROL_RATE_HZ / wall_s, sim_s, wall_s


def time_shares(profile_path: Path) -> dict[str, float]:
    """Own (not cumulative) time per category, as fractions of the busy time.

    Time blocked in ``epoll``/``select`` is the other process's turn (in lockstep the two
    alternate) and is left out of the total. On one CPU, ``sendto`` also absorbs part of the
    receiver's wake-up, so "asyncio+sockets" includes some of the other side's work.
    """
    stats = pstats.Stats(str(profile_path))
    shares: dict[str, float] = {}
    total = 0.0
    for (filename, _line, name), (_cc, _nc, own, _cum, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        total += own
        if filename == "~":  # a built-in: file unknown, the name says what it is
            category = next(
                (cat for cat, marks in BUILTIN_CATEGORIES if any(m in name for m in marks)),
                "other built-ins",
            )
        else:
            category = next(
                (cat for cat, marks in CATEGORIES if any(m in filename for m in marks)), "other"
            )
        shares[category] = shares.get(category, 0.0) + own
    busy = total - shares.pop(WAITING, 0.0)
    return {k: v / busy for k, v in sorted(shares.items(), key=lambda kv: -kv[1])}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m tools.bench.hil",
        description="Lockstep HIL flight (emulator + companion over UDP) against the bare "
        "UDP + pymavlink ping-pong ceiling, measured in the same run.",
    )
    p.add_argument(
        "--max-sim-time-s",
        type=float,
        default=60.0,
        metavar="S",
        help="simulated seconds of flight (default 60)",
    )
    p.add_argument(
        "--frames",
        type=int,
        default=3000,
        help="ping-pong frames of the ceiling measurement (default 3000)",
    )
    p.add_argument(
        "--profile",
        action="store_true",
        help="also fly once under cProfile and split the time by component",
    )
    args = p.parse_args(argv)

    ceiling = measure_ceiling(3, args.frames, 0)
    with tempfile.TemporaryDirectory() as tmp:
        rows = [("UDP + pymavlink ping-pong (ceiling, pinned)", ceiling.cycles_per_s)]
        for pinned in (True, False):
            result = fly(
                SCENARIO,
                Path(tmp) / f"flight-{pinned}",
                max_sim_time_s=args.max_sim_time_s,
                pin_cpu=pinned,
            )
            rate, sim_s, _ = offboard_rate(result.files.events)
            label = "pinned to one CPU" if pinned else "unpinned"
            rows.append((f"HIL flight, lockstep, {label}", rate))
        print(f"{'run':48s} {'cycles/s':>9s} {'x real time':>12s} {'/ ceiling':>10s}")
        for label, cycles in rows:
            print(
                f"{label:48s} {cycles:9.0f} {cycles / CONTROL_RATE_HZ:12.1f} "
                f"{cycles / ceiling.cycles_per_s:10.0%}"
            )
        print(f"(each flight: {sim_s:.1f} s simulated in OFFBOARD; rates over that span)")
        if args.profile:
            prof = fly(
                SCENARIO, Path(tmp) / "profiled", max_sim_time_s=args.max_sim_time_s, profile=True
            )
            for program in ("emulator", "companion"):
                shares = time_shares(prof.files.directory / f"{program}.prof")
                print(f"\n{program}: own time by component, share of busy time (cProfile)")
                for category, share in shares.items():
                    print(f"  {category:26s} {share:6.1%}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
