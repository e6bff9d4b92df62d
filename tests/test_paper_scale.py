"""The paper's own scenarios at paper scale: P0–P9, P3b, and P9b (report only).

Paper scale means point masses without a flight envelope, as the paper evidently simulated:
first-order kinematics ṗ = v for the single-UAV Fig. 8 cases, double integrators p̈ = μ for the
formation (Figs. 9/12). Every term comes from the law's own functions; the integration is here.

Assumptions the paper leaves open, fixed for every test below:

* cylinder r = 3 m, half-height h = 4 m; influence ellipsoid 1.5 × Eq. 21 (A = 7.79 m,
  B = 10.39 m); safety distance d_s = 1 m; blend gain k_w = 4;
* single UAV (Fig. 8): conic attraction k_t = 1, r_t = 5 m to the goal, ṗ = sat_10(F);
  baseline repulsion η = 4000, ρ0 = A;
* formation (Figs. 9/12): :func:`companion.law.params.paper_scale` — r_a = 4 m,
  2 k_s r_a² = 0.5, k_r q² = 3 k_s r_a⁵ (R* = 5.29 m), μ = sat_30(F_n + 2 (v_l − v_n) + v̇_l),
  leader m = k_m = 1 under the Sec. VI force.

Time steps: explicit Euler with dt = 0.005 s (Fig. 8) and 0.01 s (formation) instead of the
notes' 0.002 s: the fastest time constants are 1 s (attraction inside r_t) and 0.5 s (K_v = 2),
so both are ≥ 50 steps per time constant, and every criterion is met with margin (the Fig. 8
numbers agree with the notes' dt = 0.002 s reference to ~0.1 s and ~0.05 m).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from companion.law import (
    AvoidanceMode,
    AvoidanceParams,
    FollowerStates,
    ModeRule,
    Obstacle,
    control_cycle,
    initial_memory,
    paper_scale,
)
from companion.law.baseline import khatib_repulsion
from companion.law.formation import equilibrium_radius_m, saturate_norm
from companion.law.leader import LeaderState, conic_attraction
from companion.law.obstacles import avoid, influence_field
from companion.law.params import FormationParams, LeaderParams
from tests.law_strategies import corrected_eq1_accel
from tests.law_terms import (
    cylinder_clearance_m,
    eq3_controls,
    formation_force,
    leader_force,
    nominal_velocity,
    sphere_attraction,
    step_double_integrator,
)

R_CYL, H_CYL = 3.0, 4.0
K_T, R_T = 1.0, 5.0
V_MAX = 10.0
D_S = 1.0
DT_FIG8 = 0.005
DT_FORMATION = 0.01

START = np.array([0.0, 2.0, 0.0])
CENTRE = np.array([40.0, 10.0, 6.0])
GOAL = 2.0 * CENTRE - START  # (80, 18, 12)
E_LINE = (GOAL - START) / np.linalg.norm(GOAL - START)
E_LAT = np.cross([0.0, 0.0, 1.0], E_LINE) / np.linalg.norm(np.cross([0.0, 0.0, 1.0], E_LINE))


@dataclasses.dataclass
class SingleRun:
    """Trajectory of one Fig. 8-style run: positions [K+1, 3], velocities [K, 3]."""

    path: np.ndarray
    vel: np.ndarray
    modes: np.ndarray
    in_region: np.ndarray
    t_goal: float | None
    clearance_m: float

    @property
    def length_m(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.path, axis=0), axis=1)))


def fly_single(
    obstacles: list[Obstacle],
    *,
    avoidance: AvoidanceParams,
    baseline: bool = False,
    start: np.ndarray = START,
    goal: np.ndarray = GOAL,
    duration_s: float = 25.0,
    planar: bool = False,
) -> SingleRun:
    """One UAV, ṗ = v: goal attraction (Eq. 12–13) plus either the baseline or the rotational term.

    ``planar`` zeroes every vertical component (the horizontal-plane P3b case).
    """
    field = influence_field(obstacles, avoidance)
    p = start[None].astype(float).copy()
    v = np.zeros((1, 3))
    modes = np.zeros(1, np.int8)
    steps = round(duration_s / DT_FIG8)
    path, vels, mode_log, region_log = [p[0].copy()], [], [], []
    t_goal = None
    for k in range(steps):
        force = conic(p, goal)
        if baseline:
            force = force + khatib_repulsion(p, field, avoidance.khatib_eta)
        if planar:
            force[:, 2] = 0.0
        v_nominal = saturate_norm(force, V_MAX)
        if baseline:
            v_cmd, in_region = v_nominal, False
        else:
            res = avoid(v_nominal, p, v if np.any(v) else v_nominal, modes, field, avoidance)
            v_cmd, modes, in_region = res.vel_cmd_m_s, res.modes, bool(res.in_region[0])
            if planar:
                v_cmd[:, 2] = 0.0
        p = p + v_cmd * DT_FIG8
        v = v_cmd
        path.append(p[0].copy())
        vels.append(v[0].copy())
        mode_log.append(int(modes[0]))
        region_log.append(in_region)
        if t_goal is None and np.linalg.norm(p[0] - goal) < 0.5:
            t_goal = (k + 1) * DT_FIG8
    path_arr = np.array(path)
    return SingleRun(
        path=path_arr,
        vel=np.array(vels),
        modes=np.array(mode_log),
        in_region=np.array(region_log),
        t_goal=t_goal,
        clearance_m=float(cylinder_clearance_m(path_arr, field).min()),
    )


def conic(p: np.ndarray, goal: np.ndarray) -> np.ndarray:
    return conic_attraction(p, goal, K_T, R_T)


def fig8_avoidance(**changes: object) -> AvoidanceParams:
    return dataclasses.replace(AvoidanceParams(eq21_scale=1.5, safety_m=D_S, k_w=4.0), **changes)


def abeam(path: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Offset from the centre where the path passes the centre's along-track station."""
    station = (path - centre) @ E_LINE
    return path[np.argmax(station >= 0.0)] - centre


