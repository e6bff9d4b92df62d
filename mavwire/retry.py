"""The retry policy of a MAVLink request-answer exchange.

Commands, parameter reads and mission transfers all wait a while for an answer and ask again a
bounded number of times; each kind keeps its own defaults (a subclass), the checks are here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["RetryPolicy"]


@dataclass(frozen=True, slots=True)
class RetryPolicy:
    """How long to wait for an answer and how many times to ask.

    Attributes
    ----------
    timeout_s : float
        Wall-clock seconds without an answer before the request is sent again.
    max_tries : int
        Sends before the exchange fails.
    """

    timeout_s: float = 0.5
    max_tries: int = 5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0):
            raise ValueError(f"timeout_s must be > 0, got {self.timeout_s!r}")
        if self.max_tries < 1:
            raise ValueError(f"max_tries must be ≥ 1, got {self.max_tries!r}")
