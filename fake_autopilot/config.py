"""What the emulator's command line decides: aircraft count, clock, ports, outputs.

:class:`EmulatorConfig` is built by ``fake_autopilot.__main__`` from the options and checked on
construction; a bad value raises :class:`ConfigError`, which the command line turns into exit
code 2 with its message. :class:`PortPlan` says where every link binds and whom it talks to
first (PX4 SITL's layout by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from fake_autopilot.clock import ClockParams
from fake_autopilot.link import Address

__all__ = ["ConfigError", "EmulatorConfig", "PortPlan"]


class ConfigError(ValueError):
    """A bad option or scenario; the CLI exits with code 2 and this message."""


@dataclass(frozen=True, slots=True)
class PortPlan:
    """Where every link binds and whom it talks to first (PX4 SITL layout by default).

    Aircraft i: the GCS link binds ``gcs_local_base + i`` and sends to ``gcs_remote``; the API
    link binds ``api_local_base + i`` and sends to ``api_remote_base + i``. A base of 0 binds
    ephemeral ports (the READY line reports them); a remote port of 0 means no default remote
    (the link stays silent until a peer speaks to it).
    """

    bind_address: str = "127.0.0.1"
    remote_host: str = "127.0.0.1"
    gcs_remote_port: int = 14550
    api_remote_base: int = 14540
    api_local_base: int = 14580
    gcs_local_base: int = 18570

    def check(self, n_aircraft: int) -> None:
        """Raise :class:`ConfigError` when a port would fall outside 0..65535."""
        for name in ("api_remote_base", "api_local_base", "gcs_local_base"):
            base = getattr(self, name)
            if base < 0 or (base > 0 and base + n_aircraft - 1 > 65535):
                raise ConfigError(f"{name} {base} leaves no room for {n_aircraft} aircraft")
        if not 0 <= self.gcs_remote_port <= 65535:
            raise ConfigError(f"GCS port {self.gcs_remote_port} is not a UDP port")

    @staticmethod
    def _at(base: int, i: int) -> int:
        return 0 if base == 0 else base + i

    def gcs_local(self, i: int) -> Address:
        """Bind address of aircraft ``i``'s GCS link."""
        return (self.bind_address, self._at(self.gcs_local_base, i))

    def api_local(self, i: int) -> Address:
        """Bind address of aircraft ``i``'s API link."""
        return (self.bind_address, self._at(self.api_local_base, i))

    def gcs_remote(self) -> Address | None:
        """Default remote of every GCS link."""
        return None if self.gcs_remote_port == 0 else (self.remote_host, self.gcs_remote_port)

    def api_remote(self, i: int) -> Address | None:
        """Default remote of aircraft ``i``'s API link."""
        port = self._at(self.api_remote_base, i)
        return None if port == 0 else (self.remote_host, port)


@dataclass(frozen=True, slots=True)
class EmulatorConfig:
    """Everything the command line decides.

    Attributes
    ----------
    n_aircraft : int
        Number of aircraft (1..254).
    scenario_path : Path or None
        Scenario file; None uses the default scenario for ``n_aircraft``.
    clock_mode : {"realtime", "lockstep"}
        Which driver advances ``t_sim``.
    clock : ClockParams
        Physics/control rates, speedup and lockstep timeout.
    pin_cpu : bool
        Pin the process to one CPU (``os.sched_setaffinity``).
    ports : PortPlan
        Bind and remote addresses.
    tlog_path, events_path, truth_path : Path or None
        Optional outputs.
    duration_s : float or None
        Stop after this much simulated time (None: run until signalled).
    quiet : bool
        Print only READY and SUMMARY.
    """

    n_aircraft: int = 1
    scenario_path: Path | None = None
    clock_mode: str = "realtime"
    clock: ClockParams = field(default_factory=ClockParams)
    pin_cpu: bool = False
    ports: PortPlan = field(default_factory=PortPlan)
    tlog_path: Path | None = None
    events_path: Path | None = None
    truth_path: Path | None = None
    duration_s: float | None = None
    quiet: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.n_aircraft <= 254:
            raise ConfigError(f"--aircraft must be 1..254, got {self.n_aircraft}")
        if self.clock_mode not in ("realtime", "lockstep"):
            raise ConfigError(f"--clock must be realtime or lockstep, got {self.clock_mode!r}")
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and self.duration_s > 0
        ):
            raise ConfigError(f"--duration must be a positive number, got {self.duration_s}")
        self.ports.check(self.n_aircraft)