# --------------------------------------------------------------------------------------------
# P0, P1, P2: the equations themselves.


def test_p0_eq3_round_trip_10k_samples() -> None:
    """P0: 10⁴ random (V, γ, ψ, m, D, μ) in the §A.3 ranges: max |p̈ − μ| < 1e-9, L ≥ 0."""
    rng = np.random.default_rng(0)
    n = 10_000
    speed = rng.uniform(11.0, 30.0, n)
    gamma = rng.uniform(-1.2, 1.2, n)
    psi = rng.uniform(-math.pi, math.pi, n)
    mass = rng.uniform(1.0, 20.0, n)
    drag = rng.uniform(0.0, 50.0, n)
    direction = rng.normal(size=(n, 3))
    mu = direction / np.linalg.norm(direction, axis=1)[:, None] * rng.uniform(0.0, 15.0, n)[:, None]
    vel = speed[:, None] * np.stack(
        (np.cos(gamma) * np.cos(psi), np.cos(gamma) * np.sin(psi), np.sin(gamma)), axis=1
    )
    g = 9.80665
    thrust, lift, bank = eq3_controls(mu, vel, drag, mass, g)
    p_ddot = corrected_eq1_accel(vel, thrust, lift, bank, drag, mass, g)
    assert np.max(np.abs(p_ddot - mu)) < 1e-9
    assert np.all(lift >= 0.0)
    assert np.all(np.abs(bank) <= math.pi)


