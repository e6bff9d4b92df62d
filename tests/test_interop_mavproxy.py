"""MAVProxy against the emulator in its own process, driven through stdin.

MAVProxy listens on the GCS link's remote port (``--master udpin:127.0.0.1:<port>``, as it
listens on 14550 for SITL), headless (``--no-state``, commands on stdin, console on stdout). The
test waits on MAVProxy's own console lines, never on fixed delays, and checks what changed on
the emulator with an independent MAVLink client on the GCS link's bound port.

Proven (C23, C25, C18/C19 for MAVProxy): all parameters arrive ("Received N parameters" with N
the table size; the FTP NAK makes MAVProxy fall back to the parameter protocol), ``param show``
prints the value, ``param set`` changes the value held by the emulator, a DO_SET_MODE to RTL is
acknowledged and shows in the HEARTBEAT (C12), ``arm throttle`` is acknowledged (C11), and a
QGC WPL 110 file loaded with ``wp load`` comes back item for item with ``wp list``.
"""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from fake_autopilot.param_table import PARAM_COUNT, spec_for
from mavwire.testing import MavClient
from tests.emulator_harness import running_emulator
from tests.processes import stop

pytestmark = [pytest.mark.slow, pytest.mark.interop]

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
TIMEOUT_S = 60.0  # MAVProxy starts slowly on a loaded machine; only a hang takes this long
SYSID = 1

# PX4 persona: seq 0 is the first real item (no home line). Takeoff, two waypoints, RTL.
WAYPOINTS = [
    (0, 1, 3, 22, 15.0, 0.0, 0.0, 0.0, 47.399000, 8.545500, 60.0, 1),
    (1, 0, 3, 16, 0.0, 0.0, 0.0, 0.0, 47.402000, 8.550000, 80.0, 1),
    (2, 0, 3, 16, 2.0, 0.0, 0.0, 0.0, 47.400500, 8.552000, 70.0, 1),
    (3, 0, 2, 20, 0.0, 0.0, 0.0, 0.0, 0.000000, 0.000000, 0.0, 1),
]


def write_wpl(path: Path) -> Path:
    lines = ["QGC WPL 110"]
    for row in WAYPOINTS:
        seq, cur, frame, cmd, p1, p2, p3, p4, lat, lon, alt, auto = row
        lines.append(
            f"{seq}\t{cur}\t{frame}\t{cmd}\t{p1:f}\t{p2:f}\t{p3:f}\t{p4:f}\t"
            f"{lat:f}\t{lon:f}\t{alt:f}\t{auto}"
        )
    path.write_text("\n".join(lines) + "\n")
    return path


class Console:
    """A MAVProxy child process: write command lines, wait for console lines."""

    def __init__(self, master: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(MAVPROXY), f"--master={master}", "--no-state"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: list[str] = []
        self._changed = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._changed:
                self.lines.append(line.rstrip("\n"))
                self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    def send(self, command: str) -> int:
        """Send one command line; returns the console position to expect answers from."""
        with self._changed:
            start = len(self.lines)
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return start

    def expect(self, pattern: str, start: int = 0, timeout_s: float = TIMEOUT_S) -> re.Match:
        """First console line at or after ``start`` matching ``pattern`` (regex search)."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._changed:
            i = start
            while True:
                while i < len(self.lines):
                    match = regex.search(self.lines[i])
                    if match:
                        return match
                    i += 1
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    tail = "\n".join(self.lines[-40:])
                    raise AssertionError(f"MAVProxy never printed /{pattern}/; last lines:\n{tail}")
                self._changed.wait(min(left, 0.5))

    def close(self) -> None:
        stop(self.proc, self._reader, timeout_s=15)


@pytest.fixture
def session(tmp_path: Path) -> Iterator[tuple[Any, Console]]:
    with running_emulator(n_aircraft=1, clock="realtime") as emu:
        console = Console(f"udpin:127.0.0.1:{emu.remote_gcs_port()}")
        try:
            console.expect(rf"Detected vehicle {SYSID}:1")
            yield emu, console
        finally:
            console.close()


def test_mavproxy_params_and_waypoints(session, tmp_path):
    emu, console = session
    received = console.expect(r"Received (\d+) parameters")
    assert int(received.group(1)) == PARAM_COUNT

    trim = spec_for("FW_AIRSPD_TRIM").default
    shown = console.expect(r"FW_AIRSPD_TRIM\s+(\S+)", console.send("param show FW_AIRSPD_TRIM"))
    assert float(shown.group(1)) == pytest.approx(trim)

    with MavClient(emu.gcs_port(0), sysid=250, compid=1, target_system=SYSID) as emulator:
        assert emulator.wait_param("NAV_LOITER_RAD").param_value != pytest.approx(120.0)
        console.send("param set NAV_LOITER_RAD 120")  # MAVProxy prints nothing on success
        emulator.wait_param(
            "NAV_LOITER_RAD", lambda m: m.param_value == pytest.approx(120.0), TIMEOUT_S
        )

    # MAVProxy 1.8.75's own "mode RTL" fails client-side against any PX4 ("required argument is
    # not a float": it passes pymavlink's px4_map tuple as param1), so send the DO_SET_MODE
    # that pymavlink would have sent: p1 CUSTOM_MODE_ENABLED, p2 main 4 (AUTO), p3 sub 5 (RTL).
    start = console.send("long DO_SET_MODE 1 4 5")
    console.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", start)
    console.expect(r"Mode RTL", start)  # printed when the HEARTBEAT shows the new mode
    start = console.send("long DO_SET_MODE 1 4 3")
    console.expect(r"Mode LOITER", start)
    start = console.send("arm throttle")
    console.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", start)

    wpl = write_wpl(tmp_path / "mission.txt")
    start = console.send(f"wp load {wpl}")
    console.expect(rf"Loaded {len(WAYPOINTS)} waypoints", start)
    console.expect(rf"Sent all {len(WAYPOINTS)} waypoints", start)
    console.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", start)

    start = console.send("wp list")
    item = r"(\d+) (\d+) (-?[\d.]+) (-?[\d.]+) (-?[\d.]+) p1=(-?[\d.]+) .* cur=\d auto=(\d)"
    listed = []
    for _ in WAYPOINTS:
        match = console.expect(item, start)
        listed.append(match)
        start = console.lines.index(match.string, start) + 1
    for row, match in zip(WAYPOINTS, listed, strict=True):
        _, _, frame, cmd, p1, _, _, _, lat, lon, alt, auto = row
        got = match.groups()
        assert (int(got[0]), int(got[1]), int(got[6])) == (cmd, frame, auto)
        assert float(got[2]) == pytest.approx(lat, abs=1e-7)
        assert float(got[3]) == pytest.approx(lon, abs=1e-7)
        assert float(got[4]) == pytest.approx(alt, abs=1e-4)
        assert float(got[5]) == pytest.approx(p1, abs=0.05)
