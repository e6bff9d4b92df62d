"""Run the emulator as a separate process on free loopback ports, for end-to-end tests.

Usage::

    from tests.emulator_harness import running_emulator

    with running_emulator(n_aircraft=3, clock="lockstep") as emu:
        emu.api_port(0)          # UDP port aircraft 0's API link is bound to (send here)
        emu.gcs_port(0)          # UDP port aircraft 0's GCS link is bound to
        emu.remote_api_port(0)   # port aircraft 0's API link sends to from boot (listen here)
        emu.remote_gcs_port()    # port every GCS link sends to from boot (listen here)
        emu.events()             # JSON lines of --events so far, as dicts
    # on exit: SIGTERM, wait for a clean exit; emu.returncode / emu.stdout_lines are kept

``running_emulator`` waits for the ``READY {json}`` line the emulator prints once every socket is
bound (never a sleep), fails with the emulator's stderr if it exits or does not get ready within
``ready_timeout_s``, and always tears the process down. Local ports are ephemeral (the emulator
binds port 0 and reports the ports it got); remote ports are a block of consecutive free ports
found by binding them briefly, so a test can then listen on them (``mavutil`` ``udpin:``).
Everything stays on 127.0.0.1.

``wait_for(predicate, timeout_s)`` polls a condition with a generous timeout; it is the only way
tests here wait for anything.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tools.flight.hil import free_port_block

HOST = "127.0.0.1"
REPO_ROOT = Path(__file__).resolve().parent.parent


def wait_for(
    predicate: Callable[[], Any], timeout_s: float = 20.0, interval_s: float = 0.02
) -> Any:
    """Poll ``predicate`` until it returns something truthy; return it, or raise on timeout."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise TimeoutError(f"condition not met within {timeout_s} s")
        time.sleep(interval_s)


@dataclass
class EmulatorProcess:
    """A running emulator and what it reported."""

    proc: subprocess.Popen[str]
    ready: dict[str, Any]
    workdir: Path
    events_path: Path | None
    tlog_path: Path | None
    truth_path: Path | None
    stdout_lines: list[str] = field(default_factory=list)
    stderr_text: str = ""
    returncode: int | None = None
    _reader: threading.Thread | None = None

    # -- ports ------------------------------------------------------------------------------
    def _aircraft(self, i: int) -> dict[str, Any]:
        return self.ready["aircraft"][i]

    def api_port(self, i: int = 0) -> int:
        """Bound port of aircraft ``i``'s API link."""
        return int(self._aircraft(i)["api_port"])

    def gcs_port(self, i: int = 0) -> int:
        """Bound port of aircraft ``i``'s GCS link."""
        return int(self._aircraft(i)["gcs_port"])

    def remote_api_port(self, i: int = 0) -> int:
        """Port aircraft ``i``'s API link sends to from boot."""
        return int(self._aircraft(i)["api_remote"][1])

    def remote_gcs_port(self) -> int:
        """Port every GCS link sends to from boot."""
        return int(self._aircraft(0)["gcs_remote"][1])

    # -- outputs ----------------------------------------------------------------------------
    def events(self) -> list[dict[str, Any]]:
        """The events file parsed so far (complete lines only)."""
        if self.events_path is None or not self.events_path.exists():
            return []
        out = []
        for line in self.events_path.read_text().splitlines():
            with contextlib.suppress(json.JSONDecodeError):
                out.append(json.loads(line))
        return out

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 20.0) -> int:
        """Signal the process, wait for it and collect its output; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=timeout_s)
        if self._reader is not None:
            self._reader.join(timeout=timeout_s)
        assert self.proc.stderr is not None
        self.stderr_text = self.proc.stderr.read()
        self.returncode = self.proc.returncode
        return self.returncode

    @property
    def summary_line(self) -> str | None:
        """The one-line summary the emulator prints on exit (after :meth:`stop`)."""
        for line in reversed(self.stdout_lines):
            if line.startswith("SUMMARY "):
                return line
        return None


def emulator_command(args: Sequence[str]) -> list[str]:
    """``python -m fake_autopilot`` with ``args``, using this interpreter."""
    return [sys.executable, "-m", "fake_autopilot", *args]


@contextlib.contextmanager
def running_emulator(
    n_aircraft: int = 1,
    clock: str = "realtime",
    scenario: str | Path | None = None,
    *,
    workdir: Path | None = None,
    events: bool = True,
    tlog: bool = False,
    truth: bool = False,
    extra_args: Sequence[str] = (),
    ready_timeout_s: float = 30.0,
) -> Iterator[EmulatorProcess]:
    """Start the emulator in its own process, yield it once READY, stop it on exit.

    Parameters
    ----------
    n_aircraft : int
        ``--aircraft``.
    clock : {"realtime", "lockstep"}
        ``--clock``.
    scenario : path, optional
        the positional SCENARIO.
    workdir : Path, optional
        Where the events/tlog/truth files go (a fresh temporary directory by default).
    events, tlog, truth : bool
        Write ``--events``, ``--tlog``, ``--truth`` files in ``workdir``.
    extra_args : sequence of str
        More command-line options (``--speedup``, ``--lockstep-timeout-s``...).
    ready_timeout_s : float
        How long to wait for the READY line.
    """
    import tempfile

    tmp = None
    if workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="emu-")
        workdir = Path(tmp.name)
    gcs_remote = free_port_block(1)
    api_remote = free_port_block(n_aircraft)
    events_path = workdir / "events.jsonl" if events else None
    tlog_path = workdir / "run.tlog" if tlog else None
    truth_path = workdir / "truth.csv" if truth else None
    args = [
        "--aircraft",
        str(n_aircraft),
        "--clock",
        clock,
        "--gcs-remote-port",
        str(gcs_remote),
        "--api-remote-port",
        str(api_remote),
        "--api-local-port",
        "0",
        "--gcs-local-port",
        "0",
        "--bind-address",
        HOST,
        "--quiet",
    ]
    if scenario is not None:
        args += [str(scenario)]
    if events_path is not None:
        args += ["--events", str(events_path)]
    if tlog_path is not None:
        args += ["--tlog", str(tlog_path)]
    if truth_path is not None:
        args += ["--truth", str(truth_path)]
    args += list(extra_args)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        emulator_command(args),
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    lines: list[str] = []
    ready: dict[str, Any] = {}
    got_ready = threading.Event()

    def read_stdout() -> None:
        assert proc.stdout is not None
        for raw in proc.stdout:
            line = raw.rstrip("\n")
            lines.append(line)
            if line.startswith("READY ") and not got_ready.is_set():
                ready.update(json.loads(line[len("READY ") :]))
                got_ready.set()
        got_ready.set()  # EOF: unblock the waiter, which then sees the process has ended

    reader = threading.Thread(target=read_stdout, daemon=True)
    reader.start()
    emu = EmulatorProcess(
        proc, ready, workdir, events_path, tlog_path, truth_path, lines, _reader=reader
    )
    try:
        if not got_ready.wait(ready_timeout_s) or not ready:
            emu.stop(signal.SIGKILL)
            raise RuntimeError(
                f"emulator did not get ready (exit {emu.returncode}):\n{emu.stderr_text}"
            )
        yield emu
    finally:
        if emu.returncode is None:
            emu.stop()
        if tmp is not None:
            tmp.cleanup()
