"""What an emulator run did: the ``SUMMARY`` line printed on exit and the summary event."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["Summary"]


@dataclass(slots=True)
class Summary:
    """What the run did, for the SUMMARY line and the summary event."""

    aircraft: int
    clock: str
    sim_time_s: float
    wall_time_s: float
    datagrams_in: int
    datagrams_out: int
    bad_frames: int
    rejected_setpoints: int
    lockstep_timeouts: int
    collisions: int

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else 0.0

    def line(self) -> str:
        """The one-line summary printed on exit."""
        return (
            f"SUMMARY aircraft={self.aircraft} clock={self.clock} "
            f"sim_time_s={self.sim_time_s:.3f} wall_time_s={self.wall_time_s:.3f} "
            f"x_realtime={self.realtime_factor:.2f} datagrams_in={self.datagrams_in} "
            f"datagrams_out={self.datagrams_out} bad_frames={self.bad_frames} "
            f"rejected_setpoints={self.rejected_setpoints} "
            f"lockstep_timeouts={self.lockstep_timeouts} collisions={self.collisions}"
        )

    def as_dict(self) -> dict[str, Any]:
        """Fields for the summary event."""
        return {
            "aircraft": self.aircraft,
            "clock": self.clock,
            "sim_time_s": round(self.sim_time_s, 6),
            "wall_time_s": round(self.wall_time_s, 3),
            "x_realtime": round(self.realtime_factor, 3),
            "datagrams_in": self.datagrams_in,
            "datagrams_out": self.datagrams_out,
            "bad_frames": self.bad_frames,
            "rejected_setpoints": self.rejected_setpoints,
            "lockstep_timeouts": self.lockstep_timeouts,
            "collisions": self.collisions,
        }
