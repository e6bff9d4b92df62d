"""Shared setup of the law tests: one control cycle from a fresh memory, and the outputs read
by name.

Every law test that starts the law cold does the same two steps (a fresh memory for N
followers and M obstacles, then one :func:`~companion.law.control_cycle`); :func:`cycle` is
that one definition, so the tests differ only in the scene they fly.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike

from companion.law import (
    CycleOutput,
    FollowerStates,
    LawMemory,
    LawParams,
    Obstacle,
    control_cycle,
    initial_memory,
)

__all__ = ["COMMANDS", "assert_finite", "cycle", "output"]

COMMANDS = (
    "accel_cmd_m_s2",
    "thrust_n",
    "lift_n",
    "bank_rad",
    "setpoints.roll_ned_rad",
    "setpoints.pitch_rad",
    "setpoints.thrust_frac",
    "leader_pos_m",
)
"""The outputs a cycle commands the aircraft with (and the leader it flies after)."""


def cycle(
    params: LawParams,
    pos: np.ndarray,
    vel: np.ndarray,
    leader_pos_m: ArrayLike,
    leader_vel_m_s: ArrayLike,
    target_m: ArrayLike,
    obstacles: list[Obstacle],
    *,
    dt: float = 0.02,
    memory: LawMemory | None = None,
    modes: ArrayLike | None = None,
) -> CycleOutput:
    """One control cycle of followers at ``pos`` / ``vel`` (ENU, [N, 3]).

    Without ``memory`` the cycle starts from :func:`~companion.law.initial_memory` with the
    virtual leader at ``leader_pos_m`` / ``leader_vel_m_s``; ``modes`` then latches each
    follower's avoidance mode in that fresh memory.
    """
    if memory is None:
        memory = initial_memory(leader_pos_m, leader_vel_m_s, pos.shape[0], len(obstacles), params)
        if modes is not None:
            memory = dataclasses.replace(memory, follower_modes=np.asarray(modes, dtype=np.int8))
    return control_cycle(memory, FollowerStates(pos, vel), target_m, obstacles, params, dt)


def output(out: CycleOutput, dotted: str) -> np.ndarray:
    """The output named ``dotted`` (e.g. ``"setpoints.pitch_rad"``) as an array."""
    value: object = out
    for name in dotted.split("."):
        value = getattr(value, name)
    return np.asarray(value)


def assert_finite(out: CycleOutput, names: tuple[str, ...] = COMMANDS) -> None:
    """Every output in ``names`` is finite (the failure names the output)."""
    for name in names:
        assert np.all(np.isfinite(output(out, name))), name
