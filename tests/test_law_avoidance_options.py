"""Properties of the two fixed-wing avoidance options: the directional safety level and the
mode switch margin (``AvoidanceParams.directional_safety``, ``mode_switch_margin``)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from companion.law import (
    AvoidanceMode,
    FollowerStates,
    Obstacle,
    control_cycle,
    fixed_wing_scale,
    initial_memory,
    paper_scale,
)
from companion.law.obstacles import avoid, influence_field
from companion.law.params import AvoidanceParams, ModeRule
from tests.law_strategies import accelerations, flight_velocity, obstacle
from tests.law_terms import (
    cylinder_clearance_m,
    ellipsoid_level,
    normal_braking,
    rotational_tangents,
    safety_level,
)

FW_AVOID = fixed_wing_scale().avoidance
LATCHED = st.sampled_from(
    [int(AvoidanceMode.CW), int(AvoidanceMode.CCW), int(AvoidanceMode.UP), int(AvoidanceMode.DOWN)]
)
NEAR_ONE_TOWER = {
    "data": st.data(),
    "obs": obstacle(60.0),
    "v_nom": flight_velocity(1.0, 30.0),
    "vel": flight_velocity(1.0, 30.0),
}
"""A tower, a follower's nominal and actual velocities; ``data`` places the follower."""


@st.composite
def offset_in_band(draw: st.DrawFn, obs: Obstacle, ds: float, outer: float) -> np.ndarray:
    """Offset from the centre with horizontal distance and |Δz| each up to ``outer`` times the
    safety cylinder's (r + d_s, h + d_s), at any azimuth."""
    q = draw(st.floats(0.0, outer)) * (obs.radius_m + ds)
    z = draw(st.floats(-outer, outer)) * (obs.half_height_m + ds)
    az = draw(st.floats(-math.pi, math.pi))
    return np.array([q * math.cos(az), q * math.sin(az), z])


def _one(obs: Obstacle, offset: np.ndarray) -> np.ndarray:
    return (obs.center_m + offset)[None]


@settings(max_examples=200, deadline=None)
@given(data=st.data(), obs=obstacle(60.0), ds=st.floats(0.5, 20.0))
def test_safety_level_is_bounded_by_the_rim_and_ray_invariant(data, obs, ds: float) -> None:
    """Outside the solid cylinder the level is finite, positive and at most ρ_safe; it depends
    only on the direction from the centre (the shell point on a ray does not move along it)."""
    params = dataclasses.replace(FW_AVOID, safety_m=ds)
    field = influence_field([obs], params)
    offset = data.draw(offset_in_band(obs, ds, 4.0))
    p = _one(obs, offset)
    assume(
        math.hypot(offset[0], offset[1]) > obs.radius_m * (1 + 1e-9)
        or abs(offset[2]) > obs.half_height_m * (1 + 1e-9)
    )
    rho, _ = ellipsoid_level(p, field)
    level = safety_level(p, rho, field, ds)
    assert level.shape == (1, 1)
    assert np.isfinite(level[0, 0]) and level[0, 0] > 0.0
    assert level[0, 0] <= field.rho_safe[0]
    scale = data.draw(st.floats(0.2, 5.0))
    p2 = _one(obs, scale * offset)
    rho2, _ = ellipsoid_level(p2, field)
    np.testing.assert_allclose(safety_level(p2, rho2, field, ds), level, rtol=1e-12)


@settings(max_examples=200, deadline=None)
@given(
    obs=obstacle(60.0),
    ds=st.floats(0.5, 20.0),
    on_side=st.booleans(),
    frac=st.floats(-1.0, 1.0),
    az=st.floats(-math.pi, math.pi),
)
def test_a_point_on_the_safety_cylinder_is_at_its_own_level(obs, ds, on_side, frac, az) -> None:
    """On the safety cylinder (side wall or cap), ρ_E equals the safety level to round-off; at
    the rim that level is ρ_safe."""
    params = dataclasses.replace(FW_AVOID, safety_m=ds)
    field = influence_field([obs], params)
    rs, hs = obs.radius_m + ds, obs.half_height_m + ds
    if on_side:
        q, z = rs, frac * hs
    else:
        q, z = abs(frac) * rs, math.copysign(hs, frac)
    p = _one(obs, np.array([q * math.cos(az), q * math.sin(az), z]))
    rho, _ = ellipsoid_level(p, field)
    level = safety_level(p, rho, field, ds)
    np.testing.assert_allclose(level, rho, rtol=1e-12)
    rim = _one(obs, np.array([rs * math.cos(az), rs * math.sin(az), math.copysign(hs, frac)]))
    rho_rim, _ = ellipsoid_level(rim, field)
    np.testing.assert_allclose(safety_level(rim, rho_rim, field, ds)[0], field.rho_safe, rtol=1e-12)


