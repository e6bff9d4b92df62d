"""Scenario families (tools.simulation.families) and the campaign runner (tools.campaign).

The generators are checked on the files they write, read back by the scenario-file loader:
the same seed writes the same file, and the obstacles have the documented geometry (the gap of
a close pair, the forest's minimum gap, the U opening towards the start and its width). The
pure geometry (chains of cylinders, the forest's hard core) is checked over hypothesis-drawn
inputs. A tiny campaign flown on the local process pool and on a dask LocalCluster writes the
same CSV; the command line refuses bad arguments with exit status 2.
"""

from __future__ import annotations

import csv
import itertools
import math
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavwire.exit_codes import ExitCode
from tools import campaign
from tools.simulation import families as fam
from tools.simulation.scenario_file import ScenarioFile, load_scenario_file

REPO = Path(__file__).resolve().parents[1]
TOL_M = 0.05
"""Positions read back from a file: written to the millimetre, the course to the millidegree."""


def _course_frame(sf: ScenarioFile) -> list[tuple[float, float, float]]:
    """The file's obstacles as (along, left, radius) from the leader's start along its course."""
    east0, north0, _ = sf.companion.leader_start_m  # type: ignore[misc]
    psi = sf.emulator.aircraft[0].state.heading_rad  # NED: from north, clockwise
    out = []
    for o in sf.emulator.world.obstacles:
        dn, de = o.north_m - north0, o.east_m - east0
        along = dn * math.cos(psi) + de * math.sin(psi)
        left = dn * math.sin(psi) - de * math.cos(psi)
        out.append((along, left, o.radius_m))
    return out


@pytest.mark.parametrize("name", sorted(fam.FAMILIES))
def test_each_family_writes_the_same_loadable_file_for_a_seed(name: str, tmp_path: Path) -> None:
    family = fam.FAMILIES[name]
    texts = []
    for run in ("a", "b"):
        directory = tmp_path / run
        directory.mkdir()
        path = family.write(7, directory, mode="formation")
        sf = load_scenario_file(path)
        assert sf.criteria.goal_reached and sf.criteria.collisions_max == 0
        assert sf.criteria.clearance_min_m == 10.0 and sf.criteria.separation_min_m == 15.0
        assert sf.companion.leader.get("avoid_obstacles") is True
        assert sf.emulator.world.obstacles
        texts.append((path.read_text(), path.with_suffix(".plan").read_text()))
    assert texts[0] == texts[1]
    assert f"Safe path by construction: {family.safe_path}" in texts[0][0]
    other = family.write(8, tmp_path, mode="formation")
    assert other.read_text() != texts[0][0]
    individual = load_scenario_file(family.write(7, tmp_path, mode="individual"))
    assert "avoid_obstacles" not in individual.companion.leader
    # The mode changes the companion's tables only, never the world.
    assert individual.emulator.world.obstacles == load_scenario_file(path).emulator.world.obstacles


@pytest.mark.parametrize("gap_m", [fam.NARROW_GAP_M, fam.WIDE_GAP_M])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_close_pair_has_its_gap_across_the_course(gap_m: float, seed: int, tmp_path) -> None:
    sf = load_scenario_file(fam.close_pair(seed, tmp_path, gap_m=gap_m))
    (a1, l1, r1), (a2, l2, r2) = _course_frame(sf)
    assert math.hypot(a1 - a2, l1 - l2) - r1 - r2 == pytest.approx(gap_m, abs=TOL_M)
    assert min(r1, r2) >= 20.0 and max(r1, r2) <= 35.0
    # The towers stand on either side of the course, square to it within 20°.
    assert l1 * l2 < 0.0
    assert abs(math.degrees(math.atan2(a1 - a2, l1 - l2))) <= 20.0 + 1e-6
    narrow = gap_m < fam.FORMATION_WIDTH_M
    assert narrow == (sf.name.startswith("close_pair_narrow"))


@pytest.mark.parametrize("turnable", [True, False])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_dead_end_opens_towards_the_start(turnable: bool, seed: int, tmp_path) -> None:
    sf = load_scenario_file(fam.dead_end(seed, tmp_path, turnable=turnable))
    cylinders = _course_frame(sf)
    radius = fam.CHAIN_RADIUS_M
    assert all(r == radius for _, _, r in cylinders)
    base = max(a for a, _, _ in cylinders)
    lefts = [left for _, left, _ in cylinders]
    outer, inner = max(lefts), min(lefts)
    width = outer - inner - 2.0 * radius
    low, high = fam.TURNABLE_WIDTH_M if turnable else fam.BLIND_WIDTH_M
    assert low - TOL_M <= width <= high + TOL_M
    assert (width > fam.UTURN_WIDTH_M) == turnable
    # Off the base, every cylinder is on one of the two arms: the side towards the start is open.
    arms = [(a, left) for a, left, _ in cylinders if a < base - TOL_M]
    assert arms and all(min(abs(left - outer), abs(left - inner)) < TOL_M for _, left in arms)
    mouth = min(a for a, _ in arms)
    assert 0.0 < mouth < base and 200.0 - TOL_M <= base - mouth <= 300.0 + TOL_M
    assert sum(abs(a - base) < TOL_M for a, _, _ in cylinders) >= 2 + width / fam.CHAIN_SPACING_M


