"""The compiled kernel: its cache, its remainder, and the same code run interpreted.

:mod:`companion.law.kernel` holds every term and the cycle, compiled with numba and cached on
disk; with ``NUMBA_DISABLE_JIT=1`` a new process runs the whole law interpreted and agrees.
"""

from __future__ import annotations

import json
import math
import os

import numba
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.law import (
    FollowerStates,
    control_cycle,
    fixed_wing_scale,
    initial_memory,
    kernel,
)
from tests.processes import python_output


@settings(max_examples=500, deadline=None)
@given(
    x=st.floats(-1e6, 1e6, allow_nan=False) | st.sampled_from([math.pi, -math.pi, 3.0 * math.pi]),
    y=st.sampled_from([2.0 * math.pi, 1.0, 0.3]),
)
def test_kernel_remainder_is_the_ieee_remainder(x: float, y: float) -> None:
    """The remainder of the fixed-wing leader's turn angle equals Python's ``math.remainder``:
    within [−y/2, y/2] and exact, except that an exact half keeps its sign."""
    got, want = kernel._remainder(x, y), math.remainder(x, y)
    assert abs(got) <= 0.5 * y
    if abs(want) != 0.5 * y:
        assert got == want
    else:
        assert abs(got) == abs(want)


def test_a_new_process_loads_the_compiled_cycle_from_the_cache() -> None:
    """This process compiled (or loaded) the cycle, so a new process finds it in the on-disk
    cache when it imports the law, and its cycles, with obstacles or without, run that one
    specialisation (none compiles at a flight's first cycle)."""
    params = fixed_wing_scale()
    memory = initial_memory(np.array([0.0, 0.0, 100.0]), np.array([18.0, 0.0, 0.0]), 2, 0, params)
    states = FollowerStates(np.array([[30.0, 0.0, 100.0], [-30.0, 0.0, 100.0]]), np.ones((2, 3)))
    control_cycle(memory, states, [900.0, 0.0, 100.0], [], params, 0.02)
    child = (
        "import numpy as np\n"
        "from companion.law import FollowerStates, control_cycle, fixed_wing_scale\n"
        "from companion.law import Obstacle, initial_memory, kernel\n"
        "params = fixed_wing_scale()\n"
        "memory = initial_memory(np.zeros(3), np.array([18.0, 0.0, 0.0]), 2, 0, params)\n"
        "states = FollowerStates(np.array([[30.0, 0, 100], [-30.0, 0, 100]]), np.ones((2, 3)))\n"
        "control_cycle(memory, states, [900.0, 0.0, 100.0], [], params, 0.02)\n"
        "tower = Obstacle(np.array([60.0, 0.0, 100.0]), 15.0, 80.0)\n"
        "control_cycle(memory, states, np.zeros(3), [tower], params, 0.02)\n"
        "stats = kernel.cycle.stats\n"
        "print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))\n"
        "print(len(kernel.cycle.signatures))\n"
    )
    assert python_output(child, timeout_s=300).split() == ["1", "0", "1"]


def test_the_cycle_is_compiled() -> None:
    """Without ``NUMBA_DISABLE_JIT`` the cycle is a numba dispatcher."""
    assert isinstance(kernel.cycle, numba.core.registry.CPUDispatcher)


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
    "from companion.law import kernel\n"
    "assert not isinstance(kernel.cycle, numba.core.registry.CPUDispatcher)\n"
    + _SCENE
    + "json.dump(rows, sys.stdout)\n"
)


def test_the_law_runs_interpreted_with_numba_disabled() -> None:
    """``NUMBA_DISABLE_JIT=1``: a new process runs the same code interpreted (the kernel is
    then a plain function) and gives the compiled outputs of this process to 1e-12."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    child = json.loads(python_output(_CHILD, timeout_s=120, env=env))
    namespace: dict[str, object] = {}
    exec(compile(_SCENE, "<scene>", "exec"), namespace)
    here = namespace["rows"]
    assert len(child) == len(here) == 4
    assert any(any(row[5]) for row in here), "the scene must enter the tower's region"
    for got, want in zip(child, here, strict=True):
        for a, b in zip(got[:4], want[:4], strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        assert got[4:] == want[4:]