@settings(max_examples=200, deadline=None)
@given(data=st.data(), obs=obstacle(60.0), ds=st.floats(0.5, 20.0))
def test_below_the_safety_level_means_inside_the_safety_cylinder(data, obs, ds: float) -> None:
    """ρ_E ≤ safety level exactly where the point lies inside the safety cylinder."""
    params = dataclasses.replace(FW_AVOID, safety_m=ds)
    field = influence_field([obs], params)
    offset = data.draw(offset_in_band(obs, ds, 3.0))
    rs, hs = obs.radius_m + ds, obs.half_height_m + ds
    q_rel = math.hypot(offset[0], offset[1]) / rs
    z_rel = abs(offset[2]) / hs
    assume(abs(q_rel - 1.0) > 1e-9 and abs(z_rel - 1.0) > 1e-9)
    assume(q_rel > 1e-6 or z_rel > 1e-6)
    p = _one(obs, offset)
    rho, _ = ellipsoid_level(p, field)
    inside = q_rel < 1.0 and z_rel < 1.0
    assert (rho[0, 0] <= safety_level(p, rho, field, ds)[0, 0]) == inside


@settings(max_examples=300, deadline=None)
@given(
    **NEAR_ONE_TOWER,
    mode=st.sampled_from([int(m) for m in AvoidanceMode]),
)
def test_directional_safety_removes_every_inward_component_below_the_level(
    data, obs, v_nom, vel, mode: int
) -> None:
    """With the option on, ``safe_level`` is the directional level, and wherever ρ_E is at or
    below it the command has no inward component; compared with the option off, only the
    normal component changes, and it is never more outward."""
    on = FW_AVOID
    off = dataclasses.replace(FW_AVOID, directional_safety=False)
    assert on.directional_safety
    field = influence_field([obs], on)
    p = _one(obs, data.draw(offset_in_band(obs, on.safety_m, 2.5)))
    args = (v_nom[None], p, vel[None], np.array([mode], np.int8), field)
    res = avoid(*args, on)
    res_off = avoid(*args, off)
    # In a region or not, the result reports the level the option defines.
    np.testing.assert_allclose(
        res.safe_level, safety_level(p, res.rho, field, on.safety_m), rtol=1e-15
    )
    np.testing.assert_array_equal(res_off.safe_level, field.rho_safe[None, :])
    out, n_hat = res.vel_cmd_m_s[0], res.normal[0, 0]
    tol = 1e-9 * np.linalg.norm(v_nom)
    if res.rho[0, 0] <= res.safe_level[0, 0]:
        assert out @ n_hat >= -tol
    diff = out - res_off.vel_cmd_m_s[0]
    np.testing.assert_allclose(diff - (diff @ n_hat) * n_hat, 0.0, atol=tol)
    assert diff @ n_hat <= tol
    np.testing.assert_array_equal(res.modes, res_off.modes)


def test_directional_safety_lets_an_inward_component_through_outside_the_shell() -> None:
    """Beside the middle of a tall tower, outside the safety shell but below the rim level,
    the option is what lets an inward component through (off: none survives)."""
    on = FW_AVOID
    off = dataclasses.replace(FW_AVOID, directional_safety=False)
    tower = Obstacle(np.array([0.0, 0.0, 150.0]), 20.0, 150.0)
    field = influence_field([tower], on)
    x = 1.5 * (tower.radius_m + on.safety_m)
    p = np.array([[x, 0.0, 150.0]])
    v = np.array([[-18.0, 0.0, 0.0]])
    cw = np.array([int(AvoidanceMode.CW)], np.int8)
    res_on, res_off = avoid(v, p, v, cw, field, on), avoid(v, p, v, cw, field, off)
    assert res_on.safe_level[0, 0] < res_on.rho[0, 0] < field.rho_safe[0]
    n_hat = res_on.normal[0, 0]
    assert res_on.vel_cmd_m_s[0] @ n_hat < -1e-3
    assert res_off.vel_cmd_m_s[0] @ n_hat >= -1e-9 * 18.0