def test_a_forest_file_keeps_its_minimum_gap_and_box(tmp_path: Path) -> None:
    sf = load_scenario_file(fam.forest(5, tmp_path, min_gap_m=80.0, radius_range_m=(12.0, 18.0)))
    trees = _course_frame(sf)
    assert len(trees) >= 10
    for (a1, l1, r1), (a2, l2, r2) in itertools.combinations(trees, 2):
        assert math.hypot(a1 - a2, l1 - l2) - r1 - r2 >= 80.0 - TOL_M
    assert all(12.0 - 1e-3 <= r <= 18.0 + 1e-3 for _, _, r in trees)
    assert all(
        fam.FOREST_ALONG_M[0] - TOL_M <= a <= fam.FOREST_ALONG_M[1] + TOL_M for a, _, _ in trees
    )
    assert all(abs(left) <= fam.FOREST_LEFT_M + TOL_M for _, left, _ in trees)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.0, 200.0),
    low=st.floats(5.0, 30.0),
    extra=st.floats(0.0, 20.0),
    gap=st.floats(0.0, 150.0),
)
def test_forest_towers_never_come_closer_than_the_gap(seed, density, low, extra, gap) -> None:
    course = fam.forest_course(seed, density, (low, low + extra), gap)
    for t1, t2 in itertools.combinations(course.towers, 2):
        assert math.hypot(t1.along_m - t2.along_m, t1.left_m - t2.left_m) >= (
            t1.radius_m + t2.radius_m + gap - 1e-9
        )
    assert all(low <= t.radius_m <= low + extra for t in course.towers)


def test_forest_density_sets_the_mean_tower_count() -> None:
    """Without a hard core the count is Poisson with mean density × area (0.8 km²)."""
    counts = [len(fam.forest_course(s, 50.0, (10.0, 10.0), 0.0).towers) for s in range(200)]
    mean = sum(counts) / len(counts)
    assert mean == pytest.approx(40.0, abs=4 * math.sqrt(40.0 / 200))


points = st.tuples(st.floats(-500.0, 500.0), st.floats(-500.0, 500.0))


@settings(max_examples=60, deadline=None)
@given(vertices=st.lists(points, min_size=2, max_size=6), closed=st.booleans())
def test_a_wall_chain_has_a_cylinder_on_every_vertex_and_no_gaps(vertices, closed) -> None:
    wall = fam.Wall(tuple(vertices), closed)
    chain = fam.chain_cylinders(wall)
    centres = [(c.along_m, c.left_m) for c in chain]
    for v in vertices:
        assert min(math.dist(v, c) for c in centres) < 1e-6
    ring = [*centres, centres[0]] if closed else centres
    assert all(math.dist(p, q) <= fam.CHAIN_SPACING_M + 1e-6 for p, q in itertools.pairwise(ring))
    # Spacing below the diameter: neighbouring cylinders overlap, nothing slips through.
    assert fam.CHAIN_SPACING_M < 2.0 * fam.CHAIN_RADIUS_M


def test_an_unknown_mode_and_a_bad_gap_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="mode must be one of individual, formation"):
        fam.wall(0, tmp_path, mode="leader")
    with pytest.raises(ValueError, match="gap_m"):
        fam.close_pair(0, tmp_path, gap_m=-1.0)


def _campaign_csv(tmp_path: Path, name: str, *extra: str) -> list[dict[str, str]]:
    out = tmp_path / name
    args = ["close_pair_wide", "--seeds", "2", "--max-sim-time-s", "45", "--out", str(out)]
    assert campaign.main([*args, *extra]) == ExitCode.OK
    assert (out / "campaign.md").read_text().startswith("# Campaign: close_pair_wide")
    assert (out / "campaign.png").stat().st_size > 0
    assert sorted(p.name for p in (out / "scenarios").glob("*.toml")) == [
        f"close_pair_wide_s{s}_{m}.toml" for s in (0, 1) for m in ("formation", "individual")
    ]
    with (out / "campaign.csv").open() as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames or ()) == campaign.CSV_FIELDS
        return list(reader)


def test_a_campaign_on_the_process_pool_and_on_a_dask_cluster_gives_the_same_rows(
    tmp_path: Path, capsys
) -> None:
    distributed = pytest.importorskip("distributed")
    pool_rows = _campaign_csv(tmp_path, "pool", "--workers", "2")
    assert "4/4 runs" in capsys.readouterr().err
    assert [(r["seed"], r["mode"]) for r in pool_rows] == [
        ("0", "individual"),
        ("0", "formation"),
        ("1", "individual"),
        ("1", "formation"),
    ]
    # 45 s of a 1600 m course: past the pair (700 m ahead), short of the goal, as the table says.
    assert all(r["success"] == "false" and r["time_to_goal_s"] == "inf" for r in pool_rows)
    assert all("goal not reached" in r["failed_criteria"] for r in pool_rows)
    assert all(float(r["min_separation_m"]) > 0.0 for r in pool_rows)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        dask_rows = _campaign_csv(tmp_path, "dask", "--scheduler", cluster.scheduler_address)
    assert dask_rows == pool_rows


@pytest.mark.parametrize(
    "argv",
    [
        ["no_such_family", "--out", "x"],
        ["forest", "--out", "x", "--modes", "individual,leader"],
        ["forest", "--out", "x", "--seeds", "0"],
        ["forest", "--out", "x", "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"],
        ["forest", "--out", "x", "--max-sim-time-s", "nan"],
        ["forest"],
    ],
)
def test_bad_arguments_exit_2(argv: list[str], tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stop:
        campaign.main(argv)
    assert stop.value.code == ExitCode.USAGE
    assert "python -m tools.campaign" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_help_explains_every_flag_and_the_exit_status() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "tools.campaign", "--help"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    for flag in ("--seeds", "--first-seed", "--modes", "--out", "--workers", "--scheduler"):
        assert flag in text
    assert "--max-sim-time-s" in text and "Exit status: 0 once the campaign ran" in text
    assert all(name in text for name in fam.FAMILIES)
