"""Hardware-in-the-loop style flight on one machine: emulator and companion as separate processes.

The launcher (:mod:`tools.fly`), the end-to-end tests and the HIL benchmark all run a flight the
same way:

1. start ``python -m fake_autopilot`` with the scenario on free loopback ports and wait for its
   ``READY {json}`` line;
2. act as the ground station (:class:`tools.flight.gcs.GroundStation`): hear every aircraft, upload
the
   scenario's mission and the exclusion fence built from its ``[[obstacles]]``, each circle with
   the obstacle's height in its altitude, where the companion reads it
   (:func:`tools.simulation.scenario_file.load_scenario_file`: the one source of the world's
   obstacles);
3. start ``python -m companion`` on the API ports the emulator sends to, pinned to the emulator's
   CPU in lockstep (the two processes never run at once there, and one CPU saves the cross-CPU
   wake-ups);
4. while it flies, keep draining the ground-station socket and report progress from the
   companion's JSON-lines log;
5. when the companion exits, stop the emulator with SIGTERM and collect both processes' outputs.

The scenario file and its plan are copied into the run directory (``scenario/``) first, so the
directory holds what a replay (:mod:`tools.replay`) needs beside the tlog.

Only loopback addresses are used. Nothing here sleeps to wait for a process: it waits on the
READY line, on HEARTBEATs and on process exit, each with a timeout.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import random
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tools.flight.gcs import GroundStation
from tools.simulation.scenario_file import load_scenario_file

HOST = "127.0.0.1"


class FlightSetupError(RuntimeError):
    """The flight could not be set up (bad scenario, a process did not start, upload failed)."""


@dataclass(frozen=True, slots=True)
class FlightFiles:
    """Where one flight writes its records."""

    directory: Path

    @property
    def tlog(self) -> Path:
        return self.directory / "emulator.tlog"

    @property
    def events(self) -> Path:
        return self.directory / "events.jsonl"

    @property
    def truth(self) -> Path:
        return self.directory / "truth.csv"

    @property
    def companion_log(self) -> Path:
        return self.directory / "companion.jsonl"

    @property
    def scenario_dir(self) -> Path:
        """The copy of the scenario file and its plan the flight flew (what a replay reads)."""
        return self.directory / "scenario"

    @property
    def emulator_stderr(self) -> Path:
        return self.directory / "emulator.stderr.txt"

    @property
    def companion_stderr(self) -> Path:
        return self.directory / "companion.stderr.txt"


@dataclass
class FlightResult:
    """Exit codes and summary lines of both programs, and where their records are."""

    files: FlightFiles
    companion_returncode: int
    emulator_returncode: int
    emulator_summary: dict[str, Any]
    wall_time_s: float
    ready: dict[str, Any] = field(default_factory=dict)


def _ephemeral_port_low() -> int:
    """Lowest port the kernel hands out for port-0 binds (Linux's default when unknown)."""
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def free_port_block(n: int, attempts: int = 200) -> int:
    """First of ``n`` consecutive UDP ports on 127.0.0.1 that are free right now.

    The block is taken below the kernel's ephemeral range, so the port-0 sockets that the
    emulator and the ground station bind meanwhile can never land in it before its owner binds.
    """
    rng = random.Random()
    high = max(10000 + n + 1, _ephemeral_port_low())
    for _ in range(attempts):
        base = rng.randrange(10000, high - n)
        socks: list[socket.socket] = []
        try:
            for port in range(base, base + n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind((HOST, port))
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
        return base
    raise FlightSetupError(f"no block of {n} free UDP ports found")


class _LineReader:
    """Collect a child's stdout lines on a thread, so the caller can wait for one with a timeout."""

    def __init__(self, stream: Any) -> None:
        self.lines: queue.Queue[str] = queue.Queue()
        self.all: list[str] = []
        self._thread = threading.Thread(target=self._run, args=(stream,), daemon=True)
        self._thread.start()

    def _run(self, stream: Any) -> None:
        for line in stream:
            self.all.append(line.rstrip("\n"))
            self.lines.put(line.rstrip("\n"))

    def wait_prefix(self, prefix: str, timeout_s: float) -> str | None:
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                line = self.lines.get(timeout=remaining)
            except queue.Empty:
                return None
            if line.startswith(prefix):
                return line
        return None

    def join(self, timeout_s: float) -> None:
        self._thread.join(timeout_s)


def _python_module(module: str, *args: str, profile_to: Path | None = None) -> list[str]:
    """The command running ``python -m module args``, under cProfile when ``profile_to`` is set."""
    profiler = ["-m", "cProfile", "-o", str(profile_to)] if profile_to is not None else []
    return [sys.executable, *profiler, "-m", module, *args]


def fly(
    scenario_path: str | Path,
    out_dir: str | Path,
    *,
    clock: str = "lockstep",
    speedup: float = 1.0,
    max_sim_time_s: float | None = None,
    companion_args: tuple[str, ...] = (),
    progress: Callable[[dict[str, Any], GroundStation], None] | None = None,
    progress_interval_s: float = 0.5,
    timeout_s: float = 1800.0,
    profile: bool = False,
    pin_cpu: bool = True,
) -> FlightResult:
    """Fly ``scenario_path`` with both programs over UDP; return when the companion has exited.

    Parameters
    ----------
    scenario_path : path
        Scenario file (docs/scenario_format.md); a bad one raises
        :class:`tools.simulation.scenario_file.ScenarioFileError`.
    out_dir : path
        Directory for the tlog, events, truth, companion log and the programs' stderr.
    clock : {"lockstep", "realtime"}
        The emulator's clock; ``speedup`` applies to realtime.
    max_sim_time_s : float, optional
        Passed to the companion: end the flight after this much simulated time (the launcher
        passes the file's ``[mission] time_limit_s`` unless told otherwise).
    progress : callable, optional
        Called every ``progress_interval_s`` of wall time with the latest companion log record
        and the ground station (whose ``latest`` holds each aircraft's newest telemetry).
    timeout_s : float
        Wall-clock limit of the whole flight; the programs are stopped when it passes.
    pin_cpu : bool
        In lockstep, run both programs on one CPU (the emulator's default; the companion is
        pinned to the CPU the emulator reports). False lets the scheduler place them.
    profile : bool
        Run both programs under cProfile, writing ``emulator.prof`` and ``companion.prof``
        into ``out_dir`` (slower; for finding where the time goes).
    """
    scenario_path = Path(scenario_path).resolve()
    files = FlightFiles(Path(out_dir).resolve())
    files.directory.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario_file(scenario_path)
    copy_scenario(scenario_path, scenario.plan_path, files.scenario_dir)
    plan = scenario.plan
    n = len(scenario.emulator.aircraft)
    started = time.monotonic()

    with GroundStation(HOST) as gcs:
        api_base = free_port_block(n)
        emu_cmd = _python_module(
            "fake_autopilot",
            str(scenario_path),
            "--aircraft",
            str(n),
            "--clock",
            clock,
            "--speedup",
            str(speedup),
            "--gcs-remote-port",
            str(gcs.port),
            "--api-remote-port",
            str(api_base),
            "--api-local-port",
            "0",
            "--gcs-local-port",
            "0",
            "--tlog",
            str(files.tlog),
            "--events",
            str(files.events),
            "--truth",
            str(files.truth),
            "--quiet",
            *(() if pin_cpu else ("--no-pin-cpu",)),
            profile_to=files.directory / "emulator.prof" if profile else None,
        )
        with files.emulator_stderr.open("w") as emu_err:
            emu = subprocess.Popen(emu_cmd, stdout=subprocess.PIPE, stderr=emu_err, text=True)
        emu_out = _LineReader(emu.stdout)
        companion: subprocess.Popen[bytes] | None = None
        try:
            ready_line = emu_out.wait_prefix("READY ", 30.0)
            if ready_line is None:
                raise FlightSetupError(
                    "the emulator did not get ready: " + files.emulator_stderr.read_text()[-2000:]
                )
            ready = json.loads(ready_line.removeprefix("READY "))
            gcs.wait_heartbeats(range(1, n + 1), 10.0)
            for sysid in range(1, n + 1):
                gcs.upload(sysid, plan.mission, 0)
                if plan.fence:
                    gcs.upload(sysid, plan.fence, 1)
            comp_cmd = _python_module(
                "companion",
                str(scenario_path),
                "--aircraft",
                str(n),
                "--api-local-port",
                str(api_base),
                "--log",
                str(files.companion_log),
                "-q",
                *(("--max-sim-time-s", str(max_sim_time_s)) if max_sim_time_s else ()),
                *companion_args,
                profile_to=files.directory / "companion.prof" if profile else None,
            )
            with files.companion_stderr.open("w") as comp_err:
                companion = subprocess.Popen(comp_cmd, stdout=comp_err, stderr=subprocess.STDOUT)
            if pin_cpu and clock == "lockstep" and ready.get("cpu") is not None:
                _pin(companion.pid, int(ready["cpu"]))
            _watch(
                companion,
                gcs,
                files.companion_log,
                progress,
                progress_interval_s,
                started + timeout_s,
            )
        finally:
            if companion is not None and companion.poll() is None:
                companion.send_signal(signal.SIGTERM)
                companion.wait(30)
            if emu.poll() is None:
                emu.send_signal(signal.SIGTERM)
            emu.wait(30)
            emu_out.join(5.0)

    summary: dict[str, Any] = {}
    for line in emu_out.all:
        if line.startswith("SUMMARY "):
            summary = dict(kv.split("=", 1) for kv in line.removeprefix("SUMMARY ").split())
    return FlightResult(
        files=files,
        companion_returncode=companion.returncode if companion else -1,
        emulator_returncode=emu.returncode,
        emulator_summary=summary,
        wall_time_s=time.monotonic() - started,
        ready=ready,
    )


def copy_scenario(scenario_path: Path, plan_path: Path, dest: Path) -> Path:
    """Copy the scenario file and its plan into ``dest``; the copy's path.

    The plan keeps its path relative to the scenario file when it lies beside or below it;
    otherwise it is copied beside the scenario and the copy's ``plan =`` names it there.
    """
    dest.mkdir(parents=True, exist_ok=True)
    text = scenario_path.read_text()
    try:
        relative = plan_path.resolve().relative_to(scenario_path.parent)
    except ValueError:
        relative = Path(plan_path.name)
        text = re.sub(
            r'^(\s*plan\s*=\s*)"[^"]*"',
            rf'\g<1>"{relative.as_posix()}"',
            text,
            count=1,
            flags=re.MULTILINE,
        )
    (dest / relative).parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(plan_path, dest / relative)
    copy = dest / scenario_path.name
    copy.write_text(text)
    return copy


def _pin(pid: int, cpu: int) -> None:
    # Not permitted, or the CPU is gone: run unpinned (slower, still correct).
    with contextlib.suppress(OSError):
        os.sched_setaffinity(pid, {cpu})


def _watch(
    companion: subprocess.Popen[bytes],
    gcs: GroundStation,
    log_path: Path,
    progress: Callable[[dict[str, Any], GroundStation], None] | None,
    interval_s: float,
    deadline: float,
) -> None:
    """Drain the ground-station socket and report progress until the companion exits."""
    tail = _LogTail(log_path)
    next_report = time.monotonic()
    while companion.poll() is None:
        if time.monotonic() > deadline:
            raise FlightSetupError("the flight exceeded its wall-clock limit")
        gcs.pump(0.05)
        if progress is not None and time.monotonic() >= next_report:
            latest = tail.latest()
            if latest is not None:
                progress(latest, gcs)
            next_report = time.monotonic() + interval_s


class _LogTail:
    """The last complete record of a JSON-lines file that another process is appending to."""

    def __init__(self, path: Path) -> None:
        self._path = path
        self._offset = 0
        self._last: dict[str, Any] | None = None

    def latest(self) -> dict[str, Any] | None:
        try:
            with self._path.open("rb") as f:
                f.seek(self._offset)
                chunk = f.read()
        except FileNotFoundError:
            return self._last
        end = chunk.rfind(b"\n")
        if end >= 0:
            lines = chunk[:end].splitlines()
            self._offset += end + 1
            if lines:
                self._last = json.loads(lines[-1])
        return self._last