@settings(max_examples=300, deadline=None)
@given(
    **NEAR_ONE_TOWER,
    mu=accelerations(20.0),
)
def test_braking_relaxes_from_the_directional_level(data, obs, v_nom, vel, mu) -> None:
    """Outside the safety shell and inside the region, the braking bound is
    a_n,min = −v_n|v_n|/(2 s) − a_max (ρ − ρ_dir)₊/(1 − ρ) with ρ_dir the directional level:
    a braked μ has exactly that normal component (within ±a_max), an unbraked μ is untouched
    and already satisfies it."""
    params = FW_AVOID
    a_max = fixed_wing_scale().formation.accel_max_m_s2
    field = influence_field([obs], params)
    p = _one(obs, data.draw(offset_in_band(obs, params.safety_m, 3.0)))
    room = cylinder_clearance_m(p, field)[0, 0] - params.safety_m
    rho, _ = ellipsoid_level(p, field)
    assume(room > 0.1 and rho[0, 0] < 1.0 - 1e-6)
    res = avoid(v_nom[None], p, vel[None], np.zeros(1, np.int8), field, params)
    out, braked = normal_braking(mu[None], vel[None], res, params, a_max)
    n_hat = res.normal[0, 0]
    v_n = vel @ n_hat
    level = safety_level(p, res.rho, field, params.safety_m)[0, 0]
    r = res.rho[0, 0]
    need = -v_n * abs(v_n) / (2.0 * room) - a_max * max(r - level, 0.0) / (1.0 - r)
    tol = 1e-9 * max(1.0, abs(need), a_max)
    if braked[0]:
        assert math.isclose(out[0] @ n_hat, np.clip(need, -a_max, a_max), abs_tol=tol)
        assert np.linalg.norm(out[0]) <= a_max * (1.0 + 1e-12)
    else:
        np.testing.assert_array_equal(out[0], mu)
        assert mu @ n_hat >= need - tol


def _scores(res, pos: np.ndarray, vel: np.ndarray, v_nom: np.ndarray, params) -> np.ndarray:
    """Least-steering scores of v̂_d0 on the four tangents at one obstacle (stated here from
    the docstrings: v̂·t̂, minus the vertical penalty on up and down)."""
    n_hat = res.normal[:, 0]
    heading = vel.copy()
    heading[:, 2] = 0.0
    heading /= np.linalg.norm(heading, axis=1, keepdims=True)
    tangents = rotational_tangents(n_hat, heading)
    wish = v_nom / np.linalg.norm(v_nom, axis=1, keepdims=True)
    score = (tangents * wish[:, None, :]).sum(axis=2)
    score[:, 2:] -= params.vertical_penalty
    return score[0]


@settings(max_examples=300, deadline=None)
@given(
    **NEAR_ONE_TOWER,
    latched=LATCHED,
    delta=st.floats(1e-6, 0.05),
)
def test_latched_mode_switches_only_when_beaten_by_more_than_the_margin(
    data, obs, v_nom, vel, latched: int, delta: float
) -> None:
    """Inside a region, with the margin just below the best tangent's lead over the latched one
    the mode switches to the best; just above it (and with the margin off) it is kept."""
    field = influence_field([obs], FW_AVOID)
    p = _one(obs, data.draw(offset_in_band(obs, FW_AVOID.safety_m, 3.0)))
    rho, _ = ellipsoid_level(p, field)
    assume(rho[0, 0] < 1.0)
    modes = np.array([latched], np.int8)
    probe = avoid(v_nom[None], p, vel[None], modes, field, FW_AVOID)
    score = _scores(probe, p, vel[None], v_nom[None], FW_AVOID)
    best = int(np.argmax(score))
    lead = score[best] - score[latched - 1]
    others = np.delete(score, best)
    assume(score[best] - others.max() > 1e-6)  # a unique best tangent

    def mode_with(margin: float) -> int:
        params = dataclasses.replace(FW_AVOID, mode_switch_margin=margin)
        return int(avoid(v_nom[None], p, vel[None], modes, field, params).modes[0])

    assert mode_with(math.inf) == latched
    assert mode_with(lead + delta) == latched
    if lead > 1e-9:
        assert mode_with(lead - min(delta, 0.5 * lead)) == best + 1
    else:
        assert mode_with(0.0) == latched  # the latched tangent is the best already


