"""MAVSDK-Python (classic gRPC API, ``mavsdk_grpc``) against the emulator in its own process.

Each test starts the emulator, then the bundled ``mavsdk_server`` listening on the API link's
remote port (``udpin://127.0.0.1:<port>``, like a companion on 14540), and drives it through
``System(mavsdk_server_address=..., port=<its gRPC port>)``. The gRPC port is chosen by the
server (``-p 0``) and read from its log, so nothing is guessed.

What is proven: discovery and
``health_all_ok``; ``action.arm()``; ``offboard.start()`` refused locally without a setpoint,
refused by the autopilot's gate (COMMAND_DENIED, its reason in ``telemetry.status_text``)
right after the first setpoint, accepted once
the 20 Hz stream has run; the commanded 20° roll is reached and held for several seconds of
simulated time (``telemetry.attitude_euler`` timestamps); ``offboard.stop()`` goes to Hold; a
``mission_raw`` upload downloads back unchanged; ``info.get_version()`` and
``telemetry.set_rate_position()`` succeed (REQUEST_MESSAGE and SET_MESSAGE_INTERVAL, C6–C8).
"""

from __future__ import annotations

import asyncio
import contextlib
import re
import subprocess
import threading
from collections.abc import AsyncIterator, Iterator
from importlib.resources import files
from typing import Any

import pytest

from tests import processes
from tests.emulator_harness import running_emulator

mavsdk = pytest.importorskip("mavsdk_grpc")
from mavsdk_grpc.mission_raw import MissionItem  # noqa: E402
from mavsdk_grpc.offboard import Attitude, OffboardError  # noqa: E402
from mavsdk_grpc.telemetry import FlightMode  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.interop]

TIMEOUT_S = 30.0  # generous: mavsdk_server, the emulator and the tests share two cores
_LISTEN = re.compile(r"Server set to listen on [0-9.]+:(\d+)")


class MavsdkServer:
    """The bundled ``mavsdk_server`` as a child process, its log collected by a thread."""

    def __init__(self, system_address: str) -> None:
        binary = files("mavsdk_grpc") / "bin" / "mavsdk_server"
        self.proc = subprocess.Popen(
            [str(binary), "-p", "0", system_address],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: list[str] = []
        self._port: int | None = None
        self._ready = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
            match = _LISTEN.search(line)
            if match and self._port is None:
                self._port = int(match.group(1))
                self._ready.set()
        self._ready.set()

    def grpc_port(self) -> int:
        """Block until the server has discovered the vehicle and opened its gRPC port."""
        if not self._ready.wait(TIMEOUT_S) or self._port is None:
            raise RuntimeError("mavsdk_server did not start:\n" + "\n".join(self.lines))
        return self._port

    def stop(self) -> None:
        processes.stop(self.proc, self._reader, timeout_s=10)


@pytest.fixture
def emulator() -> Iterator[Any]:
    with running_emulator(n_aircraft=1, clock="realtime") as emu:
        yield emu


@contextlib.asynccontextmanager
async def connected(emu: Any) -> AsyncIterator[Any]:
    """A ``System`` connected to aircraft 0 with every health check passed."""
    server = MavsdkServer(f"udpin://127.0.0.1:{emu.remote_api_port(0)}")
    try:
        port = await asyncio.to_thread(server.grpc_port)
        drone = mavsdk.System(mavsdk_server_address="127.0.0.1", port=port)
        await drone.connect()
        await first(drone.core.connection_state(), lambda s: s.is_connected)
        await first(drone.telemetry.health_all_ok(), bool)
        yield drone
    finally:
        server.stop()


async def first(stream: AsyncIterator[Any], predicate: Any, timeout_s: float = TIMEOUT_S) -> Any:
    """The first item of ``stream`` that satisfies ``predicate`` (fails after ``timeout_s``)."""

    async def scan() -> Any:
        async for item in stream:
            if predicate(item):
                return item
        raise AssertionError("stream ended")

    return await asyncio.wait_for(scan(), timeout_s)


async def start_offboard_when_allowed(drone: Any) -> int:
    """Retry ``offboard.start()`` while the gate says COMMAND_DENIED; return the refusals."""
    refusals = 0

    async def attempt() -> None:
        nonlocal refusals
        while True:
            try:
                await drone.offboard.start()
                return
            except OffboardError as err:
                assert err._result.result == err._result.Result.COMMAND_DENIED, str(err)
                refusals += 1
                # Try again 0.1 s of simulated time later.
                now = await first(drone.telemetry.attitude_euler(), bool)
                await first(
                    drone.telemetry.attitude_euler(),
                    lambda a, t0=now.timestamp_us: a.timestamp_us >= t0 + 100_000,
                )

    await asyncio.wait_for(attempt(), TIMEOUT_S)
    return refusals


def test_health_arm_offboard_attitude_hold(emulator):
    async def scenario() -> None:
        async with connected(emulator) as drone:
            await drone.action.arm()
            assert await first(drone.telemetry.armed(), bool)

            with pytest.raises(OffboardError) as no_setpoint:
                await drone.offboard.start()
            assert no_setpoint.value._result.result.name == "NO_SETPOINT_SET"

            texts: list[str] = []

            async def collect_texts() -> None:
                async for status in drone.telemetry.status_text():
                    texts.append(status.text)

            collector = asyncio.create_task(collect_texts())
            await drone.offboard.set_attitude(Attitude(20.0, 0.0, 0.0, 0.6))
            # The stream is milliseconds old: the autopilot's gate wants more than 1 s of it.
            refusals = await start_offboard_when_allowed(drone)
            assert refusals >= 1
            collector.cancel()
            assert any("Offboard is currently not available" in t for t in texts), texts
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.OFFBOARD)

            reached = await first(
                drone.telemetry.attitude_euler(), lambda a: abs(a.roll_deg - 20.0) < 1.0
            )
            held = []
            async for att in drone.telemetry.attitude_euler():
                held.append(att)
                if att.timestamp_us - reached.timestamp_us >= 4_000_000:  # 4 s simulated
                    break
            worst = max(abs(a.roll_deg - 20.0) for a in held)
            assert worst < 1.5, f"roll strayed {worst:.2f}° from 20° while held"
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.OFFBOARD)

            await drone.offboard.stop()
            await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD)

    asyncio.run(scenario())


def test_mission_raw_upload_download_round_trip(emulator):
    def item(seq: int, command: int, lat: float, lon: float, alt: float, p1: float = 0.0):
        x, y = round(lat * 1e7), round(lon * 1e7)
        return MissionItem(seq, 6, command, int(seq == 0), 1, p1, 0.0, 0.0, 0.0, x, y, alt, 0)

    plan = [
        item(0, 16, 47.3990, 8.5455, 60.0),
        item(1, 16, 47.4020, 8.5500, 80.0, p1=2.0),
        item(2, 16, 47.4000, 8.5520, 70.0),
    ]

    async def scenario() -> list[Any]:
        async with connected(emulator) as drone:
            # AUTOPILOT_VERSION on request, SET_MESSAGE_INTERVAL acknowledged (each raises on
            # failure or timeout).
            await drone.info.get_version()
            await drone.telemetry.set_rate_position(10.0)
            await drone.mission_raw.upload_mission(plan)
            return await drone.mission_raw.download_mission()

    got = asyncio.run(scenario())
    key = ("seq", "frame", "command", "autocontinue", "param1", "param2", "param3", "param4")
    key += ("x", "y", "z", "mission_type")
    assert [tuple(getattr(i, k) for k in key) for i in got] == [
        tuple(getattr(i, k) for k in key) for i in plan
    ]