def test_p1_lemma_lyapunov_function_never_increases() -> None:
    """P1: ṗ = −(p − p_l)(d² − r_a²), r_a = 1, 200 starts d₀ ∈ (0.01, 5]: W = (d − r_a)² ↓.

    The flow is the law's realisation v = v_l + K_f F_na with v_l = 0, K_f = 1, k_s = 1 (Eq. 16
    in the leader frame), integrated with explicit Euler dt = 0.002 s for 20 s.
    """
    params = FormationParams(r_a_m=1.0, k_s=1.0, k_r_q2=0.0, attraction_max=math.inf, k_f_s=1.0)
    rng = np.random.default_rng(1)
    n = 200
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    d0 = rng.uniform(0.01, 5.0, n)
    d0[0] = 0.01
    p = direction * d0[:, None]
    leader = np.zeros(3)
    w_prev = (np.linalg.norm(p, axis=1) - 1.0) ** 2
    for _ in range(10_000):
        v = nominal_velocity(leader, sphere_attraction(p - leader, 1.0, 1.0, math.inf), params)
        p = p + 0.002 * v
        w = (np.linalg.norm(p, axis=1) - 1.0) ** 2
        assert np.all(w <= w_prev + 1e-12)
        w_prev = w
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1.0, atol=1e-6)
    # The centre is an (unstable) equilibrium: a follower exactly on the leader stays there.
    force, _ = formation_force(np.zeros((1, 3)), leader, params)
    assert np.all(force == 0.0)


THOMSON_SIGNATURES = {
    3: [1.7321] * 3,
    4: [1.6330] * 6,
    5: [1.4144] * 6 + [1.731] * 3 + [2.002],
    6: [1.4142] * 12 + [2.000] * 3,
}


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_p2_thomson_configurations(n: int) -> None:
    """P2: leader fixed, k_s = r_a = 1, k_r q² = 0.2, gradient flow ṗ = F until |F|∞ < 1e-9.

    Pair distances / mean radius match the Thomson shapes (N = 3 triangle, 4 tetrahedron,
    5 bipyramid, 6 octahedron) within 2e-3; the
    radius law gives R* within 1e-3 (N = 3, 4, 6); the N = 5 bipyramid has pole radius >
    equator radius. Explicit Euler, dt = 0.1 (radial time constant 0.5).
    """
    params = FormationParams(r_a_m=1.0, k_s=1.0, k_r_q2=0.2, attraction_max=math.inf)
    pos = np.random.default_rng(n).normal(size=(n, 3))
    for _ in range(100_000):
        force, _ = formation_force(pos, np.zeros(3), params)
        if np.abs(force).max() < 1e-9:
            break
        pos = pos + 0.1 * force
    else:
        pytest.fail("gradient flow did not converge")
    radii = np.linalg.norm(pos, axis=1)
    pairs = np.linalg.norm(pos[:, None] - pos[None], axis=2)[np.triu_indices(n, 1)]
    np.testing.assert_allclose(np.sort(pairs) / radii.mean(), THOMSON_SIGNATURES[n], atol=2e-3)
    if n == 5:
        i, j = np.unravel_index(np.argmax(np.linalg.norm(pos[:, None] - pos[None], axis=2)), (n, n))
        poles = radii[[i, j]]
        equator = np.delete(radii, [i, j])
        assert poles.min() > equator.max()
    else:
        np.testing.assert_allclose(radii, equilibrium_radius_m(params, n), atol=1e-3)


# --------------------------------------------------------------------------------------------
# P3–P6, P3b: Fig. 8 and Figs. 10/11.


def test_p3_baseline_is_held_at_the_saddle() -> None:
    """P3: general APF (η = 4000, ρ0 = A) on the Fig. 8 line stops at the force balance.

    At t = 15 s: |v| < 1e-3 m/s, on the start–goal line (< 1e-3 m), |p − c| = d* ± 1 % with
    k_t r_t = η (1/d* − 1/ρ0)/d*², goal not reached.
    """
    avoidance = fig8_avoidance()
    obstacles = [Obstacle(CENTRE, R_CYL, H_CYL)]
    run = fly_single(obstacles, avoidance=avoidance, baseline=True, duration_s=15.0)
    rho0 = float(influence_field(obstacles, avoidance).semi_axis_h_m[0])
    d_star = brentq(
        lambda d: avoidance.khatib_eta * (1 / d - 1 / rho0) / d**2 - K_T * R_T, 1.0, rho0
    )
    assert d_star == pytest.approx(5.847, abs=1e-3)
    end = run.path[-1]
    assert np.linalg.norm(run.vel[-1]) < 1e-3
    rel = end - START
    assert np.linalg.norm(rel - (rel @ E_LINE) * E_LINE) < 1e-3
    assert np.linalg.norm(end - CENTRE) == pytest.approx(d_star, rel=0.01)
    assert run.t_goal is None


