"""The companion program: connect, read the airframe and the plan, fly the formation, hand back.

One :class:`Companion` wires the parts and runs them in one ``asyncio.TaskGroup`` (cancellation
reaches every task):

- the links (:mod:`companion.link`), whose messages :class:`~companion.fleet.Fleet` dispatches
  by message id; each request/response exchange runs on its own deadline
  (:mod:`companion.exchanges`);
- the 1 Hz own HEARTBEAT and the in-flight link watch;
- the setpoint keep-alive (:mod:`companion.streamer`);
- the start-up (:mod:`companion.startup`), then the flight (:mod:`companion.flight`), whose
  mission logic is the pure navigator (:mod:`companion.navigator`).

The flight ends at the goal (or the loiter flown, or the time limit, or a signal): every
aircraft is put in AUTO.LOITER (hold) and the program ends with a status of
:class:`mavwire.exit_codes.ExitCode`. Losing an
autopilot's HEARTBEAT in flight, or its telemetry frames, like a signal, cancels the flight.
Once the flight has begun, every ending puts each aircraft that can still be reached on hold; a
start-up failure leaves the aircraft in the mode they were in.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal

from companion.config import CompanionConfig, ConfigError
from companion.cycle_log import CycleLog
from companion.fleet import Fleet
from companion.flight import Flight
from companion.link import open_link
from companion.services.heartbeat import companion_heartbeat
from companion.startup import StartupError, start_up
from companion.streamer import KeepAlive, Streamer
from mavwire.codec import Codec
from mavwire.exit_codes import ExitCode

__all__ = ["Companion", "StartupError"]

log = logging.getLogger("companion")


class Companion:
    """The companion program (see the module docstring).

    Parameters
    ----------
    config : CompanionConfig
        Settings (links, gains, limits).
    """

    def __init__(self, config: CompanionConfig) -> None:
        self.config = config
        self._loop = asyncio.get_running_loop()
        self._fleet = Fleet(self._loop.time)
        self._streamer = Streamer(
            KeepAlive(config.aircraft, 1.0 / config.keepalive_hz),
            self._fleet.send_setpoint,
            self._loop.time,
        )
        self._stop: tuple[ExitCode, str] | None = None
        self._main: asyncio.Task[object] | None = None
        self._finishing = False

    async def run(self) -> ExitCode:
        """Fly the mission; return the exit status. Installs SIGINT/SIGTERM handlers."""
        self._main = asyncio.current_task()
        cycle_log = None
        if self.config.log_path is not None:
            try:
                cycle_log = CycleLog(self.config.log_path)
            except OSError as exc:
                raise ConfigError(
                    f"cannot write the log {self.config.log_path}: {exc.strerror}"
                ) from exc
        for signum in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                self._loop.add_signal_handler(signum, self._on_signal, signum)
        try:
            try:
                await self._open_links()
            except asyncio.CancelledError:
                if self._stop is None:
                    raise
                return self._stop[0]
            flight = Flight(self._fleet, self.config, self._streamer, cycle_log)
            async with asyncio.TaskGroup() as tg:
                background = [
                    tg.create_task(self._heartbeat_loop()),
                    tg.create_task(self._streamer.run()),
                ]
                try:
                    code = await self._flight(flight)
                finally:
                    for task in background:
                        task.cancel()
            return code
        finally:
            for signum in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError, RuntimeError):
                    self._loop.remove_signal_handler(signum)
            self._fleet.close()
            if cycle_log is not None:
                cycle_log.close()

    def _on_signal(self, signum: int) -> None:
        code = ExitCode.SIGINT if signum == signal.SIGINT else ExitCode.SIGTERM
        self._abort(code, f"signal {signal.Signals(signum).name}")

    def _abort(self, code: ExitCode, reason: str) -> None:
        """End the flight from outside it (signal, lost link): cancel it, then hold.

        Ignored once the flight is ending anyway (the hold must not be interrupted).
        """
        if self._stop is None and not self._finishing and self._main is not None:
            self._stop = (code, reason)
            self._main.cancel()

    async def _flight(self, flight: Flight) -> ExitCode:
        """Start-up, flight, and the final hold; exceptions become exit codes."""
        try:
            plan = await start_up(self._fleet, self.config)
            await flight.fly(plan)
            code = ExitCode.OK
        except asyncio.CancelledError:
            task = asyncio.current_task()
            if self._stop is None or task is None:
                raise
            task.uncancel()
            code, reason = self._stop
            level = logging.ERROR if code == ExitCode.LINK_LOST else logging.WARNING
            log.log(level, "%s: ending the flight", reason)
        except StartupError as exc:
            log.error("start-up failed: %s", exc)
            code = ExitCode.SETUP_FAILED
        except Exception:
            log.exception("internal error")
            code = ExitCode.INTERNAL_ERROR
        self._finishing = True
        if self._fleet.in_flight:
            await flight.hold_all()
        return code

    async def _open_links(self) -> None:
        cfg = self.config
        for i in range(cfg.aircraft):
            codec = Codec(cfg.sysid, cfg.compid)
            port = cfg.api_port_base + i
            try:
                link = await open_link(i, cfg.bind_address, port, codec, self._fleet.on_message)
            except OSError as exc:
                self._fleet.close()
                raise StartupError(
                    f"aircraft {i}: cannot bind {cfg.bind_address}:{port}: {exc.strerror}"
                ) from exc
            self._fleet.add(link)
        ports = ", ".join(str(ac.link.local_port) for ac in self._fleet.aircraft)
        log.info(
            "listening for %d autopilot(s) on %s ports %s", cfg.aircraft, cfg.bind_address, ports
        )

    async def _heartbeat_loop(self) -> None:
        """Own HEARTBEAT at 1 Hz; in flight, a silent autopilot or a stalled frame is a lost link.

        Without new frames the keep-alive would go on resending a stale setpoint, so a flight
        whose telemetry stops for ``link_timeout_s`` ends like one whose HEARTBEAT stops.
        """
        beat = companion_heartbeat()
        fleet = self._fleet
        timeout_s = self.config.link_timeout_s
        while True:
            now = self._loop.time()
            stalled_s = now - fleet.last_frame_s
            if fleet.in_flight and stalled_s > timeout_s:
                self._abort(ExitCode.LINK_LOST, f"no telemetry frame for {stalled_s:.1f} s")
            for ac in fleet.aircraft:
                ac.link.send(beat)
                if (
                    fleet.in_flight
                    and ac.heartbeat is not None
                    and ac.heartbeat.is_lost(now, timeout_s)
                ):
                    silent_s = now - ac.heartbeat.last_seen_s
                    self._abort(ExitCode.LINK_LOST, f"{ac.name}: no HEARTBEAT for {silent_s:.1f} s")
            await asyncio.sleep(min(1.0, timeout_s / 3))