@settings(max_examples=100, deadline=None)
@given(
    **NEAR_ONE_TOWER,
    latched=LATCHED,
    variant=st.sampled_from(["paper_rule", "forced"]),
)
def test_margin_never_switches_under_the_paper_rule_or_a_forced_mode(
    data, obs, v_nom, vel, latched: int, variant: str
) -> None:
    """The re-scoring belongs to the least-steering rule only: with the paper rule or a forced
    mode, even a zero margin keeps the latched mode."""
    change = (
        {"mode_rule": ModeRule.PAPER}
        if variant == "paper_rule"
        else {"forced_mode": AvoidanceMode.UP}
    )
    params = dataclasses.replace(FW_AVOID, mode_switch_margin=0.0, **change)
    field = influence_field([obs], params)
    p = _one(obs, data.draw(offset_in_band(obs, params.safety_m, 3.0)))
    rho, _ = ellipsoid_level(p, field)
    assume(rho[0, 0] < 1.0)
    res = avoid(v_nom[None], p, vel[None], np.array([latched], np.int8), field, params)
    assert int(res.modes[0]) == latched


def _assert_same(a, b, path: str = "out") -> None:
    """Every field of two (nested) law outputs is exactly equal (the memory's context holds
    the parameters themselves, which differ by construction)."""
    if dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            if f.name == "context":
                continue
            _assert_same(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert a == b, path


@settings(max_examples=60, deadline=None)
@given(
    data=st.data(),
    obs=st.lists(obstacle(30.0), min_size=1, max_size=2),
    n=st.integers(1, 6),
    latched=st.lists(st.sampled_from([int(m) for m in AvoidanceMode]), min_size=6, max_size=6),
)
def test_paper_preset_has_both_options_off(data, obs, n: int, latched) -> None:
    """The paper preset's cycle equals the cycle with the options written out as off, and
    equals one with a finite margin no tangent can beat (scores span at most 2 + penalty),
    for followers inside and around the influence regions with any latched mode."""
    paper = paper_scale()
    ap = paper.avoidance
    assert not ap.directional_safety and ap.mode_switch_margin == math.inf
    never = 2.0 + ap.vertical_penalty + 0.01
    variants = [
        dataclasses.replace(
            paper,
            avoidance=dataclasses.replace(ap, directional_safety=False, mode_switch_margin=margin),
        )
        for margin in (math.inf, never)
    ]
    pick = [data.draw(st.integers(0, len(obs) - 1)) for _ in range(n)]
    pos = np.stack(
        [obs[k].center_m + data.draw(offset_in_band(obs[k], ap.safety_m, 4.0)) for k in pick]
    )
    vel = np.stack([data.draw(flight_velocity(1.0, 12.0)) for _ in range(n)])
    memory = dataclasses.replace(
        initial_memory(np.array([0.0, 0.0, 20.0]), np.array([5.0, 0.0, 0.0]), n, len(obs), paper),
        follower_modes=np.array(latched[:n], dtype=np.int8),
    )
    target = np.array([80.0, 10.0, 20.0])
    states = FollowerStates(pos, vel)
    want = control_cycle(memory, states, target, obs, paper, 0.02)
    for params in variants:
        _assert_same(control_cycle(memory, states, target, obs, params, 0.02), want)
    field = influence_field(obs, ap)
    res = avoid(vel, pos, vel, np.array(latched[:n], np.int8), field, ap)
    np.testing.assert_array_equal(res.safe_level, np.broadcast_to(field.rho_safe, res.rho.shape))


@pytest.mark.parametrize("margin", [math.nan, -0.1])
def test_a_nan_or_negative_switch_margin_is_refused(margin: float) -> None:
    with pytest.raises(ValueError, match="mode_switch_margin"):
        AvoidanceParams(mode_switch_margin=margin)