@pytest.mark.parametrize(
    ("mode", "axis", "sign", "half_size"),
    [
        (AvoidanceMode.CW, 1, 1.0, R_CYL),
        (AvoidanceMode.CCW, 1, -1.0, R_CYL),
        (AvoidanceMode.UP, 2, 1.0, H_CYL),
        (AvoidanceMode.DOWN, 2, -1.0, H_CYL),
    ],
)
def test_p4_each_rotational_mode_escapes(
    mode: AvoidanceMode, axis: int, sign: float, half_size: float
) -> None:
    """P4: the Fig. 8 set-up with the rotational field forced to one mode (blend + modulation).

    Goal within 0.5 m before 25 s, clearance ≥ d_s, passing on the mode's side when abeam the
    centre (cw: y − y_c > r; ccw: < −r; up: z − z_c > h; down: < −h), path ≤ 1.10 × straight.
    """
    run = fly_single([Obstacle(CENTRE, R_CYL, H_CYL)], avoidance=fig8_avoidance(forced_mode=mode))
    assert run.t_goal is not None and run.t_goal < 25.0
    assert run.clearance_m >= D_S
    assert sign * abeam(run.path, CENTRE)[axis] > half_size
    assert run.length_m <= 1.10 * np.linalg.norm(GOAL - START)
    assert set(run.modes[run.in_region].tolist()) == {int(mode)}


@pytest.mark.parametrize(
    ("rule", "expected"),
    [(ModeRule.LEAST_STEERING, AvoidanceMode.CW), (ModeRule.PAPER, AvoidanceMode.CW)],
)
def test_p5_automatic_choice_is_deterministic_under_the_exact_tie(
    rule: ModeRule, expected: AvoidanceMode
) -> None:
    """P5: mode by rule, Fig. 8 head-on (velocity through the obstacle centre).

    At entry t̂_cw and t̂_ccw are exactly ⊥ v̂ (a tie); t̂_up leans toward v̂ (v̂·t̂_up = 0.063,
    because the ellipsoid is not a sphere its normal is not along the line of sight) but
    carries the vertical penalty (0.3), so least steering picks a horizontal mode and the
    explicit tie-break (cw before ccw) makes it cw. The literal rule: Eq. 33's φ_n = ρ_n tie
    goes to cw by "≥", and its plane test (Eq. 37/38) finds |γ − ζ| = 86.4° < |φ − χ| = 90°,
    so the x–y field. Same pass criteria as P4.
    """
    run = fly_single([Obstacle(CENTRE, R_CYL, H_CYL)], avoidance=fig8_avoidance(mode_rule=rule))
    chosen = set(run.modes[run.in_region].tolist())
    assert chosen == {int(expected)}
    assert run.t_goal is not None and run.t_goal < 25.0
    assert run.clearance_m >= D_S
    assert abeam(run.path, CENTRE)[1] > R_CYL
    assert run.length_m <= 1.10 * np.linalg.norm(GOAL - START)


def _heading_metrics(run: SingleRun) -> tuple[float, int, float]:
    """Heading peak-to-peak (deg), heading-rate sign changes inside regions, max lateral offset."""
    speed = np.linalg.norm(run.vel, axis=1)
    moving = speed > 0.1
    heading = np.unwrap(np.arctan2(run.vel[:, 1], run.vel[:, 0]))
    rate = np.diff(heading) / DT_FIG8
    in_region = run.in_region[1:] & moving[1:]
    signs = np.sign(rate[in_region & (np.abs(rate) > 0.02)])
    sign_changes = int(np.count_nonzero(np.diff(signs) != 0))
    rel = run.path - START
    lateral = np.linalg.norm(rel - np.outer(rel @ E_LINE, E_LINE), axis=1).max()
    return math.degrees(np.ptp(heading[moving])), sign_changes, float(lateral)


