"""Properties of the pure law: symmetry, monotonicity, tangency, envelope, the Lemma."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from companion.law import (
    AvoidanceMethod,
    AvoidanceMode,
    FollowerStates,
    LeaderForce,
    Obstacle,
    control_cycle,
    fixed_wing_scale,
    initial_memory,
    paper_scale,
)
from companion.law.formation import equilibrium_radius_m
from companion.law.obstacles import avoid, influence_field
from companion.law.params import AvoidanceParams, FormationParams, ModeRule, SafetyParams
from tests.law_cases import assert_finite, cycle, output
from tests.law_strategies import follower_swarm, obstacle, vec3
from tests.law_terms import (
    coulomb_repulsion,
    cylinder_clearance_m,
    ellipsoid_level,
    formation_force,
    neighbour_cutoff_m,
    nominal_velocity,
    rotational_tangents,
    sphere_attraction,
)

CONIC_PAPER = dataclasses.replace(
    paper_scale(),
    leader=dataclasses.replace(paper_scale().leader, force=LeaderForce.CONIC_TARGET),
)


@settings(max_examples=60, deadline=None)
@given(
    swarm=follower_swarm(2, 7),
    target=vec3(100.0),
    obs=obstacle(40.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_permutation_equivariance(swarm, target, obs, seed) -> None:
    """Relabelling the followers relabels the commands and nothing else."""
    pos, vel = swarm
    perm = np.random.default_rng(seed).permutation(pos.shape[0])
    leader = np.array([5.0, -3.0, 20.0])
    a = cycle(CONIC_PAPER, pos, vel, leader, np.zeros(3), target, [obs])
    b = cycle(CONIC_PAPER, pos[perm], vel[perm], leader, np.zeros(3), target, [obs])
    np.testing.assert_allclose(b.accel_cmd_m_s2, a.accel_cmd_m_s2[perm], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.bank_rad, a.bank_rad[perm], rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(b.modes, a.modes[perm])


@settings(max_examples=60, deadline=None)
@given(swarm=follower_swarm(1, 6), target=vec3(100.0), obs=obstacle(40.0), shift=vec3(500.0))
def test_translation_invariance(swarm, target, obs, shift) -> None:
    """Moving the whole scene (followers, leader, target, obstacles) changes no command.

    Followers on the obstacle's axis are left out: there the outward horizontal direction is
    undefined (the law picks one, and the round-off of the shift decides which); that point
    is covered by the bad-input tests, which only ask for finite, clamped commands.
    """
    pos, vel = swarm
    axis_offset = np.hypot(pos[:, 0] - obs.center_m[0], pos[:, 1] - obs.center_m[1])
    assume(bool(np.all(axis_offset > 1e-6)))
    leader = np.array([5.0, -3.0, 20.0])
    moved = Obstacle(obs.center_m + shift, obs.radius_m, obs.half_height_m)
    a = cycle(CONIC_PAPER, pos, vel, leader, np.zeros(3), target, [obs])
    b = cycle(CONIC_PAPER, pos + shift, vel, leader + shift, np.zeros(3), target + shift, [moved])
    np.testing.assert_allclose(b.accel_cmd_m_s2, a.accel_cmd_m_s2, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b.leader_pos_m, a.leader_pos_m + shift, rtol=1e-9, atol=1e-6)
    np.testing.assert_array_equal(b.modes, a.modes)


@given(d1=st.floats(0.01, 100.0), factor=st.floats(1.01, 10.0), direction=vec3(1.0))
def test_repulsion_grows_as_followers_approach(d1: float, factor: float, direction) -> None:
    """|F_rep| = k_r q²/d² (Eq. 7 as a vector): strictly larger at the smaller distance."""
    norm = np.linalg.norm(direction)
    assume(norm > 1e-3)
    e = direction / norm
    k = 48.0
    near, _ = coulomb_repulsion(np.stack((np.zeros(3), d1 * e)), k, 1e-3)
    far, _ = coulomb_repulsion(np.stack((np.zeros(3), factor * d1 * e)), k, 1e-3)
    assert np.linalg.norm(near[0]) > np.linalg.norm(far[0])
    assert np.linalg.norm(near[0]) == pytest.approx(k / d1**2, rel=1e-12)
    np.testing.assert_allclose(near[0], -near[1])  # action = reaction
    assert near[1] @ e > 0.0  # like charges push apart


def test_neighbour_cutoff_matches_a_brute_force_oracle() -> None:
    """The cKDTree path sums the shifted force k q² (1/d² − 1/d_c²) over pairs within d_c."""
    rng = np.random.default_rng(3)
    params = FormationParams()
    n = 80
    pos = rng.normal(size=(n, 3)) * 6.0
    cutoff = neighbour_cutoff_m(params, n)
    got, _ = coulomb_repulsion(pos, params.k_r_q2, 1e-3, cutoff)
    diff = pos[:, None, :] - pos[None, :, :]
    d = np.linalg.norm(diff, axis=2)
    np.fill_diagonal(d, np.inf)
    mag = np.where(d < cutoff, params.k_r_q2 * (1 / d**2 - 1 / cutoff**2), 0.0)
    expected = (diff * (mag / d)[:, :, None]).sum(axis=1)
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)
    # And the formation force switches to that path from neighbour_min_n on.
    many, _ = formation_force(pos[: params.neighbour_min_n], np.zeros(3), params)
    assert np.all(np.isfinite(many))


def test_equilateral_great_circle_at_r_star_is_an_equilibrium() -> None:
    """Eq. 6 + Eq. 8 balance on the triangle of side √3 R* with R* from the radius law."""
    params = paper_scale().formation
    r_star = equilibrium_radius_m(params, 3)
    ang = np.radians([0.0, 120.0, 240.0])
    pos = r_star * np.stack((np.cos(ang), np.sin(ang), np.zeros(3)), axis=1)
    force, _ = formation_force(pos, np.zeros(3), params)
    assert np.abs(force).max() < 1e-9 * params.k_r_q2
    bigger, _ = formation_force(1.05 * pos, np.zeros(3), params)
    assert np.all(np.einsum("ij,ij->i", bigger, pos) < 0.0)  # pulled back in


@given(d0=st.floats(1e-3, 5.0), direction=vec3(1.0), dt=st.floats(1e-4, 1.0))
def test_lemma_w_never_increases(d0: float, direction, dt: float) -> None:
    """P1 as a property: one Euler step of the Lemma's flow (Eq. 16 in the leader frame) with
    dt·d(d + r_a) ≤ 1 never increases W = (d − r_a)² (Eq. 18–20)."""
    norm = np.linalg.norm(direction)
    assume(norm > 1e-3)
    assume(dt * d0 * (d0 + 1.0) <= 1.0)
    params = FormationParams(r_a_m=1.0, k_s=1.0, k_r_q2=0.0, attraction_max=math.inf, k_f_s=1.0)
    p = (direction / norm * d0)[None]
    v = nominal_velocity(np.zeros(3), sphere_attraction(p, 1.0, 1.0, math.inf), params)
    d1 = np.linalg.norm(p + dt * v)
    assert (d1 - 1.0) ** 2 <= (d0 - 1.0) ** 2 + 1e-15


@settings(max_examples=200, deadline=None)
@given(obs=obstacle(30.0), point=vec3(150.0), heading=st.floats(-math.pi, math.pi))
def test_rotational_fields_are_tangent_to_the_level_sets(obs, point, heading: float) -> None:
    """All four fields ⊥ ∇ρ_E; cw ∝ Eq. 31 (Δy, −Δx, 0); up ∝ corrected Eq. 34 with a = A/B."""
    field = influence_field([obs], AvoidanceParams())
    _, grad = ellipsoid_level(point[None], field)
    delta = point - obs.center_m
    assume(np.hypot(delta[0], delta[1]) > 1e-3)
    e_h = np.array([[math.cos(heading), math.sin(heading), 0.0]])
    t = rotational_tangents(grad[:, 0], e_h)[0]
    g_hat = grad[0, 0] / np.linalg.norm(grad[0, 0])
    np.testing.assert_allclose(t @ g_hat, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-12)
    eq31 = np.array([delta[1], -delta[0], 0.0])
    np.testing.assert_allclose(t[0], eq31 / np.linalg.norm(eq31), atol=1e-12)
    a = field.semi_axis_h_m[0] / field.semi_axis_v_m[0]
    s = delta[0] * math.cos(heading) + delta[1] * math.sin(heading)
    eq34 = np.array([a * delta[2] * math.cos(heading), a * delta[2] * math.sin(heading), -s / a])
    assume(np.linalg.norm(eq34) > 1e-6)
    np.testing.assert_allclose(t[2], eq34 / np.linalg.norm(eq34), atol=1e-9)
    np.testing.assert_allclose(t[1], -t[0])
    np.testing.assert_allclose(t[3], -t[2])


def test_flow_along_a_field_keeps_the_ellipsoid_level() -> None:
    """Kinematic limit: following t̂_cw or t̂_up (RK4) keeps ρ_E constant (envelope following)."""
    obs = Obstacle(np.array([0.0, 0.0, 0.0]), 3.0, 4.0)
    field = influence_field([obs], AvoidanceParams())
    e_h = np.array([[1.0, 0.0, 0.0]])

    def tangent(p: np.ndarray, k: int) -> np.ndarray:
        _, grad = ellipsoid_level(p[None], field)
        return rotational_tangents(grad[:, 0], e_h)[0, k]

    for k in (0, 2):
        p = np.array([-5.0, 0.5, 1.0])
        rho0 = ellipsoid_level(p[None], field)[0][0, 0]
        h = 0.01
        for _ in range(500):
            k1 = tangent(p, k)
            k2 = tangent(p + 0.5 * h * k1, k)
            k3 = tangent(p + 0.5 * h * k2, k)
            k4 = tangent(p + h * k3, k)
            p = p + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        assert ellipsoid_level(p[None], field)[0][0, 0] == pytest.approx(rho0, abs=1e-8)


@settings(max_examples=200, deadline=None)
@given(obs=obstacle(30.0), point=vec3(120.0), v_nom=vec3(20.0), vel=vec3(20.0))
def test_blend_and_modulation(obs, point, v_nom, vel) -> None:
    """Outside every region the command is untouched (Eq. 30); inside the safety level no
    inward component survives; between, the blend keeps |v_d0| unless the modulation cut it."""
    params = AvoidanceParams()
    field = influence_field([obs], params)
    res = avoid(v_nom[None], point[None], vel[None], np.zeros(1, np.int8), field, params)
    rho = res.rho[0, 0]
    out = res.vel_cmd_m_s[0]
    if rho >= 1.0:
        np.testing.assert_array_equal(out, v_nom)
        assert res.modes[0] == int(AvoidanceMode.NONE)
        return
    assert res.modes[0] != int(AvoidanceMode.NONE)
    if rho <= field.rho_safe[0]:
        assert out @ res.normal[0, 0] >= -1e-9 * max(1.0, np.linalg.norm(v_nom))
    assert np.linalg.norm(out) <= np.linalg.norm(v_nom) * (1 + 1e-12) + 1e-12


def test_mode_latches_until_exit_plus_hysteresis() -> None:
    params = AvoidanceParams()
    obs = Obstacle(np.zeros(3), 3.0, 4.0)
    field = influence_field([obs], params)
    a = field.semi_axis_h_m[0]
    v = np.array([[0.0, -5.0, 0.0]])
    res = avoid(v, np.array([[-0.9 * a, 0.0, 0.0]]), v, [int(AvoidanceMode.UP)], field, params)
    assert res.modes[0] == int(AvoidanceMode.UP)  # already latched: kept
    res = avoid(v, np.array([[-1.02 * a, 0.0, 0.0]]), v, [int(AvoidanceMode.UP)], field, params)
    assert res.modes[0] == int(AvoidanceMode.UP)  # in the hysteresis band
    res = avoid(v, np.array([[-1.1 * a, 0.0, 0.0]]), v, [int(AvoidanceMode.UP)], field, params)
    assert res.modes[0] == int(AvoidanceMode.NONE)  # released


@settings(max_examples=150, deadline=None)
@given(
    swarm=follower_swarm(1, 6, spread_m=400.0, speed_max_m_s=60.0, min_separation_m=0.0),
    target=vec3(2000.0),
    obs=obstacle(200.0),
    dt=st.floats(0.0, 2.0),
)
def test_outputs_finite_and_inside_the_envelope(swarm, target, obs, dt: float) -> None:
    """Any finite input: finite commands, |φ| ≤ φ_max, T ∈ [0, T_max], L within load and stall."""
    params = fixed_wing_scale()
    env = params.envelope
    pos, vel = swarm
    out = cycle(params, pos, vel, [0.0, 0.0, 100.0], [18.0, 0.0, 0.0], target, [obs], dt=dt)
    assert_finite(out)
    speed = np.linalg.norm(vel, axis=1)
    qs = 0.5 * env.air_density_kg_m3 * env.wing_area_m2 * speed**2
    assert np.all(np.abs(out.bank_rad) <= env.bank_max_rad + 1e-12)
    assert np.all((out.thrust_n >= 0.0) & (out.thrust_n <= env.thrust_max_n + 1e-9))
    assert np.all(out.lift_n <= env.load_factor_max * env.mass_kg * env.g_m_s2 * (1 + 1e-12))
    assert np.all(out.lift_n <= qs * env.cl_max * (1 + 1e-12) + 1e-9)
    assert np.all((out.setpoints.thrust_frac >= 0.0) & (out.setpoints.thrust_frac <= 1.0))
    assert np.all(
        np.linalg.norm(out.accel_cmd_m_s2, axis=1) <= params.formation.accel_max_m_s2 * (1 + 1e-9)
    )
    assert set(out.modes.tolist()) <= {int(m) for m in AvoidanceMode}


def test_fixed_wing_leader_flies_cruise_with_bounded_turns_and_avoids_inflated_tower() -> None:
    """Fixed-wing leader (A.6): constant V_c, |ψ̇| ≤ V_c/R_l,min; with formation-level avoidance
    it clears the tower by at least R* + d_s (FW-3(b) geometry), then reaches the goal area."""
    base = fixed_wing_scale()
    params = dataclasses.replace(
        base, leader=dataclasses.replace(base.leader, avoid_obstacles=True)
    )
    r_star = equilibrium_radius_m(params.formation, 3)
    tower = Obstacle(np.array([700.0, 0.0, 100.0]), 30.0, 100.0)
    goal = np.array([1600.0, 0.0, 100.0])
    memory = initial_memory(np.array([0.0, 0.0, 100.0]), np.array([18.0, 0.0, 0.0]), 3, 1, params)
    offsets = np.array([[0.0, 29.0, 0.0], [-25.0, -14.0, 0.0], [25.0, -14.0, 0.0]])
    dt = 0.05
    track, vel = [], []
    for _ in range(round(100.0 / dt)):
        followers = FollowerStates(
            memory.leader.pos_m + offsets, np.tile(memory.leader.vel_m_s, (3, 1))
        )
        memory = control_cycle(memory, followers, goal, [tower], params, dt).memory
        track.append(memory.leader.pos_m)
        vel.append(memory.leader.vel_m_s)
    track_arr, vel_arr = np.array(track), np.array(vel)
    np.testing.assert_allclose(np.linalg.norm(vel_arr, axis=1), params.leader.speed_m_s, rtol=1e-12)
    heading = np.unwrap(np.arctan2(vel_arr[:, 1], vel_arr[:, 0]))
    max_rate = params.leader.speed_m_s / params.leader.turn_radius_min_m
    assert np.abs(np.diff(heading)).max() / dt <= max_rate * (1 + 1e-9)
    field = influence_field([tower], params.avoidance)
    assert cylinder_clearance_m(track_arr, field).min() >= r_star + params.avoidance.safety_m
    assert np.linalg.norm(track_arr[-1] - goal) < 100.0


def test_general_apf_method_pushes_radially() -> None:
    """GENERAL_APF adds the Khatib repulsion to F_n (no rotation, no modes)."""
    base = paper_scale()
    tower = Obstacle(np.array([6.0, 0.0, 0.0]), 3.0, 4.0)
    pos = np.array([[0.0, 0.5, 0.0]])
    vel = np.zeros((1, 3))
    outs = {}
    for method in (AvoidanceMethod.NONE, AvoidanceMethod.GENERAL_APF):
        params = dataclasses.replace(
            base, avoidance=dataclasses.replace(base.avoidance, method=method)
        )
        memory = initial_memory(np.array([-4.0, 0.0, 0.0]), np.zeros(3), 1, 1, params)
        outs[method] = control_cycle(
            memory, FollowerStates(pos, vel), np.zeros(3), [tower], params, 0.0
        )
    push = (
        outs[AvoidanceMethod.GENERAL_APF].vel_cmd_m_s[0] - outs[AvoidanceMethod.NONE].vel_cmd_m_s[0]
    )
    away = pos[0] - tower.center_m
    assert push @ away > 0.0
    np.testing.assert_allclose(np.cross(push, away), 0.0, atol=1e-9 * np.linalg.norm(push))
    assert np.all(outs[AvoidanceMethod.GENERAL_APF].modes == 0)


def test_planarity_term_levels_the_formation() -> None:
    params = FormationParams(k_plane=0.5)
    pos = np.array([[4.0, 0.0, 3.0], [-4.0, 0.0, -3.0]])
    with_plane, _ = formation_force(pos, np.zeros(3), params)
    without, _ = formation_force(pos, np.zeros(3), dataclasses.replace(params, k_plane=0.0))
    np.testing.assert_allclose(with_plane - without, [[0.0, 0.0, -1.5], [0.0, 0.0, 1.5]])


# --------------------------------------------------------------------------- golden scenes
GOLDEN_PATH = Path(__file__).parent / "data" / "law_golden_cycles.npz"
GOLDEN_CYCLES = 3
_GOLDEN_FLOATS = (
    "setpoints.roll_ned_rad",
    "setpoints.pitch_rad",
    "setpoints.thrust_frac",
    "accel_cmd_m_s2",
    "accel_achieved_m_s2",
    "vel_cmd_m_s",
    "thrust_n",
    "lift_n",
    "bank_rad",
    "leader_pos_m",
    "leader_vel_m_s",
    "memory.leader.accel_m_s2",
    "diagnostics.accel_lost_m_s2",
    "diagnostics.dt_used_s",
)
_GOLDEN_INTS = (
    "modes",
    "memory.follower_modes",
    "memory.leader_mode",
    "diagnostics.coincident_pairs",
)
_GOLDEN_BOOLS = (
    "diagnostics.invalid_state",
    "diagnostics.target_replaced",
    "diagnostics.dt_replaced",
    "diagnostics.in_region",
    "diagnostics.inside_obstacle",
    "diagnostics.accel_saturated",
    "diagnostics.speed_limited",
    "diagnostics.gamma_limited",
    "diagnostics.lift_limited",
    "diagnostics.bank_limited",
    "diagnostics.thrust_limited",
    "diagnostics.nonfinite_output",
)


def _golden_params(k: int):
    """The parameter set of golden scene k: mostly the fixed-wing preset, every variant too."""
    fw, paper = fixed_wing_scale(), paper_scale()
    variant = k % 10
    if variant == 7:
        return paper
    if variant == 8:
        return CONIC_PAPER
    base = fw
    if variant == 1:
        base = dataclasses.replace(
            fw, avoidance=dataclasses.replace(fw.avoidance, mode_rule=ModeRule.PAPER)
        )
    elif variant == 2:
        base = dataclasses.replace(
            fw, avoidance=dataclasses.replace(fw.avoidance, method=AvoidanceMethod.GENERAL_APF)
        )
    elif variant == 3:
        base = dataclasses.replace(fw, leader=dataclasses.replace(fw.leader, avoid_obstacles=True))
    elif variant == 4:
        base = dataclasses.replace(fw, formation=dataclasses.replace(fw.formation, k_plane=0.02))
    elif variant == 5:
        base = dataclasses.replace(
            fw, avoidance=dataclasses.replace(fw.avoidance, horizontal_only=True)
        )
    elif variant == 6:
        base = dataclasses.replace(
            fw, avoidance=dataclasses.replace(fw.avoidance, method=AvoidanceMethod.NONE)
        )
    elif variant == 9:
        base = dataclasses.replace(
            CONIC_PAPER,
            avoidance=dataclasses.replace(CONIC_PAPER.avoidance, forced_mode=AvoidanceMode.UP),
        )
    return base


def _golden_scene(k: int):
    """Inputs of golden scene k: params, obstacles, leader, and GOLDEN_CYCLES follower states.

    Followers sit around the leader at 0.2–2.5 formation radii with random speeds (some below
    the speed floor, some steep), obstacles are placed among them (so regions are entered,
    modes latch and the braking acts), and some scenes carry a NaN state, a coincident pair,
    a zero velocity, a bad target or a bad dt.
    """
    rng = np.random.default_rng(1000 + k)
    # The recorded outputs are the law's own: the safety layer after it is off.
    params = dataclasses.replace(_golden_params(k), safety=SafetyParams(enabled=False))
    fixed_wing = params.leader.model.value == "fixed_wing"
    scale = equilibrium_radius_m(params.formation, 3)
    n = (0, 1, 2, 3, 3, 4, 5, 6, 8, 10, 3, 7, 50 if k % 26 == 12 else 9)[k % 13]
    leader = np.array([0.0, 0.0, 100.0]) + rng.normal(size=3) * scale
    leader_vel = np.array([18.0, 0.0, 0.0]) if fixed_wing else rng.normal(size=3)
    target = leader + rng.normal(size=3) * 40.0 * scale
    obstacles = [
        Obstacle(
            leader + rng.normal(size=3) * scale * rng.uniform(0.5, 3.0),
            scale * rng.uniform(0.05, 0.5),
            scale * rng.uniform(0.05, 1.5),
        )
        for _ in range(int(rng.integers(0, 4)))
    ]
    direction = rng.normal(size=(n, 3))
    direction /= np.maximum(np.linalg.norm(direction, axis=1), 1e-12)[:, None]
    pos = leader + direction * scale * rng.uniform(0.2, 2.5, size=(n, 1))
    speed = rng.uniform(5.0, 30.0, size=(n, 1)) if fixed_wing else rng.uniform(0, 8, (n, 1))
    heading = rng.normal(size=(n, 3)) * np.array([1.0, 1.0, rng.uniform(0.1, 1.5)])
    heading /= np.maximum(np.linalg.norm(heading, axis=1), 1e-12)[:, None]
    vel = heading * speed
    if n >= 2 and k % 11 == 0:
        pos[1] = pos[0]
    if n >= 1 and k % 17 == 0:
        vel[0] = 0.0
    if n >= 3 and k % 19 == 0:
        pos[2, 1] = math.nan
    states, targets, dts = [], [], []
    dt = 0.02 if fixed_wing else 0.05
    for c in range(GOLDEN_CYCLES):
        states.append((pos.copy(), vel.copy()))
        targets.append(np.full(3, math.nan) if (k % 23 == 0 and c == 1) else target.copy())
        dts.append({(29, 0): 0.0, (31, 2): math.inf, (37, 1): 1.0}.get((k % 41, c), dt))
        # Move on roughly (the golden file stores the states, so only variety matters here).
        pos = pos + vel * dt
        vel = vel + rng.normal(size=(n, 3)) * 0.5
    return params, obstacles, leader, leader_vel, states, targets, dts


def _run_golden_scene(k: int):
    params, obstacles, leader, leader_vel, states, targets, dts = _golden_scene(k)
    memory = initial_memory(leader, leader_vel, states[0][0].shape[0], len(obstacles), params)
    outs = []
    for (pos, vel), target, dt in zip(states, targets, dts, strict=True):
        out = control_cycle(memory, FollowerStates(pos, vel), target, obstacles, params, dt)
        memory = out.memory
        outs.append(out)
    return outs


GOLDEN_SCENES = 130


def _packed(out) -> dict[str, np.ndarray]:
    """One cycle's outputs flattened into a float, an int, a bool vector and the notes."""
    return {
        "f": np.concatenate([output(out, name).ravel() for name in _GOLDEN_FLOATS]),
        "i": np.concatenate([output(out, name).ravel() for name in _GOLDEN_INTS]),
        "b": np.concatenate([output(out, name).ravel() for name in _GOLDEN_BOOLS]),
        "notes": np.array("\n".join(out.diagnostics.notes)),
    }


