"""Hypothesis strategies for the formation law, and the corrected Eq. 1 forward model.

The forward model lives here (not imported from the emulator) so that the law's Eq. 3 is
checked against an independent statement of the physics.
"""

from __future__ import annotations

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from companion.law.obstacles import Obstacle

__all__ = [
    "accelerations",
    "corrected_eq1_accel",
    "flight_velocity",
    "follower_swarm",
    "obstacle",
    "vec3",
]


def corrected_eq1_accel(
    vel_m_s: np.ndarray,
    thrust_n: np.ndarray,
    lift_n: np.ndarray,
    bank_rad: np.ndarray,
    drag_n: np.ndarray,
    mass_kg: np.ndarray | float,
    g_m_s2: float,
) -> np.ndarray:
    """p̈ of the corrected point mass (paper Eq. 1 with 1/(mV) on γ̇), ENU, [N, 3].

    V̇ = (T − D)/m − g sin γ; γ̇ = (L cos φ − m g cos γ)/(m V); ψ̇ = L sin φ/(m V cos γ);
    ẋ = V cos γ cos ψ, ẏ = V cos γ sin ψ, ż = V sin γ, differentiated once.
    """
    v = np.asarray(vel_m_s, dtype=float)
    speed = np.linalg.norm(v, axis=1)
    gamma = np.arcsin(v[:, 2] / speed)
    psi = np.arctan2(v[:, 1], v[:, 0])
    m = np.asarray(mass_kg, dtype=float)
    v_dot = (thrust_n - drag_n) / m - g_m_s2 * np.sin(gamma)
    gamma_dot = (lift_n * np.cos(bank_rad) - m * g_m_s2 * np.cos(gamma)) / (m * speed)
    psi_dot = lift_n * np.sin(bank_rad) / (m * speed * np.cos(gamma))
    cg, sg, cp, sp = np.cos(gamma), np.sin(gamma), np.cos(psi), np.sin(psi)
    ax = v_dot * cg * cp - speed * sg * cp * gamma_dot - speed * cg * sp * psi_dot
    ay = v_dot * cg * sp - speed * sg * sp * gamma_dot + speed * cg * cp * psi_dot
    az = v_dot * sg + speed * cg * gamma_dot
    return np.stack((ax, ay, az), axis=1)


def vec3(bound: float) -> st.SearchStrategy[np.ndarray]:
    """A finite 3-vector with components in [−bound, bound]."""
    return hnp.arrays(np.float64, 3, elements=st.floats(-bound, bound, allow_nan=False))


@st.composite
def flight_velocity(
    draw: st.DrawFn, speed_min: float = 11.0, speed_max: float = 30.0
) -> np.ndarray:
    """A velocity with V ∈ [speed_min, speed_max], |γ| ≤ 1.2 rad, any course."""
    speed = draw(st.floats(speed_min, speed_max))
    gamma = draw(st.floats(-1.2, 1.2))
    psi = draw(st.floats(-np.pi, np.pi))
    return speed * np.array(
        [np.cos(gamma) * np.cos(psi), np.cos(gamma) * np.sin(psi), np.sin(gamma)]
    )


@st.composite
def accelerations(draw: st.DrawFn, bound: float = 15.0) -> np.ndarray:
    """A virtual acceleration with |μ| ≤ bound."""
    direction = draw(vec3(1.0))
    norm = np.linalg.norm(direction)
    if norm < 1e-9:
        return np.zeros(3)
    return direction / norm * draw(st.floats(0.0, bound))


@st.composite
def follower_swarm(
    draw: st.DrawFn,
    min_n: int = 2,
    max_n: int = 7,
    spread_m: float = 60.0,
    speed_max_m_s: float = 30.0,
    min_separation_m: float = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities ([N, 3] each) of N followers at least ``min_separation_m`` apart."""
    n = draw(st.integers(min_n, max_n))
    pos = draw(
        hnp.arrays(np.float64, (n, 3), elements=st.floats(-spread_m, spread_m, allow_nan=False))
    )
    vel = draw(
        hnp.arrays(
            np.float64, (n, 3), elements=st.floats(-speed_max_m_s, speed_max_m_s, allow_nan=False)
        )
    )
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2) + np.eye(n) * 1e9
    assume(d.min() >= min_separation_m)
    return pos, vel


@st.composite
def obstacle(draw: st.DrawFn, spread_m: float = 60.0) -> Obstacle:
    """A vertical cylinder with radius 1–30 m and half-height 1–100 m."""
    return Obstacle(
        draw(vec3(spread_m)),
        draw(st.floats(1.0, 30.0)),
        draw(st.floats(1.0, 100.0)),
    )
