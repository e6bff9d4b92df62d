"""Emulator throughput: lockstep control cycles/s against a UDP ceiling, and realtime CPU load.

Run ``python -m tools.bench.emulator`` (about a minute). It measures, in the same run:

1. **Ceiling**: a bare UDP + pymavlink ping-pong of the same messages a lockstep cycle carries
   (per aircraft one datagram with LOCAL_POSITION_NED + ATTITUDE out, one SET_ATTITUDE_TARGET
   back), between two processes, with no physics and no services.
2. **Lockstep**: the real emulator (``--clock lockstep``) driven by :func:`respond`, a minimal
   pymavlink responder in a separate process; control cycles per wall second.

Both pinned to one CPU (the emulator's default in lockstep; the responder pinned to the same
CPU) and unpinned. The lockstep/ceiling ratio is the figure of merit.

3. **Realtime load**: 100 aircraft (``--clock realtime``), onboard telemetry with position and
   attitude at 50 Hz on every API link, and a client sending SET_ATTITUDE_TARGET to every
   aircraft at 50 Hz; the emulator's CPU use = (user + system time) / wall time.

``respond`` is also the responder the lockstep tests use.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import selectors
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from mavwire.attitude import euler_to_quaternion

HOST = "127.0.0.1"
RESPONDER_SYSID = 191
RESPONDER_COMPID = 191


@dataclass(frozen=True, slots=True)
class FrameRecord:
    """What the responder saw of one telemetry frame of one aircraft."""

    aircraft: int
    time_boot_ms: int
    values: tuple[float, ...]
    wall_s: float = field(default=0.0, compare=False)


def setpoint_for(time_boot_ms: int, aircraft: int) -> tuple[float, float, float]:
    """Deterministic (roll, pitch, thrust) answer to a frame: a gentle weave per aircraft."""
    t = time_boot_ms / 1000.0
    roll = 0.3 * math.sin(0.5 * t + aircraft)
    return roll, 0.06, 0.45


def respond(
    api_ports: Sequence[int],
    listen_ports: Sequence[int] | None = None,
    *,
    frames: int | None = None,
    wall_limit_s: float = 60.0,
    stop_answering_after: int | None = None,
    offboard_at_frame: int | None = None,
    record: bool = True,
) -> list[FrameRecord]:
    """Answer every telemetry frame of every aircraft with a SET_ATTITUDE_TARGET.

    Parameters
    ----------
    api_ports : sequence of int
        Bound API port of each aircraft. Answers go to the address a frame came from, which
        is this port for the emulator.
    listen_ports : sequence of int, optional
        Ports to bind, one per aircraft (the emulator's default API remotes); None binds
        ephemeral ports and first sends a setpoint stamped 0 to each API port, so that the
        emulator learns them.
    frames : int, optional
        Stop after this many distinct frame times have been answered by every aircraft.
    wall_limit_s : float
        Give up after this long.
    stop_answering_after : int, optional
        Keep reading but stop answering after this many distinct frame times (to provoke
        lockstep timeouts).
    offboard_at_frame : int, optional
        With the answer to this (1-based) distinct frame, also ask for OFFBOARD (DO_SET_MODE,
        in the same datagram), so that the setpoints are flown from then on.
    record : bool
        Keep the LOCAL_POSITION_NED + ATTITUDE values of each new frame.

    Returns
    -------
    list of FrameRecord
        One record per aircraft per distinct frame time, in arrival order.
    """
    n = len(api_ports)
    socks = []
    parsers = []
    encoders = []
    sel = selectors.DefaultSelector()
    for i in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((HOST, 0 if listen_ports is None else listen_ports[i]))
        s.setblocking(False)
        socks.append(s)
        parsers.append(mavlink.MAVLink(None))
        parsers[-1].robust_parsing = True
        encoders.append(mavlink.MAVLink(None, RESPONDER_SYSID, RESPONDER_COMPID))
        sel.register(s, selectors.EVENT_READ, i)

    def answer(i: int, time_boot_ms: int, offboard: bool = False, to: Any = None) -> None:
        roll, pitch, thrust = setpoint_for(time_boot_ms, i)
        msgs: list[mavlink.MAVLink_message] = []
        if offboard:
            msgs.append(mavlink.MAVLink_command_long_message(i + 1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0))
        msgs.append(
            mavlink.MAVLink_set_attitude_target_message(
                time_boot_ms,
                i + 1,
                1,
                7,
                euler_to_quaternion(roll, pitch, 0.0),
                0.0,
                0.0,
                0.0,
                thrust,
            )
        )
        datagram = b""
        for msg in msgs:
            datagram += msg.pack(encoders[i])
            encoders[i].seq = (encoders[i].seq + 1) % 256
        socks[i].sendto(datagram, to if to is not None else (HOST, api_ports[i]))

    if listen_ports is None:
        for i in range(n):
            answer(i, 0)
    records: list[FrameRecord] = []
    last_ms = [-1] * n
    seen = [0] * n  # distinct frame times per aircraft
    deadline = time.monotonic() + wall_limit_s
    try:
        while time.monotonic() < deadline:
            if frames is not None and min(seen) >= frames:
                break
            for key, _ in sel.select(timeout=0.5):
                i = key.data
                try:
                    data, source = socks[i].recvfrom(65535)
                except BlockingIOError:
                    continue
                frame = _frame_of(parsers[i].parse_buffer(data) or [])
                if frame is None:
                    continue
                lpn, att = frame
                ms = lpn.time_boot_ms
                if ms != last_ms[i]:
                    last_ms[i] = ms
                    seen[i] += 1
                    if record:
                        values = (lpn.x, lpn.y, lpn.z, lpn.vx, lpn.vy, lpn.vz)
                        values = (*values, att.roll, att.pitch, att.yaw)
                        records.append(FrameRecord(i, ms, values, time.monotonic()))
                if stop_answering_after is None or seen[i] <= stop_answering_after:
                    answer(i, ms, offboard=seen[i] == offboard_at_frame, to=source)
    finally:
        for s in socks:
            s.close()
    return records


def _frame_of(msgs: list[mavlink.MAVLink_message]) -> tuple[mavlink.MAVLink_message, ...] | None:
    """(LOCAL_POSITION_NED, ATTITUDE) of a telemetry frame with equal stamps, else None."""
    lpn = att = None
    for m in msgs:
        kind = m.get_type()
        if kind == "LOCAL_POSITION_NED":
            lpn = m
        elif kind == "ATTITUDE":
            att = m
    if lpn is None or att is None or lpn.time_boot_ms != att.time_boot_ms:
        return None
    return lpn, att


# --------------------------------------------------------------------------- benchmark roles
def _pin(cpu: int | None) -> None:
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})


def _cycles_per_s(records: list[FrameRecord], skip: int = 20) -> float:
    """Frame rate seen by aircraft 0, after ``skip`` warm-up frames."""
    stamps = [r.wall_s for r in records if r.aircraft == 0 and r.time_boot_ms > 0]
    stamps = stamps[skip:]
    if len(stamps) < 2:
        return 0.0
    return (len(stamps) - 1) / (stamps[-1] - stamps[0])


def role_responder(args: argparse.Namespace) -> None:
    """Answer frames (see :func:`respond`) and print the measured cycle rate as JSON."""
    _pin(args.cpu)
    ports = [int(p) for p in args.api_ports.split(",")]
    records = respond(ports, frames=args.frames, wall_limit_s=args.wall_limit_s)
    print(json.dumps({"cycles_per_s": _cycles_per_s(records), "frames": len(records)}))


def role_ceiling(args: argparse.Namespace) -> None:
    """The transport ceiling: send the frames a lockstep cycle sends, wait for the answers.

    No physics, no services: per aircraft one pymavlink-encoded datagram with
    LOCAL_POSITION_NED + ATTITUDE out, one SET_ATTITUDE_TARGET parsed back, per cycle.
    """
    _pin(args.cpu)
    n = args.aircraft
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    for s in socks:
        s.bind((HOST, 0))
    encoders = [mavlink.MAVLink(None, i + 1, 1) for i in range(n)]
    parsers = [mavlink.MAVLink(None) for _ in range(n)]
    print(json.dumps({"ports": [s.getsockname()[1] for s in socks]}), flush=True)
    peers = [s.recvfrom(65535)[1] for s in socks]  # the responder speaks first
    for s in socks:
        s.settimeout(5.0)
    for k in range(1, args.frames + 50):
        t_ms = 20 * k
        for i, s in enumerate(socks):
            lpn = mavlink.MAVLink_local_position_ned_message(t_ms, 1.0, 2.0, -100.0, 18, 0, 0)
            att = mavlink.MAVLink_attitude_message(t_ms, 0.1, 0.05, 1.0, 0.0, 0.0, 0.0)
            datagram = b""
            for msg in (lpn, att):
                datagram += msg.pack(encoders[i])
                encoders[i].seq = (encoders[i].seq + 1) % 256
            s.sendto(datagram, peers[i])
        for i, s in enumerate(socks):
            while True:
                try:
                    data = s.recv(65535)
                except TimeoutError:
                    return
                msgs = parsers[i].parse_buffer(data) or []
                if any(
                    m.get_type() == "SET_ATTITUDE_TARGET" and m.time_boot_ms >= t_ms for m in msgs
                ):
                    break


def _spawn(args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen(args, stdout=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)


def _responder_cmd(ports: Sequence[int], frames: int, cpu: int | None) -> list[str]:
    cmd = [sys.executable, "-m", "tools.bench.emulator", "--role", "responder"]
    cmd += ["--api-ports", ",".join(map(str, ports)), "--frames", str(frames)]
    return cmd + ([] if cpu is None else ["--cpu", str(cpu)])


@dataclass(frozen=True, slots=True)
class Rate:
    """One lockstep-style measurement."""

    cycles_per_s: float
    server_cpu_us_per_cycle: float  # CPU time of the emulator (or ceiling server) per cycle


def _run_responder(ports: Sequence[int], frames: int, cpu: int | None, server_pid: int) -> Rate:
    c0 = _cpu_seconds(server_pid)
    done = subprocess.run(
        _responder_cmd(ports, frames, cpu), capture_output=True, text=True, timeout=600
    )
    c1 = _cpu_seconds(server_pid)
    rate = float(json.loads(done.stdout.strip().splitlines()[-1])["cycles_per_s"])
    return Rate(rate, 1e6 * (c1 - c0) / frames)


def measure_ceiling(n: int, frames: int, cpu: int | None) -> Rate:
    """Cycles/s of the bare UDP + pymavlink ping-pong (two processes)."""
    cmd = [sys.executable, "-m", "tools.bench.emulator", "--role", "ceiling"]
    cmd += ["--aircraft", str(n), "--frames", str(frames)]
    server = _spawn(cmd + ([] if cpu is None else ["--cpu", str(cpu)]))
    assert server.stdout is not None
    ports = json.loads(server.stdout.readline())["ports"]
    try:
        return _run_responder(ports, frames, cpu, server.pid)
    finally:
        server.kill()
        server.wait()


def _emulator(args: list[str]) -> tuple[subprocess.Popen[str], dict[str, Any]]:
    cmd = [sys.executable, "-m", "fake_autopilot", "--quiet", "--api-local-port", "0"]
    cmd += ["--gcs-local-port", "0", "--api-remote-port", "0", *args]
    proc = _spawn(cmd)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line.startswith("READY "):
        proc.kill()
        raise RuntimeError(f"emulator did not start: {line!r}")
    return proc, json.loads(line[len("READY ") :])


def measure_lockstep(n: int, frames: int, pinned: bool, physics_hz: float) -> Rate:
    """Cycles/s of the emulator in lockstep driven by the responder (separate processes)."""
    flag = "--pin-cpu" if pinned else "--no-pin-cpu"
    proc, ready = _emulator(
        [
            "--clock",
            "lockstep",
            "--aircraft",
            str(n),
            "--gcs-remote-port",
            "0",
            flag,
            "--physics-rate-hz",
            str(physics_hz),
        ]
    )
    try:
        ports = [a["api_port"] for a in ready["aircraft"]]
        return _run_responder(ports, frames, ready["cpu"] if pinned else None, proc.pid)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=30)


def _cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def role_client(args: argparse.Namespace) -> None:
    """Realtime load client: SET_ATTITUDE_TARGET to every aircraft at ``rate`` Hz; drain."""
    ports = [int(p) for p in args.api_ports.split(",")]
    socks = []
    sel = selectors.DefaultSelector()
    for _ in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((HOST, 0))
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
        socks.append(s)
    encoder = mavlink.MAVLink(None, RESPONDER_SYSID, RESPONDER_COMPID)
    period = 1.0 / args.control_rate_hz
    start = time.monotonic()
    deadline = start + args.wall_limit_s
    k = 0
    received = 0
    while time.monotonic() < deadline:
        k += 1
        t_ms = round(1000 * (time.monotonic() - start))
        for i, s in enumerate(socks):
            roll, pitch, thrust = setpoint_for(t_ms, i)
            msg = mavlink.MAVLink_set_attitude_target_message(
                t_ms, i + 1, 1, 7, euler_to_quaternion(roll, pitch, 0.0), 0.0, 0.0, 0.0, thrust
            )
            s.sendto(msg.pack(encoder), (HOST, ports[i]))
            encoder.seq = (encoder.seq + 1) % 256
        next_send = start + k * period
        while (left := next_send - time.monotonic()) > 0:
            for key, _ in sel.select(timeout=left):
                try:
                    while True:
                        key.fileobj.recv(65535)  # type: ignore[union-attr]
                        received += 1
                except BlockingIOError:
                    pass
    print(json.dumps({"sent": k * len(socks), "received": received}))


def measure_realtime_load(n: int, seconds: float, rate_hz: float) -> dict[str, float]:
    """CPU share of the emulator with ``n`` aircraft taking setpoints at ``rate_hz``."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind((HOST, 0))
    proc, ready = _emulator(
        [
            "--clock",
            "realtime",
            "--aircraft",
            str(n),
            "--gcs-remote-port",
            str(sink.getsockname()[1]),
        ]
    )
    try:
        ports = [a["api_port"] for a in ready["aircraft"]]
        cmd = [sys.executable, "-m", "tools.bench.emulator", "--role", "client"]
        cmd += ["--api-ports", ",".join(map(str, ports)), "--control-rate-hz", str(rate_hz)]
        client = _spawn([*cmd, "--wall-limit-s", str(seconds + 4.0)])
        time.sleep(2.0)  # benchmark pacing (not a test): let the streams settle
        c0, w0 = _cpu_seconds(proc.pid), time.monotonic()
        time.sleep(seconds)
        c1, w1 = _cpu_seconds(proc.pid), time.monotonic()
        out, _ = client.communicate(timeout=60)
        stats = json.loads(out.strip().splitlines()[-1])
    finally:
        proc.send_signal(signal.SIGTERM)
        summary = proc.communicate(timeout=60)[0].strip().splitlines()[-1]
        sink.close()
    fields = dict(item.split("=", 1) for item in summary.split()[1:])
    return {
        "cpu_cores": (c1 - c0) / (w1 - w0),
        "x_realtime": float(fields["x_realtime"]),
        "setpoints_sent": stats["sent"],
        "datagrams_received_by_client": stats["received"],
    }


def measure_inprocess_load(n: int, rate_hz: float) -> float:
    """CPU seconds per simulated second of ``n`` aircraft, in this process (no scheduler).

    The emulator's own objects with real sockets: every link sends to one draining socket and
    every aircraft gets a SET_ATTITUDE_TARGET at ``rate_hz`` through its API link's receive path.
    """
    import asyncio

    from fake_autopilot.app import Emulator, EmulatorConfig, PortPlan
    from fake_autopilot.scenario import default_scenario

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind((HOST, 0))
    sink.setblocking(False)
    port = sink.getsockname()[1]
    ports = PortPlan(gcs_remote_port=port, api_remote_base=0, api_local_base=0, gcs_local_base=0)
    emu = Emulator(EmulatorConfig(n_aircraft=n, ports=ports), default_scenario(n))
    encoder = mavlink.MAVLink(None, RESPONDER_SYSID, RESPONDER_COMPID)
    setpoints = [
        mavlink.MAVLink_set_attitude_target_message(
            0, i + 1, 1, 7, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.5
        ).pack(encoder)
        for i in range(n)
    ]

    def one_second() -> None:
        every = round(emu.config.clock.physics_rate_hz / rate_hz)
        for k in range(round(emu.config.clock.physics_rate_hz)):
            emu.physics_step(stream_api=True)
            if k % every == 0:
                for ac, datagram in zip(emu.aircraft, setpoints, strict=True):
                    ac.links["api"].link.datagram_received(datagram, (HOST, port))
            try:
                while True:
                    sink.recv(65535)
            except BlockingIOError:
                pass

    async def run() -> float:
        await emu.open()
        api_sink = (HOST, port)
        for ac in emu.aircraft:  # the API links talk to the sink as to a learned peer
            ac.links["api"].link.datagram_received(setpoints[ac.index], api_sink)
        one_second()
        t0 = time.process_time()
        one_second()
        spent = time.process_time() - t0
        emu.close()
        return spent

    try:
        return asyncio.run(run())
    finally:
        sink.close()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the whole benchmark (or one role of it) and print a Markdown report."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--role",
        choices=("bench", "responder", "ceiling", "client", "inprocess"),
        default="bench",
        help="bench (default) runs everything and prints the report; the other roles are the "
        "child processes it starts (a pymavlink responder, the ping-pong ceiling server, the "
        "setpoint load client, the in-process load run)",
    )
    p.add_argument(
        "--api-ports",
        default="",
        help="child roles: comma-separated UDP ports of the emulator's API links on 127.0.0.1",
    )
    p.add_argument(
        "--aircraft", type=int, default=3, help="aircraft in the lockstep rows (default 3)"
    )
    p.add_argument(
        "--frames", type=int, default=2000, help="control cycles per measurement (default 2000)"
    )
    p.add_argument(
        "--cpu",
        type=int,
        default=None,
        help="child roles: CPU to pin to (default: not pinned)",
    )
    p.add_argument(
        "--control-rate-hz",
        type=float,
        default=50.0,
        metavar="HZ",
        help="control and setpoint rate (default 50)",
    )
    p.add_argument(
        "--wall-limit-s",
        type=float,
        metavar="S",
        default=120.0,
        help="give up a measurement after this many wall seconds (default 120)",
    )
    p.add_argument(
        "--realtime-aircraft",
        type=int,
        default=100,
        help="aircraft in the real-time load rows (default 100)",
    )
    p.add_argument(
        "--realtime-wall-s",
        type=float,
        metavar="S",
        default=10.0,
        help="wall seconds of the real-time load run (default 10)",
    )
    args = p.parse_args(argv)
    if args.role == "responder":
        role_responder(args)
        return 0
    if args.role == "ceiling":
        role_ceiling(args)
        return 0
    if args.role == "client":
        role_client(args)
        return 0
    if args.role == "inprocess":
        load = measure_inprocess_load(args.realtime_aircraft, args.control_rate_hz)
        print(f"{load:.3f} CPU s per simulated second, {args.realtime_aircraft} aircraft")
        return 0
    cpu = min(os.sched_getaffinity(0))
    n, frames = args.aircraft, args.frames
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f}"
    )
    print(f"command: python -m tools.bench.emulator --aircraft {n} --frames {frames}\n")
    print("| run | pinned | cycles/s | × real time (50 Hz) | / ceiling | server CPU µs/cycle |")
    print("|---|---|---|---|---|---|")
    for pinned in (True, False):
        ceiling = measure_ceiling(n, frames, cpu if pinned else None)
        rows = [("UDP + pymavlink ping-pong (ceiling)", ceiling)]
        for physics_hz in (250.0, 50.0):
            rate = measure_lockstep(n, frames, pinned, physics_hz)
            rows.append((f"emulator lockstep, physics {physics_hz:g} Hz", rate))
        for name, r in rows:
            print(
                f"| {name} | {'yes' if pinned else 'no'} | {r.cycles_per_s:,.0f} "
                f"| {r.cycles_per_s / 50:,.1f} | {r.cycles_per_s / ceiling.cycles_per_s:.0%} "
                f"| {r.server_cpu_us_per_cycle:,.0f} |"
            )
    load = measure_realtime_load(args.realtime_aircraft, args.realtime_wall_s, args.control_rate_hz)
    inproc = measure_inprocess_load(args.realtime_aircraft, args.control_rate_hz)
    print(
        f"in-process: {inproc:.2f} CPU s per simulated second for {args.realtime_aircraft} aircraft"
    )
    print(
        f"\nrealtime, {args.realtime_aircraft} aircraft, "
        f"setpoints at {args.control_rate_hz:g} Hz each: "
        f"emulator CPU {load['cpu_cores']:.2f} core, x_realtime {load['x_realtime']:.2f}, "
        f"client received {load['datagrams_received_by_client']} datagrams"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