def assert_cycles_agree(got, want, rel: float) -> None:
    """Two cycles' outputs agree: every float output within ``rel`` of its largest magnitude,
    the integer and boolean outputs and the notes exactly.

    Two evaluation orders of the same maths agree to round-off relative to each output's scale:
    coincident followers at rest make some sums ill-conditioned, so an element-wise tolerance
    would judge the conditioning of the scene, not the equality of the two paths.
    """
    for name in _GOLDEN_FLOATS:
        expected = output(want, name)
        scale = max(1.0, float(np.max(np.abs(expected), initial=0.0)))
        np.testing.assert_allclose(
            output(got, name), expected, rtol=rel, atol=rel * scale, err_msg=name
        )
    a, b = _packed(got), _packed(want)
    np.testing.assert_array_equal(a["i"], b["i"])
    np.testing.assert_array_equal(a["b"], b["b"])
    assert str(a["notes"]) == str(b["notes"])


def _write_golden() -> None:
    """Record the current law's outputs on the golden scenes (run only to re-baseline)."""
    arrays = {}
    for k in range(GOLDEN_SCENES):
        for c, out in enumerate(_run_golden_scene(k)):
            for key, value in _packed(out).items():
                arrays[f"{k}/{c}/{key}"] = value
    GOLDEN_PATH.parent.mkdir(exist_ok=True)
    np.savez_compressed(GOLDEN_PATH, **arrays)


def test_cycle_matches_the_recorded_outputs_of_the_reference_law() -> None:
    """Every output of ``control_cycle`` on the golden scenes equals the one recorded from the
    law before its fast paths existed (git 7e3799c), to round-off: floats to 1e-9, modes,
    counts, flags and notes exactly. The scenes cover both presets and every method and mode
    rule, obstacles entered and latched, envelope saturation, N from 0 to 50 and bad input."""
    with np.load(GOLDEN_PATH) as golden:
        for k in range(GOLDEN_SCENES):
            for c, out in enumerate(_run_golden_scene(k)):
                got = _packed(out)
                where = f"scene {k}, cycle {c}"
                np.testing.assert_allclose(
                    got["f"], golden[f"{k}/{c}/f"], rtol=1e-9, atol=1e-9, err_msg=where
                )
                np.testing.assert_array_equal(got["i"], golden[f"{k}/{c}/i"], err_msg=where)
                np.testing.assert_array_equal(got["b"], golden[f"{k}/{c}/b"], err_msg=where)
                assert str(got["notes"]) == str(golden[f"{k}/{c}/notes"]), where


if __name__ == "__main__":
    _write_golden()