@pytest.mark.parametrize("shift_m", [0.5, 1.5])
def test_p6_rotational_beats_general_apf(shift_m: float) -> None:
    """P6 (Figs. 10/11): obstacle shifted sideways by 0.5 / 1.5 m, horizontal modes only.

    Rotational vs general APF: path length ≤, max lateral deviation <, heading peak-to-peak ≤,
    time to goal <; both collision-free; ≤ 3 heading-rate sign changes in the region.
    """
    obstacles = [Obstacle(CENTRE + shift_m * E_LAT, R_CYL, H_CYL)]
    rot = fly_single(obstacles, avoidance=fig8_avoidance(horizontal_only=True))
    base = fly_single(obstacles, avoidance=fig8_avoidance(), baseline=True)
    rot_pp, rot_changes, rot_lat = _heading_metrics(rot)
    base_pp, _, base_lat = _heading_metrics(base)
    assert rot.t_goal is not None and base.t_goal is not None
    assert rot.length_m <= base.length_m
    assert rot_lat < base_lat
    assert rot_pp <= base_pp
    assert rot.t_goal < base.t_goal
    assert rot.clearance_m > 0.0 and base.clearance_m > 0.0
    assert rot_changes <= 3


@pytest.mark.parametrize("offset_m", [0.0, 0.3])
def test_p3b_true_local_minimum(offset_m: float) -> None:
    """P3b: plane z = 6, two cylinders at c₀ ± 3.5 ê_lat (1 m gap < 2 d_s), vertical forces zeroed.

    The baseline stops (speed < 1e-3 m/s for ≥ 20 s, > 40 m from the goal), also from a 0.3 m
    lateral start offset; the rotational field (one mode latched for the pair, horizontal only)
    reaches the goal with clearance ≥ d_s.
    """
    start = np.array([0.0, 2.0, 6.0]) + offset_m * E_LAT
    goal = np.array([80.0, 18.0, 6.0])
    centre = np.array([40.0, 10.0, 6.0])
    obstacles = [
        Obstacle(centre + 3.5 * E_LAT, R_CYL, H_CYL),
        Obstacle(centre - 3.5 * E_LAT, R_CYL, H_CYL),
    ]
    base = fly_single(
        obstacles,
        avoidance=fig8_avoidance(),
        baseline=True,
        start=start,
        goal=goal,
        duration_s=45.0,
        planar=True,
    )
    speed = np.linalg.norm(base.vel, axis=1)
    last_20_s = round(20.0 / DT_FIG8)
    assert speed[-last_20_s:].max() < 1e-3
    assert np.linalg.norm(base.path[-1] - goal) > 40.0
    rot = fly_single(
        obstacles,
        avoidance=fig8_avoidance(horizontal_only=True),
        start=start,
        goal=goal,
        duration_s=30.0,
        planar=True,
    )
    assert rot.t_goal is not None
    assert rot.clearance_m >= D_S
    assert len(set(rot.modes[rot.in_region].tolist())) == 1


# --------------------------------------------------------------------------------------------
# P7–P9: the Sec. VI leader, Fig. 9 assembly and Fig. 12 avoidance.


def test_p7_section_vi_leader() -> None:
    """P7: leader from rest at (20, 10, 10), m v̇ = F_a − k_m v, F_a = (8, 10 cos(x/8), 2).

    m = k_m = 1. For t > 20 s: v_x → 8 ± 1e-3; y amplitude 10/√2 = 7.07 m ± 1 % (forcing frequency
    v_x/8 = 1 rad/s); z slope dz/dx = 0.250 ± 1e-3; speed spans [8.25, 10.86] m/s.
    Semi-implicit Euler, dt = 0.005 s, 80 s.
    """
    params = LeaderParams(force=paper_scale().leader.force, mass_kg=1.0, k_m=1.0)
    state = LeaderState(np.array([20.0, 10.0, 10.0]), np.zeros(3), np.zeros(3))
    dt = 0.005
    samples = []
    for k in range(round(80.0 / dt)):
        state = step_double_integrator(
            state, leader_force(state, np.zeros(3), np.zeros(3), params), 1.0, dt
        )
        if (k + 1) * dt > 20.0:
            samples.append(np.concatenate((state.pos_m, state.vel_m_s)))
    s = np.array(samples)
    assert np.abs(s[:, 3] - 8.0).max() < 1e-3
    amplitude = 0.5 * np.ptp(s[:, 1])
    assert amplitude == pytest.approx(10.0 / math.sqrt(2.0), rel=0.01)
    slope = np.polyfit(s[:, 0], s[:, 2], 1)[0]
    assert slope == pytest.approx(0.25, abs=1e-3)
    speed = np.linalg.norm(s[:, 3:], axis=1)
    assert speed.min() == pytest.approx(math.sqrt(68.0), abs=0.02)
    assert speed.max() == pytest.approx(math.sqrt(68.0 + 50.0), abs=0.02)


