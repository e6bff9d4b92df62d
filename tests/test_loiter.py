"""The formation loiter's carrot geometry and its turn/time counting (companion.loiter)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.loiter import LoiterEnd, LoiterOrbit, LoiterProgress

coords = st.floats(-5000.0, 5000.0)
radii = st.floats(30.0, 500.0)
angles = st.floats(-math.pi, math.pi)
leads = st.floats(0.1, 1.2)


def _orbit(clockwise: bool = False, end: LoiterEnd = LoiterEnd.TURNS, amount: float = 2.0):
    return LoiterOrbit((1200.0, 0.0, 100.0), 80.0, clockwise, end, amount)


@given(coords, coords, radii, angles, leads, st.booleans(), st.floats(10.0, 2000.0))
def test_carrot_sits_lead_ahead_on_the_stretched_circle(cx, cy, r, theta, lead, cw, dist):
    orbit = LoiterOrbit((cx, cy, 120.0), r, cw, LoiterEnd.UNLIMITED, lead_rad=lead)
    leader = (cx + dist * math.cos(theta), cy + dist * math.sin(theta), 80.0)
    carrot = orbit.carrot_m(leader)
    assert math.hypot(carrot[0] - cx, carrot[1] - cy) == pytest.approx(r / math.cos(lead))
    ahead = math.remainder(orbit.polar_angle_rad(carrot) - theta, 2.0 * math.pi)
    assert ahead == pytest.approx(-lead if cw else lead, abs=1e-9)
    assert carrot[2] == 120.0  # the loiter altitude, whatever the leader's


@given(radii, angles, leads, st.booleans())
def test_leader_on_the_circle_aims_along_its_tangent_in_the_orbit_direction(r, theta, lead, cw):
    """On the circle, pursuing the carrot is flying the circle: the aim is the tangent."""
    orbit = LoiterOrbit((0.0, 0.0, 100.0), r, cw, LoiterEnd.UNLIMITED, lead_rad=lead)
    leader = np.array([r * math.cos(theta), r * math.sin(theta), 100.0])
    aim = orbit.carrot_m(leader) - leader
    radial = leader[:2] / r
    assert abs(float(np.dot(aim[:2], radial))) <= 1e-9 * r
    # z component of radial × aim: positive for counter-clockwise motion.
    spin = radial[0] * aim[1] - radial[1] * aim[0]
    assert (spin < 0.0) if cw else (spin > 0.0)


def _fly_circle(orbit, progress, omega_rad_s, t0_s, t1_s, r_m=None, dt_s=0.02):
    """Move a leader round the orbit's circle at ``omega`` (rad/s, ENU sign) from t0 to t1."""
    r = orbit.radius_m if r_m is None else r_m
    cx, cy, _ = orbit.center_m
    t = t0_s
    while t < t1_s - 1e-12:
        t += dt_s
        a = omega_rad_s * t
        progress = progress.update(orbit, (cx + r * math.cos(a), cy + r * math.sin(a)), t, 10.0)
    return progress


@pytest.mark.parametrize("clockwise", [False, True])
def test_turns_are_counted_in_the_orbit_direction_after_the_capture(clockwise) -> None:
    orbit = _orbit(clockwise)
    omega = (-1.0 if clockwise else 1.0) * 2.0 * math.pi / 30.0  # one turn in 30 s
    p = _fly_circle(orbit, LoiterProgress(), omega, 0.0, 45.0)
    assert p.captured_s == pytest.approx(0.02)
    assert p.turns == pytest.approx(45.0 / 30.0, abs=1e-3)
    assert not p.done(orbit, 45.0)
    p = _fly_circle(orbit, p, omega, 45.0, 61.0)
    assert p.done(orbit, 61.0)


def test_flying_the_circle_backwards_counts_negative_turns() -> None:
    orbit = _orbit(clockwise=False, amount=1.0)
    p = _fly_circle(orbit, LoiterProgress(), -2.0 * math.pi / 30.0, 0.0, 40.0)
    assert p.turns == pytest.approx(-40.0 / 30.0, abs=1e-3)
    assert not p.done(orbit, 40.0)


def test_no_capture_while_the_leader_is_off_the_circle() -> None:
    orbit = _orbit(end=LoiterEnd.TIME, amount=0.0)
    p = _fly_circle(orbit, LoiterProgress(), 0.2, 0.0, 60.0, r_m=orbit.radius_m + 11.0)
    assert p.captured_s is None and p.turns == 0.0 and not p.done(orbit, 60.0)


def test_time_loiter_ends_its_seconds_after_the_capture_and_unlimited_never() -> None:
    timed = _orbit(end=LoiterEnd.TIME, amount=20.0)
    p = _fly_circle(timed, LoiterProgress(), 0.2, 0.0, 20.0)
    assert not p.done(timed, 20.0) and p.done(timed, 20.02 + 1e-9)
    unlimited = _orbit(end=LoiterEnd.UNLIMITED, amount=0.0)
    assert not _fly_circle(unlimited, LoiterProgress(), 0.2, 0.0, 300.0).done(unlimited, 300.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"radius_m": 0.0}, "radius must be > 0"),
        ({"radius_m": math.nan}, "radius must be > 0"),
        ({"center_m": (0.0, math.inf, 0.0)}, "centre must be 3 finite"),
        ({"amount": -1.0}, "turns must be >= 0"),
        ({"lead_rad": math.pi / 2}, "lead angle"),
    ],
)
def test_unflyable_orbit_is_refused(kwargs, message) -> None:
    args = {
        "center_m": (0.0, 0.0, 100.0),
        "radius_m": 80.0,
        "clockwise": False,
        "end": LoiterEnd.TURNS,
        "amount": 1.0,
    }
    with pytest.raises(ValueError, match=message):
        LoiterOrbit(**(args | kwargs))
