"""The obstacle term among towers: mode switching, the directional level, degenerate sizes.

Followers are placed at chosen ellipsoid levels of one to three (possibly overlapping) towers:
deep inside a region (some inside the solid), entering it, leaving it within the exit
hysteresis with a latched mode, and released beyond it, with any latched mode, under every
avoidance option (directional safety level on/off, finite/zero/no mode switch margin, the
paper's mode rule, a forced mode, horizontal-only fields).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.law import (
    AvoidanceMode,
    LawParams,
    Obstacle,
    fixed_wing_scale,
    paper_scale,
)
from companion.law.obstacles import avoid, influence_field
from companion.law.params import AvoidanceParams, ModeRule
from tests.law_cases import assert_finite, cycle
from tests.law_strategies import flight_velocity, obstacle
from tests.test_law_properties import _GOLDEN_FLOATS

FW = fixed_wing_scale()
PAPER = paper_scale()
VARIANTS: dict[str, LawParams] = {
    "fixed_wing": FW,
    "options_off": dataclasses.replace(
        FW,
        avoidance=dataclasses.replace(
            FW.avoidance, directional_safety=False, mode_switch_margin=math.inf
        ),
    ),
    "margin_zero": dataclasses.replace(
        FW, avoidance=dataclasses.replace(FW.avoidance, mode_switch_margin=0.0)
    ),
    "paper_rule": dataclasses.replace(
        FW, avoidance=dataclasses.replace(FW.avoidance, mode_rule=ModeRule.PAPER)
    ),
    "forced_down": dataclasses.replace(
        FW, avoidance=dataclasses.replace(FW.avoidance, forced_mode=AvoidanceMode.DOWN)
    ),
    "horizontal_only": dataclasses.replace(
        FW, avoidance=dataclasses.replace(FW.avoidance, horizontal_only=True)
    ),
    "paper_scale": PAPER,
}
MODES = st.sampled_from([int(m) for m in AvoidanceMode])


@st.composite
def tower_scene(draw: st.DrawFn, max_n: int = 10):
    """(params, obstacles, positions, velocities, nominal velocities, latched modes)."""
    params = VARIANTS[draw(st.sampled_from(sorted(VARIANTS)))]
    shrink = 10.0 if params is PAPER else 1.0
    first = draw(obstacle(60.0))
    towers = [first]
    for _ in range(draw(st.integers(0, 2))):
        # Neighbours within a few radii of the first: their regions often overlap.
        near = first.center_m + np.array(
            [draw(st.floats(-4.0, 4.0)) * first.radius_m for _ in range(2)] + [0.0]
        )
        towers.append(Obstacle(near, draw(st.floats(1.0, 30.0)), draw(st.floats(1.0, 100.0))))
    towers = [Obstacle(o.center_m / shrink, o.radius_m / shrink, o.half_height_m) for o in towers]
    field = influence_field(towers, params.avoidance)
    n = draw(st.integers(1, max_n))
    pos, vel, v_nom = [], [], []
    for _ in range(n):
        k = draw(st.integers(0, field.count - 1))
        a, b = field.semi_axis_h_m[k], field.semi_axis_v_m[k]
        # A direction and the ellipsoid level to put the follower at: ρ_E is homogeneous in
        # the offset, so scaling a unit direction by ρ / ρ(direction) lands on level ρ.
        az, el = draw(st.floats(-math.pi, math.pi)), draw(st.floats(-1.5, 1.5))
        d = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        level = math.sqrt((d[0] ** 2 + d[1] ** 2) / a**2 + d[2] ** 2 / b**2)
        rho = draw(st.sampled_from([0.3, 0.6, 0.8, 0.95, 1.02, 1.2]) | st.floats(0.05, 1.3))
        pos.append(field.center_m[k] + d * rho / level)
        zero = np.zeros(3)
        vel.append(draw(flight_velocity(1.0, 30.0) | st.just(zero)) / math.sqrt(shrink))
        v_nom.append(draw(flight_velocity(1.0, 30.0) | st.just(zero)) / math.sqrt(shrink))
    modes = draw(st.lists(MODES, min_size=n, max_size=n))
    return params, towers, np.array(pos), np.array(vel), np.array(v_nom), modes


def _head_on(params: AvoidanceParams, latched: int, vel: np.ndarray) -> int:
    """Mode after one call for an aircraft on the −x side of a tower at the origin, in its
    region, flying ``vel`` with v_d0 = ``vel`` (so the switch re-scores the entry scores)."""
    tower = Obstacle(np.zeros(3), 20.0, 100.0)
    field = influence_field([tower], params)
    p = np.array([[-0.5 * field.semi_axis_h_m[0], 0.0, 0.0]])
    v = vel[None]
    return int(avoid(v, p, v, np.array([latched], np.int8), field, params).modes[0])


def test_margin_switch_picks_in_the_entry_rules_tie_order() -> None:
    """Toward the tower, a little left and up, cw scores ≈ 0.028 and up ≈ 0.055 (penalty off):
    with a tie tolerance of 0.05 the entry rule takes cw, the first within the tolerance of the
    best. A latched ccw (≈ −0.028) beaten by more than the margin switches to that same cw,
    not to the single highest score (up)."""
    params = dataclasses.replace(
        FW.avoidance, vertical_penalty=0.0, tie_tolerance=0.05, mode_switch_margin=0.02
    )
    vel = np.array([18.0, 0.5, 1.0])
    entry = _head_on(params, int(AvoidanceMode.NONE), vel)
    assert entry == int(AvoidanceMode.CW)
    assert _head_on(params, int(AvoidanceMode.CCW), vel) == entry
    # Without the tolerance the best is up, and the switch follows the entry rule there too.
    exact = dataclasses.replace(params, tie_tolerance=1e-12)
    assert _head_on(exact, int(AvoidanceMode.NONE), vel) == int(AvoidanceMode.UP)
    assert _head_on(exact, int(AvoidanceMode.CCW), vel) == int(AvoidanceMode.UP)


@settings(max_examples=300, deadline=None)
@given(
    scene=tower_scene(max_n=1),
    tolerance=st.floats(0.0, 0.5),
    penalty=st.floats(-0.3, 0.3),
    margin=st.floats(0.0, 0.5),
)
def test_a_margin_switch_lands_on_the_mode_the_entry_rule_picks(
    scene, tolerance: float, penalty: float, margin: float
) -> None:
    """With v_d0 along the velocity, the switch scores the same tangents as the entry rule,
    so whenever a latched mode switches it switches to the mode an aircraft entering at that
    point would be given, ties within the tolerance included."""
    _, towers, pos, vel, _, modes = scene
    params = dataclasses.replace(
        FW.avoidance, tie_tolerance=tolerance, vertical_penalty=penalty, mode_switch_margin=margin
    )
    field = influence_field(towers, params)
    latched = np.array([max(modes[0], 1)], np.int8)
    res = avoid(vel, pos, vel, latched, field, params)
    entry = avoid(vel, pos, vel, np.zeros(1, np.int8), field, params)
    if res.in_region[0] and res.modes[0] != latched[0]:
        assert res.modes[0] == entry.modes[0]


def test_safe_level_is_the_directional_one_outside_every_region_too() -> None:
    """With the directional level on, ``safe_level`` and the clearance are the same functions
    of the position whether or not anybody is in a region."""
    params = FW.avoidance
    tower = Obstacle(np.array([0.0, 0.0, 150.0]), 20.0, 150.0)
    field = influence_field([tower], params)
    a = field.semi_axis_h_m[0]
    v = np.array([[18.0, 0.0, 0.0]])
    outside = np.array([[-1.5 * a, 0.0, 150.0]])
    both = np.array([[-1.5 * a, 0.0, 150.0], [-0.5 * a, 0.0, 150.0]])
    alone = avoid(v, outside, v, np.zeros(1, np.int8), field, params)
    assert not alone.in_region.any()
    together = avoid(
        np.repeat(v, 2, 0), both, np.repeat(v, 2, 0), np.zeros(2, np.int8), field, params
    )
    assert together.in_region.tolist() == [False, True]
    np.testing.assert_array_equal(alone.safe_level[0], together.safe_level[0])
    np.testing.assert_array_equal(alone.clearance_m[0], together.clearance_m[0])
    # The directional level beside the middle of the tower is far below the rim's.
    assert alone.safe_level[0, 0] < 0.5 * field.rho_safe[0]
    assert alone.clearance_m[0, 0] == 1.5 * a - tower.radius_m


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # NumPy warns on the overflowed axes
@settings(max_examples=200, deadline=None)
@given(
    exponents=st.lists(
        st.tuples(st.floats(-300, 300), st.floats(-300, 300)), min_size=1, max_size=2
    ),
    n=st.integers(1, 6),
    seed=st.integers(0, 2**32 - 1),
    preset=st.sampled_from(["fixed_wing", "paper_scale"]),
)
def test_degenerate_tower_sizes_never_raise(exponents, n: int, seed: int, preset: str):
    """Towers from 1e-300 m to 1e300 m (their influence axes overflow or underflow) around
    followers at rest or flying: the cycle never raises, and every output is finite."""
    params = VARIANTS[preset]
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=(n, 3)) * 50.0
    vel = rng.normal(size=(n, 3)) * rng.choice([0.0, 1e-9, 15.0])
    towers = [
        Obstacle(pos[k % n] + rng.normal(size=3) * min(10.0**r, 100.0), 10.0**r, 10.0**h)
        for k, (r, h) in enumerate(exponents)
    ]
    modes = rng.integers(0, 5, n).astype(np.int8)
    out = cycle(
        params, pos, vel, pos[0] + 5.0, [18.0, 0.0, 0.0], pos[0] + 300.0, towers, modes=modes
    )
    assert_finite(out, _GOLDEN_FLOATS)