@dataclasses.dataclass
class FormationRun:
    t: np.ndarray
    radius_err_m: np.ndarray  # max_n | |p_n − p_l| − R* |
    side_spread: np.ndarray  # (max side − min side) / mean side
    sides_final_m: np.ndarray
    min_pair_m: float
    clearance_m: np.ndarray  # per follower, min over the run
    in_region: np.ndarray  # [K] any follower in an influence region
    modes: list[set[int]]
    obstacle_dist_m: np.ndarray  # [K, N] distance to the obstacle centre
    along_track_m: np.ndarray  # [K] leader x


FIG9_FOLLOWERS = np.array([[2.0, 2.0, 6.0], [-10.0, 2.0, 7.0], [20.0, 0.0, 5.0]])
FIG9_LEADER = np.array([20.0, 10.0, 10.0])


def fly_formation(obstacles: list[Obstacle], duration_s: float) -> FormationRun:
    """Fig. 9 start, paper-scale law through :func:`control_cycle`, followers p̈ = μ."""
    params = paper_scale()
    r_star = equilibrium_radius_m(params.formation, 3)
    memory = initial_memory(FIG9_LEADER, np.zeros(3), 3, len(obstacles), params)
    pos, vel = FIG9_FOLLOWERS.copy(), np.zeros((3, 3))
    field = influence_field(obstacles, params.avoidance)
    out = control_cycle(memory, FollowerStates(pos, vel), np.zeros(3), obstacles, params, 0.0)
    ts, r_err, spread, region, modes, dist, along = [], [], [], [], [], [], []
    clearance = np.full(3, np.inf)
    min_pair = np.inf
    for k in range(round(duration_s / DT_FORMATION)):
        vel = vel + out.accel_cmd_m_s2 * DT_FORMATION
        pos = pos + vel * DT_FORMATION
        out = control_cycle(
            out.memory, FollowerStates(pos, vel), np.zeros(3), obstacles, params, DT_FORMATION
        )
        leader = out.leader_pos_m
        sides = np.linalg.norm(pos[[0, 0, 1]] - pos[[1, 2, 2]], axis=1)
        ts.append((k + 1) * DT_FORMATION)
        r_err.append(np.abs(np.linalg.norm(pos - leader, axis=1) - r_star).max())
        spread.append((sides.max() - sides.min()) / sides.mean())
        min_pair = min(min_pair, sides.min())
        if obstacles:
            clearance = np.minimum(clearance, cylinder_clearance_m(pos, field).min(axis=1))
            dist.append(np.linalg.norm(pos - obstacles[0].center_m, axis=1))
        region.append(bool(out.diagnostics.in_region.any()))
        modes.append(set(out.modes.tolist()))
        along.append(leader[0])
    return FormationRun(
        t=np.array(ts),
        radius_err_m=np.array(r_err),
        side_spread=np.array(spread),
        sides_final_m=sides,
        min_pair_m=float(min_pair),
        clearance_m=clearance,
        in_region=np.array(region),
        modes=modes,
        obstacle_dist_m=np.array(dist),
        along_track_m=np.array(along),
    )


