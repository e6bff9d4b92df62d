"""The compiled float path equals the same code interpreted, and runs without the compiler.

The compiled entry point (:mod:`companion.law.compiled`) runs the float path's definitions
(:func:`companion.law.followers.follower_rows` and the component functions) compiled; with
``COMPILED_FLOAT_PATH`` off the cycle runs them interpreted on Python floats. Both must give
the same outputs to round-off of each output's scale (1e-12), modes, counts, flags and notes
exactly, among towers and in clear scenes, for every avoidance option; with
``NUMBA_DISABLE_JIT=1`` a new process runs the whole law interpreted and agrees.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from unittest import mock

import numba
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.law import (
    AvoidanceMethod,
    FollowerStates,
    Obstacle,
    control_cycle,
    fixed_wing_scale,
    initial_memory,
)
from companion.law import compiled as compiled_module
from companion.law import cycle as cycle_module
from tests import test_law_properties as golden
from tests.law_strategies import follower_swarm, obstacle, vec3
from tests.test_law_float_obstacles import VARIANTS, tower_scene
from tests.test_law_properties import assert_cycles_agree

_ROOT = Path(__file__).resolve().parents[1]


def _interpreted(*args):
    with mock.patch.object(cycle_module, "COMPILED_FLOAT_PATH", False):
        return control_cycle(*args)


def _compiled(*args):
    """The cycle, asserting that the compiled entry ran and the batched path did not."""
    entry = mock.Mock(wraps=cycle_module.cycle_compiled)
    with (
        mock.patch.object(cycle_module, "cycle_compiled", entry),
        mock.patch.object(cycle_module, "_followers_on_arrays", side_effect=AssertionError),
    ):
        out = control_cycle(*args)
    assert entry.call_count == 1
    return out


def _assert_same(got, want) -> None:
    assert_cycles_agree(got, want, rel=1e-12)


def test_the_entry_point_is_compiled_for_its_signature() -> None:
    """Compiled once, eagerly, for the one explicit signature (no per-call specialisation)."""
    entry = compiled_module.cycle_compiled
    assert isinstance(entry, numba.core.registry.CPUDispatcher)
    assert len(entry.signatures) == 1


@numba.njit(cache=False)
def _compiled_remainder(x: float, y: float) -> float:
    return math.remainder(x, y)


@settings(max_examples=500, deadline=None)
@given(
    x=st.floats(-1e6, 1e6, allow_nan=False) | st.sampled_from([math.pi, -math.pi, 3.0 * math.pi]),
    y=st.sampled_from([2.0 * math.pi, 1.0, 0.3]),
)
def test_compiled_remainder_is_the_ieee_remainder(x: float, y: float) -> None:
    """The ``math.remainder`` the compiled namespace gives numba (the leader's turn angle)
    equals Python's: within [−y/2, y/2] and exact, except that an exact half keeps its sign."""
    got, want = _compiled_remainder(x, y), math.remainder(x, y)
    assert abs(got) <= 0.5 * y
    if abs(want) != 0.5 * y:
        assert got == want
    else:
        assert abs(got) == abs(want)


def test_a_new_process_loads_the_compiled_code_from_the_cache() -> None:
    """This process compiled (or loaded) the entry point, so a new process finds it in the
    on-disk cache: the closure's cache key is the same in every process."""
    child = (
        "from companion.law import compiled\n"
        "stats = compiled.cycle_compiled.stats\n"
        "print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", child],
        cwd=_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["1", "0"]


@settings(max_examples=150, deadline=None)
@given(scene=tower_scene(), target=st.sampled_from([(1600.0, 0.0, 100.0), (0.0, -900.0, 40.0)]))
def test_compiled_equals_interpreted_among_towers(scene, target) -> None:
    """Followers in, entering and leaving overlapping regions with any latched mode, under
    every avoidance option: the compiled path gives the interpreted one's outputs."""
    params, towers, pos, vel, _, modes = scene
    n = pos.shape[0]
    memory = dataclasses.replace(
        initial_memory(np.array([0.0, 0.0, 100.0]), np.array([18.0, 0.0, 0.0]), n, 1, params),
        follower_modes=np.array(modes, dtype=np.int8),
    )
    args = (memory, FollowerStates(pos, vel), np.array(target), towers, params, 0.02)
    _assert_same(_compiled(*args), _interpreted(*args))


@settings(max_examples=100, deadline=None)
@given(
    swarm=follower_swarm(1, 10, spread_m=300.0, speed_max_m_s=30.0, min_separation_m=0.0),
    obstacles=st.lists(obstacle(250.0), max_size=3),
    target=vec3(2000.0),
    preset=st.sampled_from(sorted(VARIANTS)),
    dt=st.sampled_from([0.0, 0.02, 0.3]),
)
def test_compiled_equals_interpreted_in_open_scenes(swarm, obstacles, target, preset, dt) -> None:
    """Random formations (coincident followers and followers at rest included), towers
    anywhere or none, saturated envelopes: the compiled path gives the interpreted outputs."""
    pos, vel = swarm
    params = VARIANTS[preset]
    n = pos.shape[0]
    memory = initial_memory(np.array([0.0, 0.0, 100.0]), np.array([18.0, 0.0, 0.0]), n, 1, params)
    args = (memory, FollowerStates(pos, vel), target, obstacles, params, dt)
    _assert_same(_compiled(*args), _interpreted(*args))


def test_golden_scenes_through_the_interpreted_float_path() -> None:
    """The recorded outputs of the reference law also hold with the float path interpreted
    (the compiled path is what the golden test itself runs)."""
    with mock.patch.object(cycle_module, "COMPILED_FLOAT_PATH", False):
        golden.test_cycle_matches_the_recorded_outputs_of_the_reference_law()


def test_scenes_the_compiled_path_does_not_take_fall_back_to_the_batched_path() -> None:
    """An invalid follower state and the general APF go to the batched path, as before."""
    params = fixed_wing_scale()
    pos = np.array([[0.0, 30.0, 100.0], [0.0, -30.0, 100.0], [30.0, 0.0, 100.0]])
    vel = np.tile([18.0, 0.0, 0.0], (3, 1))
    memory = initial_memory(np.array([0.0, 0.0, 100.0]), np.array([18.0, 0.0, 0.0]), 3, 1, params)
    tower = [Obstacle(np.array([40.0, 0.0, 100.0]), 10.0, 50.0)]
    bad = pos.copy()
    bad[1, 2] = np.nan
    general = dataclasses.replace(
        params,
        avoidance=dataclasses.replace(params.avoidance, method=AvoidanceMethod.GENERAL_APF),
    )
    for states, law_params in (
        (FollowerStates(bad, vel), params),
        (FollowerStates(pos, vel), general),
    ):
        arrays = mock.Mock(wraps=cycle_module._followers_on_arrays)
        with mock.patch.object(cycle_module, "_followers_on_arrays", arrays):
            out = control_cycle(memory, states, [900.0, 0.0, 100.0], tower, law_params, 0.02)
        assert arrays.call_count == 1
        assert np.all(np.isfinite(out.setpoints.pitch_rad))
    assert out.diagnostics.invalid_state.tolist() == [False, False, False]


_SCENE = """
import numpy as np
from companion.law import FollowerStates, Obstacle, control_cycle, fixed_wing_scale, initial_memory
params = fixed_wing_scale()
pos = np.array([[-20.0, 25.0, 100.0], [-20.0, -25.0, 102.0], [25.0, 0.0, 98.0]])
vel = np.array([[18.0, 0.5, 0.0], [18.0, -0.5, 0.2], [17.5, 0.0, -0.1]])
memory = initial_memory(np.array([0.0, 0.0, 100.0]), np.array([18.0, 0.0, 0.0]), 3, 1, params)
towers = [Obstacle(np.array([60.0, 30.0, 100.0]), 15.0, 80.0)]
target = [1600.0, 0.0, 100.0]
rows = []
for _ in range(4):
    out = control_cycle(memory, FollowerStates(pos, vel), target, towers, params, 0.02)
    memory = out.memory
    pos = pos + 0.02 * vel
    setpoints = out.setpoints
    rows.append([setpoints.roll_ned_rad.tolist(), setpoints.pitch_rad.tolist(),
                 setpoints.thrust_frac.tolist(), out.vel_cmd_m_s.tolist(),
                 out.modes.tolist(), out.diagnostics.in_region.tolist()])
"""
_CHILD = (
    "import json, sys, numba\n"
    "from companion.law import compiled\n"
    "assert not isinstance(compiled.cycle_compiled, numba.core.registry.CPUDispatcher)\n"
    + _SCENE
    + "json.dump(rows, sys.stdout)\n"
)


def test_the_law_runs_interpreted_with_numba_disabled() -> None:
    """``NUMBA_DISABLE_JIT=1``: a new process runs the same code interpreted (the entry point
    is then a plain function) and gives the compiled outputs of this process to 1e-12."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    done = subprocess.run(
        [sys.executable, "-c", _CHILD],
        cwd=_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    child = json.loads(done.stdout)
    namespace: dict[str, object] = {}
    exec(compile(_SCENE, "<scene>", "exec"), namespace)
    here = namespace["rows"]
    assert len(child) == len(here) == 4
    assert any(any(row[5]) for row in here), "the scene must enter the tower's region"
    for got, want in zip(child, here, strict=True):
        for a, b in zip(got[:4], want[:4], strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        assert got[4:] == want[4:]