def settle_time(ok: np.ndarray, t: np.ndarray) -> float:
    """First time from which ``ok`` holds to the end of the run (inf if never)."""
    bad = np.flatnonzero(~ok)
    if bad.size == 0:
        return float(t[0])
    if bad[-1] == ok.size - 1:
        return math.inf
    return float(t[bad[-1] + 1])


def test_p8_fig9_assembly() -> None:
    """P8: Fig. 9 starts; settle (radii within 0.05 r_a of R*, side spread < 5 %) ≤ 20 s and stay;
    final sides within 1 % of √3 R*; min pairwise distance ≥ 0.4 R* during the run (40 s)."""
    params = paper_scale()
    r_a = params.formation.r_a_m
    r_star = equilibrium_radius_m(params.formation, 3)
    assert r_star == pytest.approx(5.29, abs=0.01)
    run = fly_formation([], 40.0)
    settled = (run.radius_err_m < 0.05 * r_a) & (run.side_spread < 0.05)
    assert settle_time(settled, run.t) <= 20.0
    np.testing.assert_allclose(run.sides_final_m, math.sqrt(3.0) * r_star, rtol=0.01)
    assert run.min_pair_m >= 0.4 * r_star


P9_OBSTACLE = Obstacle(np.array([60.0, -1.02, 20.0]), R_CYL, H_CYL)


@pytest.fixture(scope="module")
def p9_run() -> FormationRun:
    return fly_formation([P9_OBSTACLE], 30.0)


def test_p9_fig12_formation_avoids_the_cylinder(p9_run: FormationRun) -> None:
    """P9: P8 + cylinder (r 3, h 4, ×1.5) on the leader path at x = 60 m, c = (60, −1.02, 20).

    Clearance ≥ d_s for every UAV; min pairwise ≥ 0.4 R*; the formation radius is back within
    0.05 r_a of R* (max over followers of |r_n − R*|) ≤ 5 s after the last UAV leaves the
    region, and stays. (The even spacing, a much slower tangential mode, takes longer: it is
    not part of the criterion.)
    """
    params = paper_scale()
    r_star = equilibrium_radius_m(params.formation, 3)
    run = p9_run
    assert np.all(run.clearance_m >= D_S)
    assert run.min_pair_m >= 0.4 * r_star
    assert run.in_region.any()
    last_exit = run.t[np.flatnonzero(run.in_region)[-1]]
    reformed = settle_time(run.radius_err_m < 0.05 * params.formation.r_a_m, run.t)
    assert reformed - last_exit <= 5.0
    used = set().union(*run.modes) - {int(AvoidanceMode.NONE)}
    assert used <= {int(AvoidanceMode.CW), int(AvoidanceMode.CCW)}  # turns, not climbs


def test_p9b_fig13_plateau_report(p9_run: FormationRun, capsys: pytest.CaptureFixture[str]) -> None:
    """P9b (report only): the longest leader along-track interval over which one UAV's distance
    to the obstacle centre stays within ±10 % of its mean, counted while the UAV is within
    2 A of the centre (the paper shows 2.6 m over 27.5 m). The obstacle size and the distance
    definition of Fig. 13 are unknown, so only the report is produced."""
    run = p9_run
    reach = 2.0 * float(influence_field([P9_OBSTACLE], paper_scale().avoidance).semi_axis_h_m[0])
    best = (0.0, math.nan, -1)
    for n in range(run.obstacle_dist_m.shape[1]):
        near = run.obstacle_dist_m[:, n] < reach
        d, x = run.obstacle_dist_m[near, n], run.along_track_m[near]
        i = 0
        for j in range(len(d)):
            while i < j and np.ptp(d[i : j + 1]) > 0.2 * d[i : j + 1].mean():
                i += 1
            if x[j] - x[i] > best[0]:
                best = (float(x[j] - x[i]), float(d[i : j + 1].mean()), n)
    with capsys.disabled():
        print(
            f"\nP9b: longest ±10 % plateau {best[0]:.1f} m along-track, "
            f"mean distance {best[1]:.2f} m, UAV {best[2]}"
        )
    assert best[2] >= 0
